"""Torque controllers behind one interface: the thesis's PI re-adhesion controller and baselines.

Every controller maps :class:`ControllerInputs` to a :class:`TorqueCommand` each step; the
command is finite and within [0, driver_demand] (for a non-positive demand, braking, which is
outside this project's scope, the demand is passed through unchanged). Create them by name
with :func:`readhesion_controller.registry.make_controller`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from readhesion_common.flat import check_fields, spec

from . import _validate as v
from .filters import FilteredDerivative, SecondOrderLowPass

RATED_MOTOR_TORQUE = 1500.0
"""Constant-torque demand of the thesis (4.1.2) [N m, motor side]; scales default gains."""
DEFAULT_GEAR_RATIO = 4.0
"""133.2 = 62.8 + n^2 4.4 (Tables 2.1, 3.2) gives n = 4 (PHYSICS_AND_PARAMETERS.md)."""
DEFAULT_WHEEL_RADIUS = 0.5
"""Not in the thesis; 0.5 m (PHYSICS_AND_PARAMETERS.md)."""
DEFAULT_EQUIVALENT_MASS = 2714.0 + 10000.0
"""Wheelset plus a quarter of a 40 t vehicle [kg] (PHYSICS_AND_PARAMETERS.md assumption)."""


@dataclass(slots=True)
class ControllerInputs:
    """What a controller may see at step t (no ground truth; KPIS.md). Built every step:
    a slots dataclass (a frozen one costs about twice as much to build); treat as read-only."""

    t: float
    """Simulated time [s]."""
    driver_demand: float
    """Driver's torque demand at the motor shaft [N m]."""
    measured_wheel_speed: float = math.nan
    """Measured motor-side wheel angular speed [rad/s] (axle encoder or ideal sensor)."""
    speed_valid: bool = True
    vibration_magnitude: float = 0.0
    """Detector magnitude (thesis T_mag) [N m or rad/s]."""
    slip_flag: bool = False
    """Detector slip flag (with hysteresis)."""
    reference_speed: float = math.nan
    """Vehicle speed from the trailer-axle encoder [m/s]; only the creep-speed baseline uses it."""
    reference_valid: bool = False
    previous_command: float = math.nan
    """Torque command applied during the previous step [N m]; NaN if unknown."""


@dataclass(slots=True)
class TorqueCommand:
    """One command (fields mirror readhesion_msgs/TorqueCommand). A slots dataclass, cheaper
    to build every step than a frozen one; treat as read-only."""

    driver_demand: float
    reduction: float
    command: float
    mode: str
    """normal | reducing | holding | restoring | failsafe"""
    controller: str = ""
    failsafe_reason: str = ""


def quantum_at(constant_rad_s: float, per_speed2_s: float, omega: float) -> float:
    """The measured speed's quantum [rad/s] at ``omega``: q_0 + q_2 omega^2, the largest step
    of a pulse-timed speed that is no speed change (tuning.speed_quantum)."""
    return constant_rad_s + per_speed2_s * omega**2


def finalise(demand: float, reduction: float, mode: str, controller: str) -> TorqueCommand:
    """Clamp to [0, demand], make every field finite (failsafe command 0 on a bad demand)."""
    if not math.isfinite(demand):
        return TorqueCommand(0.0, 0.0, 0.0, "failsafe", controller, "driver demand not finite")
    if demand <= 0.0:
        return TorqueCommand(
            demand, 0.0, demand, mode if mode == "failsafe" else "normal", controller
        )
    if not math.isfinite(reduction):
        return TorqueCommand(demand, demand, 0.0, "failsafe", controller, "reduction not finite")
    cmd = min(max(demand - reduction, 0.0), demand)
    return TorqueCommand(demand, demand - cmd, cmd, mode, controller)


class Controller(Protocol):
    """The common interface."""

    name: str

    def update(self, inputs: ControllerInputs) -> TorqueCommand: ...


class NoController:
    """Passes the driver's demand through (the 'no control' baseline)."""

    name = "none"

    def __init__(self, dt: float = 1e-3) -> None:
        self.dt = dt

    def update(self, inputs: ControllerInputs) -> TorqueCommand:
        """Command = demand."""
        return finalise(inputs.driver_demand, 0.0, "normal", self.name)


