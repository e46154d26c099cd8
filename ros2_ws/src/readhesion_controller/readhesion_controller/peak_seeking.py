"""Peak-seeking re-adhesion controller: finds the top of the creep curve and holds the wheel there.

Signals a real drive has: the pulse-timed wheel speed, the torque it commanded the previous
step (the field-oriented drive follows it within a few ms) and the vehicle data the other
controllers' rules use (gear ratio, wheel radius, inertias, mass). No vehicle-speed reference.

The contact's adhesion torque is observed from the rigid wheelset balance
J dw/dt = n T_m - T_a (thesis 1.4.2, Ohishi/Kadowaki: the creep force as the motor's load).
With the vehicle's equation m r dv/dt = T_a/r the same balance gives the wheel's acceleration
*relative to the vehicle*, e = a_w - T_a/(r m): on the stable side of the curve a constant
torque settles at e = 0 (wheel and vehicle accelerate together), beyond the peak any excess
torque drives e > 0 (the creepage grows). The controller

1. cuts the whole command when the wheel's acceleration jumps above twice what the vehicle can
   reach (a sudden loss of adhesion; the excess is unknown and is the whole demand in the worst
   case),
2. learns the peak adhesion torque while the wheel comes back through the peak under zero
   torque: there T_a = -J dw/dt exactly, and its largest value on the way back is T_a at
   lambda* (the curve's peak, where dT_a/dlambda = 0),
3. restores fast to just below that level, then probes upwards slowly (extremum seeking by a
   ramp) and backs off by the probe margin as soon as the relative acceleration shows the wheel
   creeping beyond the peak, re-learning the peak from the quasi-static observer there;
   the probe rate grows while no creep is seen, so the command climbs back when adhesion
   returns.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from readhesion_common.flat import check_fields, spec

from . import _validate as v
from .controllers import (
    DEFAULT_EQUIVALENT_MASS,
    DEFAULT_GEAR_RATIO,
    DEFAULT_WHEEL_RADIUS,
    RATED_MOTOR_TORQUE,
    ControllerInputs,
    TorqueCommand,
    finalise,
    quantum_at,
)
from .filters import FilteredDerivative


@dataclass(frozen=True)
class PeakSeekingConfig:
    """Parameters of :class:`PeakSeekingController`; rules in tuning.peak_seeking_config."""

    gear_ratio: float = spec(DEFAULT_GEAR_RATIO, "1", 0.0, low_open=True)
    """Motor-to-wheel gear ratio n [1]."""
    wheel_radius: float = spec(DEFAULT_WHEEL_RADIUS, "m", 0.0, low_open=True)
    """Wheel radius [m], for the surface speed and acceleration."""
    inertia_total: float = spec(133.2 + 62.8, "kg m^2", 0.0, low_open=True)
    """Rigid wheelset plus reflected motor [kg m^2] (Tables 2.1, 3.2)."""
    equivalent_mass: float = spec(DEFAULT_EQUIVALENT_MASS, "kg", 0.0, low_open=True)
    """Translating mass per wheelset [kg], for the vehicle's acceleration T_a / (r m)."""
    rated_torque: float = spec(RATED_MOTOR_TORQUE, "N m", 0.0, low_open=True)
    """Rated motor torque [N m, motor side] (thesis 4.1.2), the scale of the probe rates."""
    observer_bandwidth_hz: float = spec(6.0, "Hz", 0.0, low_open=True)
    """Adhesion-torque observer Q = (g / (s + g))^2 [Hz]; rule f_n / 10 (the torsional mode is
    no load)."""
    onset_filter_hz: float = spec(5.0, "Hz", 0.0, low_open=True)
    """Bandwidth of the onset criterion's differentiator [Hz]."""
    onset_accel_limit: float = spec(1.89, "m/s^2", 0.0, low_open=True)
    """Sudden-slip criterion on the wheel's surface acceleration [m/s^2]: 2 a_max."""
    speed_quantum_rad_s: float = spec(0.0, "rad/s", 0.0)
    """Speed-independent part of the measured speed's quantum [rad/s] (tuning.speed_quantum)."""
    speed_quantum_per_speed2_s: float = spec(0.0, "s", 0.0)
    """Pulse-timing part of the quantum per omega^2 [s] (tuning.speed_quantum, plus the edge
    jitter's share, tuning.speed_error_terms)."""
    speed_error_fraction: float = spec(0.0, "1", 0.0)
    """Part of the quantum proportional to omega [1]: the encoder's pitch error
    (tuning.speed_error_terms)."""
    count_angle_rad: float = spec(0.0, "rad", 0.0)
    """Wheel angle of one count of a pulse-timed speed (eq 4.33) [rad]; 0: the speed is not
    pulse-timed and the creep test takes one whole quantum (:meth:`PeakSeekingController.
    creep_quantum`)."""
    creep_drift: float = spec(0.047, "m/s^2", 0.0)
    """Drift of the creep test [m/s^2]: the relative acceleration e = a_w - T_a / (r m) is
    summed as a one-sided CUSUM, s = max(0, s + (e - creep_drift) dt), the creep speed the
    wheel has gained on the vehicle beyond what a bias of creep_drift explains. Rule
    0.05 a_max: the observer's bias from the drive's torque lag on the demand ramp and the
    acceleration noise of a 100 pulses/rev encoder at 10 km/h are both below it."""
    creep_creepage: float = spec(0.004, "1", 0.0, 1.0, low_open=True)
    """The creep test fires when s exceeds this creepage times the measured wheel surface
    speed (s is a creep speed): a fifth of KPIS.md's 0.02 slip margin above lambda*."""
    peak_window_s: float = spec(0.02, "s", 0.0, 1.0, low_open=True)
    """Window of the finite difference that measures T_a = n T_m - J dw/dt during the cut [s]:
    about two pulse intervals of a 100 pulses/rev axle encoder at 10 km/h."""
    onset_span_s: float = spec(0.005, "s", 0.0, 1.0)
    """Shortest span between two changes of the measured speed that measures T_a at an onset
    [s]: T_a = n mean(T_m) - J dw / dt between the last two pulse-timed speed values (each is
    the mean over one pulse interval, so their difference over the time between them is the
    acceleration of the last interval before the cut). 5 ms: several samples of an ideal
    sensor, one pulse interval of an encoder (11 ms at 10 km/h with 100 pulses/rev)."""
    readhered_fraction: float = spec(0.6, "1", 0.0, 1.0)
    """The cut ends when the windowed T_a has fallen below this fraction of its largest value
    in the episode (under zero torque the creep force dies once the wheel is back on the
    stable side)."""
    hold_margin: float = spec(0.03, "1", 0.0, 0.5)
    """Held command = (1 - hold_margin) x the learned peak (motor side, with the vehicle's
    share of the wheel inertia)."""
    settle_creepage: float = spec(0.02, "1", 0.0, 1.0)
    """Extra creepage the creep test allows for 2.5 x 2 / g after the step back from a cut
    (the wheel's move up the stable side): KPIS.md's slip margin."""
    restore_fraction: float = spec(0.9, "1", 0.0, 1.0)
    """After a cut the command steps back to this fraction of the learned peak (the onset's
    estimate can hold some of the pre-drop contact: the last pulse interval before the cut may
    straddle the drop), then the fast probe climbs."""
    probe_fast_fraction: float = spec(0.5, "1/s", 0.0, low_open=True)
    """Probe rate after a cut, as a fraction of the peak learned there per second: that peak is
    uncertain (the wheel crosses the peak in a few pulse intervals), so the probe climbs fast
    until the first creep, where the peak is learned quasi-statically."""
    probe_rate_fraction: float = spec(0.03, "1/s", 0.0, low_open=True)
    """Initial probe rate above the hold level, as a fraction of the learned peak per second."""
    probe_doubling_s: float = spec(0.25, "s", 0.0, low_open=True)
    """The probe rate doubles every probe_doubling_s without creep (climbs back when adhesion
    returns)."""
    risen_margin: float = spec(0.1, "1", 0.0, low_open=True)
    """Once the probe is this fraction above a peak the creep test measured (not a cut's rough
    estimate) without a creep detection, the adhesion has risen and the probe climbs at
    probe_rate_max [1]: 0.1, above the probe's overshoot of the peak before the creep test
    fires on constant adhesion (a few %)."""
    probe_rate_max: float = spec(1500.0, "N m/s", 0.0, low_open=True)
    """Cap of the probe rate [N m/s]."""
    cut_ramp_s: float = spec(0.0, "s", 0.0, 1.0)
    """The cut ramps the command to zero over this time [s]; rule a quarter of the torsional
    period, 1 / (4 f_n)."""
    min_cut_time_s: float = spec(0.01, "s", 0.0)
    """A cut lasts at least this long [s]."""
    dt: float = spec(1e-3, "s", 1e-5, 1e-2)
    """Control step [s] (the lockstep period)."""

    def __post_init__(self) -> None:
        check_fields(self, "peak_seeking.")
        for name in ("observer_bandwidth_hz", "onset_filter_hz"):
            v.in_range(
                f"peak_seeking.{name}", getattr(self, name), 0.0, 0.25 / self.dt, "Hz", lo_open=True
            )
        v.in_range("peak_seeking.peak_window_s", self.peak_window_s, self.dt, 1.0, "s")


