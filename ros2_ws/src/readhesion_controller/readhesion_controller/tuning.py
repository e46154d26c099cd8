"""Tuning rules: every stage's parameters from f_n and the sensor configuration.

No per-scenario numbers: a run states its axle (f_n), its speed sensor and, for the baselines,
the vehicle data; these functions derive the rest. The reasoning is in each docstring and in
docs/readhesion_controller.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from . import _validate as v
from .controllers import (
    DEFAULT_EQUIVALENT_MASS,
    DEFAULT_GEAR_RATIO,
    DEFAULT_WHEEL_RADIUS,
    RATED_MOTOR_TORQUE,
    CreepSpeedConfig,
    DisturbanceObserverConfig,
    ReadhesionConfig,
)
from .detector import DetectorConfig, VibrationDetector
from .kalman import KalmanConfig, TorsionKalmanEstimator
from .peak_seeking import PeakSeekingConfig

THESIS_IDEAL_THRESHOLD = 10.0
"""Thesis 6.1.2: 10 N m on the Kalman magnitude with an ideal speed sensor (5-10 N m, 6.1.1)."""
THRESHOLD_SAFETY_FACTOR = 2.0
"""Threshold = 2 x the largest no-slip magnitude of a 4 s calibration run: the flag must stay
down through the noise envelope's peaks (its std is about half its mean for a 3 Hz band and a
1 Hz low-pass). 2 gave no false alarm in 8 s of S10 with margin; 1.5 gave two."""


def trend_cutoff_hz(natural_frequency_hz: float) -> float:
    """Operating-point high-pass corner f_n / 10: the 2nd-order high-pass then passes f_n with
    |H| > 0.99 and < 12 deg of phase, while the vehicle's acceleration (ramp) and the slip's
    speed rise (time scale 0.1-1 s) are removed."""
    v.positive("natural_frequency_hz", natural_frequency_hz, "Hz")
    return natural_frequency_hz / 10.0


def kalman_config(natural_frequency_hz: float, **overrides: object) -> KalmanConfig:
    """Thesis Kalman settings (Q 1e6, R 1e-6, k1 = k2 = 2e3, 1 ms) for the axle f_n."""
    cfg = KalmanConfig(
        natural_frequency_hz=natural_frequency_hz,
        trend_cutoff_hz=trend_cutoff_hz(natural_frequency_hz),
    )
    return replace(cfg, **overrides) if overrides else cfg  # type: ignore[arg-type]


def detector_config(
    natural_frequency_hz: float, threshold: float = THESIS_IDEAL_THRESHOLD, **overrides: object
) -> DetectorConfig:
    """Band-pass at f_n, 3 Hz, 1 Hz low-pass (thesis 5.1.2) with the given threshold."""
    cfg = DetectorConfig(natural_frequency_hz=natural_frequency_hz, threshold=threshold)
    return replace(cfg, **overrides) if overrides else cfg  # type: ignore[arg-type]


def noise_magnitude_white(
    detector: DetectorConfig, noise_std: float, kalman: KalmanConfig | None = None
) -> float:
    """Mean magnitude produced by white input noise of ``noise_std`` per sample.

    The chain up to the rectifier is linear, so its output is Gaussian with variance
    noise_std^2 * sum(h^2) (h the impulse response of [high-pass, Kalman,] band-pass); the
    rectified mean of a zero-mean Gaussian is sqrt(2/pi) sigma, which the low-pass keeps.
    With ``kalman`` the noise is on the measured speed [rad/s], else on the detector input.
    """
    v.non_negative("noise_std", noise_std)
    n = int(20.0 / detector.dt)
    det = VibrationDetector(detector)
    est = TorsionKalmanEstimator(kalman) if kalman is not None else None
    h = np.empty(n)
    if est is not None:
        est.update(0.0)  # initialise the operating-point trend at 0
    for k in range(n):
        x = 1.0 if k == 0 else 0.0
        if est is not None:
            x = est.update(x).torsional_torque
        h[k] = det.bandpass.update(x)
    return float(math.sqrt(2.0 / math.pi) * noise_std * math.sqrt(float(np.sum(h * h))))


def calibrate_threshold(
    detector: DetectorConfig,
    samples: Sequence[float] | np.ndarray,
    kalman: KalmanConfig | None = None,
    settle_s: float = 1.0,
    safety_factor: float = THRESHOLD_SAFETY_FACTOR,
    floor: float = THESIS_IDEAL_THRESHOLD,
    fresh: Sequence[bool] | np.ndarray | None = None,
) -> float:
    """Threshold = max(floor, safety_factor x max no-slip magnitude) for this sensor.

    ``samples`` is what the sensor produces on a slip-free run (the measured wheel speed for the
    Kalman route with ``kalman`` given, else the detector input itself), e.g. from
    :func:`encoder_calibration_speed`, with its ``fresh`` flags (new edge in the sample) for the
    Kalman filter. The first ``settle_s`` (filter start-up) is ignored. With
    an ideal sensor the result is the thesis's 10 N m floor; an encoder raises it (thesis 6.2:
    'a higher threshold value is needed').
    """
    v.positive("safety_factor", safety_factor)
    est = TorsionKalmanEstimator(kalman) if kalman is not None else None
    det = VibrationDetector(replace(detector, threshold=1e300))
    skip = int(settle_s / detector.dt)
    peak = 0.0
    fr = np.ones(len(samples), dtype=bool) if fresh is None else np.asarray(fresh, dtype=bool)
    for k, y in enumerate(np.asarray(samples, dtype=float)):
        if est is not None:
            x = est.update(float(y), fresh=bool(fr[k])).torsional_torque
        else:
            x = float(y)
        m = det.update(x).magnitude
        if k >= skip:
            peak = max(peak, m)
    return max(floor, safety_factor * peak)


def encoder_calibration_speed(
    speed_of_sensor: Callable[[float, float], tuple[float, bool]],
    initial_speed_mps: float,
    acceleration_mps2: float = 0.5,
    duration_s: float = 4.0,
    dt: float = 1e-3,
    wheel_radius: float = DEFAULT_WHEEL_RADIUS,
) -> tuple[np.ndarray, np.ndarray]:
    """Measured speed (and fresh flags) of a slip-free, constantly accelerating wheel, through
    the real sensor.

    ``speed_of_sensor(t, wheel_angle) -> (measured omega, fresh)`` wraps the encoder and speed
    calculator of the run (so the calibration sees exactly its pulses/rev, mounting, method and
    clock). 0.5 m/s^2 is about half the vehicle's maximum acceleration, the order of the thesis's
    pre-slip phase; the threshold is then set from the quantisation noise alone.
    """
    v.positive("initial_speed_mps", initial_speed_mps, "m/s")
    n = int(duration_s / dt)
    out = np.empty(n)
    fresh = np.empty(n, dtype=bool)
    for k in range(n):
        t = (k + 1) * dt
        theta = (initial_speed_mps * t + 0.5 * acceleration_mps2 * t * t) / wheel_radius
        out[k], fresh[k] = speed_of_sensor(t, theta)
    return out, fresh


def speed_quantum(
    method: int,
    counts_per_wheel_rev: float = 100.0,
    counter_clock_s: float = 1e-5,
    count_window_s: float = 5e-3,
    noise_rms_rad_s: float = 0.0,
) -> tuple[float, float]:
    """Largest step of a measured wheel speed that is no speed change, as (constant [rad/s],
    coefficient of omega^2 [s]) for ReadhesionConfig.speed_quantum_rad_s / _per_speed2_s.

    Count angle dphi = 2 pi / counts_per_wheel_rev. Method 3 (pulse timing, eq 4.33): an
    interval t = dphi / omega read with the clock T_c is off by up to T_c, so the speed steps by
    omega^2 T_c / dphi (one pulse per measurement, the largest quantum; at 100 km/h, 100
    pulses/rev, 10 us: 0.49 rad/s). Methods 1 and 2 (counting over a window t_w, eq 4.32):
    one count more or less, dphi / t_w. Method 0: the seeded white noise, whose largest
    sample-to-sample step over an 8 s run is about 6 sigma (4.4 x the sqrt(2) sigma of a
    difference)."""
    if method not in (0, 1, 2, 3):
        raise ValueError(f"method = {method!r}: must be 0, 1, 2 or 3")
    v.non_negative("noise_rms_rad_s", noise_rms_rad_s, "rad/s")
    if method == 0:
        return 6.0 * noise_rms_rad_s, 0.0
    v.positive("counts_per_wheel_rev", counts_per_wheel_rev)
    dphi = 2.0 * math.pi / counts_per_wheel_rev
    if method == 3:
        v.positive("counter_clock_s", counter_clock_s, "s")
        return 0.0, counter_clock_s / dphi
    v.positive("count_window_s", count_window_s, "s")
    return dphi / count_window_s, 0.0


def speed_error_terms(
    counts_per_wheel_rev: float, pitch_error_rms_rad: float = 0.0, jitter_rms_s: float = 0.0
) -> tuple[float, float]:
    """The encoder faults' share of the measured speed's quantum, as (coefficient of omega [1],
    coefficient of omega^2 [s]), added to :func:`speed_quantum`'s terms. Pulse timing reads
    omega = dphi / t over one count angle: a pitch error e_k displaces each edge, so an
    interval's angle is off by e_k - e_{k-1}, within 6 sigma_p (3 sigma each), a relative
    speed error 6 sigma_p / dphi; jitter moves each edge time, within 6 sigma_j per interval,
    the clock's omega^2 T_c / dphi with T_c -> 6 sigma_j."""
    v.positive("counts_per_wheel_rev", counts_per_wheel_rev)
    v.non_negative("pitch_error_rms_rad", pitch_error_rms_rad, "rad")
    v.non_negative("jitter_rms_s", jitter_rms_s, "s")
    dphi = 2.0 * math.pi / counts_per_wheel_rev
    return 6.0 * pitch_error_rms_rad / dphi, 6.0 * jitter_rms_s / dphi