@dataclass(frozen=True)
class ReadhesionConfig:
    """Thesis PI torque-reduction controller (6.1.1 eq 6.1, appendix C 4.3).

    The threshold and its hysteresis are the detector's (DetectorConfig.threshold,
    release_ratio): this controller acts on the detector's slip flag and magnitude. Defaults
    come from :func:`readhesion_controller.tuning.readhesion_gains` for a 10 N m threshold.
    """

    kp: float = spec(2.0, "1", 0.0)
    """Proportional gain [N m reduction per N m magnitude]."""
    ki: float = spec(100.0, "1/s", 0.0)
    """Integral gain [N m reduction per (N m magnitude) s]."""
    max_reduction_fraction: float = spec(1.0, "1", 0.0, 1.0, low_open=True)
    """Anti-windup: P + I and the integral alone are clamped to this fraction of the driver's
    demand (the actuator range), so the integral cannot wind up beyond what it can remove and
    still remembers the needed reduction when a large P part saturated the output."""
    hold_time_s: float = spec(0.5, "s", 0.0)
    """After the flag falls the reduction is held (the integral 'maintains the torque demand',
    appendix C 4.3) for this long before the restore ramp starts. 0.5 s: about three time
    constants of the 1 Hz magnitude low-pass, so a slip that the flag missed has time to show."""
    restore_rate: float = spec(300.0, "N m/s", 0.0, low_open=True)
    """Restore ramp [N m/s, motor side]: the reduction shrinks at this rate while no slip is
    seen (the thesis's 'hysteresis restores the demand'). 300 N m/s = 20 % of the rated
    1500 N m per second: back to full demand in 5 s if adhesion returns, and a re-slip on the
    way is caught by the detector (thesis Fig 6.9's second slip)."""
    release_peak_fraction: float = spec(0.0, "1", 0.0, 1.0)
    """The reducing phase also ends once the magnitude has fallen below this fraction of its
    peak in the slip episode (the vibration is dying out, so the wheel is back on the stable
    side), without waiting for the flag to fall below release_ratio x threshold. After such an
    early release a flag that is still up re-enters 'reducing' only if the magnitude rises above
    both the threshold and its value at the release (a re-slip), so a flag held up by
    noise-level magnitude does not latch the cut. 0 = off: only the flag's fall ends the phase
    (the one-rate scheme). Tuning rule 0.5."""
    restore_fast_rate: float = spec(0.0, "N m/s", 0.0)
    """Two-rate restore [N m/s]: the reduction shrinks at this rate until the command reaches
    restore_knee_fraction x L, then at restore_rate (probing just below the peak, thesis Fig
    6.9), L being the command at which the last re-slip was detected (inf until one has been
    seen: the first restore after a slip runs at this rate all the way, and the re-slip guard
    ends it when it overshoots the new adhesion level). 0 = off (one rate, restore_rate)."""
    restore_knee_fraction: float = spec(0.9, "1", 0.0, 1.0)
    """Fast restore up to this fraction of the learned level L (see restore_fast_rate)."""
    guard_accel_limit: float = spec(0.0, "m/s^2", 0.0)
    """Re-slip guard [m/s^2 wheel surface acceleration], armed only while a reduction is held or
    restored after a vibration-detected slip: measured closed loop (S1), a torque ramped slowly
    past the adhesion peak lets the wheel creep away without any torsional vibration (magnitude
    < 1 N m at 0.5 creepage), so the vibration flag cannot end a restore that overshoots. While
    armed and the measured wheel's filtered acceleration exceeds this limit, the reduction grows
    at guard_cut_rate until the wheel decelerates, and the command at the trigger becomes the
    learned level L. 0 = off (the
    thesis's vibration-only scheme). Tuning rule: 2 x the vehicle's largest acceleration, as the
    creep-speed baseline's acceleration criterion (thesis 1.4.1)."""
    onset_accel_limit: float = spec(0.0, "m/s^2", 0.0)
    """Slip-onset acceleration criterion [m/s^2] (a HYBRID with the conventional scheme of thesis
    1.4.1, not the thesis's vibration-only detection): armed while no reduction is active; when
    the wheel's surface acceleration, from a second-order differentiator (guard_filter_hz,
    roll-off above it so the torsional mode at f_n does not pass), exceeds this limit, the whole
    demand is cut at once and the guard holds the cut until the wheel decelerates, then the
    usual hold and restore follow. Full cut: the excess torque (demand minus what the new
    contact carries) is unknown at the trigger and is the whole demand in the worst case
    (adhesion lost); it is also what the PI does at a vibration detection with the encoder's
    magnitude (measured S2: command 1500 -> 0 N m in 2 ms). While it is on, a vibration flag
    starts a PI episode only while the wheel outruns the vehicle (guard acceleration > half the
    guard limit, ThesisController._accelerating). 0 = off: the thesis's vibration-only scheme
    (node parameter thesis.onset_accel_limit = 0.0). Tuning rule: the guard's 2 x the
    vehicle's largest acceleration."""
    guard_cut_rate: float = spec(3000.0, "N m/s", 0.0)
    """Growth of the reduction while the guard is exceeded [N m/s]: 2 x rated torque per second."""
    guard_filter_hz: float = spec(2.0, "Hz", 0.0, low_open=True)
    """Bandwidth of the guard's differentiator [Hz]: a 100 pulses/rev axle encoder at 10 km/h
    gives 88 speed steps per second; 2 Hz keeps their derivative impulses well below the limit."""
    guard_filter_order: int = spec(1, "1", 1, 2)
    """Order of the re-slip guard's differentiator s / (1 + s / w_c)^order: 1 = first order
    while its quantum noise floor at the measured speed is below half the limit, second order
    above (ThesisController.guard_acceleration); 2 = always second order (as the onset
    criterion)."""
    speed_quantum_rad_s: float = spec(0.0, "rad/s", 0.0)
    """Speed-independent part of the measured speed's quantum [rad/s] (the largest step of the
    measured speed that is no speed change: pulse counting over a period, sensor noise)."""
    speed_quantum_per_speed2_s: float = spec(0.0, "s", 0.0)
    """Pulse-timing part of the quantum per omega^2 [s]: an interval of one count angle dphi
    timed with a clock T_c is wrong by up to T_c, so omega = dphi / t steps by omega^2 T_c /
    dphi (tuning.speed_quantum). The guard's limit is raised by the filter's answer to one
    quantum step at the current measured speed (ThesisController.guard_noise_floor)."""
    wheel_radius: float = spec(DEFAULT_WHEEL_RADIUS, "m", 0.0, low_open=True)
    """For the guard's surface acceleration [m]."""
    learned_level_from_balance: bool = False
    """At an onset or guard trigger the learned level L (restore knee) is at most the
    torque the contact carried then, from the rigid wheelset's balance J dw/dt = n T_m - T_a:
    T_a / n = LP(T_m) - J a / (r n), with a the guard's filtered acceleration and LP the
    low-pass of the same filter (ThesisController.carried_torque). The command at the trigger
    overstates what the contact carries when the demand ramps past the adhesion peak: measured
    S7, the onset criterion fires 0.33 s after t_event with the demand at 873 N m against the
    624 N m the poor contact carries, so the fast restore ran to 0.9 x 873 N m and re-slipped
    0.4 s after the recovery (peak 0.25, recovery 1.45 s). False: L is the command (rounds
    2-4)."""
    gear_ratio: float = spec(DEFAULT_GEAR_RATIO, "1", 0.0, low_open=True)
    """For learned_level_from_balance."""
    inertia_total: float = spec(133.2 + 62.8, "kg m^2", 0.0, low_open=True)
    """Rigid wheelset plus reflected motor [kg m^2] (Tables 2.1, 3.2), for
    learned_level_from_balance."""
    dt: float = spec(1e-3, "s", 1e-5, 1e-2)
    """Control step [s] (the lockstep period)."""

    def __post_init__(self) -> None:
        check_fields(self, "readhesion.")
        v.in_range(
            "readhesion.guard_filter_hz",
            self.guard_filter_hz,
            0.0,
            0.25 / self.dt,
            "Hz",
            lo_open=True,
        )


