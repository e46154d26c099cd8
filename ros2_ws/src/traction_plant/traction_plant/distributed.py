"""Distributed-parameter (modal) torsional model of the wheelset axle, thesis section 3.2.

The axle is a uniform elastic shaft (wave equation 3.25) with a rigid inertia at each end:
the left wheel at x = 0 and the right wheel plus the reflected motor and gearbox at x = L
(boundary conditions 3.27 and 3.30). Its natural wavenumbers are the roots of the
transcendental equation 3.44, found numerically here (sign-change bracketing and Brent's
method) instead of graphically as in the thesis. The time-domain model is the modal form of
eq 3.91 truncated to a configurable number of modes: each mode n obeys

    q_n'' + 2 zeta omega_n q_n' + omega_n^2 q_n = Theta_n(0) tau_0 + Theta_n(L) tau_L,

with mass-normalised mode shapes Theta_n (eq 3.48 divided by the square root of the modal
mass), theta(x, t) = sum_n Theta_n(x) q_n(t).

Notation used throughout: z_n = beta_n L (dimensionless eigenvalue), a = I_l / (rho J L) and
b = I_r / (rho J L) (end inertias relative to the shaft's own polar inertia), so that the
thesis's alpha^2 k_0 beta_n = a z_n and alpha^2 k_L beta_n = b z_n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import brentq

from readhesion_common.flat import check_fields, spec

from .wheelset import DEFAULT_WHEEL_RADIUS, TorsionalStateSpace, WheelsetModel

__all__ = [
    "DistributedWheelset",
    "ModalStateSpace",
    "ShaftParameters",
    "Table34",
    "characteristic_function",
    "modal_coefficients",
    "modal_masses",
    "modal_state_space",
    "mode_shape",
    "mode_shape_slope",
    "natural_frequencies",
    "natural_wavenumbers",
    "shaft_radius_for_frequency",
    "table_3_4",
]


def _positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value} {unit}: must be finite and > 0")


@dataclass(frozen=True)
class ShaftParameters:
    """Axle and end inertias of the distributed model (thesis Tables 3.1 and 3.2).

    Defaults are the 60 Hz wheelset of Table 3.2. The thesis states it gives 60 Hz; solved
    numerically (not graphically) these values give 58.6 Hz, see docs/wheelset_models.md.
    """

    density: float = spec(7.8e3, "kg/m^3", 0.0, low_open=True)
    """rho, kg/m^3 (steel, Table 3.2)."""
    shear_modulus: float = spec(80.77e9, "Pa", 0.0, low_open=True)
    """G, Pa (Table 3.2)."""
    radius: float = spec(0.09, "m", 0.0, low_open=True)
    """Shaft radius r, m (Table 3.2)."""
    length: float = spec(1.435, "m", 0.0, low_open=True)
    """Shaft length L between the two wheels, m (Table 3.2; equal to the standard gauge)."""
    inertia_left: float = spec(62.8, "kg m^2", 0.0, low_open=True)
    """I_l at x = 0, kg m^2: the left (free) wheel (Table 3.2)."""
    inertia_right: float = spec(133.2, "kg m^2", 0.0, low_open=True)
    """I_r at x = L, kg m^2: right wheel plus motor rotor and gearbox reflected through the
    gear ratio n = 4 (62.8 + 4^2 * 4.4, Tables 2.1 and 3.2)."""

    def __post_init__(self) -> None:
        check_fields(self, "shaft.")

    @property
    def polar_moment(self) -> float:
        """J = (pi/2) r^4, m^4 (Table 3.1)."""
        return 0.5 * math.pi * self.radius**4

    @property
    def wave_speed(self) -> float:
        """alpha = sqrt(G / rho), m/s (eq 3.26)."""
        return math.sqrt(self.shear_modulus / self.density)

    @property
    def torsional_rigidity(self) -> float:
        """G J, N m^2."""
        return self.shear_modulus * self.polar_moment

    @property
    def static_stiffness(self) -> float:
        """G J / L, N m/rad: the stiffness a lumped model of the same shaft would use."""
        return self.torsional_rigidity / self.length

    @property
    def shaft_inertia(self) -> float:
        """rho J L, kg m^2: the axle's own polar inertia (ignored by the lumped model)."""
        return self.density * self.polar_moment * self.length

    @property
    def total_inertia(self) -> float:
        """I_l + I_r + rho J L, kg m^2: the rigid-body (zero) mode's modal mass."""
        return self.inertia_left + self.inertia_right + self.shaft_inertia


