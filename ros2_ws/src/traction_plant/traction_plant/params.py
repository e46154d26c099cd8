"""Parameter dataclasses of the traction plant (thesis Table 2.1, sections 2.2-2.3, 3.3, 4.1).

All values SI. Every value the thesis leaves out carries its reasoning in the field docstring.
Validation happens in __post_init__ and raises ValueError naming the parameter; a field's unit
and range (flat.spec) are checked there and shown in the plant node's parameter descriptors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from readhesion_common.flat import check_fields, spec

from .contact import ContactLaw, ParametricCurve, blend_laws
from .wheelset import LumpedWheelset, SampledTrack, WheelsetModel

__all__ = [
    "ContactSchedule",
    "DriveParams",
    "InverterParams",
    "MotorParams",
    "PlantConfig",
    "SolverParams",
    "VehicleParams",
]


def _num(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _pos(name: str, value: float, unit: str = "") -> None:
    if not (_num(value) and value > 0.0):
        raise ValueError(f"{name} = {value}{' ' + unit if unit else ''}: must be > 0")


@dataclass(frozen=True)
class MotorParams:
    """Induction motor, Table 2.1 (250 kW, 660 V, 80 Hz light-duty traction motor)."""

    r1: float = spec(0.0442, "ohm", 0.0, low_open=True)
    """Stator phase resistance, ohm."""
    r2: float = spec(0.0665, "ohm", 0.0, low_open=True)
    """Rotor phase resistance referred to the stator, ohm."""
    l1m: float = spec(1.342e-2, "H", 0.0, low_open=True)
    """Inductance of the air-gap primary flux linkage, H (L_m = 1.5 l1m, eq 1.19)."""
    l1l: float = spec(6.650e-4, "H", 0.0, low_open=True)
    """Stator leakage inductance, H."""
    l2l: float = spec(6.680e-4, "H", 0.0, low_open=True)
    """Rotor leakage inductance referred to the stator, H."""
    pole_pairs: int = spec(3, "", 1, 20)
    """Pole pairs p (Table 2.1)."""
    rotor_inertia: float = spec(4.4, "kg m^2", 0.0, low_open=True)
    """Rotor plus gearbox inertia, kg m^2 (already inside the wheelset's right inertia)."""

    def __post_init__(self) -> None:
        check_fields(self, "motor.")

    @property
    def lm(self) -> float:
        """L_m = 1.5 L_1m, H."""
        return 1.5 * self.l1m

    @property
    def ls(self) -> float:
        """L_s = L_1l + L_m, H."""
        return self.l1l + self.lm

    @property
    def lr(self) -> float:
        """L_r = L_2l + L_m, H."""
        return self.l2l + self.lm

    @property
    def l_sigma(self) -> float:
        """L_sigma = L_s - L_m^2 / L_r (eq 2.16), H."""
        return self.ls - self.lm**2 / self.lr

    @property
    def r_transient(self) -> float:
        """R = r1 + (L_m / L_r)^2 r2 (eq 2.16), ohm."""
        return self.r1 + (self.lm / self.lr) ** 2 * self.r2

    @property
    def rotor_time_constant(self) -> float:
        """T_2 = L_r / r_2, s (0.313 s)."""
        return self.lr / self.r2


@dataclass(frozen=True)
class DriveParams:
    """Indirect rotor-flux-oriented control (section 2.2, eqs 1.24-1.42)."""

    flux_ref: float = spec(1.0, "Wb", 0.0, 3.0)
    """Rotor flux demand psi_2*, Wb (section 4.1.2)."""
    flux_step_time: float = spec(0.2, "s", 0.0)
    """Time of the flux demand step, s (section 4.1.2)."""
    current_bandwidth_hz: float = spec(100.0, "Hz", 0.0, low_open=True)
    """Closed-loop bandwidth of the d/q PI current controllers (pole-zero cancellation:
    K_p = L_sigma w_c, K_i = R w_c). Not in the thesis; 100 Hz gives a torque rise to 90 % in
    about 4 ms with the 2 kHz sampling, well inside the 10 ms requirement."""
    current_limit: float = spec(1000.0, "A", 0.0, low_open=True)
    """Stator current vector limit (power-invariant alpha-beta amplitude), A. Not in the
    thesis; about twice the 520 A needed for 1500 Nm at 1 Wb."""
    torque_limit: float = spec(2500.0, "N m", 0.0, low_open=True)
    """Clamp on the torque command, N m (not in the thesis; above the 1500 Nm demand)."""
    flux_min: float = spec(0.05, "Wb", 0.0, low_open=True)
    """Floor of the flux estimate in the i_q* and slip-frequency divisions, Wb (avoids the
    division by zero of eqs 1.38/1.41 before the flux is built)."""
    rotor_angle_source: Literal["true", "encoder"] = "true"
    """Rotor angle for the FOC: the true rotor position, or eq 1.42's quantised encoder angle."""
    encoder_pulses_per_rev: int = spec(100, "", 1)
    """n_ps of the wheel-axle encoder used by eq 1.42."""
    decoupling: bool = True
    """Add the steady-state d/q cross-coupling and back-emf feed-forward to the PI outputs."""
    angle_advance: bool = True
    """Rotate the held voltage demand by half the angle the flux turns in a half carrier
    period (compensates the sampling delay of regular-sampled PWM)."""

    def __post_init__(self) -> None:
        check_fields(self, "drive.")
        if self.rotor_angle_source not in ("true", "encoder"):
            raise ValueError(
                f"drive.rotor_angle_source = {self.rotor_angle_source!r}: must be 'true' or "
                "'encoder'"
            )


@dataclass(frozen=True)
class InverterParams:
    """Voltage-source PWM inverter (section 2.3)."""

    model: Literal["switched", "averaged"] = "switched"
    """'switched': ideal switches, each leg compared with a triangular carrier; 'averaged': the
    held demand itself (no ripple), a faster option."""
    dc_link_voltage: float = spec(1500.0, "V", 0.0, low_open=True)
    """V_DC, V (section 2.3)."""
    carrier_frequency: float = spec(1000.0, "Hz", 0.0, 20000.0, low_open=True)
    """Triangular carrier, Hz (section 2.3). 2 f_c times the 1 ms step must be an integer."""

    def __post_init__(self) -> None:
        if self.model not in ("switched", "averaged"):
            raise ValueError(f"inverter.model = {self.model!r}: must be 'switched' or 'averaged'")
        check_fields(self, "inverter.")

    @property
    def voltage_limit(self) -> float:
        """Largest alpha-beta voltage amplitude of sinusoidal PWM without over-modulation:
        phase peak V_DC / 2, i.e. sqrt(3/2) V_DC / 2 in the power-invariant frame, V."""
        return math.sqrt(1.5) * 0.5 * self.dc_link_voltage


@dataclass(frozen=True)
class SolverParams:
    """Inner integration of one control step (module core)."""

    max_step: float = spec(100e-6, "s", 0.0, 5e-4, low_open=True)
    """Longest RK4 step, s. The switching instants are integrated exactly, so this only sets
    the accuracy within constant-voltage intervals: 100 us vs 12.5 us changes the 60 Hz
    sudden-drop run at 4.5 s by < 2e-8 relative (docs/traction_plant.md)."""
    contact_step_factor: float = spec(0.5, "", 0.0, 2.0, low_open=True)
    """RK4 step <= factor / (max dF/domega / I): keeps the creep-force damper accurate."""
    oscillation_step_factor: float = spec(0.035, "", 0.0, 2.0, low_open=True)
    """RK4 step <= factor / max|eig(A)| of the torsional state space. RK4 dissipates
    (w h)^6 / 72 of an undamped mode's energy per step, so 0.035 keeps the drift below 5e-7
    per second for any lumped axle up to 80 Hz (the 80 Hz axle then runs at 70 us). Raise it
    for models with kHz modes when speed matters more than their energy conservation."""

    def __post_init__(self) -> None:
        check_fields(self, "solver.")


@dataclass(frozen=True)
class VehicleParams:
    """Longitudinal dynamics of the wheelset plus a quarter of the vehicle (eq 3.96)."""

    wheelset_mass: float = spec(2714.0, "kg", 0.0, low_open=True)
    """kg (Table 6.1)."""
    vehicle_mass: float = spec(40000.0, "kg", 0.0)
    """Whole vehicle, kg; not in the thesis: a 40 t vehicle gives ~62 kN per wheel."""
    vehicle_share: float = spec(0.25, "", 0.0, 1.0)
    """Share of the vehicle carried and pulled by this wheelset ("1/4 of a typical vehicle")."""
    gravity: float = spec(9.81, "m/s^2", 0.0, low_open=True)
    """Gravitational acceleration g."""
    grade: float = spec(0.0, "rad", -0.2, 0.2, low_open=True, high_open=True)
    """Track gradient, rad (positive uphill); the thesis runs on level track."""
    resistance_a: float = spec(0.0, "N", 0.0)
    """Davis running resistance a + b v + c v^2 on this wheelset, N, N s/m, N s^2/m^2. The
    thesis neglects running resistance, so all default to zero."""
    resistance_b: float = spec(0.0, "N s/m", 0.0)
    """Davis coefficient b (see resistance_a)."""
    resistance_c: float = spec(0.0, "N s^2/m^2", 0.0)
    """Davis coefficient c (see resistance_a)."""
    normal_load_left: float | None = None
    """Wheel load, N; None: half the weight of the translating mass (62.36 kN by default)."""
    normal_load_right: float | None = None
    creep_speed_floor: float = spec(0.5, "m/s", 0.0, low_open=True)
    """v_floor, m/s: creepages use v_den = max(|v|, v_floor) in their denominators. Eq 1.1 is
    singular at v = 0; with the floor the creepage below 1.8 km/h is the slip velocity divided
    by 0.5 m/s, continuous, with a bounded creep-force damping. Above 0.5 m/s it is exact."""

    def __post_init__(self) -> None:
        check_fields(self, "vehicle.")
        for name in ("normal_load_left", "normal_load_right"):
            v = getattr(self, name)
            if v is not None:
                _pos(f"vehicle.{name}", v, "N")

    @property
    def mass(self) -> float:
        """Translating mass M_v = wheelset + share of the vehicle, kg."""
        return self.wheelset_mass + self.vehicle_share * self.vehicle_mass

    def normal_loads(self) -> tuple[float, float]:
        """(N_left, N_right), N."""
        half = 0.5 * self.mass * self.gravity * math.cos(self.grade)
        nl = half if self.normal_load_left is None else self.normal_load_left
        nr = half if self.normal_load_right is None else self.normal_load_right
        return nl, nr


ContactSchedule = tuple[tuple[float, ContactLaw, float], ...]
"""((t_start, law, ramp_s), ...) sorted by t_start; the first entry must start at 0. With
ramp_s > 0 the law changes from the previous entry's to this one over [t_start, t_start +
ramp_s] (contact.blend_laws, both parametric); ramp_s = 0 is a sudden switch. Entries may be
given as (t_start, law) pairs."""
ContactScheduleInput = tuple[tuple[float, ContactLaw] | tuple[float, ContactLaw, float], ...]
"""What PlantConfig accepts: entries with or without ramp_s."""


def _schedule(name: str, value: object) -> ContactSchedule:
    if isinstance(value, ContactLaw):
        return ((0.0, value, 0.0),)
    if not isinstance(value, (tuple, list)) or not value:
        raise ValueError(f"{name} = {value!r}: must be a ContactLaw or ((t_start, law), ...)")
    out: list[tuple[float, ContactLaw, float]] = []
    for item in value:
        if not (isinstance(item, (tuple, list)) and len(item) in (2, 3)):
            raise ValueError(
                f"{name} entry {item!r}: must be (t_start, law) or (t_start, law, ramp_s)"
            )
        t, law = item[0], item[1]
        ramp = item[2] if len(item) == 3 else 0.0
        if not (_num(t) and t >= 0.0):
            raise ValueError(f"{name} t_start = {t}: must be a finite time >= 0 s")
        if not isinstance(law, ContactLaw):
            raise ValueError(f"{name} law = {law!r}: must be a ContactLaw")
        if not (_num(ramp) and ramp >= 0.0):
            raise ValueError(f"{name} ramp_s = {ramp}: must be a finite time >= 0 s")
        out.append((float(t), law, float(ramp)))
    out.sort(key=lambda e: e[0])
    if out[0][0] != 0.0:
        raise ValueError(f"{name} first t_start = {out[0][0]} s: must be 0")
    if out[0][2] != 0.0:
        raise ValueError(
            f"{name} first ramp_s = {out[0][2]} s: the first law has nothing to ramp from"
        )
    for i in range(1, len(out)):
        prev, cur = out[i - 1], out[i]
        nxt = out[i + 1] if i + 1 < len(out) else None
        if cur[2] > 0.0:
            blend_laws(prev[1], cur[1], 0.5)  # raises unless both are parametric
            if nxt is not None and cur[0] + cur[2] > nxt[0] + 1e-12:
                raise ValueError(
                    f"{name} ramp from {cur[0]} s over {cur[2]} s: must end by the next change "
                    f"at {nxt[0]} s"
                )
    return tuple(out)


@dataclass(frozen=True)
class PlantConfig:
    """Everything a TractionPlant needs."""

    motor: MotorParams = field(default_factory=MotorParams)
    drive: DriveParams = field(default_factory=DriveParams)
    inverter: InverterParams = field(default_factory=InverterParams)
    solver: SolverParams = field(default_factory=SolverParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    wheelset: WheelsetModel = field(default_factory=LumpedWheelset)
    gear_ratio: float = spec(4.0, "", 0.0, low_open=True)
    """R_g (eq 4.1): not stated in the thesis; 133.2 = 62.8 + R_g^2 4.4 gives 4. The gearbox
    is rigid and lossless (section 3): T_gear = R_g T_e, rotor speed = R_g omega_right."""
    contact_left: ContactScheduleInput | ContactLaw = field(
        default_factory=lambda: ParametricCurve.group(1, "good")
    )
    """Law of the left wheel, or ((t_start, law), ...): a switch takes effect at the first
    control-step boundary at or after t_start."""
    contact_right: ContactScheduleInput | ContactLaw = field(
        default_factory=lambda: ParametricCurve.group(1, "good")
    )
    initial_vehicle_speed: float = spec(10.0 / 3.6, "m/s", 0.0, 150.0)
    """m/s; both wheels start rolling without creep at v / r_0."""
    initial_shaft_twist: float = spec(0.0, "rad", -0.1, 0.1, low_open=True, high_open=True)
    """Static twist theta_r - theta_l at t = 0, rad (free-oscillation tests)."""
    track: SampledTrack | None = None
    control_period: float = spec(1e-3, "s", 0.0, low_open=True)
    """Step of TractionPlant.step, s (the 1 ms of the ROS graph)."""
    record_trace: bool = False
    """Keep [t, T_e, i_alpha, i_beta, v_alpha, v_beta] after every RK4 step of the last control
    step (TractionPlant.last_trace()); for spectra and tests, costs time."""

    def __post_init__(self) -> None:
        for name, cls in (
            ("motor", MotorParams),
            ("drive", DriveParams),
            ("inverter", InverterParams),
            ("solver", SolverParams),
            ("vehicle", VehicleParams),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"config.{name} = {getattr(self, name)!r}: must be {cls.__name__}")
        if not isinstance(self.wheelset, WheelsetModel):
            raise ValueError(f"config.wheelset = {self.wheelset!r}: must be a WheelsetModel")
        check_fields(self, "config.")
        object.__setattr__(
            self, "contact_left", _schedule("config.contact_left", self.contact_left)
        )
        object.__setattr__(
            self, "contact_right", _schedule("config.contact_right", self.contact_right)
        )
        if self.track is not None and not isinstance(self.track, SampledTrack):
            raise ValueError(f"config.track = {self.track!r}: must be a SampledTrack or None")
        n_half = 2.0 * self.inverter.carrier_frequency * self.control_period
        if abs(n_half - round(n_half)) > 1e-9 or round(n_half) < 1:
            raise ValueError(
                f"inverter.carrier_frequency = {self.inverter.carrier_frequency} Hz: 2 f_c "
                f"control_period must be a positive integer (is {n_half:g})"
            )
