"""Driver's torque demand profile (thesis section 4.1.2, Figs 4.2-4.3)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from readhesion_common.flat import check_fields, spec

__all__ = ["DriverDemandProfile"]

_BASE_SPEED_DEFAULT = 2.0 * math.pi * 80.0 / 3.0 / 4.0 * 0.5
"""Vehicle speed at the motor's base speed, m/s: 80 Hz synchronous speed / 3 pole pairs /
gear ratio 4 * wheel radius 0.5 m = 20.9 m/s (75.4 km/h)."""


@dataclass(frozen=True)
class DriverDemandProfile:
    """Motor torque demand T_e* (N m at the motor shaft) as a function of time and speed.

    mode 'profile' (Fig 4.2): zero before t0; a linear torque ramp of ramp_time seconds (the
    jerk-limited region: constant torque slope means constant vehicle jerk); torque_max
    (constant torque, constant acceleration) up to base_speed; torque_max base_speed / v
    (constant power) above it; and a constant-speed region: the demand fades linearly to zero
    over speed_band below max_speed, so the vehicle settles at max_speed (the vehicle model has
    no running resistance by default, so holding a constant speed needs no torque).
    mode 'constant': torque_max from t0 on, no ramp, no speed dependence.
    """

    t0: float = spec(1.5, "s", 0.0)
    """Start of the demand, s: time for the flux to build (section 4.1.2)."""
    ramp_time: float = spec(2.0, "s", 0.0)
    """t_a - t0 of Fig 4.3, s. With the default vehicle this is a jerk of 0.44 m/s^3 (the
    thesis quotes 0.38 m/s^3 for its unstated vehicle mass)."""
    torque_max: float = spec(1500.0, "N m", 0.0, low_open=True)
    """Constant-torque level, N m at the motor shaft (section 4.1.2)."""
    base_speed: float = spec(_BASE_SPEED_DEFAULT, "m/s", 0.0, low_open=True)
    """Vehicle speed where constant power starts, m/s."""
    max_speed: float = spec(160.0 / 3.6, "m/s", 0.0, low_open=True)
    """Operating (top) speed, m/s; not in the thesis, 160 km/h assumed."""
    speed_band: float = spec(1.0, "m/s", 0.0, low_open=True)
    """Width of the fade-out below max_speed, m/s."""
    mode: Literal["profile", "constant"] = "profile"

    def __post_init__(self) -> None:
        check_fields(self, "demand.")
        if self.max_speed <= self.base_speed:
            raise ValueError(
                f"demand.max_speed = {self.max_speed} m/s: must be > base_speed {self.base_speed}"
            )
        if self.mode not in ("profile", "constant"):
            raise ValueError(f"demand.mode = {self.mode!r}: must be 'profile' or 'constant'")

    @property
    def max_power_at_base(self) -> float:
        """Constant-power level expressed as torque_max * base_speed (N m * m/s)."""
        return self.torque_max * self.base_speed

    def torque(self, t: float, vehicle_speed: float) -> float:
        """T_e* at time t (s) and vehicle speed (m/s), N m."""
        if not (math.isfinite(t) and math.isfinite(vehicle_speed)):
            raise ValueError(f"demand.torque(t={t}, vehicle_speed={vehicle_speed}): must be finite")
        if t < self.t0:
            return 0.0
        if self.mode == "constant":
            return self.torque_max
        frac = 1.0 if self.ramp_time == 0.0 else min((t - self.t0) / self.ramp_time, 1.0)
        tq = self.torque_max * frac
        v = abs(vehicle_speed)
        if v > self.base_speed:
            tq = min(tq, self.torque_max * self.base_speed / v)
        fade = (self.max_speed - v) / self.speed_band
        if fade < 1.0:
            tq *= max(fade, 0.0)
        return tq
