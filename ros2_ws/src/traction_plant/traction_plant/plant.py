"""TractionPlant: the whole traction chain advanced one 1 ms control step per call.

Induction motor (eqs 1.19-1.23) under indirect rotor-flux-oriented control (eqs 1.24-1.42),
PWM inverter (section 2.3), rigid gearbox (eq 4.1), wheelset (eqs 3.93-3.98 or any
WheelsetModel), wheel-rail contact at both wheels and the longitudinal vehicle (eq 3.96).
The inner integration of a step runs in one compiled call (core.step_kernel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import cast

import numpy as np

from . import core
from .contact import ContactLaw, blend_laws
from .motor import motor_parameter_vector
from .params import ContactSchedule, PlantConfig

__all__ = ["PlantSample", "TractionPlant", "pack_parameters"]

_TRACE_ROWS = 4096
_new_sample = object.__new__
_set_dict = object.__setattr__


@dataclass(frozen=True)
class PlantSample:
    """Plant state at one instant, SI units (rad, rad/s, m, m/s, N, N m, A, V, Wb)."""

    t: float
    omega_left: float
    omega_right: float
    theta_left: float
    theta_right: float
    shaft_twist: float
    """theta_right - theta_left, rad."""
    shaft_torque: float
    vehicle_speed: float
    vehicle_position: float
    creepage_left: float
    """Longitudinal creepage (eq 1.1 / 3.9) with the regularised denominator."""
    creepage_right: float
    creep_force_left: float
    """Longitudinal creep force on the rail, N (positive in traction)."""
    creep_force_right: float
    normal_load_left: float
    normal_load_right: float
    adhesion_max_left: float
    """Peak mu of the left wheel's current law at the current speed."""
    adhesion_max_right: float
    creepage_at_peak_left: float
    creepage_at_peak_right: float
    lateral_displacement: float
    lateral_velocity: float
    yaw_angle: float
    yaw_rate: float
    track_irregularity: float
    rolling_radius_left: float
    rolling_radius_right: float
    lateral_creepage: float
    lateral_force_left: float
    lateral_force_right: float
    torque_electromagnetic: float
    """T_e at this instant (includes the PWM ripple), N m at the motor shaft."""
    torque_reference: float
    """Torque command after the drive's clamp, N m at the motor shaft."""
    torque_gear: float
    """R_g T_e applied to the right wheel, N m."""
    rotor_speed: float
    """Mechanical rotor speed R_g omega_right, rad/s."""
    rotor_angle_used: float
    """Mechanical rotor angle the FOC used at its last sample (true or eq 1.42), rad."""
    i_d: float
    """Stator currents in the controller's d-q frame, A (power-invariant)."""
    i_q: float
    i_d_ref: float
    i_q_ref: float
    i_alpha: float
    i_beta: float
    rotor_flux: float
    """|psi_2| of the motor, Wb."""
    rotor_flux_ref: float
    dc_link_voltage: float
    v_d: float
    """Held d-q voltage demand after the voltage limit, V."""
    v_q: float
    slip_frequency: float
    """omega_s of eq 1.41, rad/s (electrical)."""
    contact_left: str
    contact_right: str
    wheelset_model: str
    inverter_model: str


_FLOAT_FIELDS = core.OUT_FIELDS
_STRING_FIELDS = ("contact_left", "contact_right", "wheelset_model", "inverter_model")
assert tuple(f.name for f in fields(PlantSample)) == _FLOAT_FIELDS + _STRING_FIELDS


_step_kernel = core.step_kernel


def pack_buffer(
    p: np.ndarray, ss: np.ndarray, law_l: np.ndarray, law_r: np.ndarray, track: np.ndarray
) -> np.ndarray:
    """The kernel's one parameter buffer q = [p, ss row-major, law_l, law_r, track, 8 zeros]
    with the offsets of ss and the others in q[P_OSS], q[P_OLL], q[P_OLR], q[P_OTR] (the
    padding lets the kernel read the six parameter slots of any law type)."""
    o_ss = p.size
    o_ll = o_ss + ss.size
    o_lr = o_ll + law_l.size
    o_tr = o_lr + law_r.size
    q = np.concatenate(
        (p, np.ascontiguousarray(ss, dtype=float).ravel(), law_l, law_r, track, np.zeros(8))
    )
    q[core.P_OSS] = o_ss
    q[core.P_OLL] = o_ll
    q[core.P_OLR] = o_lr
    q[core.P_OTR] = o_tr
    return q