class AdhesionTorqueObserver:
    """T_a = Q(s) (n T_m - J s w), Q = (g / (s + g))^2, without differentiating w (thesis 1.4.2).

    Also gives the wheel's surface acceleration a = r J^-1 (Q n T_m - T_a) = r Q s w from the
    same filter, so a and T_a lag alike."""

    def __init__(self, bandwidth_hz: float, inertia: float, gear_ratio: float, radius: float,
                 dt: float) -> None:  # fmt: skip
        self._g = 2.0 * math.pi * bandwidth_hz
        self._a = math.exp(-self._g * dt)
        self._j = inertia
        self._n = gear_ratio
        self._r = radius
        self._started = False
        self._z = self._w_prev = self._y = self._u1 = self._u2 = 0.0
        self.torque = 0.0
        """Observed adhesion torque at the wheels [N m]."""
        self.acceleration = 0.0
        """Observed wheel surface acceleration [m/s^2]."""

    def update(self, omega: float, motor_torque: float) -> None:
        """One step with the measured wheel speed and the motor torque applied over the step."""
        u = self._n * motor_torque
        gj = self._g * self._j
        if not self._started:
            self._z = u + gj * omega
            self._w_prev = omega
            self._y = self._u1 = self._u2 = u
            self._started = True
        a = self._a
        self._z = a * self._z + (1.0 - a) * (u + gj * 0.5 * (omega + self._w_prev))
        self._w_prev = omega
        t1 = self._z - gj * omega
        self._y = a * self._y + (1.0 - a) * t1
        self._u1 = a * self._u1 + (1.0 - a) * u
        self._u2 = a * self._u2 + (1.0 - a) * self._u1
        self.torque = self._y
        self.acceleration = self._r * (self._u2 - self._y) / self._j