class ThesisController:
    """T_red = (K_p + K_I / s) T_mag while the slip flag is up (eq 6.1), then hold and restore.

    Modes: 'normal' (no reduction), 'reducing' (flag up, PI active), 'holding' (flag down, the
    integral keeps the reduction for hold_time_s), 'restoring' (the reduction ramps to zero at
    restore_rate; a new flag goes back to 'reducing' from the current level). At the end of
    'reducing' the proportional part is folded into the integral (bumpless, no torque step).
    With ``release_peak_fraction`` > 0 'reducing' also ends when the magnitude has halved from
    its episode peak, and with ``restore_fast_rate`` > 0 the restore is two-rate up to a level
    learned at the last re-slip (see ReadhesionConfig).
    """

    name = "thesis"

    def __init__(self, cfg: ReadhesionConfig, name: str = "thesis") -> None:
        self.cfg = cfg
        self.name = name
        self.integral = 0.0
        self._since_release = 0.0
        self._reducing = False
        self._reduction = 0.0
        self._prev_flag = False
        self._rise_mag = 0.0
        self._episode_peak = 0.0
        self._early_release_mag = math.inf
        """Magnitude at an early (peak-fraction) release while the flag stayed up; inf if none."""
        self.learned_level = math.inf
        """Command [N m] at which the last re-slip (during holding/restoring) was detected."""
        self._acc = FilteredDerivative(cfg.guard_filter_hz, cfg.dt)
        self.acceleration = 0.0
        self._onset_acc = FilteredDerivative(cfg.guard_filter_hz, cfg.dt, order=2)
        self.onset_acceleration = 0.0
        self._onset_episode = False
        """A slip caught by the onset criterion is being cut or held (not yet restoring)."""
        self._onset_peak_mag = 0.0
        self._guarding = False
        self._speed = 0.0
        self._cmd_lp = SecondOrderLowPass(cfg.guard_filter_hz, cfg.dt)
        self.carried_torque = math.inf
        """Torque the contact carries [N m, motor side] from the rigid balance (_carried)."""

    def _carried(self, command: float) -> float:
        """T_a / n = LP(T_m) - J a / (r n) (rigid wheelset J dw/dt = n T_m - T_a, thesis 1.4.2's
        observer) with the guard's acceleration a and LP its differentiator's own low-pass, so
        both terms carry the same lag (LP s w = the filtered derivative)."""
        cfg = self.cfg
        l2 = self._cmd_lp.update(command)
        l1 = self._cmd_lp.first
        second = self._guard_second_order()
        lp, acc = (l2, self.onset_acceleration) if second else (l1, self.acceleration)
        return lp - cfg.inertia_total * acc / (cfg.wheel_radius * cfg.gear_ratio)

    def noise_floor(self, derivative: FilteredDerivative) -> float:
        """An acceleration criterion's noise [m/s^2] at the last measured speed: the
        differentiator's largest answer to one quantum step of the measured speed
        (FilteredDerivative.step_peak) times r (speed_quantum_rad_s + speed_quantum_per_speed2_s
        omega^2)."""
        cfg = self.cfg
        q = quantum_at(cfg.speed_quantum_rad_s, cfg.speed_quantum_per_speed2_s, self._speed)
        return cfg.wheel_radius * derivative.step_peak * q

    def _accelerating(self, acc: float) -> bool:
        """Hybrid only (onset_accel_limit > 0): a vibration flag starts a PI episode only while
        the wheel's surface accelerates faster than an adhering vehicle can (a_max, half the
        guard limit): on the falling side of the creep curve the creepage grows, so a slipping
        wheel outruns the vehicle. Measured S4: the flag rose on quantisation noise at 7.32 s
        with the wheel held at a constant 9.9 rad/s (guard acceleration 0.2 m/s^2), where the
        deterministic clock pattern dwells near f_n, which no calibration ramp sees."""
        cfg = self.cfg
        return cfg.onset_accel_limit <= 0.0 or acc > 0.5 * cfg.guard_accel_limit

    def guard_acceleration(self) -> float:
        """What the re-slip guard reads [m/s^2]: the first-order differentiator (the faster,
        lag 1/w_c) while its quantum noise floor is within the margin between the limit and the
        adhering vehicle's largest acceleration (half the limit, as the limit is 2 a_max), else
        the second-order one, which averages the quantisation error over 1/w_c (measured S8,
        100 km/h, adhering: first order 3.1 m/s^2 peaks, second order < 0.1 m/s^2)."""
        return self.onset_acceleration if self._guard_second_order() else self.acceleration

    def _guard_second_order(self) -> bool:
        """The guard reads the second-order differentiator (see guard_acceleration)."""
        cfg = self.cfg
        return cfg.guard_filter_order == 2 or (
            self.noise_floor(self._acc) > 0.5 * cfg.guard_accel_limit
        )

    def _enter_reducing(self, demand: float) -> None:
        if self.integral > 0.0:
            self.learned_level = max(demand - self._reduction, 0.0)
        self._reducing = True
        self._guarding = False
        self._episode_peak = 0.0
        self._early_release_mag = math.inf

    def update(self, inputs: ControllerInputs) -> TorqueCommand:
        """One step."""
        cfg = self.cfg
        demand = inputs.driver_demand
        if not math.isfinite(demand):
            return finalise(demand, 0.0, "failsafe", self.name)
        limit = cfg.max_reduction_fraction * max(demand, 0.0)
        mag = inputs.vibration_magnitude if math.isfinite(inputs.vibration_magnitude) else 0.0
        mag = max(mag, 0.0)
        flag = inputs.slip_flag
        if inputs.speed_valid and math.isfinite(inputs.measured_wheel_speed):
            w = inputs.measured_wheel_speed
            self.acceleration = cfg.wheel_radius * self._acc.update(w)
            self.onset_acceleration = cfg.wheel_radius * self._onset_acc.update(w)
            self._speed = abs(w)
        armed = cfg.guard_accel_limit > 0.0 and self.integral > 0.0 and not self._reducing
        acc = self.guard_acceleration()
        over = acc > cfg.guard_accel_limit
        applied = max(min(demand - self._reduction, demand), 0.0) if demand > 0 else 0.0
        self.carried_torque = self._carried(applied)
        if armed and over and not self._guarding:
            self._guarding = True
            self.learned_level = max(demand - self._reduction, 0.0)
            if cfg.learned_level_from_balance:
                self.learned_level = min(self.learned_level, max(self.carried_torque, 0.0))
        onset = (
            cfg.onset_accel_limit > 0.0
            and self.integral <= 0.0
            and not self._reducing
            and not self._guarding
            and demand > 0.0
            and self.onset_acceleration > cfg.onset_accel_limit
        )
        if onset:
            self._guarding = True
            self.learned_level = max(demand, 0.0)
            if cfg.learned_level_from_balance:
                self.learned_level = min(self.learned_level, max(self.carried_torque, 0.0))
            self.integral = limit
            self._onset_episode = True
            self._onset_peak_mag = 0.0
        if self._guarding:
            # cut until the wheel decelerates: past the peak the creep force falls with the
            # creepage, so a wheel still accelerating below the limit would keep running away
            if acc < 0.0:
                self._guarding = False
                self._since_release = 0.0
            else:
                self.integral = min(self.integral + cfg.guard_cut_rate * cfg.dt, limit)
        rising = flag and not self._prev_flag
        if rising:
            self._rise_mag = mag
        if self._onset_episode:
            # the vibration of the slip the onset criterion has already cut (measured S2: the
            # flag rises 0.1 s after the cut, when the wheel has re-adhered) starts no PI episode
            if flag:
                self._onset_peak_mag = max(self._onset_peak_mag, mag)
        elif (
            not self._reducing
            and flag
            and (rising or mag > self._early_release_mag)
            and self._accelerating(acc)
        ):
            self._enter_reducing(demand)
        self._prev_flag = flag
        if self._reducing:
            self._episode_peak = max(self._episode_peak, mag)
            decayed = cfg.release_peak_fraction > 0.0 and (
                mag < cfg.release_peak_fraction * self._episode_peak
            )
            if not flag or decayed:
                self._reducing = False
                self.integral = min(self._reduction, limit)
                self._since_release = 0.0
                # re-slip level: above the magnitude now and the one at which the flag rose
                # (the threshold, within a sample), or the flag must fall and rise again
                self._early_release_mag = max(mag, self._rise_mag) if flag else math.inf
        if self._reducing:
            p = cfg.kp * mag
            self.integral = min(self.integral + cfg.ki * mag * cfg.dt, limit)
            red = min(p + self.integral, limit)
            mode = "reducing"
        else:
            if self._guarding:
                mode = "reducing"
            elif self._since_release >= cfg.hold_time_s and self.integral > 0.0:
                if self._onset_episode:
                    self._onset_episode = False
                    # a flag still up re-enters 'reducing' only above that slip's vibration
                    if flag:
                        self._early_release_mag = max(self._onset_peak_mag, mag, self._rise_mag)
                rate = cfg.restore_rate
                knee = cfg.restore_knee_fraction * self.learned_level
                if cfg.restore_fast_rate > 0.0 and demand - self.integral < knee:
                    rate = max(rate, cfg.restore_fast_rate)
                self.integral = max(0.0, self.integral - rate * cfg.dt)
                mode = "restoring" if self.integral > 0.0 else "normal"
            else:
                mode = "holding" if self.integral > 0.0 else "normal"
            self._since_release += cfg.dt
            self.integral = min(self.integral, limit)
            if not flag:
                self._early_release_mag = math.inf
            red = self.integral
        self._reduction = red
        return finalise(demand, red, mode, self.name)