def pack_parameters(config: PlantConfig) -> tuple[np.ndarray, np.ndarray]:
    """(p, ss): the kernel's float parameter vector and the [[A B], [C D]] matrix."""
    m = config.motor
    d = config.drive
    inv = config.inverter
    sol = config.solver
    veh = config.vehicle
    ws = config.wheelset
    sp = ws.state_space()
    n = sp.n_states
    p = motor_parameter_vector(m)
    p[core.P_INV_LSIG] = 1.0 / m.l_sigma
    p[core.P_INV_T2] = 1.0 / m.rotor_time_constant
    wc = 2.0 * math.pi * d.current_bandwidth_hz
    p[core.P_FLUX_REF] = d.flux_ref
    p[core.P_FLUX_T] = d.flux_step_time
    p[core.P_KP] = m.l_sigma * wc
    p[core.P_KI] = m.r_transient * wc
    p[core.P_IMAX] = d.current_limit
    p[core.P_TLIM] = d.torque_limit
    p[core.P_PSI_MIN] = d.flux_min
    p[core.P_ANGLE_SRC] = core.ANGLE_ENCODER if d.rotor_angle_source == "encoder" else 0
    p[core.P_ENC_PPR] = d.encoder_pulses_per_rev
    p[core.P_GEAR] = config.gear_ratio
    p[core.P_DECOUPLE] = 1.0 if d.decoupling else 0.0
    p[core.P_ADVANCE] = 1.0 if d.angle_advance else 0.0
    p[core.P_INV_MODEL] = core.INV_AVERAGED if inv.model == "averaged" else core.INV_SWITCHED
    p[core.P_VDC] = inv.dc_link_voltage
    p[core.P_VMAX] = inv.voltage_limit
    p[core.P_NHALF] = round(2.0 * inv.carrier_frequency * config.control_period)
    p[core.P_DT] = config.control_period
    w_max = float(np.max(np.abs(np.linalg.eigvals(sp.A))))
    h = sol.max_step
    if w_max > 0.0:
        h = min(h, sol.oscillation_step_factor / w_max)
    p[core.P_HMAX] = h
    p[core.P_CFACT] = sol.contact_step_factor
    p[core.P_MASS] = veh.mass
    p[core.P_INV_MASS] = 1.0 / veh.mass
    p[core.P_RES_GRADE] = veh.mass * veh.gravity * math.sin(veh.grade)
    p[core.P_RES_A] = veh.resistance_a
    p[core.P_RES_B] = veh.resistance_b
    p[core.P_RES_C] = veh.resistance_c
    res_on = veh.grade != 0.0 or veh.resistance_a or veh.resistance_b or veh.resistance_c
    p[core.P_RES_ON] = 1.0 if res_on else 0.0
    nl, nr = veh.normal_loads()
    p[core.P_NL] = nl
    p[core.P_NR] = nr
    p[core.P_VFLOOR] = veh.creep_speed_floor
    p[core.P_NMECH] = n
    p[core.P_IL] = ws.inertia_left
    p[core.P_IR] = ws.inertia_right
    p[core.P_R0] = ws.wheel_radius
    p[core.P_KFLAG] = ws.kinematics_flag
    p[core.P_TRACE] = 1.0 if config.record_trace else 0.0
    kp = np.asarray(ws.kinematics_params(), dtype=float)
    if kp.shape != (core.N_KIN,) or not np.all(np.isfinite(kp)):
        raise ValueError(
            f"wheelset.kinematics_params() shape {kp.shape}: must be ({core.N_KIN},) finite"
        )
    p[core.P_KIN0 : core.P_KIN0 + core.N_KIN] = kp
    ss = np.zeros((n + 5, n + 3))
    ss[:n, :n] = sp.A
    ss[:n, n:] = sp.B
    ss[n:, :n] = sp.C
    ss[n:, n:] = sp.D if sp.D is not None else 0.0
    return p, ss