class PeakSeekingController:
    """Cut on a sudden slip, learn the peak on the way back, hold just below it, probe upwards.

    Modes: 'normal' (command = demand), 'reducing' (a slip was detected: cut, or a back-off
    from a creep beyond the peak), 'restoring' (ramp back to the hold level, then the probe),
    'holding' is not used (the probe never rests)."""

    name = "peak_seeking"

    def __init__(self, cfg: PeakSeekingConfig) -> None:
        self.cfg = cfg
        self.observer = AdhesionTorqueObserver(
            cfg.observer_bandwidth_hz, cfg.inertia_total, cfg.gear_ratio, cfg.wheel_radius, cfg.dt
        )
        self._acc1 = FilteredDerivative(cfg.onset_filter_hz, cfg.dt)
        self._acc2 = FilteredDerivative(cfg.onset_filter_hz, cfg.dt, order=2)
        self.onset_acceleration = 0.0
        self._onset_first = True
        self.relative_acceleration = 0.0
        self._speed = 0.0
        self._hist: deque[tuple[float, float]] = deque(
            maxlen=max(2, round(cfg.peak_window_s / cfg.dt) + 1)
        )
        self._t = 0.0
        self._u_int = 0.0
        self._changes: deque[tuple[float, float, float]] = deque(maxlen=64)
        """(time, measured speed, integral of the applied torque) where the speed changed."""
        self._onset_peak = 0.0
        self._edge_onset = False
        self._applied: deque[float] = deque(maxlen=max(2, round(1.0 / cfg.dt)))
        """Applied commands of the last second, newest last."""
        self._creep_start = 0.0
        self._observer_delay = 2.0 / (2.0 * math.pi * cfg.observer_bandwidth_hz)
        self.mode = "normal"
        self.level = math.inf
        """Command level the controller allows [N m, motor side]; inf = the demand."""
        self.peak = math.inf
        """Learned peak adhesion torque at the wheels [N m]."""
        self._cut_peak = 0.0
        self._cut_time = 0.0
        self.creep_sum = 0.0
        """One-sided CUSUM of the relative acceleration: creep speed gained [m/s]."""
        self._probe_time = 0.0
        self._last_cmd = 0.0
        self._creep_armed = True
        self._back_time = 0.0
        self._slip_sum = 0.0
        self._settle = 0.0
        self.fall_sum = 0.0
        """One-sided CUSUM of the relative acceleration downwards while probing,
        min(0, s + (e + creep_drift) dt), restarted every 2.5 x 2 / g: creep speed given
        back [m/s]."""
        self._fall_armed = False
        self._fall_start = 0.0
        self._risen = False
        self._uncertain = False
        self._unresolved = False
        """The last cut's torque balance could not resolve the peak (pulse timing too coarse
        over the onset span): its restore level is only a lower bound."""
        self._inertia_share = 1.0 + cfg.inertia_total / (cfg.equivalent_mass * cfg.wheel_radius**2)
        """n T_m / T_a of a wheel rolling at constant creepage (wheel and vehicle accelerate
        together): 1 + J / (m r^2)."""

    def hold_command(self) -> float:
        """Motor torque that holds the wheel at (1 - hold_margin) of the learned peak."""
        cfg = self.cfg
        return (1.0 - cfg.hold_margin) * self.peak * self._inertia_share / cfg.gear_ratio

    def quantum(self) -> float:
        """Largest step of the measured speed that is no speed change [rad/s], at the last
        measured speed: q_0 + q_1 omega + q_2 omega^2."""
        cfg = self.cfg
        w = self._speed
        return quantum_at(cfg.speed_quantum_rad_s, cfg.speed_quantum_per_speed2_s, w) + (
            cfg.speed_error_fraction * w
        )

    def noise_floor(self, derivative: FilteredDerivative) -> float:
        """The differentiator's answer to one quantum step of the measured speed [m/s^2]."""
        cfg = self.cfg
        q = self.quantum()
        return cfg.wheel_radius * derivative.step_peak * q

    def creep_quantum(self) -> float:
        """Largest error of the creep speed the CUSUM sums from the measured speed's quantum
        [rad/s]. The CUSUM is the observer's filtered speed change, r (Q w(t) - Q w(t0)) less the
        vehicle's, so a measurement error eps = d phi_e / dt reaches it through Q s =
        g^2 s / (s + g)^2, whose impulse response has the L1 norm 2 g / e. Pulse timing's
        errors telescope: each edge's capture (clock, jitter, pitch) enters one interval with
        + and the next with -, so the angle the measured speed integrates to is off by at most
        one interval's error, |phi_e| <= q tau with tau = count angle / w. The CUSUM's error is
        then within 2 (2 / e) g tau q = 1.47 g tau q: 0.06 q at 100 km/h with 100 pulses/rev
        (tau = 1.1 ms), q itself (the bound of a single reading) once 1.47 g tau >= 1."""
        cfg = self.cfg
        q = self.quantum()
        if cfg.count_angle_rad <= 0.0 or self._speed <= 0.0:
            return q
        tau = cfg.count_angle_rad / self._speed
        g = 2.0 * math.pi * cfg.observer_bandwidth_hz
        return q * min(1.0, 4.0 / math.e * g * tau)

    def creep_limit(self) -> float:
        """The creep test's threshold [m/s]: creep_creepage x the wheel's surface speed plus the
        creep speed's quantisation bound (:meth:`creep_quantum`)."""
        cfg = self.cfg
        return cfg.wheel_radius * (cfg.creep_creepage * self._speed + self.creep_quantum())

    def onset_noise_bound(self) -> float:
        """Largest answer of the second-order onset criterion to the measured speed's errors
        [m/s^2], at the last measured speed. The criterion is H = wc^2 s / (s + wc)^2 on the
        speed, so an error eps = d phi_e / dt reaches it as wc^2 s^2 / (s + wc)^2 phi_e, whose
        impulse response wc^2 (delta - 2 wc e^(-wc t) + wc^2 t e^(-wc t)) has the L1 norm
        wc^2 (2 + 2 / e^2). With pulse timing each edge's capture error (pitch, jitter, clock)
        displaces the angle the readings integrate to by at most half a reading's quantum times
        its interval, E = q tau / 2 (3 sigma of pitch and jitter, half a clock tick): the bound
        is r (2 + 2 / e^2) wc^2 E, for the pitch error independent of the speed (2.1 m/s^2
        with 0.63 mrad rms at the 5 Hz corner). Without pulse timing a reading is
        only known within one quantum: the criterion's answer to one quantum step."""
        cfg = self.cfg
        if cfg.count_angle_rad <= 0.0 or self._speed <= 0.0:
            return self.noise_floor(self._acc2)
        edge = 0.5 * self.quantum() * cfg.count_angle_rad / self._speed
        wc = self._acc2.corner
        return cfg.wheel_radius * (2.0 + 2.0 / math.e**2) * wc * wc * edge

    def onset_limit(self) -> float:
        """The onset criterion's limit [m/s^2]: onset_accel_limit = 2 a_max for the first-order
        differentiator, chosen while its quantum floor is within a_max (a_max of the adhering
        wheel's own acceleration plus a_max of measurement error); at full demand ('normal')
        the second-order one takes a_max plus the larger of a_max and its error bound
        (:meth:`onset_noise_bound`). After a detection (backing off, restoring) the wheel is
        known to run at the peak, where a slow slide (2-3 m/s^2, under a bound of 2 m/s^2)
        missed would run into macro-slip and a cut on noise costs one restore: 2 a_max."""
        a_max = 0.5 * self.cfg.onset_accel_limit
        if self._onset_first or self.mode != "normal":
            return self.cfg.onset_accel_limit
        return a_max + max(a_max, self.onset_noise_bound())

    def _onset_criterion(self) -> float:
        """The first-order differentiator while its quantum floor is within a_max (half the
        limit), else the second-order one (as the thesis guard). After a detection the other
        a_max of the 2 a_max limit is shared by the measurement error and the wheel's creep
        acceleration while the probe climbs the stable side (~1 m/s^2 at 100 km/h at the
        probe's cap): there the first-order one is kept only while its floor is within
        a_max / 2, else the second-order one where its edge-error bound is smaller."""
        floor = self.noise_floor(self._acc1)
        a_max = 0.5 * self.cfg.onset_accel_limit
        first = floor <= a_max
        if self.mode != "normal" and floor > 0.5 * a_max:
            first = first and self.onset_noise_bound() >= floor
        self._onset_first = first
        d = self._acc1 if first else self._acc2
        return self.cfg.wheel_radius * d.value

    def _windowed_torque(self) -> float:
        """T_a = n mean(T_m) - J (w_now - w_then) / W over the window [N m at the wheels]."""
        cfg = self.cfg
        if len(self._hist) < 2:
            return 0.0
        w0 = self._hist[0][0]
        w1 = self._hist[-1][0]
        span = (len(self._hist) - 1) * cfg.dt
        u_mean = sum(u for _, u in list(self._hist)[1:]) / (len(self._hist) - 1)
        return cfg.gear_ratio * u_mean - cfg.inertia_total * (w1 - w0) / span

    def _interval_onset(self) -> bool:
        """The sudden-slip criterion on the last two readings of the measured speed alone,
        without the differentiator's filter lag: (dw - 2 q) r / (dt + one step) above the
        limit, dw the step between them and dt the time between their arrivals. Each reading is
        within one quantum q, so no measurement error can exceed the limit. Only at full
        demand ('normal': a restore's own transients stay with the filtered criterion) and for
        readings onset_span_s to 2 onset_span_s apart (a reading that averages over a pulse
        interval; an ideal sensor's 1 ms steps carry the torsional mode unfiltered; and the
        interval that fires can straddle the drop, so the onset's torque estimate from it holds
        up to one span of the good curve's force: 60 pulses/rev at 10 km/h, 19 ms, put it at
        twice the poor peak and the restore step re-slipped the wheel, 3.07 kN m shaft torque
        against 2.94). With pulse timing
        the first reading entirely after a drop decides (S5: the cut 8 ms sooner, before the
        drop's own shaft transient peaks; at 100 km/h 2 q / dt exceeds any acceleration and
        only the differentiator decides)."""
        cfg = self.cfg
        if len(self._changes) < 2:
            return False
        t2, w2, _ = self._changes[-1]
        t1, w1, _ = self._changes[-2]
        if (
            self.mode != "normal"
            or not cfg.onset_span_s - 1e-12 <= t2 - t1 <= 2.0 * cfg.onset_span_s
        ):
            return False
        span = t2 - t1 + cfg.dt
        return (w2 - w1 - 2.0 * self.quantum()) * cfg.wheel_radius / span > cfg.onset_accel_limit

    def _edge_torque(self, at_demand: bool) -> float:
        """T_a [N m at the wheels] between the latest change of the measured speed and the most
        recent one at least onset_span_s before it; 0 without such a pair."""
        cfg = self.cfg
        if len(self._changes) < 2:
            return 0.0
        t2, w2, u2 = self._changes[-1]
        q = self.quantum()
        for t1, w1, u1 in reversed(self._changes):
            span = t2 - t1
            if span >= cfg.onset_span_s - 1e-12:
                t_a = cfg.gear_ratio * (u2 - u1) / span - cfg.inertia_total * (w2 - w1) / span
                error = cfg.inertia_total * 2.0 * q / span
                error += self._straddle_bound(w1, span, t_a, at_demand)
                if error > 0.05 * cfg.gear_ratio * cfg.rated_torque:
                    return 0.0  # not resolved within 5 % of the rated torque
                return t_a
        return 0.0

    def _straddle_bound(self, w1: float, span: float, t_a: float, at_demand: bool) -> float:
        """Bound of the onset estimate's error from the earlier reading's averaging [N m]. A
        pulse-timed reading is the mean over its pulse interval tau_1 = count angle / w_1, so
        the acceleration (w_2 - w_1) / span is the mean from the middle of that interval on:
        when the drop falls inside it, a share f <= tau_1 / (2 span) of the estimate is the
        force before the drop, T = (1 - f) T_after + f T_before. With the observed T_a at the
        onset for T_before (the observer still holds the force before the drop), the estimate
        is above T_after by at most f / (1 - f) (T_before - T). 0 for a speed that is not
        pulse-timed (each reading is the speed at its sample), and after a detection (a cut
        while restoring is the probe's own pass over the peak on the same curve, no drop)."""
        cfg = self.cfg
        if cfg.count_angle_rad <= 0.0 or w1 == 0.0 or not at_demand:
            return 0.0
        f = min(0.5 * cfg.count_angle_rad / abs(w1) / span, 0.5)
        return f / (1.0 - f) * max(0.0, self.observer.torque - t_a)

    def _cut_command(self) -> float:
        """The cut's command: a ramp from the command at the onset to zero over cut_ramp_s (a
        ramp of a quarter of the torsional period leaves 0.9 of the mode a step excites,
        |sin(pi/4) / (pi/4)|, so the shaft's swing after the cut stays below its load before)."""
        cfg = self.cfg
        if cfg.cut_ramp_s <= 0.0:
            return 0.0
        return max(0.0, self._cut_from * (1.0 - (self._cut_time + cfg.dt) / cfg.cut_ramp_s))

    def _crossing_torque(self) -> float:
        """Peak adhesion torque [N m at the wheels] at a creep detection: the command applied
        when the creep began, i.e. when the CUSUM left zero minus the observer's delay 2/g
        (the wheel follows a slowly probed command on the stable side, n T_m = (1 + J/(m r^2))
        T_a, until the command passes the peak)."""
        cfg = self.cfg
        back = round((self._t - self._creep_start + self._observer_delay) / cfg.dt)
        idx = max(0, len(self._applied) - 1 - back)
        return self._applied[idx] * cfg.gear_ratio / self._inertia_share

    def _reset_fall(self) -> None:
        """Restart the fall-back test (:meth:`_track`) after a cut or a creep back-off."""
        self.fall_sum = 0.0
        self._fall_armed = False
        self._risen = False

    def _track(self, demand: float, applied: float, ta: float, speed_ok: bool) -> str:
        """Normal running, backing off from a creep, restoring and probing; the mode."""
        cfg = self.cfg
        e = self.relative_acceleration
        if self.mode == "backing":
            self._back_time += cfg.dt
            if e < 0.0:
                # the wheel falls back towards the vehicle: on the stable side again
                self.mode = "restoring"
                self._creep_armed = True
                self._probe_time = 0.0
                self._reset_fall()
                return "restoring"
            if self._back_time > self._observer_delay and e > cfg.creep_drift:
                # still creeping once the back-off has reached the observer: back off further
                base = max(self.peak / cfg.gear_ratio, 0.1 * cfg.rated_torque)
                self.level = max(0.0, self.level - cfg.probe_fast_fraction * base * cfg.dt)
                share = self._inertia_share / cfg.gear_ratio
                self.peak = min(self.peak, self.level / ((1.0 - cfg.hold_margin) * share))
            return "reducing"
        allowance = 0.0
        settling = self._settle > 0.0
        if settling:
            # the step back from a cut moves the wheel up the stable side of the curve within
            # J / (dT_a / dw) ~ 5-10 ms, a creep speed the observer shows spread over its
            # settling time: the test allows settle_creepage more until then
            self._settle -= cfg.dt
            allowance = cfg.settle_creepage * cfg.wheel_radius * self._speed
            if self._settle <= 0.0:
                self.creep_sum = 0.0
        elif e < 0.0:
            self._creep_armed = True
        if demand <= 0.0:
            # no tractive torque, no creep beyond the peak: the sum restarts with the demand
            # (and so forgets the observer's start-up transient)
            self.creep_sum = 0.0
        elif speed_ok and (self._creep_armed or settling):
            if self.creep_sum <= 0.0:
                self._creep_start = self._t
            self.creep_sum = max(0.0, self.creep_sum + (e - cfg.creep_drift) * cfg.dt)
        if self.creep_sum > self.creep_limit() + allowance and demand > 0.0:
            now = applied * cfg.gear_ratio / self._inertia_share
            self.peak = min(max(self._crossing_torque(), ta), now)
            self.level = min(self.hold_command(), applied)
            self.mode = "backing"
            self._back_time = 0.0
            self.creep_sum = 0.0
            self._creep_armed = False
            self._uncertain = False
            self._unresolved = False
            self._reset_fall()
            return "reducing"
        if self.mode != "restoring":
            return "normal"
        if not settling and speed_ok and demand > 0.0:
            # fall-back test: at a held command a rise of adhesion moves the wheel down the
            # stable side of the now steeper curve within J / (dT_a / dw) ~ 5-10 ms, the wheel
            # gives back creep speed (0.78 lambda* of the poor curve, ~0.007 v, against the
            # good curve's ~0.001 v) and e < 0 for the observer's settling time; the same
            # creep speed the creep test needs, summed within 2.5 x 2 / g, says the adhesion
            # has risen (a slower fall is drift). Armed once e >= 0 after a back-off, whose own
            # fall-back is no change of the curve.
            if e >= 0.0:
                self._fall_armed = True
            if self._fall_armed:
                if self.fall_sum >= 0.0 or self._t - self._fall_start > 2.5 * self._observer_delay:
                    self.fall_sum = 0.0
                    self._fall_start = self._t
                self.fall_sum = min(0.0, self.fall_sum + (e + cfg.creep_drift) * cfg.dt)
                if self.fall_sum < -self.creep_limit():
                    self._risen = True
        base = max(self.peak / cfg.gear_ratio, 0.1 * cfg.rated_torque)
        if self._unresolved:
            # the cut could not resolve the peak: the restore level is a lower bound only
            base = cfg.rated_torque
        fraction = cfg.probe_fast_fraction if self._uncertain else cfg.probe_rate_fraction
        rate = fraction * base * 2.0 ** (self._probe_time / cfg.probe_doubling_s)
        risen = (1.0 + cfg.risen_margin) * self.hold_command() / (1.0 - cfg.hold_margin)
        if self._risen or (not self._uncertain and self.level > risen and self.creep_sum <= 0.0):
            # the wheel fell back at a held command, or the probe is well above a peak the
            # creep test measured and no creep summed at all: the adhesion has risen (a patch
            # ends, the rail dries), climb back to the demand at the probe's cap (near a flat
            # peak at speed the sum grows slowly but grows)
            rate = cfg.probe_rate_max
        self.level += min(rate, cfg.probe_rate_max) * cfg.dt
        self._probe_time += cfg.dt
        if self.level >= demand:
            self.mode = "normal"
            self.level = math.inf
            return "normal"
        return "restoring"

    def update(self, inputs: ControllerInputs) -> TorqueCommand:
        """One step."""
        cfg = self.cfg
        demand = inputs.driver_demand
        if not math.isfinite(demand):
            return finalise(demand, 0.0, "failsafe", self.name)
        applied = (
            inputs.previous_command if math.isfinite(inputs.previous_command) else self._last_cmd
        )
        speed_ok = inputs.speed_valid and math.isfinite(inputs.measured_wheel_speed)
        if speed_ok:
            w = inputs.measured_wheel_speed
            self._speed = abs(w)
            self.observer.update(w, applied)
            self._acc1.update(w)
            self._acc2.update(w)
            self.onset_acceleration = self._onset_criterion()
            self._hist.append((w, applied))
            self._edge_onset = False
            if not self._changes or w != self._changes[-1][1]:
                self._changes.append((self._t, w, self._u_int))
                self._edge_onset = self._interval_onset()
        self._u_int += applied * cfg.dt
        self._t += cfg.dt
        self._applied.append(applied)
        ta = self.observer.torque
        a_vehicle = ta / (cfg.wheel_radius**2 * cfg.equivalent_mass) * cfg.wheel_radius
        self.relative_acceleration = self.observer.acceleration - a_vehicle
        onset = (
            speed_ok
            and demand > 0.0
            and (self.onset_acceleration > self.onset_limit() or self._edge_onset)
        )
        if self.mode == "reducing":
            self._cut_time += cfg.dt
            t_a = self._windowed_torque()
            if self._cut_time > cfg.peak_window_s:
                self._cut_peak = max(self._cut_peak, t_a)
            if speed_ok:
                self._slip_sum += self.relative_acceleration * cfg.dt
            q = self.quantum()
            window_ok = (
                cfg.inertia_total * 2.0 * q / cfg.peak_window_s
                <= 0.05 * cfg.gear_ratio * cfg.rated_torque
            )
            if window_ok:
                # the windowed T_a resolves the cut: under zero torque the creep force dies
                # once the wheel is back on the stable side
                readhered = (
                    self._cut_time > cfg.peak_window_s
                    and self._cut_peak > 0.0
                    and t_a < cfg.readhered_fraction * self._cut_peak
                    and self.onset_acceleration < 0.25 * cfg.onset_accel_limit
                )
            else:
                # it does not (high speed, coarse pulse timing): the wheel has given back the
                # creep speed the observer saw it gain on the vehicle since the detection
                readhered = self._slip_sum <= 0.0
            readhered = readhered and self._cut_time >= cfg.min_cut_time_s
            if readhered:
                self.peak = self._onset_peak if self._onset_peak > 0.0 else max(ta, 0.0)
                self.mode = "restoring"
                self.level = self.hold_command() * cfg.restore_fraction / (1.0 - cfg.hold_margin)
                self._probe_time = 0.0
                self.creep_sum = 0.0
                self._settle = 2.5 * self._observer_delay
                self._uncertain = True
                self._unresolved = self._onset_peak <= 0.0
            cmd = self._cut_command()
        else:
            if onset and (self.mode == "normal" or self.level >= 0.5 * self.hold_command()):
                self._onset_peak = self._edge_torque(self.mode == "normal")
                self.mode = "reducing"
                self._reset_fall()
                self._cut_time = 0.0
                self._cut_peak = 0.0
                self._slip_sum = 0.0
                self._cut_from = applied
                cmd = self._cut_command()
            else:
                mode = self._track(demand, applied, ta, speed_ok)
                cmd = min(demand, self.level)
                out = finalise(demand, demand - cmd, mode, self.name)
                self._last_cmd = out.command
                return out
        out = finalise(demand, demand - cmd, "reducing", self.name)
        self._last_cmd = out.command
        return out
