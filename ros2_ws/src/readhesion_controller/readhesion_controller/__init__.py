"""Kalman torsion estimator, vibration detector, PI re-adhesion controller and baselines.

Pure-Python cores (no rclpy): thesis sections 5.1-5.2 and 6.1, baselines of section 1.4.
"""

from .controllers import (
    ControllerInputs,
    CreepSpeedConfig,
    CreepSpeedController,
    DisturbanceObserverConfig,
    DisturbanceObserverController,
    NoController,
    ReadhesionConfig,
    ThesisController,
    TorqueCommand,
)
from .detector import (
    DetectorConfig,
    TorqueSensor,
    TorqueSensorConfig,
    VibrationDetector,
    VibrationResult,
)
from .kalman import KalmanConfig, TorsionEstimate, TorsionKalmanEstimator
from .registry import (
    ControllerSpec,
    TuningInputs,
    controller_names,
    controller_spec,
    make_controller,
    register,
)

__all__ = [
    "ControllerInputs",
    "ControllerSpec",
    "CreepSpeedConfig",
    "CreepSpeedController",
    "DetectorConfig",
    "DisturbanceObserverConfig",
    "DisturbanceObserverController",
    "KalmanConfig",
    "NoController",
    "ReadhesionConfig",
    "ThesisController",
    "TorqueCommand",
    "TorqueSensor",
    "TorqueSensorConfig",
    "TorsionEstimate",
    "TorsionKalmanEstimator",
    "TuningInputs",
    "VibrationDetector",
    "VibrationResult",
    "controller_names",
    "controller_spec",
    "make_controller",
    "register",
]