@dataclass(frozen=True)
class CreepSpeedConfig:
    """Conventional hybrid creep-speed controller (thesis 1.4.1).

    Slip when the creep speed (wheel surface speed minus the trailer-axle reference) exceeds
    ``creep_on_mps + creep_on_fraction * v_ref`` (a reference creep speed linear in the
    vehicle speed, [28]) or the wheel's surface acceleration exceeds ``accel_limit``.
    """

    wheel_radius: float = spec(DEFAULT_WHEEL_RADIUS, "m", 0.0, low_open=True)
    """Wheel radius [m], for the surface speed and acceleration."""
    creep_on_mps: float = spec(0.14, "m/s", 0.0, low_open=True)
    """Constant part of the slip threshold [m/s]: 0.5 km/h, between the 0.1 km/h of [27] and the
    2 km/h of [26]; see tuning.creep_speed_config for the rule with encoder noise."""
    creep_on_fraction: float = spec(0.0, "1", 0.0, 1.0)
    """Part of the threshold proportional to the reference speed [1]."""
    release_ratio: float = spec(0.5, "1", 0.0, 1.0, low_open=True)
    """Re-adhesion when the creep speed falls below release_ratio times the slip threshold
    ('usually lower than the one used to detect the slip', 1.4.1)."""
    pattern_step_fraction: float = spec(0.3, "1", 0.0, 1.0)
    """Pattern control: on each detection the reduction jumps by this fraction of the demand."""
    pattern_rate: float = spec(3000.0, "N m/s", 0.0)
    """While the creep speed stays above the threshold the reduction grows at this rate
    [N m/s]: 2 x rated torque per second, so a full cut needs at most 0.5 s."""
    kp_creep: float = spec(0.0, "N m s/m", 0.0)
    """Speed-difference control gain [N m per m/s of creep speed above the threshold]."""
    accel_limit: float = spec(2.0, "m/s^2", 0.0, low_open=True)
    """Acceleration criterion on the wheel's surface acceleration [m/s^2]: about twice the
    vehicle's maximum 0.94 m/s^2 (6000 N m at the wheel on 12.7 t at r = 0.5 m)."""
    accel_filter_hz: float = spec(5.0, "Hz", 0.0, low_open=True)
    """Bandwidth of the differentiating filter for the wheel acceleration [Hz]: well below the
    88 pulses/s of a 100 pulses/rev axle encoder at 10 km/h."""
    hold_time_s: float = spec(0.5, "s", 0.0)
    """Hold of the reduced command after re-adhesion before the restore ramp starts [s]."""
    restore_rate: float = spec(300.0, "N m/s", 0.0, low_open=True)
    """Restore ramp [N m/s] after re-adhesion (same rule as the thesis controller)."""
    speed_quantum_rad_s: float = spec(0.0, "rad/s", 0.0)
    """Speed-independent part of the measured wheel speed's quantum [rad/s] (the largest step of
    the measured speed that is no speed change: tuning.speed_quantum, as
    ReadhesionConfig.speed_quantum_rad_s)."""
    speed_quantum_per_speed2_s: float = spec(0.0, "s", 0.0)
    """Pulse-timing part of the wheel speed's quantum per omega^2 [s]: omega^2 T_c / dphi
    (tuning.speed_quantum). With the reference's quantum it sets the creep-speed
    threshold's noise floor (CreepSpeedController.noise_floor) and chooses the acceleration
    criterion's differentiator (CreepSpeedController.acceleration_criterion)."""
    reference_quantum_rad_s: float = spec(0.0, "rad/s", 0.0)
    """Speed-independent part of the trailer axle's measured speed quantum [rad/s]; the trailer
    wheel has radius wheel_radius (the stage converts its speed with it)."""
    reference_quantum_per_speed2_s: float = spec(0.0, "s", 0.0)
    """Pulse-timing part of the trailer axle's speed quantum per omega_t^2 [s]."""
    dt: float = spec(1e-3, "s", 1e-5, 1e-2)
    """Control step [s] (the lockstep period)."""

    def __post_init__(self) -> None:
        check_fields(self, "creep_speed.")


