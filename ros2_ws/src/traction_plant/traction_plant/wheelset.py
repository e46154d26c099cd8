"""Wheelset torsional models behind one interface (thesis sections 3.1-3.3).

The plant kernel only sees a generic linear state space of the torsional mechanics,

    x' = A x + B u,        y = C x + D u,

with inputs u = [T_gear, T_contact_left, T_contact_right]:

* T_gear: torque the gearbox applies to the motor-side (right) wheel, R_g T_e (eq 4.1), N m;
* T_contact_left = -F_left r_left and T_contact_right = -F_right r_right: the torques of the
  longitudinal creep forces on the wheels (F > 0 in traction), N m;

and outputs y = [theta_left, theta_right, omega_left, omega_right, shaft_torque] (rad, rad/s,
N m). The lumped two-inertia model (eqs 3.93-3.98) implements it here; the distributed modal
model (distributed.py) and the comprehensive lateral/yaw model (comprehensive.py) implement the
same `WheelsetModel` interface. How to plug a model in: docs/traction_plant.md.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from readhesion_common.axle import frequency_for_stiffness, stiffness_for_frequency
from readhesion_common.flat import check_fields, spec

__all__ = [
    "INPUT_NAMES",
    "KINEMATICS_COMPREHENSIVE",
    "KINEMATICS_LONGITUDINAL",
    "N_KINEMATICS_PARAMS",
    "N_LATERAL_STATES",
    "OUTPUT_NAMES",
    "LumpedWheelset",
    "SampledTrack",
    "TorsionalStateSpace",
    "WheelsetModel",
]

INPUT_NAMES: tuple[str, str, str] = ("torque_gear", "torque_contact_left", "torque_contact_right")
OUTPUT_NAMES: tuple[str, str, str, str, str] = (
    "theta_left",
    "theta_right",
    "omega_left",
    "omega_right",
    "shaft_torque",
)

KINEMATICS_LONGITUDINAL = 0
"""Contact kinematics flag: straight track, longitudinal creepage only (section 3.1.4)."""
KINEMATICS_COMPREHENSIVE = 1
"""Contact kinematics flag: lateral displacement and yaw change creepages and rolling radii
(eqs 3.1-3.23), computed by core.contact_kinematics / core.lateral_rhs."""
N_LATERAL_STATES = 4
"""Lateral state carried by the kernel for every model: [y_w, y_w', psi_w, psi_w'] (zero and
constant when the kinematics flag is 0)."""
N_KINEMATICS_PARAMS = 16
"""Length of the float parameter slot vector handed to the kinematics functions."""

DEFAULT_INERTIA_LEFT = 62.8
"""I_l, left wheel, kg m^2 (Table 3.2)."""
DEFAULT_INERTIA_RIGHT = 133.2
"""I_r, right wheel plus reflected motor and gearbox n^2 * 4.4 with n = 4, kg m^2 (Table 3.2)."""
DEFAULT_WHEEL_RADIUS = 0.5
"""r_0, m: the thesis gives none; 0.5 m puts the motor base speed (80 Hz, 3 pole pairs,
gear ratio 4) at 75 km/h (design note PHYSICS_AND_PARAMETERS.md)."""


def _finite(x: float) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


@dataclass(frozen=True)
class TorsionalStateSpace:
    """x' = A x + B u, y = C x + D u of a wheelset's torsional mechanics.

    Shapes: A (n, n), B (n, 3), C (5, n), D (5, 3) or None (zero). Rows 0-3 of D must be zero
    (angles and speeds cannot feed through the contact torques, or the contact law would
    form an algebraic loop); only the shaft-torque row may have a feed-through.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = INPUT_NAMES
    output_names: tuple[str, ...] = OUTPUT_NAMES

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        n = A.shape[0] if A.ndim == 2 else -1
        if A.ndim != 2 or A.shape != (n, n) or n < 1:
            raise ValueError(f"state_space.A shape {A.shape}: must be square (n, n), n >= 1")
        B = np.asarray(self.B, dtype=float)
        if B.shape != (n, 3):
            raise ValueError(f"state_space.B shape {B.shape}: must be ({n}, 3)")
        C = np.asarray(self.C, dtype=float)
        if C.shape != (5, n):
            raise ValueError(f"state_space.C shape {C.shape}: must be (5, {n})")
        D = np.zeros((5, 3)) if self.D is None else np.asarray(self.D, dtype=float)
        if D.shape != (5, 3):
            raise ValueError(f"state_space.D shape {D.shape}: must be (5, 3)")
        if np.any(D[:4] != 0.0):
            raise ValueError("state_space.D rows 0-3 (angles, speeds): must be zero")
        for name, m in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(m)):
                raise ValueError(f"state_space.{name} has non-finite entries: must be finite")
        names = tuple(self.state_names) or tuple(f"x{i}" for i in range(n))
        if len(names) != n:
            raise ValueError(f"state_space.state_names has {len(names)} names: must have {n}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "state_names", names)

    @property
    def n_states(self) -> int:
        """Number of torsional states n."""
        return int(self.A.shape[0])

    def outputs(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """y = C x + D u."""
        y = self.C @ np.asarray(x, dtype=float)
        if u is not None:
            y = y + self.D @ np.asarray(u, dtype=float)
        return np.asarray(y)


class WheelsetModel(ABC):
    """Interface every wheelset model implements so the plant kernel can run it.

    Implementations are immutable (frozen dataclasses). Everything the kernel needs is read
    once when the plant is built: `state_space()`, `initial_state()`, the inertias and wheel
    radius (for the integrator's step choice and the vehicle kinematics), and the contact
    kinematics flag with its parameter slots.
    """

    name: str
    """Short model name reported in PlantSample.wheelset_model."""

    @property
    @abstractmethod
    def natural_frequency_hz(self) -> float:
        """First torsional natural frequency, Hz."""

    @property
    @abstractmethod
    def inertia_left(self) -> float:
        """Inertia seen at the left wheel, kg m^2."""

    @property
    @abstractmethod
    def inertia_right(self) -> float:
        """Inertia seen at the right (motor-side) wheel including the reflected motor, kg m^2."""

    @property
    @abstractmethod
    def wheel_radius(self) -> float:
        """Nominal rolling radius r_0, m."""

    @abstractmethod
    def state_space(self) -> TorsionalStateSpace:
        """The torsional mechanics as x' = A x + B u, y = C x + D u (module docstring)."""

    @abstractmethod
    def initial_state(self, omega: float, shaft_twist: float = 0.0) -> np.ndarray:
        """Torsional state of both wheels rolling at omega rad/s with a static shaft twist
        theta_right - theta_left = shaft_twist rad (angles start near zero)."""

    @property
    def kinematics_flag(self) -> int:
        """0: longitudinal creepage only; 1: comprehensive lateral/yaw kinematics."""
        return KINEMATICS_LONGITUDINAL

    def kinematics_params(self) -> np.ndarray:
        """N_KINEMATICS_PARAMS floats handed to core.contact_kinematics / core.lateral_rhs."""
        return np.zeros(N_KINEMATICS_PARAMS)

    def initial_lateral_state(self) -> np.ndarray:
        """[y_w, y_w', psi_w, psi_w'] at t = 0."""
        return np.zeros(N_LATERAL_STATES)


_DEFAULT_STIFFNESS_60HZ = stiffness_for_frequency(60.0, DEFAULT_INERTIA_LEFT, DEFAULT_INERTIA_RIGHT)


@dataclass(frozen=True)
class LumpedWheelset(WheelsetModel):
    """Two inertias joined by a torsional spring and damper (eqs 3.93-3.98).

    State x = [theta_left, theta_right, omega_left, omega_right]; shaft torque
    T_s = k_s (theta_r - theta_l) + C (omega_r - omega_l) (eq 3.95). Use
    `LumpedWheelset.from_frequency(60.0)` to set f_n directly (eq 3.98) or
    `LumpedWheelset.from_shaft(...)` for k_s = G J / L of a solid round axle.
    """

    inertia_left: float = spec(DEFAULT_INERTIA_LEFT, "kg m^2", 0.0, low_open=True)
    """I_l, kg m^2."""
    inertia_right: float = spec(DEFAULT_INERTIA_RIGHT, "kg m^2", 0.0, low_open=True)
    """I_r including the reflected motor and gearbox, kg m^2."""
    stiffness: float = spec(_DEFAULT_STIFFNESS_60HZ, "N m/rad", 0.0, low_open=True)
    """k_s, N m/rad; the default gives f_n = 60 Hz (6.07e6 N m/rad)."""
    damping: float = spec(0.0, "N m s/rad", 0.0)
    """C, shaft material damping, N m s/rad: "usually very small, considered as zero" (3.3.1)."""
    wheel_radius: float = spec(DEFAULT_WHEEL_RADIUS, "m", 0.0, low_open=True)
    """r_0, m."""
    name: str = field(default="lumped")

    def __post_init__(self) -> None:
        check_fields(self, "wheelset.")

    @classmethod
    def from_frequency(
        cls,
        frequency_hz: float,
        inertia_left: float = DEFAULT_INERTIA_LEFT,
        inertia_right: float = DEFAULT_INERTIA_RIGHT,
        damping: float = 0.0,
        wheel_radius: float = DEFAULT_WHEEL_RADIUS,
    ) -> LumpedWheelset:
        """Lumped wheelset with torsional frequency f_n set directly (eq 3.98)."""
        if not (_finite(frequency_hz) and frequency_hz > 0.0):
            raise ValueError(f"wheelset.natural_frequency_hz = {frequency_hz} Hz: must be > 0")
        for pname, value in (("inertia_left", inertia_left), ("inertia_right", inertia_right)):
            if not (_finite(value) and value > 0.0):
                raise ValueError(f"wheelset.{pname} = {value} kg m^2: must be > 0")
        k = stiffness_for_frequency(frequency_hz, inertia_left, inertia_right)
        return cls(inertia_left, inertia_right, k, damping, wheel_radius)

    @classmethod
    def from_shaft(
        cls,
        shaft_radius: float = 0.09,
        shaft_length: float = 1.435,
        shear_modulus: float = 80.77e9,
        inertia_left: float = DEFAULT_INERTIA_LEFT,
        inertia_right: float = DEFAULT_INERTIA_RIGHT,
        damping: float = 0.0,
        wheel_radius: float = DEFAULT_WHEEL_RADIUS,
    ) -> LumpedWheelset:
        """k_s = G (pi a^4 / 2) / L of a solid round axle (Table 3.2 defaults: 58.7 Hz; the
        shaft's own inertia, which the distributed model keeps, is neglected here)."""
        for pname, value, unit in (
            ("shaft_radius", shaft_radius, "m"),
            ("shaft_length", shaft_length, "m"),
            ("shear_modulus", shear_modulus, "Pa"),
        ):
            if not (_finite(value) and value > 0.0):
                raise ValueError(f"wheelset.{pname} = {value} {unit}: must be > 0")
        k = shear_modulus * math.pi * shaft_radius**4 / 2.0 / shaft_length
        return cls(inertia_left, inertia_right, k, damping, wheel_radius)

    @property
    def natural_frequency_hz(self) -> float:
        """f_n of eq 3.98, Hz."""
        return frequency_for_stiffness(self.stiffness, self.inertia_left, self.inertia_right)

    def state_space(self) -> TorsionalStateSpace:
        """Eq 3.97 in the generic form, with the shaft damping C of eq 3.95."""
        il, ir, k, c = self.inertia_left, self.inertia_right, self.stiffness, self.damping
        A = np.array(
            [
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [-k / il, k / il, -c / il, c / il],
                [k / ir, -k / ir, c / ir, -c / ir],
            ]
        )
        B = np.array(
            [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0 / il, 0.0], [1.0 / ir, 0.0, 1.0 / ir]]
        )
        C = np.array(
            [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
                [-k, k, -c, c],
            ]
        )
        return TorsionalStateSpace(
            A, B, C, None, ("theta_left", "theta_right", "omega_left", "omega_right")
        )

    def initial_state(self, omega: float, shaft_twist: float = 0.0) -> np.ndarray:
        """[theta_l, theta_r, omega_l, omega_r] = [-twist I_r/(I_l+I_r), twist I_l/(I_l+I_r),
        omega, omega]: the twist is split so the inertia-weighted mean angle is zero."""
        il, ir = self.inertia_left, self.inertia_right
        return np.array([-shaft_twist * ir / (il + ir), shaft_twist * il / (il + ir), omega, omega])


@dataclass(frozen=True)
class SampledTrack:
    """Lateral track irregularity y_t sampled along the track (input of eqs 3.1, 3.13).

    y_t(x) is interpolated linearly at the vehicle position x (m from the start, clamped to the
    table) and y_t' = v dy_t/dx. track.py produces these tables.
    """

    spacing: float
    """Distance between samples, m."""
    lateral: np.ndarray
    """y_t at x = 0, spacing, 2 spacing, ..., m."""

    def __post_init__(self) -> None:
        if not (_finite(self.spacing) and self.spacing > 0.0):
            raise ValueError(f"track.spacing = {self.spacing} m: must be > 0")
        y = np.asarray(self.lateral, dtype=float)
        if y.ndim != 1 or y.size < 2:
            raise ValueError(f"track.lateral has shape {y.shape}: must be 1-D with >= 2 samples")
        if not np.all(np.isfinite(y)):
            raise ValueError("track.lateral has non-finite samples: must be finite")
        object.__setattr__(self, "lateral", y)