def _ratios(shaft: ShaftParameters) -> tuple[float, float]:
    m = shaft.shaft_inertia
    return shaft.inertia_left / m, shaft.inertia_right / m


def characteristic_function(z: np.ndarray | float, shaft: ShaftParameters) -> np.ndarray:
    """Pole-free form of eq 3.44 in z = beta L: (a b z^2 - 1) sin z - (a + b) z cos z.

    Its zeros are exactly the solutions of tan(beta L) = alpha^2 (k0 + kL) beta /
    (alpha^4 k0 kL beta^2 - 1), without the poles of tan and of the right-hand side that make
    the graphical solution (thesis Fig 3.5) hard to read near the origin.
    """
    a, b = _ratios(shaft)
    zz = np.asarray(z, dtype=float)
    return np.asarray((a * b * zz * zz - 1.0) * np.sin(zz) - (a + b) * zz * np.cos(zz))


def natural_wavenumbers(shaft: ShaftParameters, n_modes: int) -> np.ndarray:
    """The first n_modes values of beta_n (rad/m) solving eq 3.44, beta_1 = 0 (rigid mode).

    Numbering follows the thesis (eq 3.46): the zero mode is counted, so n_modes = 10 gives
    the rigid mode and nine torsional modes. The scan step is a tenth of the lumped estimate
    of the first root and at most pi/64, so no two roots share a bracket (the roots of this
    Sturm-Liouville problem are simple and, past the first, about pi apart in z).
    """
    if n_modes < 1:
        raise ValueError(f"n_modes = {n_modes}: must be >= 1")
    a, b = _ratios(shaft)
    z1_estimate = math.sqrt((a + b) / (a * b))
    step = min(z1_estimate / 10.0, math.pi / 64.0)
    roots = [0.0]
    lo = step * 1e-3
    g_lo = float(characteristic_function(lo, shaft))
    while len(roots) < n_modes:
        grid = lo + step * np.arange(1, 257)
        values = characteristic_function(grid, shaft)
        prev_z, prev_g = lo, g_lo
        for zi, gi in zip(grid, values, strict=True):
            if gi == 0.0:
                roots.append(float(zi))
            elif prev_g * gi < 0.0:
                roots.append(
                    brentq(
                        lambda z: float(characteristic_function(z, shaft)),
                        prev_z,
                        zi,
                        xtol=1e-14,
                        rtol=1e-15,
                    )
                )
            if len(roots) == n_modes:
                break
            prev_z, prev_g = float(zi), float(gi)
        lo, g_lo = prev_z, prev_g
    return np.asarray(roots) / shaft.length


def natural_frequencies(shaft: ShaftParameters, n_modes: int) -> np.ndarray:
    """f_n = alpha beta_n / (2 pi) in Hz (eq 3.45), first n_modes including the zero mode."""
    return shaft.wave_speed * natural_wavenumbers(shaft, n_modes) / (2.0 * math.pi)


def mode_shape(beta: float, x: np.ndarray | float, shaft: ShaftParameters) -> np.ndarray:
    """Theta_n(x) = cos(beta x) - alpha^2 k0 beta sin(beta x) (eq 3.48, C_n = 1)."""
    c = shaft.inertia_left / (shaft.density * shaft.polar_moment) * beta
    xx = np.asarray(x, dtype=float)
    return np.asarray(np.cos(beta * xx) - c * np.sin(beta * xx))