class CreepSpeedController:
    """Creep-speed criterion with pattern reduction and an acceleration criterion (1.4.1).

    Both criteria have a noise floor from the two encoders' quanta (the rule of the
    thesis controller's re-slip guard): the slip threshold is at least the largest error of the
    difference of the two quantised speeds (noise_floor), and the acceleration criterion reads a
    second-order differentiator where the first-order one's answer to a quantum step exceeds
    the margin between its limit and the adhering vehicle's acceleration."""

    name = "creep_speed"

    def __init__(self, cfg: CreepSpeedConfig) -> None:
        self.cfg = cfg
        self._acc = FilteredDerivative(cfg.accel_filter_hz, cfg.dt)
        self._acc2 = FilteredDerivative(cfg.accel_filter_hz, cfg.dt, order=2)
        self.reduction = 0.0
        self.slipping = False
        self._since_release = math.inf
        self.creep_speed = 0.0
        self.acceleration = 0.0
        self.threshold = math.inf
        self._speed = 0.0

    def wheel_quantum(self, omega: float) -> float:
        """Largest step [m/s] of the wheel's measured surface speed that is no speed change:
        r (q_0 + q_2 omega^2) (tuning.speed_quantum)."""
        cfg = self.cfg
        return cfg.wheel_radius * quantum_at(
            cfg.speed_quantum_rad_s, cfg.speed_quantum_per_speed2_s, omega
        )

    def reference_quantum(self, reference_speed: float) -> float:
        """The same for the trailer axle's surface speed [m/s], omega_t = v_ref / r."""
        cfg = self.cfg
        w_t = reference_speed / cfg.wheel_radius
        return cfg.wheel_radius * quantum_at(
            cfg.reference_quantum_rad_s, cfg.reference_quantum_per_speed2_s, w_t
        )

    def noise_floor(self, omega: float, reference_speed: float) -> float:
        """Largest error [m/s] of the measured creep speed r w_meas - v_ref,meas while no speed
        changes: each reading is within one quantum of the truth and the signs are not known,
        so the difference is within the sum of the two quanta."""
        return self.wheel_quantum(omega) + self.reference_quantum(reference_speed)

    def acceleration_criterion(self) -> float:
        """What the acceleration criterion reads [m/s^2]: the first-order differentiator while
        its answer to one quantum step of the measured speed, r g q(omega)
        (FilteredDerivative.step_peak), is within the margin between the limit and the
        adhering vehicle's largest acceleration (half the limit, the limit being 2 a_max), else
        the second-order one, which averages the zero-mean quantisation error over 1/w_c."""
        cfg = self.cfg
        floor = self._acc.step_peak * self.wheel_quantum(self._speed)
        if floor > 0.5 * cfg.accel_limit:
            return cfg.wheel_radius * self._acc2.value
        return cfg.wheel_radius * self._acc.value

    def update(self, inputs: ControllerInputs) -> TorqueCommand:
        """One step."""
        cfg = self.cfg
        demand = inputs.driver_demand
        if not math.isfinite(demand):
            return finalise(demand, 0.0, "failsafe", self.name)
        speed_ok = inputs.speed_valid and math.isfinite(inputs.measured_wheel_speed)
        if speed_ok:
            self._speed = inputs.measured_wheel_speed
            self._acc.update(self._speed)
            self._acc2.update(self._speed)
            self.acceleration = self.acceleration_criterion()
        ref_ok = inputs.reference_valid and math.isfinite(inputs.reference_speed) and speed_ok
        if ref_ok:
            surface = cfg.wheel_radius * inputs.measured_wheel_speed
            self.creep_speed = surface - inputs.reference_speed
            threshold = max(
                cfg.creep_on_mps + cfg.creep_on_fraction * abs(inputs.reference_speed),
                self.noise_floor(inputs.measured_wheel_speed, inputs.reference_speed),
            )
        else:
            threshold = math.inf
        self.threshold = threshold
        over_creep = ref_ok and self.creep_speed > threshold
        over_acc = speed_ok and self.acceleration > cfg.accel_limit
        if (over_creep or over_acc) and not self.slipping:
            self.slipping = True
            self.reduction += cfg.pattern_step_fraction * max(demand, 0.0)
        if self.slipping:
            if over_creep or over_acc:
                self.reduction += cfg.pattern_rate * cfg.dt
            released = (not ref_ok or self.creep_speed < cfg.release_ratio * threshold) and (
                not over_acc
            )
            if released:
                self.slipping = False
                self._since_release = 0.0
            mode = "reducing"
            p = cfg.kp_creep * max(0.0, self.creep_speed - threshold) if ref_ok else 0.0
        else:
            self._since_release += cfg.dt
            if self._since_release >= cfg.hold_time_s:
                self.reduction = max(0.0, self.reduction - cfg.restore_rate * cfg.dt)
                mode = "restoring" if self.reduction > 0 else "normal"
            else:
                mode = "holding" if self.reduction > 0 else "normal"
            p = 0.0
        self.reduction = min(self.reduction, max(demand, 0.0))
        return finalise(demand, self.reduction + p, mode, self.name)


