"""From a scenario to the graph's node parameters: the one place where a test case, the
cores' defaults and the controller package's tuning rules meet.

Everything a scenario does not fix comes from a documented rule (readhesion_controller.tuning):
the Kalman filter and band-pass follow the axle's f_n, the detection threshold follows the
speed sensor (calibrated on a slip-free run through that very sensor), the PI gains follow the
threshold, the baselines follow the vehicle. ``controller.params`` in the scenario overrides
any controller parameter by name.
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from typing import Any

import readhesion_controller.tuning as tuning
from encoder_emulator.encoder import EncoderConfig, ToothedWheelEncoder
from encoder_emulator.speed import SpeedConfig, make_speed_sensor
from readhesion_bringup.faults import apply_faults
from readhesion_bringup.graph import GraphPlan, NodePlan
from readhesion_bringup.scenario import Scenario, ScenarioError
from readhesion_common import topics as tp
from readhesion_common.axle import stiffness_for_frequency
from readhesion_common.flat import config_from_values, flatten
from readhesion_controller.detector import DetectorConfig, TorqueSensorConfig
from readhesion_controller.kalman import KalmanConfig
from readhesion_controller.registry import REFERENCE_SPEED, TuningInputs, controller_spec
from traction_plant.demand import DriverDemandProfile
from traction_plant.plant_parameters import default_plant_parameters, plant_parameters

# Trailer-axle encoder of a controller that reads the reference speed: an ordinary 100
# pulses/rev axle encoder with pulse timing (the same sensor class as the motor-side one; KPIS.md).
TRAILER_ENCODER = EncoderConfig(pulses_per_rev=100, mounting="axle", seed=7)
TRAILER_SPEED = SpeedConfig(method=3)


def plant_node_parameters(s: Scenario) -> dict[str, Any]:
    """The plant node's parameters for scenario ``s``."""
    model = s.wheelset_model
    defaults = default_plant_parameters(model)
    values: dict[str, Any] = {"initial_vehicle_speed": s.initial_speed_mps}
    if model in ("lumped", "comprehensive") and "wheelset.stiffness" in defaults:
        values["wheelset.stiffness"] = stiffness_for_frequency(
            s.natural_frequency_hz,
            defaults["wheelset.inertia_left"],
            defaults["wheelset.inertia_right"],
        )
        values["wheelset.damping"] = s.shaft_damping
    if model == "distributed":
        from traction_plant.distributed import ShaftParameters, shaft_radius_for_frequency

        shaft = ShaftParameters()
        values["wheelset.shaft.radius"] = shaft_radius_for_frequency(s.natural_frequency_hz, shaft)
        values["wheelset.n_torsional_modes"] = s.distributed_modes
    for wheel, schedule in (("left", s.contact_left), ("right", s.contact_right)):
        values[f"contact.{wheel}.times"] = [c.t for c in schedule]
        values[f"contact.{wheel}.laws"] = [c.law for c in schedule]
        values[f"contact.{wheel}.ramps"] = [c.ramp_s for c in schedule]
    values["inverter.model"] = s.inverter
    values["drive.rotor_angle_source"] = s.rotor_angle
    values["drive.encoder_pulses_per_rev"] = s.speed_sensor.pulses_per_rev
    values["track.irregularity"] = s.track_irregularity
    values["track.seed"] = s.track_seed
    try:
        return plant_parameters(values, model)
    except ValueError as exc:
        raise ScenarioError(f"scenario {s.name}: plant: {exc}") from None


def encoder_configs(s: Scenario) -> tuple[EncoderConfig, SpeedConfig]:
    """The motor-side wheel's speed sensor."""
    spec = s.speed_sensor
    encoder = EncoderConfig(
        pulses_per_rev=spec.pulses_per_rev,
        mounting=spec.mounting,  # type: ignore[arg-type]
        quadrature=spec.quadrature,
        count_both_edges=spec.count_both_edges,
        counter_clock_s=spec.counter_clock_s,
        missing_pulse_probability=spec.missing_pulse_probability,
        pitch_error_rms_rad=spec.pitch_error_rms_rad,
        jitter_rms_s=spec.jitter_rms_s,
        seed=s.seed,
    )
    method = 0 if spec.type == "ideal" else spec.method
    speed = SpeedConfig(method=method, noise_rms_rad_s=spec.noise_rms_rad_s, seed=s.seed)
    return encoder, speed


