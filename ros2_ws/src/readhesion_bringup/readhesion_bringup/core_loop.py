"""The whole graph of a run as one plain Python loop: the same stages, built from the same node
parameters (a GraphPlan), called in the order the lockstep graph calls them.

It exists for speed (tuning, detection maps, closed-loop tests without DDS) and as a witness:
the ROS graph in lockstep must record exactly what this loop returns
(tests/test_graph_lockstep.py compares them).
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from encoder_emulator.stage import EncoderStage
from readhesion_bringup.driver import DriverStage
from readhesion_bringup.graph import GraphPlan
from readhesion_common.topics import STEP_NS
from readhesion_controller.stages import ControllerStage, DetectorStage, EstimatorStage
from traction_plant.core import OUT_FIELDS
from traction_plant.plant import TractionPlant
from traction_plant.plant_parameters import PlantRunConfig, field_names, plant_config_from_values

# expected_publishers: the ROS shell's publisher gate (readhesion_common.publishers), no config
PLANT_PARAMETERS_NOT_CONFIG = (*field_names(PlantRunConfig), "expected_publishers")
STAGE_FIELDS = (
    "t",
    "omega_measured",
    "speed_valid",
    "torsional_torque",
    "magnitude",
    "threshold",
    "slip",
    "driver_demand",
    "reduction",
    "command",
    "reducing",
)
"""What the loop keeps of the stages each step (``t`` is the step's stamp, not the plant's)."""
(
    I_THETA_R,
    I_OMEGA_R,
    I_POSITION,
    I_SPEED,
    I_ROTOR_SPEED,
    I_SHAFT_TORQUE,
    I_OMEGA_L,
) = (
    OUT_FIELDS.index(name)
    for name in (
        "theta_right",
        "omega_right",
        "vehicle_position",
        "vehicle_speed",
        "rotor_speed",
        "shaft_torque",
        "omega_left",
    )
)


def plant_from_parameters(values: dict) -> TractionPlant:
    """The plant the plant node builds from its parameters."""
    config = {k: v for k, v in values.items() if k not in PLANT_PARAMETERS_NOT_CONFIG}
    return TractionPlant(plant_config_from_values(config))


def run_core_loop(plan: GraphPlan) -> dict[str, np.ndarray]:
    """Run the plan's graph without ROS; arrays named like the recorded message fields, plus
    ``reducing`` (1.0 where the controller's mode is 'reducing': its own slip state)."""
    p = {n.name: n.parameters for n in plan.nodes}
    plant = plant_from_parameters(p["plant"])
    encoder = EncoderStage.from_parameters(p["encoder"])
    trailer = EncoderStage.from_parameters(p["trailer_encoder"]) if "trailer_encoder" in p else None
    driver = DriverStage.from_parameters(p["driver"])
    estimator = EstimatorStage.from_parameters(p["estimator"])
    detector = DetectorStage.from_parameters(p["detector"])
    controller = ControllerStage.from_parameters(p["controller"])
    steps = round(plan.duration_s / (STEP_NS * 1e-9))
    # The plant's numeric fields are copied as bytes, the stages' outputs appended to one
    # float array: per-step numpy element stores cost more than the stages.
    plant_rows = bytearray()
    keep_plant = plant_rows.extend
    plant_state = plant.outputs
    stage_rows = array("d")
    keep_stages = stage_rows.extend
    encoder_step = encoder.step
    trailer_step = trailer.step if trailer is not None else None
    demand_torque = driver.torque
    estimate = estimator.step
    detect = detector.step
    on_plant_state = detector.uses_plant_state
    control = controller.step
    advance = plant.advance
    nan = math.nan
    step_ns = STEP_NS
    s = plant.sample()
    theta_r, omega_r, position, speed = (
        s.theta_right,
        s.omega_right,
        s.vehicle_position,
        s.vehicle_speed,
    )
    rotor_speed, shaft_torque, omega_l = s.rotor_speed, s.shaft_torque, s.omega_left
    for k in range(steps):
        t = k * step_ns * 1e-9
        enc = encoder_step(t, theta_r, omega_r, position, speed)
        measured = enc.speed
        ref_omega, ref_valid = nan, False
        if trailer_step is not None:
            ref = trailer_step(t, theta_r, omega_r, position, speed).speed
            ref_omega, ref_valid = ref.omega, ref.valid
        demand = demand_torque(t, rotor_speed)
        torsion = estimate(measured.omega, measured.valid, enc.fresh).torsional_torque
        if on_plant_state:
            vib = detect(shaft_torque=shaft_torque, omega_right=omega_r, omega_left=omega_l)
        else:
            vib = detect(estimated_torque=torsion)
        cmd = control(
            t,
            demand,
            measured.omega,
            measured.valid,
            vib.magnitude,
            vib.slip,
            ref_omega,
            ref_valid,
            time_since_last_edge=measured.time_since_last_edge_s,
        )
        keep_plant(plant_state.tobytes())
        keep_stages(
            (
                t,
                measured.omega,
                measured.valid,
                torsion,
                vib.magnitude,
                vib.threshold,
                vib.slip,
                cmd.driver_demand,
                cmd.reduction,
                cmd.command,
                cmd.mode == "reducing",
            )
        )
        if k + 1 < steps:
            v = advance(cmd.command)
            theta_r, omega_r, position, speed = (
                v[I_THETA_R],
                v[I_OMEGA_R],
                v[I_POSITION],
                v[I_SPEED],
            )
            rotor_speed, shaft_torque, omega_l = v[I_ROTOR_SPEED], v[I_SHAFT_TORQUE], v[I_OMEGA_L]
    plant_table = np.frombuffer(plant_rows, dtype=np.float64).reshape(steps, len(OUT_FIELDS))
    stage_table = np.frombuffer(stage_rows, dtype=np.float64).reshape(steps, len(STAGE_FIELDS))
    out = dict(zip(OUT_FIELDS, plant_table.T.copy(), strict=True))
    out.update(zip(STAGE_FIELDS, stage_table.T.copy(), strict=True))
    return out