def readhesion_gains(
    threshold: float,
    rated_torque: float = RATED_MOTOR_TORQUE,
    cut_time_s: float = 0.1,
    proportional_ratio: float = 20.0,
    reference_magnitude: float = THESIS_IDEAL_THRESHOLD,
    restore_logic: str = "probe",
    gear_ratio: float = DEFAULT_GEAR_RATIO,
    wheel_radius: float = DEFAULT_WHEEL_RADIUS,
    equivalent_mass: float = DEFAULT_EQUIVALENT_MASS,
    onset_guard: bool = True,
    speed_quantum: tuple[float, float] = (0.0, 0.0),
    inertia_total: float = 133.2 + 62.8,
) -> ReadhesionConfig:
    """PI gains of eq 6.1 from the slip's vibration scale and the rated torque.

    The gains act on the magnitude a slip produces, which is a property of the axle and the
    contact, not of the sensor: thesis 6.2 keeps the PI of 6.1 with the encoder and explains its
    faster recovery by 'the higher value of the estimation output ... which results in a higher
    output of the PI controller'. So the scale is m_ref = min(threshold, reference_magnitude),
    the ideal-sensor threshold of 6.1.2 (10 N m) unless the detector's own threshold is lower.
    Integral: with the magnitude at 2 m_ref the integral alone removes the rated torque in
    ``cut_time_s`` = 0.1 s (a quarter of the ~0.4 s the thesis's wheel needs to reach 70 %
    creepage): ki = T_rated / (2 m_ref cut_time). Proportional: the rated torque at
    ``proportional_ratio`` x m_ref, kp = T_rated / (20 m_ref).

    (Until this rule the scale was the calibrated threshold itself; with the encoder's 157 N m
    the cut at detection took 0.2 s and S2 peaked at 0.92 creepage, 0.77 with this rule.)

    Hold and restore (``restore_logic``): 'thesis' is the thesis's one-rate scheme (hold 0.5 s
    after the flag falls, restore at 0.2 T_rated/s). 'probe' (default): the reducing
    phase ends when the magnitude has halved from its episode peak (a flag held up by
    noise-level magnitude no longer latches the cut: S2 at 200 pulses/rev kept 0 N m to the
    end), hold 0.2 s, a re-slip guard on the measured wheel acceleration (2 x the vehicle's
    largest acceleration n T_rated / (r m_eq), as the creep-speed baseline) armed only while a
    reduction is held or restored, and a two-rate restore: T_rated/s up to 0.9 x the command of
    the last re-slip (all the way before the first re-slip, the guard stopping an overshoot),
    0.2 T_rated/s above it.

    ``onset_guard`` (default, 'probe' only; a HYBRID with the conventional acceleration
    criterion of thesis 1.4.1): the same 2 a_max limit also detects a slip's onset before any
    vibration detection, on a second-order 2 Hz differentiator (the first-order one passes the
    torsional mode at f_n with gain ~ w_c: 3.6 m/s^2 at 100 km/h, S8), and cuts the whole demand
    at once. Why: measured S2 (core loop), the vibration flag rises 0.278 s after the drop at
    0.765 creepage, the creepage growing at 2.4-2.8 /s (r n (T_dem - T_adh) / (J v) = 3.2 /s
    with 3.5 kN m excess at the wheels, J = 196 kg m^2, v = 2.78 m/s); the PI already takes the
    command to 0 within 2 ms and the motor torque follows within 5 ms, so the peak (0.773) comes
    6 ms after the detection: no post-detection gain or initial cut can lower it below the
    creepage at the detection. The onset criterion fires 0.054 s after the drop (0.13
    creepage); the whole demand is cut because the excess torque is unknown and is the whole
    demand in the worst case. Margin: the wheel's filtered acceleration while adhering is
    0.85-0.94 m/s^2 in S1-S10 (the vehicle's own a_max plus noise), half the limit.

    ``speed_quantum`` (:func:`speed_quantum` of the run's speed sensor) sets the re-slip guard's
    noise floor: the first-order differentiator answers a step q of the measured speed with
    g q at once (g = 2 w_c / (2 + w_c dt), ~w_c), r g q = 3.1 m/s^2 at 100 km/h with the
    100 pulses/rev encoder (measured S8: 2.7-3.1 m/s^2 peaks while the wheel adheres, above the
    1.89 m/s^2 limit, so the guard re-triggered through every restore and also ended its cut
    on noise while the wheel still accelerated). Where that floor exceeds the margin a_max
    between the limit and the adhering vehicle's largest acceleration, the guard reads the
    second-order differentiator instead (with these sensors: above 30.8 rad/s, 55 km/h; at
    10 km/h the floor is 0.03 m/s^2 and nothing changes).

    Learned level ('probe'): at an onset or guard trigger the restore knee's level is
    at most the torque the contact carried then, LP(T_m) - J a / (r n) from the rigid wheelset
    (``inertia_total``, the gear ratio): measured S7, the command at the onset trigger (873 N m)
    was 1.4 x the 624 N m the poor contact carries, so the fast restore re-slipped.
    """
    v.one_of("restore_logic", restore_logic, ("thesis", "probe"))
    v.positive("threshold", threshold)
    v.positive("rated_torque", rated_torque, "N m")
    v.positive("cut_time_s", cut_time_s, "s")
    v.positive("proportional_ratio", proportional_ratio)
    v.positive("reference_magnitude", reference_magnitude)
    scale = min(threshold, reference_magnitude)
    cfg = ReadhesionConfig(
        kp=rated_torque / (proportional_ratio * scale),
        ki=rated_torque / (2.0 * scale * cut_time_s),
        restore_rate=0.2 * rated_torque,
    )
    if restore_logic == "thesis":
        return cfg
    v.positive("gear_ratio", gear_ratio)
    v.positive("wheel_radius", wheel_radius, "m")
    v.positive("equivalent_mass", equivalent_mass, "kg")
    v.positive("inertia_total", inertia_total, "kg m^2")
    a_max = gear_ratio * rated_torque / (wheel_radius * equivalent_mass)
    return replace(
        cfg,
        release_peak_fraction=0.5,
        hold_time_s=0.2,
        restore_fast_rate=rated_torque,
        restore_knee_fraction=0.9,
        guard_accel_limit=2.0 * a_max,
        guard_cut_rate=2.0 * rated_torque,
        wheel_radius=wheel_radius,
        onset_accel_limit=2.0 * a_max if onset_guard else 0.0,
        speed_quantum_rad_s=speed_quantum[0],
        speed_quantum_per_speed2_s=speed_quantum[1],
        learned_level_from_balance=True,
        gear_ratio=gear_ratio,
        inertia_total=inertia_total,
    )


