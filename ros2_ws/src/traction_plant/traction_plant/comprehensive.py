"""Comprehensive wheelset model: lateral and yaw dynamics with conicity (thesis 3.1, 6.3).

Pure numba functions (plain floats in, tuples of floats out) so a compiled plant kernel can
call them every step, plus the parameter dataclass of Table 6.1.

Axes (thesis section 3.1): x forward, z up, y to the left (right-handed), yaw psi positive
anticlockwise seen from above. The left wheel sits at y = +L_g, the right at y = -L_g.
Creepages are "wheel minus ground" in the longitudinal direction, as in eq 1.1 (positive in
traction), and the creep force F = mu(lambda) N >= 0 is the magnitude given by the slip curve
at the combined creepage of eq 3.17.

Two deviations from the printed thesis, both needed for the physics to be right:

* Sign of the lateral creep force. Eqs 3.19 and 3.21 print F_y = +F lambda_y / lambda with
  lambda_y = y'/v - psi (eq 3.14). lambda_y is the lateral sliding velocity of the wheel over
  the rail (divided by v) while lambda_x is minus the longitudinal sliding velocity; a
  friction force opposes sliding, so F_y = -F lambda_y / lambda here. With the printed sign
  the lateral force would push the wheelset along its sliding velocity (negative damping of
  every lateral motion, an instability at any speed and any adhesion).
* Sign of the conicity term in eqs 3.11-3.12. They contradict eqs 3.1-3.2 with 3.9-3.10;
  this module uses eqs 3.1-3.4 with 3.9-3.10 (larger rolling radius on the wheel the
  wheelset moves towards), which is what makes the kinematic (Klingel) oscillation
  self-centring. Eq 3.1's "y_l" is read as the track irregularity y_t.

The yaw stiffness of Table 6.1 is printed in N/m, but eq 3.22 uses it as a torque per radian;
5e6 N m/rad with the yaw inertia 1397 kg m^2 gives sqrt(k_w / I_ws) / 2 pi = 9.52 Hz, the
lateral/yaw oscillation frequency the thesis reports once the adhesion is lost (section
6.3.1), so the value is used as N m/rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from readhesion_common.flat import check_fields, spec

from .wheelset import (
    KINEMATICS_COMPREHENSIVE,
    N_KINEMATICS_PARAMS,
    LumpedWheelset,
    TorsionalStateSpace,
    WheelsetModel,
)

__all__ = [
    "ComprehensiveParameters",
    "ComprehensiveWheelset",
    "combined_creepage",
    "comprehensive_contact",
    "contact_radii",
    "kinematic_wavelength",
    "lateral_creepage",
    "lateral_yaw_accelerations",
    "longitudinal_creepages",
    "split_creep_force",
    "yaw_natural_frequency",
]

_TINY_CREEPAGE = 1e-12
"""Below this combined creepage the direction of the creep force is undefined; the force
split returns zero there (mu(0) = 0 for every slip curve, so this is continuous)."""


@dataclass(frozen=True)
class ComprehensiveParameters:
    """Lateral/yaw parameters of the comprehensive model (thesis Table 6.1)."""

    mass: float = spec(2714.0, "kg", 0.0, low_open=True)
    """m_ws, wheelset mass, kg (Table 6.1)."""
    yaw_inertia: float = spec(1397.0, "kg m^2", 0.0, low_open=True)
    """I_ws, wheelset yaw inertia, kg m^2 (Table 6.1)."""
    yaw_stiffness: float = spec(5.0e6, "N m/rad", 0.0)
    """k_w, yaw stiffness to the bogie, N m/rad (Table 6.1 prints N/m; eq 3.22 needs N m/rad,
    and only N m/rad reproduces the thesis's 9.5 Hz, see the module docstring)."""
    conicity: float = spec(0.2, "", 0.0, 1.0)
    """gamma, equivalent conicity (Table 6.1)."""
    half_gauge: float = spec(0.7175, "m", 0.0, low_open=True)
    """L_g, half the distance between the contact points, m (Table 6.1)."""
    include_track_velocity: bool = False
    """Keep the track term -y_t'/v of eq 3.13 in the lateral creepage. The thesis drops it
    (eq 3.14), so the default is False."""

    def __post_init__(self) -> None:
        check_fields(self, "comprehensive.")


@dataclass(frozen=True)
class ComprehensiveWheelset(WheelsetModel):
    """Comprehensive wheelset (sections 3.1, 6.3): a torsional model plus lateral/yaw motion.

    The torsional mechanics are those of `torsional` (the lumped model by default, as in the
    thesis's section 6.3; a DistributedWheelset works too). The plant kernel carries the
    lateral state [y_w, y_w', psi_w, psi_w'] and, with kinematics flag 1, computes creepages and
    rolling radii with `comprehensive_contact` and the lateral/yaw accelerations with
    `lateral_yaw_accelerations` (core.contact_kinematics / core.lateral_rhs).
    """

    torsional: WheelsetModel = field(default_factory=LumpedWheelset)
    lateral: ComprehensiveParameters = field(default_factory=ComprehensiveParameters)
    initial_lateral: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """[y_w (m), y_w' (m/s), psi_w (rad), psi_w' (rad/s)] at t = 0."""
    name: str = "comprehensive"

    def __post_init__(self) -> None:
        if not isinstance(self.torsional, WheelsetModel):
            raise ValueError(
                f"comprehensive.torsional = {self.torsional!r}: must be a WheelsetModel"
            )
        if isinstance(self.torsional, ComprehensiveWheelset):
            raise ValueError("comprehensive.torsional: must not itself be comprehensive")
        if len(self.initial_lateral) != 4 or not all(
            math.isfinite(v) for v in self.initial_lateral
        ):
            raise ValueError(
                f"comprehensive.initial_lateral = {self.initial_lateral}: must be 4 finite floats"
            )
        object.__setattr__(self, "initial_lateral", tuple(float(v) for v in self.initial_lateral))

    @property
    def natural_frequency_hz(self) -> float:
        """First torsional frequency of the torsional model, Hz."""
        return self.torsional.natural_frequency_hz

    @property
    def inertia_left(self) -> float:
        """Inertia at the left wheel, kg m^2."""
        return self.torsional.inertia_left

    @property
    def inertia_right(self) -> float:
        """Inertia at the right wheel with the reflected motor, kg m^2."""
        return self.torsional.inertia_right

    @property
    def wheel_radius(self) -> float:
        """Nominal rolling radius r_0 at y_w = y_t, m."""
        return self.torsional.wheel_radius

    def state_space(self) -> TorsionalStateSpace:
        """The torsional model's state space (the lateral states live in the kernel)."""
        return self.torsional.state_space()

    def initial_state(self, omega: float, shaft_twist: float = 0.0) -> np.ndarray:
        """The torsional model's initial state."""
        return self.torsional.initial_state(omega, shaft_twist)

    @property
    def kinematics_flag(self) -> int:
        """1: comprehensive lateral/yaw kinematics."""
        return KINEMATICS_COMPREHENSIVE

    def kinematics_params(self) -> np.ndarray:
        """[conicity, half_gauge, mass, yaw_inertia, yaw_stiffness, include_track_velocity,
        0 ...] (N_KINEMATICS_PARAMS slots, the layout core.contact_kinematics reads)."""
        kp = np.zeros(N_KINEMATICS_PARAMS)
        lat = self.lateral
        kp[:6] = (
            lat.conicity,
            lat.half_gauge,
            lat.mass,
            lat.yaw_inertia,
            lat.yaw_stiffness,
            1.0 if lat.include_track_velocity else 0.0,
        )
        return kp

    def initial_lateral_state(self) -> np.ndarray:
        """[y_w, y_w', psi_w, psi_w'] at t = 0."""
        return np.array(self.initial_lateral, dtype=float)


def yaw_natural_frequency(params: ComprehensiveParameters) -> float:
    """sqrt(k_w / I_ws) / 2 pi, Hz: the yaw frequency once creep forces give no stiffness or
    damping (saturated contact); 9.52 Hz for Table 6.1 (thesis section 6.3.1 sees 9.5 Hz)."""
    return math.sqrt(params.yaw_stiffness / params.yaw_inertia) / (2.0 * math.pi)


def kinematic_wavelength(nominal_radius: float, conicity: float, half_gauge: float) -> float:
    """Klingel wavelength 2 pi sqrt(r0 L_g / gamma), m, of a freely rolling coned wheelset."""
    if not (nominal_radius > 0.0 and conicity > 0.0 and half_gauge > 0.0):
        raise ValueError(
            f"kinematic_wavelength(r0={nominal_radius}, conicity={conicity}, "
            f"half_gauge={half_gauge}): all must be > 0"
        )
    return 2.0 * math.pi * math.sqrt(nominal_radius * half_gauge / conicity)


@njit(cache=True)
def contact_radii(nominal_radius: float, conicity: float, y_relative: float) -> tuple[float, float]:
    """Rolling radii (r_l, r_r) of eqs 3.1-3.2 for y_relative = y_w - y_t (m)."""
    dr = conicity * y_relative
    return nominal_radius + dr, nominal_radius - dr


@njit(cache=True)
def longitudinal_creepages(
    omega_l: float,
    omega_r: float,
    r_l: float,
    r_r: float,
    v: float,
    v_den: float,
    half_gauge: float,
    yaw_rate: float,
) -> tuple[float, float]:
    """(lambda_xl, lambda_xr) of eqs 3.9-3.10 with v_wl = omega_l r_l, v_wr = omega_r r_r.

    v_den is the speed in the denominators: v itself, or the caller's low-speed
    regularisation of it (it must be > 0).
    """
    yaw_term = half_gauge * yaw_rate / v_den
    return (omega_l * r_l - v) / v_den + yaw_term, (omega_r * r_r - v) / v_den - yaw_term


@njit(cache=True)
def lateral_creepage(y_dot_w: float, y_dot_t: float, yaw: float, v_den: float) -> float:
    """lambda_y = y_w'/v - y_t'/v - psi (eq 3.13); pass y_dot_t = 0 for eq 3.14."""
    return (y_dot_w - y_dot_t) / v_den - yaw


@njit(cache=True)
def combined_creepage(lambda_x: float, lambda_y: float) -> float:
    """lambda = sqrt(lambda_x^2 + lambda_y^2) (eq 3.17)."""
    return math.sqrt(lambda_x * lambda_x + lambda_y * lambda_y)


@njit(cache=True)
def split_creep_force(force: float, lambda_x: float, lambda_y: float) -> tuple[float, float]:
    """(F_x, F_y) on the wheel from the creep-force magnitude (eqs 3.18-3.21).

    F_x = F lambda_x / lambda (traction positive); F_y = -F lambda_y / lambda, opposing the
    lateral sliding (the thesis prints +, see the module docstring).
    """
    lam = math.sqrt(lambda_x * lambda_x + lambda_y * lambda_y)
    if lam < _TINY_CREEPAGE:
        return 0.0, 0.0
    return force * lambda_x / lam, -force * lambda_y / lam


@njit(cache=True)
def lateral_yaw_accelerations(
    f_lx: float,
    f_rx: float,
    f_ly: float,
    f_ry: float,
    yaw: float,
    mass: float,
    yaw_inertia: float,
    yaw_stiffness: float,
    half_gauge: float,
) -> tuple[float, float]:
    """(y_w'', psi'') on straight level track: eqs 3.23 (T_c = T_m = 0) and 3.22."""
    y_ddot = (f_ly + f_ry) / mass
    yaw_ddot = ((f_rx - f_lx) * half_gauge - yaw_stiffness * yaw) / yaw_inertia
    return y_ddot, yaw_ddot


@njit(cache=True)
def comprehensive_contact(
    omega_l: float,
    omega_r: float,
    v: float,
    v_den: float,
    y_w: float,
    y_dot_w: float,
    yaw: float,
    yaw_rate: float,
    y_t: float,
    y_dot_t: float,
    nominal_radius: float,
    conicity: float,
    half_gauge: float,
) -> tuple[float, float, float, float, float, float, float]:
    """Contact kinematics of the comprehensive model for one step.

    Returns (lambda_l, lambda_r, lambda_xl, lambda_xr, lambda_y, r_l, r_r): the combined
    creepages (eq 3.17) to feed the slip curve mu(lambda) of each wheel, their longitudinal
    (eqs 3.9-3.10) and common lateral (eq 3.13) components for split_creep_force, and the
    rolling radii (eqs 3.1-3.2) for the contact torques -F_x r. Pass y_dot_t = 0 for the
    thesis's eq 3.14.
    """
    r_l, r_r = contact_radii(nominal_radius, conicity, y_w - y_t)
    lam_xl, lam_xr = longitudinal_creepages(
        omega_l, omega_r, r_l, r_r, v, v_den, half_gauge, yaw_rate
    )
    lam_y = lateral_creepage(y_dot_w, y_dot_t, yaw, v_den)
    return (
        combined_creepage(lam_xl, lam_y),
        combined_creepage(lam_xr, lam_y),
        lam_xl,
        lam_xr,
        lam_y,
        r_l,
        r_r,
    )
