"""The axle's torsional natural frequency and its shaft stiffness (thesis eq 3.98).

Two inertias I_l, I_r joined by a shaft of stiffness k_s ring at
f_n = (1 / 2 pi) sqrt(k_s (I_l + I_r) / (I_l I_r)) (appendix A eq 6); the plant, the Kalman
model and the analysis tools all take k_s <-> f_n from here.
"""

from __future__ import annotations

import math


def _positive(name: str, value: float, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} {unit}: must be finite and > 0")


def stiffness_for_frequency(
    frequency_hz: float, inertia_left: float, inertia_right: float
) -> float:
    """k_s [N m/rad] giving the two-inertia torsional frequency ``frequency_hz`` (eq 3.98
    solved for k_s): (2 pi f_n)^2 I_l I_r / (I_l + I_r)."""
    _positive("natural_frequency_hz", frequency_hz, "Hz")
    w = 2.0 * math.pi * frequency_hz
    return w * w * inertia_left * inertia_right / (inertia_left + inertia_right)


def frequency_for_stiffness(stiffness: float, inertia_left: float, inertia_right: float) -> float:
    """f_n [Hz] of eq 3.98 for shaft stiffness ``stiffness`` [N m/rad]."""
    _positive("shaft_stiffness", stiffness, "N m/rad")
    w2 = stiffness * (inertia_left + inertia_right) / (inertia_left * inertia_right)
    return math.sqrt(w2) / (2.0 * math.pi)