def mode_shape_slope(beta: float, x: np.ndarray | float, shaft: ShaftParameters) -> np.ndarray:
    """dTheta_n/dx of eq 3.48, 1/m (eq 3.42 with C_n = 1, D_n = -alpha^2 k0 beta)."""
    c = shaft.inertia_left / (shaft.density * shaft.polar_moment) * beta
    xx = np.asarray(x, dtype=float)
    return np.asarray(-beta * np.sin(beta * xx) - c * beta * np.cos(beta * xx))


def modal_masses(betas: np.ndarray, shaft: ShaftParameters) -> np.ndarray:
    """rho J ||Theta_n||^2 (eq 3.72), kg m^2, for the eq 3.48 shapes, in closed form.

    ||Theta||^2 = int_0^L Theta^2 dx + alpha^2 (k_L Theta(L)^2 + k_0 Theta(0)^2); multiplied
    by rho J this is rho J int Theta^2 + I_l Theta(0)^2 + I_r Theta(L)^2, the kinetic-energy
    weight for which the modes are orthogonal (eq 3.66).
    """
    L = shaft.length
    rho_j = shaft.density * shaft.polar_moment
    out = np.empty(len(betas))
    for i, beta in enumerate(betas):
        if beta == 0.0:
            out[i] = shaft.total_inertia
            continue
        c = shaft.inertia_left / rho_j * beta
        z = beta * L
        s2 = math.sin(2.0 * z) / (4.0 * beta)
        integral = (0.5 * L + s2) - c * math.sin(z) ** 2 / beta + c * c * (0.5 * L - s2)
        theta_l = math.cos(z) - c * math.sin(z)
        out[i] = rho_j * integral + shaft.inertia_left + shaft.inertia_right * theta_l**2
    return out


