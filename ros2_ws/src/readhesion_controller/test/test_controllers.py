"""Torque controllers: the thesis PI (eq 6.1) and the baselines (1.4.1, 1.4.2)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from readhesion_controller.controllers import (
    ControllerInputs,
    CreepSpeedConfig,
    DisturbanceObserverConfig,
    ReadhesionConfig,
    ThesisController,
)
from readhesion_controller.filters import FilteredDerivative
from readhesion_controller.registry import controller_names, make_controller
from readhesion_controller.tuning import creep_speed_config, readhesion_gains, speed_quantum

DT = 1e-3


@pytest.mark.parametrize("name", controller_names())
def test_command_always_finite_and_within_demand(name: str) -> None:
    """5000 random steps with NaN, inf, negative and huge inputs (seeded): every command is
    finite and in [0, demand] for a positive demand (demand itself for a non-positive one,
    braking, which is passed through), reduction = demand - command."""
    rng = np.random.default_rng(11)
    c = make_controller(name)
    specials = [float("nan"), float("inf"), -float("inf"), -1e9, 1e9, 0.0]
    for k in range(5000):

        def pick(lo: float, hi: float) -> float:
            return (
                specials[rng.integers(len(specials))] if rng.random() < 0.1 else rng.uniform(lo, hi)
            )

        demand = pick(-100.0, 1500.0)
        out = c.update(
            ControllerInputs(
                t=k * DT,
                driver_demand=demand,
                measured_wheel_speed=pick(0.0, 20.0),
                speed_valid=bool(rng.random() < 0.9),
                vibration_magnitude=pick(-10.0, 500.0),
                slip_flag=bool(rng.random() < 0.3),
                reference_speed=pick(0.0, 10.0),
                reference_valid=bool(rng.random() < 0.9),
                previous_command=pick(0.0, 1500.0),
            )
        )
        assert all(math.isfinite(x) for x in (out.command, out.reduction, out.driver_demand))
        if math.isfinite(demand) and demand > 0:
            assert 0.0 <= out.command <= demand
            assert out.reduction == pytest.approx(demand - out.command)
        elif not math.isfinite(demand):
            assert out.command == 0.0 and out.mode == "failsafe"


def test_factory_rejects_unknown_name_and_wrong_config() -> None:
    """Unknown names and mismatched configs raise one-line ValueErrors naming the field."""
    with pytest.raises(ValueError, match="controller"):
        make_controller("fuzzy")
    with pytest.raises(ValueError, match="config"):
        make_controller("thesis", CreepSpeedConfig())


def test_pi_follows_eq_6_1_then_holds_and_restores() -> None:
    """Constant magnitude M with the flag up: T_red(t) = kp M + ki M t (eq 6.1 for a step).
    After the flag falls the reduction is held for hold_time_s, then falls at restore_rate and
    reaches zero after reduction / restore_rate. Exact up to the 1 ms step (one sample)."""
    cfg = ReadhesionConfig(kp=2.0, ki=50.0, hold_time_s=0.3, restore_rate=500.0)
    c = ThesisController(cfg)
    M, demand = 8.0, 1500.0
    for k in range(200):  # 0.2 s
        out = c.update(
            ControllerInputs(t=k * DT, driver_demand=demand, vibration_magnitude=M, slip_flag=True)
        )
    assert out.mode == "reducing"
    assert out.reduction == pytest.approx(2.0 * M + 50.0 * M * 0.2, abs=50.0 * M * DT + 1e-9)
    held = out.reduction
    modes, reds = [], []
    for k in range(2000):
        o = c.update(ControllerInputs(t=0.2 + k * DT, driver_demand=demand, slip_flag=False))
        modes.append(o.mode)
        reds.append(o.reduction)
    reds_a = np.array(reds)
    assert reds_a[0] == pytest.approx(held)  # bumpless: P part folded into the integral
    assert np.all(reds_a[: int(0.3 / DT) - 1] == pytest.approx(held))
    assert modes[10] == "holding" and modes[400] == "restoring"
    t_zero = np.flatnonzero(reds_a == 0.0)[0] * DT
    assert t_zero == pytest.approx(0.3 + held / 500.0, abs=2 * DT)
    assert modes[-1] == "normal"


def test_anti_windup_integral_never_exceeds_limit() -> None:
    """Flag up for 5 s with a huge magnitude: the reduction saturates at the demand and the
    integral is clamped at it (not 1000 x 1e4 x 5 s), so when the magnitude drops to zero the
    reduction is exactly the demand, and a demand falling under the stored integral clamps it:
    the command never leaves [0, demand]."""
    c = ThesisController(ReadhesionConfig(kp=1.0, ki=1000.0))
    for k in range(5000):
        out = c.update(
            ControllerInputs(
                t=k * DT, driver_demand=1000.0, vibration_magnitude=1e4, slip_flag=True
            )
        )
        assert c.integral <= 1000.0
    assert out.command == 0.0
    out = c.update(
        ControllerInputs(t=5.0, driver_demand=1000.0, vibration_magnitude=0.0, slip_flag=True)
    )
    assert out.reduction == 1000.0
    # the demand falling below the stored integral clamps it: never a negative command
    out = c.update(ControllerInputs(t=5.001, driver_demand=300.0, slip_flag=False))
    assert out.command == 0.0 and c.integral <= 300.0


def test_gain_rule_cuts_rated_torque_in_cut_time() -> None:
    """readhesion_gains: at twice the reference magnitude (the thesis's 10 N m, or a lower
    threshold) the integral alone removes the rated torque in cut_time_s (0.1 s):
    ki * 2 m_ref * 0.1 = 1500 N m; kp * 20 m_ref = 1500 N m. A higher (encoder) threshold does
    not lower the gains (thesis 6.2: the same PI reacts faster to the larger magnitude)."""
    for thr, m_ref in ((5.0, 5.0), (10.0, 10.0), (157.0, 10.0)):
        cfg = readhesion_gains(threshold=thr)
        assert cfg.ki * 2 * m_ref * 0.1 == pytest.approx(1500.0)
        assert cfg.kp * 20 * m_ref == pytest.approx(1500.0)


def test_creep_speed_pattern_and_release() -> None:
    """Creep speed 0.3 m/s > 0.14 m/s: the reduction jumps by 30 % of the demand and grows at
    pattern_rate while above; below release_ratio x threshold it holds, then restores."""
    cfg = CreepSpeedConfig(accel_limit=100.0)
    c = make_controller("creep_speed", cfg)
    r, demand = 0.5, 1500.0
    v = 2.78

    def step(t: float, creep: float):
        return c.update(
            ControllerInputs(
                t=t,
                driver_demand=demand,
                measured_wheel_speed=(v + creep) / r,
                reference_speed=v,
                reference_valid=True,
            )
        )

    out = step(0.0, 0.0)
    assert out.reduction == 0.0
    out = step(DT, 0.3)
    assert out.reduction == pytest.approx(0.3 * demand + cfg.pattern_rate * DT)
    for k in range(99):
        out = step((k + 2) * DT, 0.3)
    assert out.reduction == pytest.approx(0.3 * demand + 100 * cfg.pattern_rate * DT)
    red = out.reduction
    out = step(0.2, 0.05)  # below 0.5 x 0.14: re-adhesion, hold
    assert out.reduction == pytest.approx(red) and out.mode == "reducing"
    out = step(0.201, 0.05)
    assert out.mode == "holding"


def test_creep_speed_acceleration_criterion_without_reference() -> None:
    """No reference speed at all: a wheel accelerating at 4 m/s^2 (> the 2 m/s^2 limit) is
    caught by the acceleration criterion once the 5 Hz differentiator has risen past the limit
    (first order: 4 (1 - e^{-t/tau}) > 2 at t = tau ln 2 = 22 ms; allow 40 ms)."""
    c = make_controller("creep_speed")
    t_hit = None
    for k in range(300):
        out = c.update(
            ControllerInputs(
                t=k * DT, driver_demand=1500.0, measured_wheel_speed=5.56 + 8.0 * k * DT
            )
        )
        if out.reduction > 0 and t_hit is None:
            t_hit = k * DT
    assert t_hit is not None and t_hit < 0.04


def _pulse_timed(omega: float, phase: float, t: float, t_c: float = 1e-5) -> float:
    """Pulse-timing speed (eq 4.33) of a constant omega at time t: the last interval between
    two edges (100 counts/rev) with both edge times read on a t_c clock."""
    dphi = 2 * math.pi / 100
    i = math.floor((t - phase) * omega / dphi)
    t1 = math.ceil((phase + i * dphi / omega) / t_c) * t_c
    t0 = math.ceil((phase + (i - 1) * dphi / omega) / t_c) * t_c
    return dphi / (t1 - t0)


def test_creep_speed_noise_floor_from_both_encoders_quanta() -> None:
    """Wheel and trailer axle at the same constant 100 km/h (55.6 rad/s, no creep),
    both pulse-timed with 100 pulses/rev and a 10 us clock: each reading steps by
    q = omega^2 T_c / dphi = 0.49 rad/s (0.25 m/s at the surface), so the measured creep speed
    is off by up to 0.49 m/s and the first-order 5 Hz differentiator answers a quantum step
    with r g q = 7.6 m/s^2. Without the quanta the controller cuts this non-slipping wheel
    (the 0.14 m/s threshold and the 1.89 m/s^2 limit are both exceeded); with them the
    threshold is r (q_w + q_t) (analytic, 0.491 m/s), the criterion reads the second-order
    differentiator (switch where r g q = a_max: 19.6 rad/s, 35 km/h) and nothing is cut. A
    true creep of 0.8 m/s, above the floor, is still caught. At 10 km/h the floor is 0.005 m/s,
    below 0.14 m/s: the threshold stays 0.5 km/h."""
    q = speed_quantum(3, 100, 1e-5)
    r, w = 0.5, 100 / 3.6 / 0.5
    plain = creep_speed_config(encoder_pulse_rate_hz=884.0)
    tuned = creep_speed_config(encoder_pulse_rate_hz=884.0, speed_quantum=q, reference_quantum=q)

    def reductions(cfg: CreepSpeedConfig, creep: float) -> float:
        c = make_controller("creep_speed", cfg)
        out = None
        for k in range(2000):
            t = 0.01 + k * DT
            w_wheel = w + creep / r
            out = c.update(
                ControllerInputs(
                    t=t,
                    driver_demand=1000.0,
                    measured_wheel_speed=_pulse_timed(w_wheel, 3.3e-6, t),
                    reference_speed=r * _pulse_timed(w, 7.1e-6, t),
                    reference_valid=True,
                )
            )
        assert out is not None
        return out.reduction

    assert reductions(plain, 0.0) > 0.0
    assert reductions(tuned, 0.0) == 0.0
    assert reductions(tuned, 0.8) > 0.0
    c = make_controller("creep_speed", tuned)
    assert c.noise_floor(w, r * w) == pytest.approx(2 * r * q[1] * w * w, rel=1e-12)
    assert c.noise_floor(w, r * w) == pytest.approx(0.491, abs=1e-3)
    assert c.noise_floor(w / 10, r * w / 10) < tuned.creep_on_mps
    wc = 2 / DT * math.tan(math.pi * tuned.accel_filter_hz * DT)
    g = 2 * wc / (2 + wc * DT)
    w_switch = math.sqrt(0.5 * tuned.accel_limit / (r * g * q[1]))
    assert w_switch == pytest.approx(19.6, abs=0.1)
    for omega, second in ((0.99 * w_switch, False), (1.01 * w_switch, True)):
        c = make_controller("creep_speed", tuned)
        c.update(ControllerInputs(t=0.0, driver_demand=0.0, measured_wheel_speed=omega))
        c._acc.value, c._acc2.value = 1.0, 2.0
        assert c.acceleration_criterion() == r * (2.0 if second else 1.0)


def test_disturbance_observer_estimates_adhesion_torque() -> None:
    """Rigid wheelset J w' = n T_m - T_a with T_a = 5000 N m and T_m = 1500 N m: the observer
    T_a_hat = LPF(n T_m - J w') converges to 5000 N m (first-order, 6 Hz: within 0.1 % after
    0.5 s = 19 time constants)."""
    cfg = DisturbanceObserverConfig(accel_limit=1e9, force_rate_threshold=1e12)
    c = make_controller("disturbance_observer", cfg)
    w, J = 5.56, cfg.inertia_total
    for k in range(500):
        c.update(
            ControllerInputs(
                t=k * DT, driver_demand=1500.0, measured_wheel_speed=w, previous_command=1500.0
            )
        )
        w += DT * (4.0 * 1500.0 - 5000.0) / J
    assert c.adhesion_torque == pytest.approx(5000.0, rel=1e-3)


def test_disturbance_observer_cuts_on_adhesion_drop() -> None:
    """A sudden drop of the adhesion torque from 5500 to 2000 N m under a 6000 N m wheel
    torque: the estimate falls while the wheel accelerates, so the controller reduces (to a
    fraction of the estimated adhesion torque) within 0.1 s, and never commands more than
    the demand."""
    c = make_controller("disturbance_observer")
    w, J, cmd = 5.56, 196.0, 1500.0
    t_cut = None
    for k in range(1500):
        t = k * DT
        Ta = 5500.0 if t < 0.5 else 2000.0
        out = c.update(
            ControllerInputs(
                t=t, driver_demand=1500.0, measured_wheel_speed=w, previous_command=cmd
            )
        )
        cmd = out.command
        w += DT * (4.0 * cmd - Ta) / J
        if t >= 0.5 and out.mode == "reducing" and t_cut is None:
            t_cut = t - 0.5
    assert t_cut is not None and t_cut < 0.1


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (ReadhesionConfig, {"kp": -1.0}, "readhesion.kp"),
        (ReadhesionConfig, {"max_reduction_fraction": 0.0}, "readhesion.max_reduction_fraction"),
        (CreepSpeedConfig, {"creep_on_mps": 0.0}, "creep_speed.creep_on_mps"),
        (ReadhesionConfig, {"guard_filter_order": 3}, "readhesion.guard_filter_order"),
        (
            ReadhesionConfig,
            {"speed_quantum_per_speed2_s": -1.0},
            "readhesion.speed_quantum_per_speed2_s",
        ),
        (
            DisturbanceObserverConfig,
            {"observer_bandwidth_hz": 1e4},
            "disturbance_observer.observer_bandwidth_hz",
        ),
    ],
)
def test_bad_parameters_raise_one_line(cls: type, kwargs: dict, field: str) -> None:
    """Each bad parameter raises a one-line ValueError naming it."""
    with pytest.raises(ValueError, match=field) as ei:
        cls(**kwargs)
    assert "\n" not in str(ei.value)


def _episode(c: ThesisController, mags: list[float], flags: list[bool], speed: float = 8.0) -> list:
    return [
        c.update(
            ControllerInputs(
                t=k * DT,
                driver_demand=1500.0,
                measured_wheel_speed=speed,
                vibration_magnitude=m,
                slip_flag=f,
            )
        )
        for k, (m, f) in enumerate(zip(mags, flags, strict=True))
    ]


def test_learned_level_is_the_torque_the_contact_carries() -> None:
    """Rigid wheelset J w' = n T_m - T_a whose contact carries at most 2400 N m (600 N m at the
    motor): after a slip the restore ramps the command at 1500 N m/s past 600 N m, the wheel
    accelerates and the guard (2 a_max) cuts. The learned level is LP(T_m) - J a / (r n), the
    balance through the guard differentiator's own low-pass, so for a constant T_a it is T_a / n
    once the low-pass has forgotten the ramp before the saturation: that lag (4 x 1500 N m/s x
    tau, tau = 80 ms at 2 Hz) decays as e^(-t/tau) over the ~0.2 s the differentiator needs to
    cross the limit, ~10 N m at the motor, so 600 N m within 3 %; the command at the trigger
    (the rule of rounds 2-4) is above 700 N m."""
    cfg = readhesion_gains(10.0, onset_guard=False)
    c = ThesisController(cfg)
    _episode(c, [50.0] * 200, [True] * 200)
    w, cmd, J, trigger_cmd = 8.0, 0.0, cfg.inertia_total, None
    for k in range(1500):
        out = c.update(ControllerInputs(t=k * DT, driver_demand=1500.0, measured_wheel_speed=w))
        if c._guarding and trigger_cmd is None:
            trigger_cmd = cmd
        cmd = out.command
        w += DT * (4.0 * cmd - min(4.0 * cmd, 2400.0)) / J
    assert trigger_cmd is not None and trigger_cmd > 700.0
    assert c.learned_level == pytest.approx(600.0, rel=0.03)


def test_noise_held_flag_does_not_latch_the_cut() -> None:
    """S2 at 200 pulses/rev: after the slip the magnitude settled at ~175 N m, above
    the 95 N m release level, so the flag never fell and the thesis scheme kept 0 N m to the
    end. Here: magnitude 400 for 0.3 s, then 175 with the flag up for 0.7 s. With the thesis
    logic (release_peak_fraction 0) the command stays 0; with release_peak_fraction 0.5
    (175 < 0.5 x 400) the reduction is released at once, held hold_time_s (0.2 s) and restored
    at restore_fast_rate (1500 N m/s, no level learned yet), so at 1.0 s the command is
    (1.0 - 0.3 - 0.2) x 1500 = 750 N m (+- two steps). A magnitude rising back above both its
    value at the release and the level at which the flag rose (a re-slip) re-enters
    'reducing'. (Onset criterion off: at this constant speed the hybrid would not start a PI
    episode at all, test_hybrid_vibration_flag_needs_a_wheel_outrunning_the_vehicle.)"""
    mags = [400.0] * 300 + [175.0] * 700
    flags = [True] * 1000
    old = _episode(ThesisController(readhesion_gains(189.0, restore_logic="thesis")), mags, flags)
    assert old[-1].command == 0.0 and old[-1].mode == "reducing"
    c = ThesisController(readhesion_gains(189.0, onset_guard=False))
    new = _episode(c, mags, flags)
    assert new[-1].mode == "restoring"
    assert new[-1].command == pytest.approx(750.0, abs=2 * 1500.0 * DT)
    again = _episode(c, [450.0] * 5, [True] * 5)
    assert again[-1].mode == "reducing" and again[-1].command < new[-1].command


def test_reslip_guard_cuts_only_while_restoring_and_teaches_the_level() -> None:
    """The guard acts on the measured wheel's surface acceleration, and only while a reduction
    from a vibration-detected slip is held or restored: a wheel accelerating at 4 m/s^2 (limit
    2 a_max = 1.89 m/s^2) with no prior slip leaves the command at the demand; the same during a
    restore raises the reduction (at guard_cut_rate) and the command at the trigger becomes the
    learned level; once the wheel decelerates the next restore runs at restore_fast_rate
    (1500 N m/s) up to 0.9 x that level and at restore_rate (300 N m/s) above it. (The onset
    criterion, which would cut the first ramp, is off here: it has its own test; so is the
    balance estimate of the level, which this input, no rigid wheel, would not satisfy.)"""
    cfg = replace(readhesion_gains(10.0, onset_guard=False), learned_level_from_balance=False)
    assert cfg.guard_accel_limit == pytest.approx(2 * 4 * 1500 / (0.5 * 12714.0))
    acc = 4.0 / 0.5  # rad/s^2 at r = 0.5 m

    def ramp(c: ThesisController, n: int, w0: float, a: float, flag: bool = False) -> list:
        return [
            c.update(
                ControllerInputs(
                    t=k * DT,
                    driver_demand=1500.0,
                    measured_wheel_speed=w0 + a * k * DT,
                    vibration_magnitude=0.0,
                    slip_flag=flag,
                )
            )
            for k in range(n)
        ]

    free = ThesisController(cfg)
    assert all(o.command == 1500.0 for o in ramp(free, 1000, 8.0, acc))
    c = ThesisController(cfg)
    _episode(c, [50.0] * 200, [True] * 200)  # a slip cuts to 0
    rest = ramp(c, 460, 8.0, 0.0)  # hold 0.2 s, restore at 1500 N m/s (nothing learned yet)
    level = rest[-1].command
    assert level == pytest.approx(0.26 * 1500.0, abs=2 * 1500.0 * DT)
    cut = ramp(c, 500, 8.0, acc)  # re-slip: accelerating wheel during the restore
    # the 2 Hz differentiator crosses the limit after tau ln(a / (a - limit)), the restore going
    # on meanwhile: the learned level is the command at that moment (+- 5 N m, discretisation)
    tau = 1.0 / (2 * math.pi * cfg.guard_filter_hz)
    t_cross = tau * math.log(4.0 / (4.0 - cfg.guard_accel_limit))
    assert c.learned_level == pytest.approx(level + 1500.0 * t_cross, abs=5.0)
    level = c.learned_level
    assert cut[-1].command == 0.0 and cut[-1].mode == "reducing"  # 3000 N m/s x 0.45 s > level
    back = ramp(c, 1500, 8.0 + acc * 0.5, -1.0)  # decelerating: released, hold, fast restore
    cmd = np.array([o.command for o in back])
    k_knee = int(np.argmax(cmd >= 0.9 * level - 1.0))
    rate = (cmd[k_knee] - cmd[k_knee - 50]) / (50 * DT)
    assert rate == pytest.approx(1500.0, rel=0.02)
    k_end = int(np.argmax(cmd >= 1.3 * level))
    assert (cmd[k_end] - cmd[k_end - 50]) / (50 * DT) == pytest.approx(300.0, rel=0.02)


def test_second_order_differentiator_rejects_the_torsional_mode() -> None:
    """s / (1 + s/wc)^2 at 2 Hz: on a ramp it settles at the slope (a derivative); at a 60 Hz
    mode its gain relative to s / (1 + s/wc) is 1 / |1 + j 60/2| = 0.0333 (analytic; 5 % for
    the bilinear transform and the 2 s window)."""
    amp = {}
    for order in (1, 2):
        d = FilteredDerivative(2.0, DT, order)
        out = [d.update(math.sin(2 * math.pi * 60.0 * k * DT)) for k in range(4000)]
        amp[order] = max(abs(x) for x in out[2000:])
    assert amp[2] / amp[1] == pytest.approx(1.0 / abs(1 + 30j), rel=0.05)
    d = FilteredDerivative(2.0, DT, 2)
    slope = [d.update(3.0 * k * DT) for k in range(3000)]
    assert slope[-1] == pytest.approx(3.0, rel=1e-3)


def test_onset_criterion_cuts_the_demand_at_once_only_above_the_limit() -> None:
    """Onset criterion (hybrid, readhesion_gains default): a wheel accelerating at the vehicle's
    largest acceleration a_max = n T_rated / (r m_eq) = 0.94 m/s^2 (adhering, flat out) keeps the
    demand; at 8 m/s^2 (a slip after a sudden drop, S2 measured ~9 m/s^2) the whole demand is cut
    when the second-order filter's ramp response a (1 - (1 + t/tau) e^(-t/tau)) crosses the
    limit 2 a_max (within 3 ms: bilinear transform), then held while the wheel accelerates."""
    cfg = readhesion_gains(157.0)
    a_max = 4 * 1500 / (0.5 * 12714.0)
    assert cfg.onset_accel_limit == pytest.approx(2 * a_max)

    def run(a: float, n: int) -> list:
        c = ThesisController(cfg)
        return [
            c.update(
                ControllerInputs(
                    t=k * DT,
                    driver_demand=1500.0,
                    measured_wheel_speed=5.6 + a / 0.5 * k * DT,
                    vibration_magnitude=70.0,
                )
            )
            for k in range(n)
        ]

    assert all(o.command == 1500.0 for o in run(a_max, 3000))
    out = run(8.0, 300)
    k_cut = next(k for k, o in enumerate(out) if o.command < 1500.0)
    tau = 1.0 / (2 * math.pi * cfg.guard_filter_hz)
    x = np.linspace(0.0, 3.0, 300001)
    frac = 1.0 - (1.0 + x) * np.exp(-x)
    t_cross = tau * float(x[np.argmax(frac >= cfg.onset_accel_limit / 8.0)])
    assert k_cut * DT == pytest.approx(t_cross, abs=3e-3)
    assert all(o.command == 0.0 and o.mode == "reducing" for o in out[k_cut:])


def test_speed_quantum_of_pulse_timing_and_counting() -> None:
    """Method 3: omega = dphi / t with t off by up to T_c steps by omega^2 T_c / dphi; at
    100 km/h (55.6 rad/s on a 0.5 m wheel), 100 counts/rev, 10 us: 0.49 rad/s (analytic, the
    first-order guard then peaks at r g q = 3.1 m/s^2, as measured in S8). Method 1: one count
    in the window, dphi / t_w. Method 0: 6 sigma."""
    q0, q2 = speed_quantum(3, 100, 1e-5)
    dphi = 2 * math.pi / 100
    assert q0 == 0.0 and q2 == pytest.approx(1e-5 / dphi, rel=1e-12)
    assert q2 * (100 / 3.6 / 0.5) ** 2 == pytest.approx(0.4913, rel=1e-3)
    assert speed_quantum(1, 100, count_window_s=5e-3) == pytest.approx((dphi / 5e-3, 0.0))
    assert speed_quantum(0, noise_rms_rad_s=0.01) == pytest.approx((0.06, 0.0))
    with pytest.raises(ValueError, match="method"):
        speed_quantum(4)


def test_reslip_guard_reads_the_second_order_filter_where_the_quantum_exceeds_the_margin() -> None:
    """The guard reads the first-order differentiator while r g q(omega) <= a_max (half the
    2 a_max limit), the second-order one above: with 100 pulses/rev and 10 us the switch is at
    omega^2 = a_max / (r g T_c / dphi), 30.8 rad/s (analytic, g = 2 w_c / (2 + w_c dt)). At
    10 km/h (5.6 rad/s) the floor is 0.03 m/s^2 and the first-order value is read."""
    quantum = speed_quantum(3, 100, 1e-5)
    cfg = readhesion_gains(157.0, speed_quantum=quantum)
    a_max = 4 * 1500 / (0.5 * 12714.0)
    wc = 2 / DT * math.tan(math.pi * cfg.guard_filter_hz * DT)
    g = 2 * wc / (2 + wc * DT)
    w_switch = math.sqrt(a_max / (0.5 * g * quantum[1]))
    assert w_switch == pytest.approx(30.8, abs=0.1)
    for w, second in ((5.6, False), (0.99 * w_switch, False), (1.01 * w_switch, True)):
        c = ThesisController(cfg)
        for k in range(300):
            c.update(ControllerInputs(t=k * DT, driver_demand=0.0, measured_wheel_speed=w))
        assert c.noise_floor(c._acc) == pytest.approx(0.5 * g * quantum[1] * w * w)
        c.acceleration, c.onset_acceleration = 1.0, 2.0
        assert c.guard_acceleration() == (2.0 if second else 1.0)
    c = ThesisController(readhesion_gains(157.0, speed_quantum=quantum, onset_guard=False))
    c.update(ControllerInputs(t=0.0, driver_demand=0.0, measured_wheel_speed=5.6))
    c.acceleration, c.onset_acceleration = 1.0, 2.0
    assert c.guard_acceleration() == 1.0
    c2 = ThesisController(ReadhesionConfig(guard_filter_order=2))
    c2.acceleration, c2.onset_acceleration = 1.0, 2.0
    assert c2.guard_acceleration() == 2.0


def test_hybrid_vibration_flag_needs_a_wheel_outrunning_the_vehicle() -> None:
    """Hybrid (onset criterion on): a vibration flag starts a PI episode only while the wheel's
    surface acceleration exceeds a_max = 0.94 m/s^2 (half the 2 a_max guard limit; a slipping
    wheel outruns any adhering vehicle). A flag at constant speed (S4's quantisation-noise flag)
    leaves the demand; at 1.5 m/s^2 (between a_max and the onset limit 2 a_max) it cuts; with
    the onset criterion off (thesis scheme) the flag alone cuts, as eq 6.1."""

    def run(onset: bool, a: float) -> list:
        c = ThesisController(readhesion_gains(157.0, onset_guard=onset))
        out = []
        for k in range(1000):
            flag = k >= 800
            out.append(
                c.update(
                    ControllerInputs(
                        t=k * DT,
                        driver_demand=1500.0,
                        measured_wheel_speed=9.9 + a / 0.5 * k * DT,
                        vibration_magnitude=200.0 if flag else 70.0,
                        slip_flag=flag,
                    )
                )
            )
        return out

    assert all(o.command == 1500.0 and o.mode == "normal" for o in run(True, 0.0))
    assert all(o.command == 1500.0 for o in run(True, 1.5)[:800])
    assert run(True, 1.5)[-1].mode == "reducing"
    assert run(False, 0.0)[-1].mode == "reducing"


def test_registry_refuses_duplicates_and_unknown_inputs() -> None:
    """A second entry of a built-in name, an input the stages cannot wire and a name that is
    no identifier (it becomes the ROS parameter prefix) are one-line errors."""
    from readhesion_controller.registry import ControllerSpec, controller_spec, register

    with pytest.raises(ValueError, match="controller 'thesis': already registered"):
        register(ControllerSpec("thesis", ThesisController, ReadhesionConfig))
    with pytest.raises(ValueError, match="input = 'lidar': must be one of reference_speed"):
        ControllerSpec("x", ThesisController, ReadhesionConfig, inputs=("lidar",))
    with pytest.raises(ValueError, match="must be an identifier"):
        ControllerSpec("two words", ThesisController, ReadhesionConfig)
    assert controller_spec("creep_speed").needs("reference_speed")
    assert not controller_spec("thesis").needs("reference_speed")
    assert not controller_spec("none").watchdog and controller_spec("none").config is None


def test_thesis_and_hybrid_are_one_class_under_two_names() -> None:
    """'thesis' and 'hybrid' both run ThesisController (ReadhesionConfig); the command names
    the controller that produced it."""
    for name in ("thesis", "hybrid"):
        c = make_controller(name)
        assert isinstance(c, ThesisController)
        assert c.update(ControllerInputs(t=0.0, driver_demand=100.0)).controller == name


def test_peak_seeking_cuts_on_a_sudden_slip_and_learns_the_peak() -> None:
    """A rigid wheel (J = 196 kg m^2) on a contact that carries at most T_pk: the command is
    the demand until the wheel runs away, then it is cut, and after re-adhesion the command
    holds near the peak command n T_m = (1 + J / (m r^2)) T_pk (within 15 %), never above the
    demand."""
    from readhesion_controller.tuning import peak_seeking_config

    cfg = peak_seeking_config(60.0)
    c = make_controller("peak_seeking", cfg)
    j, n, r, m = cfg.inertia_total, cfg.gear_ratio, cfg.wheel_radius, cfg.equivalent_mass
    t_pk = 2500.0
    w, v, cmd = 5.56, 5.56 * r, 1500.0
    modes = []
    for k in range(3000):
        lam = (w * r - v) / v
        ta = min(t_pk, 2.0e5 * lam) if lam < 0.01 else t_pk * (1.0 - 2.0 * (lam - 0.01))
        w += (n * cmd - ta) / j * 1e-3
        v += ta / (r * m) * 1e-3
        out = c.update(ControllerInputs(t=k * 1e-3, driver_demand=1500.0,
                                        measured_wheel_speed=w, previous_command=cmd))  # fmt: skip
        assert 0.0 <= out.command <= 1500.0
        cmd = out.command
        modes.append(out.mode)
    assert "reducing" in modes
    hold = (1.0 + j / (m * r * r)) * t_pk / n
    assert abs(cmd - hold) < 0.15 * hold


@pytest.mark.parametrize("kmh", [10.0, 20.0])
def test_peak_seeking_onset_bound_covers_the_worst_edge_errors(kmh: float) -> None:
    """The second-order onset criterion's error bound r (2 + 2/e^2) wc^2 E (E = q tau / 2,
    the per-edge capture error) against the controller's own 1 ms differentiator fed by a
    pulse-timed reading whose edges are each displaced by +-E, with the signs that add up at
    the instant where they add up most (the worst case): that answer stays within the bound
    and uses more than 0.6 of it (100 pulses/rev, 0.63 mrad rms pitch error, 2 us jitter,
    10 us clock; pulse intervals of 11 and 6 ms)."""
    from readhesion_controller.tuning import peak_seeking_config, speed_error_terms

    ppr, dphi, tc = 100, 2.0 * math.pi / 100, 1e-5
    cfg = peak_seeking_config(
        60.0, speed_quantum=speed_quantum(3, ppr, tc),
        speed_error=speed_error_terms(ppr, 6.3e-4, 2e-6), count_angle_rad=dphi,
    )  # fmt: skip
    c = make_controller("peak_seeking", cfg)
    w = kmh / 3.6 / cfg.wheel_radius
    c.update(ControllerInputs(t=0.0, driver_demand=0.0, measured_wheel_speed=w))
    bound = c.onset_noise_bound()
    edge = 0.5 * c.quantum() * dphi / w
    steps, n_edges = 400, int(0.4 * w / dphi) + 4
    t = np.arange(steps) * DT

    def answer(errors: np.ndarray) -> np.ndarray:
        times = (np.arange(n_edges) * dphi + errors) / w
        j = np.searchsorted(times, t, side="right") - 1
        reading = np.where(j >= 1, dphi / (times[j] - times[np.maximum(j - 1, 0)]), w)
        d = FilteredDerivative(cfg.onset_filter_hz, DT, order=2)
        return cfg.wheel_radius * np.array([d.update(x) for x in reading])

    base = answer(np.zeros(n_edges))
    unit = [answer(np.eye(n_edges)[k] * 1e-7) - base for k in range(n_edges)]
    at = 200 + int(np.argmax(np.sum(np.abs(unit), axis=0)[200:]))
    signs = np.sign([u[at] for u in unit])
    worst = abs(answer(signs * edge)[at] - base[at])
    assert worst <= bound
    assert worst > 0.6 * bound