@dataclass(frozen=True)
class DisturbanceObserverConfig:
    """Disturbance-observer controller (thesis 1.4.2: creep force as the motor's load torque).

    The adhesion torque at the wheels is estimated with the rigid-axle observer
    T_a = LPF(n T_m - J dw/dt), J = I_r + I_l. The wheel is past the curve's peak when the
    estimate falls while the wheel accelerates ([33]: dF/dt = 0 near dF/dlambda = 0) or when the
    wheel's acceleration exceeds ``accel_limit``; the command is then cut to a fraction of the
    estimated adhesion torque; once the wheel is back on the stable side of the curve (its
    deceleration has passed its deepest point, ``release_logic`` 'trough') the command is held
    just under the adhesion torque estimated there and restored slowly.
    """

    gear_ratio: float = spec(DEFAULT_GEAR_RATIO, "1", 0.0, low_open=True)
    """Motor-to-wheel gear ratio n [1]."""
    wheel_radius: float = spec(DEFAULT_WHEEL_RADIUS, "m", 0.0, low_open=True)
    """Wheel radius [m], for the surface speed and acceleration."""
    inertia_total: float = spec(133.2 + 62.8, "kg m^2", 0.0, low_open=True)
    """Rigid wheelset plus reflected motor [kg m^2] (Tables 2.1, 3.2)."""
    observer_bandwidth_hz: float = spec(6.0, "Hz", 0.0, low_open=True)
    """Observer low-pass [Hz]; rule f_n / 10, so the torsional mode is not mistaken for a load."""
    force_rate_threshold: float = spec(2000.0, "N m/s", 0.0, low_open=True)
    """Slip when d(T_a)/dt < -force_rate_threshold [N m/s at the wheels] while accelerating.
    2000 N m/s: a third of the 6000 N m full wheel torque per second."""
    accel_limit: float = spec(2.0, "m/s^2", 0.0, low_open=True)
    """Backup acceleration criterion [m/s^2] (as the creep-speed baseline)."""
    reduce_fraction: float = spec(0.5, "1", 0.0, 1.0)
    """While reducing the command is this fraction of the estimated adhesion torque, so the
    wheel decelerates back towards the peak."""
    hold_margin: float = spec(0.05, "1", 0.0, 1.0)
    """Held command = (1 - hold_margin) times the peak adhesion torque seen while recovering."""
    restore_rate: float = spec(300.0, "N m/s", 0.0, low_open=True)
    """Probe ramp back to the demand [N m/s, motor side]."""
    hold_time_s: float = spec(0.5, "s", 0.0)
    """Hold of the reduced command after re-adhesion before the restore ramp starts [s]."""
    confirm_time_s: float = spec(0.02, "s", 0.0)
    """The past-peak condition must hold this long before reducing (debounce against encoder
    noise in the observed torque's derivative; about one period of the 6 Hz observer / 8)."""
    observer_order: int = spec(2, "1", 1, 2)
    """Order of the observer's Q-filter (g/(s+g))^order. 1 is the textbook first-order DOB
    (its output jumps by g J dw at every step of a pulse-timed speed); 2 smooths those steps,
    which a 100 pulses/rev axle encoder at 10 km/h (88 pulses/s, 0.02-0.2 rad/s steps) needs."""
    peak_accel: float = spec(0.9, "m/s^2", 0.0)
    """The falling-estimate criterion only counts while the wheel's surface acceleration exceeds
    this [m/s^2]: dF/dt = 0 marks dF/dlambda = 0 only while the creepage changes ([33]); without
    a vehicle speed the evidence for that is an acceleration above what an adhering vehicle
    reaches (tuning rule: the vehicle's maximum n T_rated / (r m_eq), 0.94 m/s^2)."""
    release_time_s: float = spec(0.01, "s", 0.0)
    """The wheel must have decelerated this long in a reduction before a re-adhesion can be
    declared (debounce; with 'decelerating' the release condition itself must hold this long)."""
    release_logic: str = "trough"
    """When a reduction ends and the command is held (DisturbanceObserverController._readhered).
    'trough': the wheel's observed acceleration has passed its minimum, i.e. risen by
    trough_margin above the deepest deceleration of the reduction: on the falling branch of the
    creep curve the reduced torque decelerates the wheel ever harder (the creep force rises as
    the creepage falls back), and the deceleration ends when the wheel crosses the peak onto the
    stable branch, where the creep force settles at the applied torque. 'decelerating' (rounds
    1-4): as soon as the wheel decelerates and the estimate stops rising (dw/dt < 0, dT_a/dt <=
    0); the estimate lags the drop by the observer's delay 2/g (53 ms at 6 Hz) and was still
    falling, so this fired at the start of the deceleration, on the falling branch (measured S2:
    held at 0.064 creepage with 621 N m, 99.5 % of the poor contact's peak), where the contact's
    negative damping makes the axle's torsional mode grow (thesis 4.2: the torsional pair moves
    into the right half plane beyond the peak): 13.7 kN m in S2, 17 kN m in S9."""
    trough_margin: float = spec(0.094, "m/s^2", 0.0)
    """Rise of the observed acceleration above its minimum that marks the trough [m/s^2]. Tuning
    rule 0.1 a_max (0.094 m/s^2): twice the largest excursion of the observer's acceleration on
    encoder quantisation at 10 km/h (measured S2/S9/S10 while adhering: 0.038-0.075 m/s^2)."""
    dt: float = spec(1e-3, "s", 1e-5, 1e-2)
    """Control step [s] (the lockstep period)."""

    def __post_init__(self) -> None:
        check_fields(self, "disturbance_observer.")
        v.one_of(
            "disturbance_observer.release_logic", self.release_logic, ("trough", "decelerating")
        )
        v.in_range(
            "disturbance_observer.observer_bandwidth_hz",
            self.observer_bandwidth_hz,
            0.0,
            0.25 / self.dt,
            "Hz",
            lo_open=True,
        )