class TractionPlant:
    """The simulated traction chain; `step()` advances exactly one control period (1 ms).

    Deterministic: the same config and command sequence give bit-identical samples.
    """

    def __init__(self, config: PlantConfig) -> None:
        if not isinstance(config, PlantConfig):
            raise ValueError(f"config = {config!r}: must be a PlantConfig")
        self.config = config
        self._p, self._ss = pack_parameters(config)
        ws = config.wheelset
        n = int(self._p[core.P_NMECH])
        self._x = np.zeros(10 + n)
        v0 = config.initial_vehicle_speed
        x_mech = np.asarray(ws.initial_state(v0 / ws.wheel_radius, config.initial_shaft_twist))
        if x_mech.shape != (n,):
            raise ValueError(f"wheelset.initial_state() shape {x_mech.shape}: must be ({n},)")
        self._x[4 : 4 + n] = x_mech
        self._x[4 + n] = v0
        lat = np.asarray(ws.initial_lateral_state(), dtype=float)
        if lat.shape != (4,):
            raise ValueError(f"wheelset.initial_lateral_state() shape {lat.shape}: must be (4,)")
        self._x[6 + n : 10 + n] = lat
        m = self._x.size
        self._w = np.zeros(core.work_size(n))
        self._w[:m] = self._x
        self._x = self._w[:m]
        self._c = self._w[m : m + core.C_SIZE]
        o_out = m + core.C_SIZE
        self._out = self._w[o_out : o_out + core.N_OUT]
        self._trace = np.zeros((_TRACE_ROWS if config.record_trace else 1, core.TRACE_COLS))
        if config.track is None:
            self._track = np.zeros(2)
        else:
            y = config.track.lateral
            self._track = np.concatenate(([config.track.spacing, float(y.size)], y))
        self._nl = float(self._p[core.P_NL])
        self._nr = float(self._p[core.P_NR])
        left = cast(ContactSchedule, config.contact_left)
        right = cast(ContactSchedule, config.contact_right)
        self._sched = {"left": list(left), "right": list(right)}
        self._idx = {"left": 0, "right": 0}
        self._ramps: dict[str, tuple[float, float, ContactLaw, ContactLaw]] = {}
        """Active contact ramps per wheel: (t_start, ramp_s, law_from, law_to)."""
        self._law: dict[str, ContactLaw] = {}
        self._packed: dict[str, np.ndarray] = {}
        self._q = self._p
        self._set_law("left", self._sched["left"][0][1])
        self._set_law("right", self._sched["right"][0][1])
        self._next_switch = self._compute_next_switch()
        core._fill_output(self._w, self._q)
        self._values: list[float] = self._out.tolist()
        self._t: float = self._values[0]
        self._sample: PlantSample | None = None
        # numba loads the compiled step kernel from its cache on the first call (about 15 ms):
        # done now on copies of the state, so no (real-time) step pays for it.
        _step_kernel(self._w.copy(), self._q.copy(), self._trace.copy(), 0.0)

    # ---------------------------------------------------------------- contact handling
    def _set_law(self, wheel: str, law: ContactLaw) -> None:
        self._law[wheel] = law
        self._packed[wheel] = law.pack(self._nl if wheel == "left" else self._nr)
        if len(self._packed) == 2:
            self._q = pack_buffer(
                self._p, self._ss, self._packed["left"], self._packed["right"], self._track
            )
            strings = (
                self._law["left"].name,
                self._law["right"].name,
                self.config.wheelset.name,
                self.config.inverter.model,
            )
            self._template: dict[str, float | str] = dict.fromkeys(_FLOAT_FIELDS, 0.0)
            self._template.update(zip(_STRING_FIELDS, strings))  # noqa: B905 (same length)

    def _compute_next_switch(self) -> float:
        nxt = math.inf
        for w in ("left", "right"):
            i = self._idx[w] + 1
            if i < len(self._sched[w]):
                nxt = min(nxt, self._sched[w][i][0])
        return nxt

    def _apply_schedule(self, t: float) -> None:
        for w in ("left", "right"):
            sched = self._sched[w]
            i = self._idx[w]
            while i + 1 < len(sched) and sched[i + 1][0] <= t + 1e-9:
                i += 1
            if i != self._idx[w]:
                self._idx[w] = i
                t0, law, ramp = sched[i]
                if ramp > 0.0 and t < t0 + ramp - 1e-9:
                    self._ramps[w] = (t0, ramp, self._law_at_end(w, i - 1), law)
                    self._set_law(w, blend_laws(self._ramps[w][2], law, (t - t0) / ramp))
                else:
                    self._ramps.pop(w, None)
                    self._set_law(w, law)
        self._next_switch = self._compute_next_switch()

    def _law_at_end(self, wheel: str, i: int) -> ContactLaw:
        """The law schedule entry ``i`` of ``wheel`` ends on."""
        return self._sched[wheel][i][1]

    def _advance_ramps(self, t: float) -> None:
        """Set each ramping wheel's law to the blend at time ``t`` (held over the step)."""
        for w, (t0, ramp, law_from, law_to) in list(self._ramps.items()):
            weight = min(max((t - t0) / ramp, 0.0), 1.0)
            if weight >= 1.0 - 1e-12:
                del self._ramps[w]
                self._set_law(w, law_to)
            else:
                self._set_law(w, blend_laws(law_from, law_to, weight))

    def set_contact(self, wheel: str, law: ContactLaw) -> None:
        """Replace the law of 'left', 'right' or 'both' wheels from the next step on (drops
        the remaining scheduled switches of that wheel)."""
        if wheel not in ("left", "right", "both"):
            raise ValueError(f"wheel = {wheel!r}: must be 'left', 'right' or 'both'")
        if not isinstance(law, ContactLaw):
            raise ValueError(f"law = {law!r}: must be a ContactLaw")
        self.sample()
        for w in ("left", "right") if wheel == "both" else (wheel,):
            self._sched[w] = [(0.0, law, 0.0)]
            self._idx[w] = 0
            self._ramps.pop(w, None)
            self._set_law(w, law)
        self._next_switch = self._compute_next_switch()

    # ---------------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Current plant time, s (an exact multiple of the control period)."""
        return self._t

    def sample(self) -> PlantSample:
        """State at the current time."""
        if self._sample is None:
            self._sample = self._make_sample()
        return self._sample

    def step(self, torque_command_motor_Nm: float) -> PlantSample:
        """Advance one control period with the motor torque command (N m at the motor shaft)
        held over it; returns the state at the end of the step."""
        self.advance(torque_command_motor_Nm)
        return self.sample()

    def advance(self, torque_command_motor_Nm: float) -> list[float]:
        """step() without building the PlantSample: the state at the end of the step as the
        numeric fields in ``core.OUT_FIELDS`` order (``outputs`` holds the same values)."""
        tq = float(torque_command_motor_Nm)
        if not math.isfinite(tq):
            raise ValueError(f"torque_command = {torque_command_motor_Nm} N m: must be finite")
        if self._t + 1e-9 >= self._next_switch:
            self._apply_schedule(self._t)
        if self._ramps:
            self._advance_ramps(self._t)
        if not _step_kernel(self._w, self._q, self._trace, tq):
            raise RuntimeError(
                f"plant state became non-finite at t = {self._out[0]:.4f} s; check parameters"
            )
        self._sample = None
        values = self._out.tolist()
        self._values = values
        self._t = values[0]
        return values

    @property
    def outputs(self) -> np.ndarray:
        """Read-only view of the numeric fields of the current state (``core.OUT_FIELDS``
        order); it changes in place with every step."""
        view = self._out.view()
        view.flags.writeable = False
        return view

    def last_trace(self) -> np.ndarray:
        """Rows [t, T_e, i_alpha, i_beta, v_alpha, v_beta] of the last step's RK4 steps
        (empty unless PlantConfig.record_trace)."""
        k = int(self._c[core.C_NTRACE]) if self.config.record_trace else 0
        return self._trace[:k].copy()

    def _make_sample(self) -> PlantSample:
        # Copying a dict with the same keys and replacing the values avoids the resizes of
        # building a 50-key dict (3.7 -> 2.9 us here).
        dct = self._template.copy()
        dct.update(zip(_FLOAT_FIELDS, self._values))  # noqa: B905 (lengths asserted)
        s = _new_sample(PlantSample)
        _set_dict(s, "__dict__", dct)
        return s