@lru_cache(maxsize=64)
def calibrated_threshold(
    encoder: EncoderConfig,
    speed: SpeedConfig,
    detector: DetectorConfig,
    kalman: KalmanConfig,
    initial_speed_mps: float,
    wheel_radius: float,
) -> float:
    """Detection threshold for this sensor: tuning.calibrate_threshold on the magnitude a
    slip-free, accelerating wheel produces through the very encoder and speed method of the
    run (thesis 6.2: an encoder needs a higher threshold than the ideal sensor's 10 N m)."""
    if speed.method == 0 and speed.noise_rms_rad_s == 0.0:
        return tuning.THESIS_IDEAL_THRESHOLD
    enc = ToothedWheelEncoder(encoder)
    sensor = make_speed_sensor(speed, encoder)
    state: dict[str, float] = {"t": 0.0, "theta": 0.0, "omega": initial_speed_mps / wheel_radius}

    def speed_of_sensor(t: float, theta: float) -> tuple[float, bool]:
        omega = (theta - state["theta"]) / (t - state["t"]) if t > state["t"] else state["omega"]
        step = enc.step(state["t"], state["theta"], state["omega"], t, theta, omega)
        state.update(t=t, theta=theta, omega=omega)
        m = sensor.update(t, step)
        return (m.omega if m.valid else float("nan")), m.method == 0 or step.new_edges > 0

    samples, fresh = tuning.encoder_calibration_speed(
        speed_of_sensor, max(initial_speed_mps, 0.1), wheel_radius=wheel_radius
    )
    return float(tuning.calibrate_threshold(detector, samples, kalman, fresh=fresh))


MAX_SENSOR_FLOOR_MPS = 5.0 / 3.6
"""A speed sensor that resolves nothing below 5 km/h (walking pace) cannot protect a start;
a scenario that starts slower than such a floor is refused by `scenarios --validate`."""


def sensor_floor_rad_s(encoder: EncoderConfig, speed: SpeedConfig) -> float:
    """The lowest axle speed the sensor reports as valid: one count per speed timeout
    (below it no edge comes within timeout_s and every method says invalid); 0 for the ideal
    sensor."""
    if speed.method == 0:
        return 0.0
    return encoder.wheel_angle_per_count_rad / speed.timeout_s


def sensor_support(s: Scenario) -> tuple[str, str]:
    """(refusal, notes) on whether the scenario's speed sensor can support the controller:
    a refusal when the sensor resolves nothing at the scenario's speed and its floor is above
    walking pace (the controller would be blind for the whole run); a note when the run
    starts below the floor (no speed until the train is faster), or below one count per
    counting window of methods 1 and 2 (their speed is quantisation noise there)."""
    if not controller_spec(s.controller).watchdog or s.speed_sensor.type == "ideal":
        return "", ""
    encoder, speed = encoder_configs(s)
    radius = float(plant_node_parameters(s).get("wheelset.wheel_radius", 0.5))
    v0 = s.initial_speed_mps
    sensor = f"speed_sensor ({s.speed_sensor.pulses_per_rev} pulses/rev, method {speed.method})"
    notes = []
    floor_mps = sensor_floor_rad_s(encoder, speed) * radius
    if floor_mps > v0:
        text = (
            f"{sensor} resolves nothing below {floor_mps * 3.6:.3g} km/h (one count per "
            f"{speed.timeout_s:g} s) and the run starts at {v0 * 3.6:g} km/h"
        )
        if floor_mps > MAX_SENSOR_FLOOR_MPS:
            return f"{text}: the controller cannot be supported (more pulses per revolution)", ""
        notes.append(f"{text}: the controller has no speed until then (watched from there on)")
    if speed.method in (1, 2):
        window = speed.period_s if speed.method == 1 else speed.window_steps * 1e-3
        count_mps = encoder.wheel_angle_per_count_rad / window * radius
        if count_mps > v0:
            notes.append(
                f"{sensor} counts over {window * 1e3:g} ms: below {count_mps * 3.6:.3g} km/h a "
                f"window holds at most one count and the speed is quantisation noise (false "
                f"slip detections possible); method 3 (pulse timing) resolves a start"
            )
    return "", "; ".join(notes)