@dataclass
class _DobState:
    z: float = 0.0
    w_prev: float = 0.0
    started: bool = False
    last_cmd: float = 0.0
    mode: str = "normal"
    peak: float = 0.0
    held: float = math.inf
    timer: float = 0.0
    confirm: float = 0.0
    release: float = 0.0
    y1: float = 0.0
    u2: float = 0.0
    decelerating: float = 0.0
    """Time the wheel has decelerated in the current reduction [s]."""
    accel_min: float = 0.0
    """Deepest observed acceleration of the current reduction [m/s^2]."""


class DisturbanceObserverController:
    """Peak-seeking torque control on an observed adhesion torque (thesis 1.4.2)."""

    name = "disturbance_observer"

    def __init__(self, cfg: DisturbanceObserverConfig) -> None:
        self.cfg = cfg
        self._g = 2.0 * math.pi * cfg.observer_bandwidth_hz
        self._s = _DobState()
        self._dF = FilteredDerivative(cfg.observer_bandwidth_hz, cfg.dt)
        self.adhesion_torque = 0.0
        self.acceleration = 0.0
        self.force_rate = 0.0

    def _observe(self, omega: float, motor_torque: float) -> None:
        cfg, s, g = self.cfg, self._s, self._g
        gJ = g * cfg.inertia_total
        u = cfg.gear_ratio * motor_torque
        if not s.started:
            s.z = u + gJ * omega
            s.w_prev = omega
            s.y1 = s.u2 = u
            s.started = True
        # First stage T_1 = g/(s+g) (n T_m - J s w), implemented without differentiating w:
        # z' = g (n T_m + g J w - z), T_1 = z - g J w. The lag is discretised exactly and fed the
        # mid-step speed, which removes the half-step bias (g J w' dt / 2) on a ramp.
        a = math.exp(-g * cfg.dt)
        w_mid = 0.5 * (omega + s.w_prev)
        s.z = a * s.z + (1.0 - a) * (u + gJ * w_mid)
        s.w_prev = omega
        t1 = s.z - gJ * omega
        if cfg.observer_order == 1:
            self.adhesion_torque = t1
            self.acceleration = cfg.wheel_radius * (u - t1) / cfg.inertia_total
            return
        # Second stage: the same lag on T_1 and on n T_m, so Q = (g/(s+g))^2 and the wheel's
        # acceleration is J^-1 (Q n T_m - T_a) = Q s w, both free of the speed's steps.
        s.y1 = a * s.y1 + (1.0 - a) * t1
        s.u2 = a * s.u2 + (1.0 - a) * u
        self.adhesion_torque = s.y1
        self.acceleration = cfg.wheel_radius * (s.u2 - s.y1) / cfg.inertia_total

    def _readhered(self, speed_ok: bool) -> bool:
        """Back on the stable branch during a reduction (DisturbanceObserverConfig.release_logic):
        'trough': decelerated for release_time_s and the observed acceleration has risen by
        trough_margin above its minimum of this reduction."""
        cfg, s = self.cfg, self._s
        acc = self.acceleration
        if cfg.release_logic == "decelerating":
            stable = speed_ok and acc < 0.0 and self.force_rate <= 0.0
            s.release = s.release + cfg.dt if stable else 0.0
            return s.release >= cfg.release_time_s - 1e-12
        if not speed_ok:
            return False
        if acc < 0.0:
            s.decelerating += cfg.dt
        s.accel_min = min(s.accel_min, acc)
        decelerated = s.decelerating >= cfg.release_time_s - 1e-12
        return decelerated and acc >= s.accel_min + cfg.trough_margin

    def update(self, inputs: ControllerInputs) -> TorqueCommand:
        """One step."""
        cfg, s = self.cfg, self._s
        demand = inputs.driver_demand
        if not math.isfinite(demand):
            return finalise(demand, 0.0, "failsafe", self.name)
        applied = inputs.previous_command if math.isfinite(inputs.previous_command) else s.last_cmd
        speed_ok = inputs.speed_valid and math.isfinite(inputs.measured_wheel_speed)
        if speed_ok:
            self._observe(inputs.measured_wheel_speed, applied)
            self.force_rate = self._dF.update(self.adhesion_torque)
        Ta_motor = max(self.adhesion_torque, 0.0) / cfg.gear_ratio
        past_peak = speed_ok and (
            (self.force_rate < -cfg.force_rate_threshold and self.acceleration > cfg.peak_accel)
            or self.acceleration > cfg.accel_limit
        )
        s.confirm = s.confirm + cfg.dt if past_peak else 0.0
        confirmed = s.confirm >= cfg.confirm_time_s - 1e-12
        if s.mode in ("normal", "holding", "restoring") and confirmed and demand > 0:
            s.mode = "reducing"
            s.release = 0.0
            s.decelerating = 0.0
            s.accel_min = 0.0
        if s.mode == "reducing":
            cmd = cfg.reduce_fraction * Ta_motor
            if self._readhered(speed_ok):
                # back on the stable side: T_a is now the adhesion torque near the peak
                s.mode = "holding"
                s.held = (1.0 - cfg.hold_margin) * Ta_motor
                s.timer = 0.0
        elif s.mode in ("holding", "restoring"):
            s.timer += cfg.dt
            if s.timer >= cfg.hold_time_s:
                s.mode = "restoring"
                s.held += cfg.restore_rate * cfg.dt
            cmd = s.held
            if s.held >= demand:
                s.mode = "normal"
                s.held = math.inf
        else:
            cmd = demand
        out = finalise(demand, demand - min(cmd, demand), s.mode, self.name)
        s.last_cmd = out.command
        return out