def creep_speed_config(
    reference_speed_noise_mps: float = 0.0,
    rated_torque: float = RATED_MOTOR_TORQUE,
    gear_ratio: float = DEFAULT_GEAR_RATIO,
    wheel_radius: float = DEFAULT_WHEEL_RADIUS,
    equivalent_mass: float = DEFAULT_EQUIVALENT_MASS,
    encoder_pulse_rate_hz: float | None = None,
    speed_quantum: tuple[float, float] = (0.0, 0.0),
    reference_quantum: tuple[float, float] = (0.0, 0.0),
) -> CreepSpeedConfig:
    """Creep-speed baseline from the sensors and the vehicle.

    Slip threshold: 0.5 km/h (0.14 m/s, inside the 0.1-2 km/h of thesis 1.4.1) or 4 x the
    creep-speed measurement noise (wheel and trailer encoders), whichever is larger.
    Acceleration limit: 2 x the largest vehicle acceleration n T_rated / (r m_eq).
    Differentiator bandwidth: 5 Hz, or a twentieth of the encoder pulse rate if that is lower
    (the derivative of a pulse-timed speed is a train of impulses at the pulse rate).

    ``speed_quantum`` / ``reference_quantum`` (:func:`speed_quantum` of the wheel's and
    the trailer axle's sensors, as the thesis controller's re-slip guard): the threshold is at
    least r (q_w(omega) + q_t(omega_t)), the largest error of the difference of the two
    quantised speeds, and the acceleration criterion reads a second-order differentiator where
    the first-order one's answer to a quantum step, r g q(omega), exceeds a_max. Pulse timing
    with 100 pulses/rev and 10 us: q = omega^2 T_c / dphi, 0.49 rad/s each at 100 km/h, floor
    0.49 m/s (1.8 km/h) and r g q = 7.6 m/s^2 at 5 Hz (measured S8 while adhering: creep speed
    error -0.247..+0.244 m/s against the 0.14 m/s threshold, acceleration 7.5 m/s^2 against the
    1.89 m/s^2 limit: 197 false alarms, the controller cut almost all torque). At 10 km/h the
    floor is 0.005 m/s and r g q 0.08 m/s^2: nothing changes there.
    """
    v.non_negative("reference_speed_noise_mps", reference_speed_noise_mps, "m/s")
    a_max = gear_ratio * rated_torque / (wheel_radius * equivalent_mass)
    f_acc = 5.0 if encoder_pulse_rate_hz is None else min(5.0, encoder_pulse_rate_hz / 20.0)
    return CreepSpeedConfig(
        wheel_radius=wheel_radius,
        creep_on_mps=max(0.5 / 3.6, 4.0 * reference_speed_noise_mps),
        accel_limit=2.0 * a_max,
        accel_filter_hz=f_acc,
        pattern_rate=2.0 * rated_torque,
        restore_rate=0.2 * rated_torque,
        speed_quantum_rad_s=speed_quantum[0],
        speed_quantum_per_speed2_s=speed_quantum[1],
        reference_quantum_rad_s=reference_quantum[0],
        reference_quantum_per_speed2_s=reference_quantum[1],
    )