def speed_quantum(encoder: EncoderConfig, speed: SpeedConfig) -> tuple[float, float]:
    """The measured speed's quantum for this sensor (tuning.speed_quantum): the noise floor the
    thesis controller's re-slip guard is calibrated against."""
    counts = encoder.pulses_per_rev * (encoder.gear_ratio if encoder.mounting == "motor" else 1.0)
    if encoder.count_both_edges:
        counts *= 4.0 if encoder.quadrature else 2.0
    window = speed.period_s if speed.method == 1 else speed.window_steps * 1e-3
    clock = speed.counter_clock_s or encoder.counter_clock_s
    return tuning.speed_quantum(speed.method, counts, clock, window, speed.noise_rms_rad_s)


def controller_config(
    s: Scenario,
    threshold: float,
    encoder_rate_hz: float | None,
    quantum: tuple[float, float] = (0.0, 0.0),
    count_angle_rad: float = 0.0,
) -> Any:
    """The controller's config from its registered tuning rule, then the scenario's overrides."""
    spec = controller_spec(s.controller)
    facts = TuningInputs(
        natural_frequency_hz=s.natural_frequency_hz,
        threshold=threshold,
        speed_quantum=quantum,
        encoder_pulse_rate_hz=encoder_rate_hz,
        reference_quantum=speed_quantum(TRAILER_ENCODER, TRAILER_SPEED),
        speed_error=tuning.speed_error_terms(
            s.speed_sensor.pulses_per_rev * (4.0 if s.speed_sensor.mounting == "motor" else 1.0),
            s.speed_sensor.pitch_error_rms_rad,
            s.speed_sensor.jitter_rms_s,
        ),
        count_angle_rad=count_angle_rad,
    )
    config = spec.tuned(facts)
    if config is None:
        if s.controller_params:
            raise ScenarioError(
                f"scenario {s.name}: controller.params: {s.controller!r} takes no parameters"
            )
        return None
    known = {f.name for f in dataclasses.fields(config)}
    for key in s.controller_params:
        if key not in known:
            raise ScenarioError(
                f"scenario {s.name}: controller.params.{key}: unknown parameter of "
                f"{type(config).__name__} (known: {', '.join(sorted(known))})"
            )
    try:
        return config_from_values(config, dict(s.controller_params))
    except ValueError as exc:
        raise ScenarioError(f"scenario {s.name}: controller.params: {exc}") from None


