"""The estimator, detector and controller stages of the graph as plain Python.

Each stage is what its ROS node computes in one step, built from the node's flat parameter
dict; the nodes and the pure-Python loop both use these, so they give the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

from readhesion_common.flat import FieldSpec, config_from_values, field_specs, flatten
from readhesion_controller.controllers import ControllerInputs, TorqueCommand
from readhesion_controller.detector import (
    DetectorConfig,
    TorqueSensor,
    TorqueSensorConfig,
    VibrationDetector,
    VibrationResult,
)
from readhesion_controller.kalman import KalmanConfig, TorsionEstimate, TorsionKalmanEstimator
from readhesion_controller.registry import REFERENCE_SPEED, controller_names, controller_spec
from readhesion_controller.watchdog import Watchdog, WatchdogConfig


class EstimatorStage:
    """Kalman torsion estimator on the measured motor-side wheel speed (section 5.2)."""

    def __init__(self, config: KalmanConfig) -> None:
        self.config = config
        self.core = TorsionKalmanEstimator(config)

    @staticmethod
    def default_parameters() -> dict[str, Any]:
        """Every parameter with its default."""
        return flatten(KalmanConfig(), "kalman.")

    @staticmethod
    def parameter_specs() -> dict[str, FieldSpec]:
        """Unit, range and meaning of each parameter."""
        return field_specs(KalmanConfig(), "kalman.")

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> EstimatorStage:
        """The stage a flat parameter dict describes."""
        return cls(config_from_values(KalmanConfig(), values, "kalman."))

    def step(self, omega: float, valid: bool, fresh: bool) -> TorsionEstimate:
        """One filter step; an invalid sample makes it predict only."""
        return self.core.update(omega if valid else math.nan, fresh=fresh)


class DetectorStage:
    """Vibration magnitude at f_n of the configured input (sections 5.1, 6.1, appendix A)."""

    def __init__(self, config: DetectorConfig, sensor: TorqueSensorConfig) -> None:
        self.config = config
        self.core = VibrationDetector(config)
        self.sensor = TorqueSensor(sensor)

    @staticmethod
    def default_parameters() -> dict[str, Any]:
        """Every parameter with its default."""
        return {
            **flatten(DetectorConfig(), "detector."),
            **flatten(TorqueSensorConfig(), "torque_sensor."),
        }

    @staticmethod
    def parameter_specs() -> dict[str, FieldSpec]:
        """Unit, range and meaning of each parameter."""
        return {
            **field_specs(DetectorConfig(), "detector."),
            **field_specs(TorqueSensorConfig(), "torque_sensor."),
        }

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> DetectorStage:
        """The stage a flat parameter dict describes."""
        return cls(
            config_from_values(DetectorConfig(), values, "detector."),
            config_from_values(TorqueSensorConfig(), values, "torque_sensor."),
        )

    @property
    def uses_plant_state(self) -> bool:
        """True for the sensor variants that read the shaft torque or both wheel speeds."""
        return self.config.input != "kalman"

    def step(
        self,
        estimated_torque: float = 0.0,
        shaft_torque: float = 0.0,
        omega_right: float = 0.0,
        omega_left: float = 0.0,
    ) -> VibrationResult:
        """One detector step on the selected input."""
        source = self.config.input
        if source == "kalman":
            x = estimated_torque
        elif source == "torque_sensor":
            x = self.sensor.measure(shaft_torque)
        else:
            x = omega_right - omega_left
        return self.core.update(x)


class ControllerStage:
    """The torque-reduction controller chosen by name from the registry
    (readhesion_controller.registry), guarded by the input watchdog (readhesion_controller.
    watchdog) unless its entry opts out (the unprotected 'none' baseline)."""

    def __init__(self, name: str, config: Any = None, watchdog: WatchdogConfig | None = None):
        self.spec = controller_spec(name)
        self.name = name
        self.core = self.spec.build(config)
        self.reference_radius = float(getattr(config, "wheel_radius", 0.5))
        self.previous_command = math.nan
        self.watchdog = Watchdog(watchdog if self.spec.watchdog else WatchdogConfig(enabled=False))

    @staticmethod
    def default_parameters() -> dict[str, Any]:
        """Every parameter of every registered controller (and the watchdog) with its default."""
        values: dict[str, Any] = {"controller": "peak_seeking"}
        for name in controller_names():
            spec = controller_spec(name)
            if spec.config is not None:
                values.update(flatten(spec.config(), spec.prefix))
        values.update(flatten(WatchdogConfig(), "watchdog."))
        return values

    @staticmethod
    def parameter_specs() -> dict[str, FieldSpec]:
        """Unit, range and meaning of each controller's and the watchdog's parameters."""
        specs: dict[str, FieldSpec] = {}
        for name in controller_names():
            entry = controller_spec(name)
            if entry.config is not None:
                specs.update(field_specs(entry.config(), entry.prefix))
        specs.update(field_specs(WatchdogConfig(), "watchdog."))
        return specs

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> ControllerStage:
        """The stage a flat parameter dict describes."""
        name = str(values.get("controller", "peak_seeking"))
        spec = controller_spec(name)
        config = None
        if spec.config is not None:
            config = config_from_values(spec.config(), values, spec.prefix)
        return cls(name, config, config_from_values(WatchdogConfig(), values, "watchdog."))

    @property
    def needs_reference(self) -> bool:
        """The controller reads the trailer-axle reference speed (its registry entry says so)."""
        return self.spec.needs(REFERENCE_SPEED)

    def step(
        self,
        t: float,
        driver_demand: float,
        omega: float,
        speed_valid: bool,
        magnitude: float,
        slip: bool,
        reference_omega: float = math.nan,
        reference_valid: bool = False,
        *,
        time_since_last_edge: float = 0.0,
        speed_present: bool = True,
        vibration_present: bool = True,
    ) -> TorqueCommand:
        """One controller step; the command is finite and within [0, demand].

        A missing input (``*_present`` False: lost, late or rejected) reaches the controller
        as 'no information' (speed invalid, no vibration, no slip) and the watchdog decides
        whether the command is still the controller's.
        """
        if not speed_present:
            omega, speed_valid = math.nan, False
        if not vibration_present:
            magnitude, slip = 0.0, False
        inputs = ControllerInputs(
            t=t,
            driver_demand=driver_demand,
            measured_wheel_speed=omega,
            speed_valid=speed_valid,
            vibration_magnitude=magnitude,
            slip_flag=slip,
            reference_speed=reference_omega * self.reference_radius,
            reference_valid=reference_valid,
            previous_command=self.previous_command,
        )
        out = self.core.update(inputs)
        state = self.watchdog.update(
            t, speed_present, omega, speed_valid, time_since_last_edge, vibration_present
        )
        if state != "normal":
            command = self.watchdog.shape(out.driver_demand, out.command, self.previous_command)
            if self.watchdog.state != "normal":
                failsafe = self.watchdog.state == "failsafe"
                out = TorqueCommand(
                    out.driver_demand,
                    out.driver_demand - command,
                    command,
                    "failsafe" if failsafe else "restoring",
                    out.controller,
                    self.watchdog.reason if failsafe else "",
                )
        self.previous_command = out.command
        return out