def disturbance_observer_config(
    natural_frequency_hz: float,
    rated_torque: float = RATED_MOTOR_TORQUE,
    gear_ratio: float = DEFAULT_GEAR_RATIO,
    wheel_radius: float = DEFAULT_WHEEL_RADIUS,
    equivalent_mass: float = DEFAULT_EQUIVALENT_MASS,
    inertia_total: float = 133.2 + 62.8,
) -> DisturbanceObserverConfig:
    """Observer bandwidth f_n / 10 (the rigid-axle observer must not see the torsional mode) with
    a second-order Q-filter (smooths the steps of a pulse-timed speed); force-rate threshold a
    third of the full wheel torque per second, counted only while the wheel accelerates faster
    than the vehicle can (a_max = n T_rated / (r m_eq)); acceleration limit 2 a_max as the
    creep-speed baseline. Re-adhesion: the reduction ends when the observed
    acceleration has risen 0.1 a_max above its deepest point (the wheel is back on the stable
    branch), not at the start of the deceleration, where the wheel is still on the falling
    branch and the contact's negative damping grows the torsional mode (S2: 13.7 kN m shaft
    torque before, 2.96 kN m after; docs/readhesion_controller.md)."""
    v.positive("natural_frequency_hz", natural_frequency_hz, "Hz")
    a_max = gear_ratio * rated_torque / (wheel_radius * equivalent_mass)
    return DisturbanceObserverConfig(
        gear_ratio=gear_ratio,
        wheel_radius=wheel_radius,
        inertia_total=inertia_total,
        observer_bandwidth_hz=natural_frequency_hz / 10.0,
        force_rate_threshold=gear_ratio * rated_torque / 3.0,
        peak_accel=a_max,
        observer_order=2,
        accel_limit=2.0 * a_max,
        restore_rate=0.2 * rated_torque,
        release_logic="trough",
        trough_margin=0.1 * a_max,
    )