def build_plan(s: Scenario, mode: str = "lockstep", record: bool = True) -> GraphPlan:
    """Every node of the run with its parameters."""
    plant = plant_node_parameters(s)
    plant.update(mode=mode, duration_s=s.duration_s)
    wheel_radius = float(plant.get("wheelset.wheel_radius", 0.5))
    gear_ratio = float(plant["gear_ratio"])
    encoder, speed = encoder_configs(s)
    kalman = tuning.kalman_config(s.natural_frequency_hz)
    detector = tuning.detector_config(s.natural_frequency_hz)
    selection: dict[str, Any] = {"input": s.detector_input, "method": s.detector_method}
    detector = dataclasses.replace(detector, **selection)
    if s.detector_threshold is not None:
        threshold = s.detector_threshold
    elif s.detector_input == "kalman":
        threshold = calibrated_threshold(
            encoder, speed, detector, kalman, s.initial_speed_mps, wheel_radius
        )
    else:
        threshold = detector.threshold
    detector = dataclasses.replace(detector, threshold=threshold)
    encoder_rate = None
    if speed.method != 0:
        encoder_rate = s.initial_speed_mps / wheel_radius * encoder.pulses_per_rev / (2 * 3.14159)
    count_angle = encoder.wheel_angle_per_count_rad if speed.method == 3 else 0.0
    controller = controller_config(
        s, threshold, encoder_rate, speed_quantum(encoder, speed), count_angle
    )
    demand = DriverDemandProfile(
        torque_max=s.driver_torque_nm,
        mode="constant" if s.driver_profile == "constant" else "profile",
    )
    nodes = [
        NodePlan("plant", "plant", plant),
        NodePlan(
            "encoder",
            "encoder",
            {**flatten(encoder, "encoder."), **flatten(speed, "speed."), "source": "wheel"},
        ),
        NodePlan(
            "driver",
            "driver",
            {**flatten(demand, "demand."), "gear_ratio": gear_ratio, "wheel_radius": wheel_radius},
        ),
        NodePlan("estimator", "estimator", flatten(kalman, "kalman.")),
        NodePlan(
            "detector",
            "detector",
            {
                **flatten(detector, "detector."),
                **flatten(TorqueSensorConfig(seed=s.seed), "torque_sensor."),
            },
        ),
    ]
    spec = controller_spec(s.controller)
    controller_params: dict[str, Any] = {"controller": s.controller}
    if controller is not None:
        controller_params.update(flatten(controller, spec.prefix))
    if spec.watchdog and speed.method != 0:
        controller_params["watchdog.low_speed_rad_s"] = 2.0 * sensor_floor_rad_s(encoder, speed)
    nodes.append(NodePlan("controller", "controller", controller_params))
    if spec.needs(REFERENCE_SPEED):
        nodes.append(
            NodePlan(
                "trailer_encoder",
                "encoder",
                {
                    **flatten(TRAILER_ENCODER, "encoder."),
                    **flatten(TRAILER_SPEED, "speed."),
                    "source": "trailer",
                    "wheel_radius": wheel_radius,
                },
            )
        )
    if mode == "realtime":
        for node in nodes:
            if node.kind != "plant":
                node.parameters["input_queue_depth"] = tp.REALTIME_INPUT_DEPTH
    plan = GraphPlan(nodes, s.duration_s)
    if record:
        per_step = plan.per_step_topics()
        topics = [*per_step, tp.DIAGNOSTICS.name]  # per_step has step_timing in real time
        metadata = {
            "scenario": s.name,
            "scenario_file": s.source,
            "controller": s.controller,
            "mode": mode,
            "gear_ratio": repr(gear_ratio),
            "wheel_radius": repr(wheel_radius),
            "equivalent_mass": repr(equivalent_mass(plant)),
            "rotating_inertia": repr(rotating_inertia(plant)),
            "expected_topics": ",".join(per_step),
            "node_parameters": json.dumps(
                {n.name: {"kind": n.kind, "parameters": n.parameters} for n in nodes}
            ),
        }
        if s.event_time_s is not None:
            metadata["t_event_s"] = repr(s.event_time_s)
        nodes.append(NodePlan("recorder", "recorder", {"topics": topics}, metadata))
    for node in nodes:  # after the metadata: a replay's re-run nodes claim their inputs
        if node.kind != "recorder":
            node.parameters["expected_publishers"] = plan.expected_publishers(node)
    apply_faults(plan, s, mode)
    return plan


def equivalent_mass(plant: dict[str, Any]) -> float:
    """Translating mass per wheelset [kg]: the wheelset plus its share of the vehicle."""
    return float(plant["vehicle.wheelset_mass"]) + float(plant["vehicle.vehicle_share"]) * float(
        plant["vehicle.vehicle_mass"]
    )


def rotating_inertia(plant: dict[str, Any]) -> float:
    """Rotating inertia at the wheels [kg m^2]: both wheels, the motor-side one with the rotor
    reflected through the gearing (Tables 2.1, 3.2: 62.8 + 133.2), of the lumped or the
    comprehensive wheelset."""
    prefix = "wheelset.torsional." if "wheelset.torsional.inertia_left" in plant else "wheelset."
    return float(plant[prefix + "inertia_left"]) + float(plant[prefix + "inertia_right"])