def modal_coefficients(shaft: ShaftParameters, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """(phi_n0, phi_nL) of eq 3.92 / Table 3.3: Theta_n(0 or L) / (J rho ||Theta_n||^2).

    Units 1/(kg m^2): phi_n0 multiplies tau_0 (left end), phi_nL tau_L (right end).
    """
    betas = natural_wavenumbers(shaft, n_modes)
    masses = modal_masses(betas, shaft)
    theta_0 = np.array([float(mode_shape(b, 0.0, shaft)) for b in betas])
    theta_l = np.array([float(mode_shape(b, shaft.length, shaft)) for b in betas])
    return theta_0 / masses, theta_l / masses


def shaft_radius_for_frequency(target_hz: float, shaft: ShaftParameters) -> float:
    """Shaft radius (m) giving a first torsional frequency of target_hz, other values kept.

    The thesis varies the torsional frequency (40, 60, 80 Hz) by changing the shaft; this
    inverts eq 3.44 for the radius with Brent's method on [r/10, 10 r].
    """
    _positive("target_hz", target_hz, "Hz")

    def error(radius: float) -> float:
        trial = replace(shaft, radius=radius)
        return float(natural_frequencies(trial, 2)[1]) - target_hz

    lo, hi = shaft.radius / 10.0, shaft.radius * 10.0
    if error(lo) * error(hi) > 0.0:
        raise ValueError(
            f"target_hz = {target_hz} Hz: not reachable with radius in [{lo:.4g}, {hi:.4g}] m"
        )
    return float(brentq(error, lo, hi, xtol=1e-12))


@dataclass(frozen=True)
class Table34:
    """Thesis Table 3.4: coefficients of the left-wheel speed transfer functions (3.99, 3.102).

    The lumped column uses the stiffness that gives the lumped model the distributed model's
    first torsional frequency, as the thesis does (its last row is equal by construction).
    """

    distributed_s2_left: float
    """phi_01 Theta_1(0) + phi_02 Theta_2(0), 1/(kg m^2); lumped: 1/I_l."""
    distributed_s0_left: float
    """alpha^2 beta_2^2 phi_01 Theta_1(0), 1/(kg m^2 s^2); lumped: k_s/(I_l I_r)."""
    distributed_s2_right: float
    """phi_L1 Theta_1(0) + phi_L2 Theta_2(0); lumped: 0."""
    distributed_s0_right: float
    """alpha^2 beta_2^2 phi_L1 Theta_1(0); lumped: k_s/(I_l I_r)."""
    omega_torsional: float
    """alpha beta_2, rad/s; lumped: sqrt(k_s (I_l + I_r) / (I_l I_r))."""
    lumped_s2_left: float
    lumped_s0: float
    lumped_stiffness: float
    """k_s giving the lumped model the same torsional frequency, N m/rad."""


def table_3_4(shaft: ShaftParameters) -> Table34:
    """Compute both columns of thesis Table 3.4 for the given shaft (section 3.3.2)."""
    betas = natural_wavenumbers(shaft, 2)
    phi_0, phi_l = modal_coefficients(shaft, 2)
    w2 = (shaft.wave_speed * betas[1]) ** 2
    il, ir = shaft.inertia_left, shaft.inertia_right
    k_s = w2 * il * ir / (il + ir)
    return Table34(
        distributed_s2_left=float(phi_0[0] + phi_0[1]),
        distributed_s0_left=float(w2 * phi_0[0]),
        distributed_s2_right=float(phi_l[0] + phi_l[1]),
        distributed_s0_right=float(w2 * phi_l[0]),
        omega_torsional=math.sqrt(w2),
        lumped_s2_left=1.0 / il,
        lumped_s0=float(k_s / (il * ir)),
        lumped_stiffness=float(k_s),
    )


def _static_twist_compliance(ss: ModalStateSpace) -> float:
    """Twist theta_r - theta_l per N m of balanced end torques, rad/(N m), over the kept modes."""
    d = ss.shape_right[1:] - ss.shape_left[1:]
    w2 = (2.0 * math.pi * ss.frequencies_hz[1:]) ** 2
    return float(np.sum(d * d / w2))


@dataclass(frozen=True)
class ModalStateSpace:
    """x' = A x + B u, y = C x of the truncated modal model (eq 3.91 in the time domain).

    State x = [q_0 .. q_N, q_0' .. q_N'] (mass-normalised modal displacements then velocities,
    q_0 the rigid mode). Inputs u = [gearbox torque on the right (motor-side) wheel, contact
    torque on the left wheel (-F_left r_left), contact torque on the right wheel
    (-F_right r_right)], N m. Outputs y = [theta_left, theta_right, omega_left, omega_right,
    shaft_torque] in rad, rad/s and N m.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    frequencies_hz: np.ndarray
    """Natural frequencies of the kept modes, rigid mode first (0 Hz)."""
    shape_left: np.ndarray
    """Mass-normalised Theta_n(0), 1/sqrt(kg m^2)."""
    shape_right: np.ndarray
    """Mass-normalised Theta_n(L), 1/sqrt(kg m^2)."""

    def initial_state(self, omega: float, shaft_twist: float = 0.0) -> np.ndarray:
        """Wheelset spinning rigidly at omega rad/s, statically twisted by shaft_twist rad
        (theta_r - theta_l) as balanced end torques would twist it; q_0 = 0, so the
        inertia-weighted mean angle is zero."""
        n = len(self.shape_left)
        x0 = np.zeros(2 * n)
        x0[n] = omega / self.shape_left[0]
        if shaft_twist != 0.0:
            torque = shaft_twist / _static_twist_compliance(self)
            d = self.shape_right[1:] - self.shape_left[1:]
            x0[1:n] = d * torque / (2.0 * math.pi * self.frequencies_hz[1:]) ** 2
        return x0


@dataclass(frozen=True)
class DistributedWheelset(WheelsetModel):
    """Distributed-parameter wheelset (section 3.2) behind the plant's WheelsetModel interface.

    Rigid mode plus n_torsional_modes modes of eq 3.44/3.48, undamped by default as in the
    thesis. `natural_frequency_hz` is the first torsional mode (58.6 Hz for Table 3.2).
    """

    shaft: ShaftParameters = field(default_factory=ShaftParameters)
    n_torsional_modes: int = spec(9, "", 1, 200)
    """Torsional modes kept besides the rigid mode; 9 reproduces the thesis's ten modes
    (eq 3.92). The second torsional mode is at 1.12 kHz and the ninth at 8.97 kHz; the
    kernel's RK4 step shrinks to 0.25 / max|eig(A)| (4.4 us with 9 modes), so fewer modes run
    much faster (docs/wheelset_models.md); 1 gives the two-mode model of eq 3.101."""
    modal_damping: float = spec(0.0, "", 0.0, 1.0, high_open=True)
    """Damping ratio zeta of every torsional mode; the thesis takes the shaft's material damping
    as zero (section 3.3.1). A lumped damping C maps to zeta_1 = C / (2 sqrt(k_s I_l I_r /
    (I_l + I_r)))."""
    torque_position: float = spec(0.5, "", 0.0, 1.0)
    """Where the shaft-torque output G J dtheta/dx is taken, as a fraction of L from the left
    wheel: 0.5 (mid-span) by default, where an axle-mounted strain-gauge torque sensor sits
    and where the torque is, to first order in the shaft inertia, the mean of the two end
    torques, i.e. the lumped model's T_s."""
    wheel_radius: float = spec(DEFAULT_WHEEL_RADIUS, "m", 0.0, low_open=True)
    """r_0, m (thesis gives none; same default as the lumped model)."""
    name: str = "distributed"

    def __post_init__(self) -> None:
        check_fields(self, "distributed.")

    @property
    def natural_frequency_hz(self) -> float:
        """First torsional natural frequency from eq 3.44, Hz."""
        return float(natural_frequencies(self.shaft, 2)[1])

    @property
    def inertia_left(self) -> float:
        """End inertia at the left wheel, kg m^2 (the shaft's own inertia is distributed)."""
        return self.shaft.inertia_left

    @property
    def inertia_right(self) -> float:
        """End inertia at the right wheel including the reflected motor, kg m^2."""
        return self.shaft.inertia_right

    def modal(self) -> ModalStateSpace:
        """The modal state space with its frequencies and end mode shapes."""
        return modal_state_space(self)

    def state_space(self) -> TorsionalStateSpace:
        """The modal model in the plant's generic form (D = 0)."""
        ss = self.modal()
        n = len(ss.shape_left)
        names = tuple(f"q{i}" for i in range(n)) + tuple(f"q{i}_dot" for i in range(n))
        return TorsionalStateSpace(ss.A, ss.B, ss.C, None, names)

    def initial_state(self, omega: float, shaft_twist: float = 0.0) -> np.ndarray:
        """Both wheels rolling at omega rad/s with a static twist theta_r - theta_l, rad."""
        return self.modal().initial_state(omega, shaft_twist)


def modal_state_space(model: DistributedWheelset) -> ModalStateSpace:
    """Time-domain form of eq 3.91 with a rigid mode and model.n_torsional_modes modes."""
    shaft = model.shaft
    n = model.n_torsional_modes + 1
    betas = natural_wavenumbers(shaft, n)
    scale = 1.0 / np.sqrt(modal_masses(betas, shaft))
    x_t = model.torque_position * shaft.length
    left = np.array([float(mode_shape(b, 0.0, shaft)) for b in betas]) * scale
    right = np.array([float(mode_shape(b, shaft.length, shaft)) for b in betas]) * scale
    slope = np.array([float(mode_shape_slope(b, x_t, shaft)) for b in betas]) * scale
    omega = shaft.wave_speed * betas

    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.diag(omega**2)
    A[n:, n:] = -np.diag(2.0 * model.modal_damping * omega)
    B = np.zeros((2 * n, 3))
    B[n:, 0] = right
    B[n:, 1] = left
    B[n:, 2] = right
    C = np.zeros((5, 2 * n))
    C[0, :n] = left
    C[1, :n] = right
    C[2, n:] = left
    C[3, n:] = right
    C[4, :n] = shaft.torsional_rigidity * slope
    return ModalStateSpace(A, B, C, omega / (2.0 * math.pi), left, right)
