"""The whole graph of a run as one plain Python loop: the same stages, built from the same node
parameters (a GraphPlan), called in the order the lockstep graph calls them.

It exists for speed (tuning, detection maps, closed-loop tests without DDS) and as a witness:
the ROS graph in lockstep must record exactly what this loop returns
(tests/test_graph_lockstep.py compares them).
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np

from encoder_emulator.stage import EncoderStage
from readhesion_bringup.driver import DriverStage
from readhesion_bringup.graph import GraphPlan
from readhesion_common.topics import STEP_NS
from readhesion_controller.stages import ControllerStage, DetectorStage, EstimatorStage
from traction_plant.plant import PlantSample, TractionPlant
from traction_plant.plant_parameters import PlantRunConfig, field_names, plant_config_from_values

# expected_publishers: the ROS shell's publisher gate (readhesion_common.publishers), no config
PLANT_PARAMETERS_NOT_CONFIG = (*field_names(PlantRunConfig), "expected_publishers")
NUMERIC_SAMPLE_FIELDS = tuple(
    f.name for f in fields(PlantSample) if f.type in ("float", float) or f.name == "t"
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
    names = (
        *NUMERIC_SAMPLE_FIELDS,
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
    out = {name: np.empty(steps) for name in names}
    sample = plant.sample()
    for k in range(steps):
        t = k * STEP_NS * 1e-9
        enc = encoder.step(
            t,
            sample.theta_right,
            sample.omega_right,
            sample.vehicle_position,
            sample.vehicle_speed,
        )
        ref_omega, ref_valid = math.nan, False
        if trailer is not None:
            ref = trailer.step(
                t,
                sample.theta_right,
                sample.omega_right,
                sample.vehicle_position,
                sample.vehicle_speed,
            )
            ref_omega, ref_valid = ref.speed.omega, ref.speed.valid
        demand = driver.step(t, sample.rotor_speed)
        estimate = estimator.step(enc.speed.omega, enc.speed.valid, enc.fresh)
        if detector.uses_plant_state:
            vib = detector.step(
                shaft_torque=sample.shaft_torque,
                omega_right=sample.omega_right,
                omega_left=sample.omega_left,
            )
        else:
            vib = detector.step(estimated_torque=estimate.torsional_torque)
        cmd = controller.step(
            t,
            demand.torque,
            enc.speed.omega,
            enc.speed.valid,
            vib.magnitude,
            vib.slip,
            ref_omega,
            ref_valid,
            time_since_last_edge=enc.speed.time_since_last_edge_s,
        )
        for name in NUMERIC_SAMPLE_FIELDS:
            out[name][k] = getattr(sample, name)
        out["t"][k] = t
        out["omega_measured"][k] = enc.speed.omega
        out["speed_valid"][k] = enc.speed.valid
        out["torsional_torque"][k] = estimate.torsional_torque
        out["magnitude"][k] = vib.magnitude
        out["threshold"][k] = vib.threshold
        out["slip"][k] = vib.slip
        out["driver_demand"][k] = cmd.driver_demand
        out["reduction"][k] = cmd.reduction
        out["command"][k] = cmd.command
        out["reducing"][k] = cmd.mode == "reducing"
        if k + 1 < steps:
            sample = plant.step(cmd.command)
    return out
