"""The driver stage (pure): the traction control unit's torque demand from time and its own
motor speed (section 4.1.2, Fig 4.2), never the plant's true vehicle speed."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from readhesion_common.flat import FieldSpec, config_from_values, field_specs, flatten
from traction_plant.demand import DriverDemandProfile


def demand_phase(profile: DriverDemandProfile, t: float, speed: float) -> str:
    """Which region of Fig 4.2 the demand is in at time t [s] and speed [m/s]."""
    if t < profile.t0:
        return "idle"
    if profile.mode == "constant":
        return "constant_torque"
    if profile.max_speed - abs(speed) < profile.speed_band:
        return "constant_speed"
    if abs(speed) > profile.base_speed:
        return "constant_power"
    if t < profile.t0 + profile.ramp_time:
        return "ramp"
    return "constant_torque"


@dataclass
class Demand:
    """One demand sample."""

    torque: float
    phase: str


class DriverStage:
    """Demand profile evaluated at the speed the drive measures (rotor speed / gear * r)."""

    def __init__(self, profile: DriverDemandProfile, gear_ratio: float, wheel_radius: float):
        if not (gear_ratio > 0 and wheel_radius > 0):
            raise ValueError(
                f"gear_ratio = {gear_ratio}, wheel_radius = {wheel_radius}: must be > 0"
            )
        self.profile, self.gear_ratio, self.wheel_radius = profile, gear_ratio, wheel_radius

    @staticmethod
    def default_parameters() -> dict[str, Any]:
        """Every parameter with its default."""
        return {**flatten(DriverDemandProfile(), "demand."), "gear_ratio": 4.0, "wheel_radius": 0.5}

    @staticmethod
    def parameter_specs() -> dict[str, FieldSpec]:
        """Unit, range and meaning of the demand profile's parameters."""
        return field_specs(DriverDemandProfile(), "demand.")

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> DriverStage:
        """The stage a flat parameter dict describes."""
        return cls(
            config_from_values(DriverDemandProfile(), values, "demand."),
            float(values.get("gear_ratio", 4.0)),
            float(values.get("wheel_radius", 0.5)),
        )

    def step(self, t: float, rotor_speed: float) -> Demand:
        """Demand at time t [s] for the drive's rotor speed [rad/s]."""
        speed = rotor_speed / self.gear_ratio * self.wheel_radius
        return Demand(float(self.profile.torque(t, speed)), demand_phase(self.profile, t, speed))

    def torque(self, t: float, rotor_speed: float) -> float:
        """The torque of step(t, rotor_speed), without its phase."""
        return float(self.profile.torque(t, rotor_speed / self.gear_ratio * self.wheel_radius))