def peak_seeking_config(
    natural_frequency_hz: float,
    rated_torque: float = RATED_MOTOR_TORQUE,
    gear_ratio: float = DEFAULT_GEAR_RATIO,
    wheel_radius: float = DEFAULT_WHEEL_RADIUS,
    equivalent_mass: float = DEFAULT_EQUIVALENT_MASS,
    inertia_total: float = 133.2 + 62.8,
    speed_quantum: tuple[float, float] = (0.0, 0.0),
    speed_error: tuple[float, float] = (0.0, 0.0),
    count_angle_rad: float = 0.0,
) -> PeakSeekingConfig:
    """Peak-seeking controller from f_n, the speed sensor and the vehicle.

    Observer f_n / 10 (second-order Q, as the disturbance observer); sudden-slip criterion
    2 a_max on a 5 Hz differentiator (second order where the first-order one's answer to a
    quantum step exceeds a_max, as the thesis guard, and after a detection a_max / 2; at full
    demand its limit carries the speed sensor's edge-error bound, PeakSeekingController.
    onset_limit); cut ramped over
    1 / (4 f_n); creep test's drift 0.05 a_max on the relative acceleration; hold 3 % under
    the learned peak; probe from 3 % of the peak per second, doubling every 0.25 s without
    creep, capped at the rated torque per second."""
    v.positive("natural_frequency_hz", natural_frequency_hz, "Hz")
    a_max = gear_ratio * rated_torque / (wheel_radius * equivalent_mass)
    return PeakSeekingConfig(
        gear_ratio=gear_ratio,
        wheel_radius=wheel_radius,
        inertia_total=inertia_total,
        equivalent_mass=equivalent_mass,
        rated_torque=rated_torque,
        observer_bandwidth_hz=natural_frequency_hz / 10.0,
        onset_accel_limit=2.0 * a_max,
        cut_ramp_s=0.25 / natural_frequency_hz,
        speed_quantum_rad_s=speed_quantum[0],
        speed_error_fraction=speed_error[0],
        speed_quantum_per_speed2_s=speed_quantum[1] + speed_error[1],
        creep_drift=0.05 * a_max,
        probe_rate_max=rated_torque,
        count_angle_rad=count_angle_rad,
    )
