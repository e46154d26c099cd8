"""Wheel-speed calculation from encoder pulses (thesis section 5.3.1, eqs 4.32-4.33, Fig 5.42).

Method 1: pulses counted over a fixed period t_v, omega = N_p (2 pi / n_ps) / t_v (eq 4.32),
updated every t_v and held in between (Fig 5.37-5.38).
Method 2: the same over a moving window of M samples of t_v0 = one call (Fig 5.39-5.40).
Method 3: pulse-width timing with the counter clock, omega = (2 pi / n_ps) / (N_c T_c)
(eq 4.33, Fig 5.41), extended (Fig 5.42) to K pulses: the smallest K <=
max_pulses_per_measurement whose span reaches min_measurement_time_s. "Both edges at low
speed" is EncoderConfig.count_both_edges (2 n_ps counts/rev).
Method 0: the ideal sensor (truth, optionally with seeded white noise).

No edge for longer than the last pulse interval: method 3 bounds the speed by
count_angle / time_since_last_edge (the wheel has moved less than one count since the last
edge), so it decays as 1/t towards zero ('inverse_time'), or holds it ('hold'). After
timeout_s without an edge every method outputs omega = 0 with valid = False. Speeds are at
the wheel axle whatever the mounting; a single-channel sensor gives |omega|.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from encoder_emulator.encoder import EncoderConfig, EncoderStep
from readhesion_common.flat import check_fields, spec

Decay = Literal["inverse_time", "hold"]


@dataclass(frozen=True)
class SpeedConfig:
    """Speed-calculation parameters (thesis section 5.3.1)."""

    method: int = spec(3, "", 0, 3)
    """0 ideal, 1 fixed-period count (eq 4.32), 2 moving window, 3 pulse width (eq 4.33).
    3 is the thesis's choice for the rest of its study."""
    period_s: float = spec(0.005, "s", 1e-4, 1.0)
    """Method 1 counting period t_v (thesis 5 ms, Fig 5.38)."""
    window_steps: int = spec(5, "steps", 1, 10_000)
    """Method 2 window M in calls of t_v0 = 1 ms (thesis M = 5, Fig 5.40)."""
    counter_clock_s: float | None = None
    """Method 3 clock T_c; None = the encoder's counter_clock_s (the capture happens there).
    If given it must equal the encoder's."""
    max_pulses_per_measurement: int = spec(1, "", 1, 1000)
    """Method 3 pulses per measurement, upper limit. 1 = eq 4.33 as in Fig 5.41; > 1 enables
    the multi-pulse extension of Fig 5.42 at high speed."""
    min_measurement_time_s: float = spec(1e-3, "s", 0.0, 1.0)
    """Method 3 with K > 1: use as few pulses as give a span >= this (one 1 ms sample keeps
    the extra lag below half a sample while the clock error falls to T_c / 1 ms)."""
    low_pass_cutoff_hz: float = spec(0.0, "Hz", 0.0, 1e5)
    """First-order low-pass on the output (section 5.3.2, value not given); 0 = off."""
    timeout_s: float = spec(0.1, "s", 1e-3, 100.0)
    """No edge for this long: omega = 0, valid = False. 0.1 s makes the lowest valid speed
    one count per 0.1 s: 0.63 rad/s (1.1 km/h on a 0.5 m wheel) with 100 pulses/rev."""
    decay: Decay = "inverse_time"
    """Method 3 between edges: 'inverse_time' bounds |omega| by count angle / time since the
    last edge; 'hold' keeps the last value until the timeout."""
    noise_rms_rad_s: float = spec(0.0, "rad/s", 0.0)
    """Method 0: white noise RMS added to the true speed."""
    seed: int = spec(0, "", 0)
    """Method 0 noise seed."""

    def __post_init__(self) -> None:
        check_fields(self, "speed.")
        tc = self.counter_clock_s
        if tc is not None and not (math.isfinite(tc) and 1e-9 <= tc <= 1e-3):
            raise ValueError(f"speed.counter_clock_s = {tc!r} s: must be None or in [1e-9, 1e-3]")
        if self.decay not in ("inverse_time", "hold"):
            raise ValueError(f"speed.decay = {self.decay!r}: must be 'inverse_time' or 'hold'")


@dataclass(slots=True)
class SpeedMeasurement:
    """Measured wheel (axle) speed at time t [s]; omega [rad/s] is 0 whenever not valid.
    (Plain slots dataclass: a frozen one costs ~1 us per sample to build; treat as read-only.)"""

    t: float
    omega: float
    valid: bool
    method: int
    time_since_last_edge_s: float


class SpeedSensor(Protocol):
    """What the ROS node calls every 1 ms."""

    def update(self, t: float, step: EncoderStep) -> SpeedMeasurement: ...


class IdealSpeedSensor:
    """Method 0: passes the true axle speed through, plus optional seeded white noise."""

    def __init__(self, noise_rms_rad_s: float = 0.0, seed: int = 0) -> None:
        SpeedConfig(method=0, noise_rms_rad_s=noise_rms_rad_s, seed=seed)
        self._sigma = noise_rms_rad_s
        self._rng = np.random.default_rng(seed)

    def measure(self, t: float, omega: float) -> SpeedMeasurement:
        """Ideal measurement of ``omega`` [rad/s] at time t."""
        if not math.isfinite(omega):
            raise ValueError(f"ideal speed: omega = {omega!r}: must be finite")
        w = omega + self._rng.normal(0.0, self._sigma) if self._sigma > 0.0 else omega
        return SpeedMeasurement(t, w, True, 0, 0.0)

    def update(self, t: float, step: EncoderStep) -> SpeedMeasurement:
        """Same interface as SpeedCalculator; uses ``step.true_omega_wheel``."""
        return self.measure(t, step.true_omega_wheel)


class SpeedCalculator:
    """Speed from encoder pulses, called once per 1 ms sample (section 5.3.1)."""

    def __init__(
        self, speed_config: SpeedConfig | None = None, encoder_config: EncoderConfig | None = None
    ) -> None:
        sc = speed_config if speed_config is not None else SpeedConfig()
        ec = encoder_config if encoder_config is not None else EncoderConfig()
        if sc.counter_clock_s is not None and sc.counter_clock_s != ec.counter_clock_s:
            raise ValueError(
                f"speed.counter_clock_s = {sc.counter_clock_s!r} s: must be None or equal "
                f"encoder.counter_clock_s = {ec.counter_clock_s!r} s"
            )
        self.speed_config = sc
        self.encoder_config = ec
        self._method = sc.method
        self._q = ec.wheel_angle_per_count_rad
        self._tc = ec.counter_clock_s
        self._signed = ec.quadrature
        self._ideal = IdealSpeedSensor(sc.noise_rms_rad_s, sc.seed) if sc.method == 0 else None
        self._t_start: float | None = None
        self._last_edge_t: float | None = None
        self._t_ref = 0.0
        self._c_ref = 0
        self._held = 0.0
        self._have = False
        self._m1_started = False
        self._win: deque[tuple[float, int]] = deque(maxlen=sc.window_steps + 1)
        self._hist: deque[tuple[int, int]] = deque(maxlen=sc.max_pulses_per_measurement + 1)
        self._kmax = sc.max_pulses_per_measurement
        self._min_ticks = sc.min_measurement_time_s / ec.counter_clock_s
        self._m3 = 0.0
        self._fc = sc.low_pass_cutoff_hz
        self._lp: float | None = None
        self._t_prev = 0.0
        self._inverse_time = sc.decay == "inverse_time"
        self._timeout = sc.timeout_s

    def _method3(self, step: EncoderStep) -> None:
        """Eq 4.33 over the last K edges (Fig 5.42). The position of an edge event in counts is
        the count after it (forward) or after it + 1 (backward crossing of the same place), so
        K pulses spanning a reversal give the net displacement."""
        n_new = step.new_edges
        if n_new:
            take = min(n_new, self._kmax + 1)
            ticks = step.edge_ticks[n_new - take :].tolist()
            dirs = step.edge_directions[n_new - take :].tolist()
            c = step.count
            newest: list[tuple[int, int]] = []
            for tk, d in zip(reversed(ticks), reversed(dirs), strict=True):
                newest.append((tk, c if (d > 0 or not self._signed) else c + 1))
                c -= d
            self._hist.extend(reversed(newest))
            h = self._hist
            if len(h) >= 2:
                last_tick, last_pos = h[-1]
                k = 0
                span = 0
                pos = last_pos
                for k in range(1, len(h)):
                    tk, pos = h[-1 - k]
                    span = last_tick - tk
                    if span >= self._min_ticks or k >= self._kmax:
                        break
                n_c = max(span, 1)
                self._m3 = (last_pos - pos) * self._q / (n_c * self._tc)
                self._have = True

    def update(self, t: float, step: EncoderStep) -> SpeedMeasurement:
        """Speed at sample time t [s] after the encoder step ending at t (section 5.3.1)."""
        if not math.isfinite(t):
            raise ValueError(f"speed update: t = {t!r}: must be finite")
        if self._ideal is not None:
            return self._ideal.update(t, step)
        if self._t_start is None:
            self._t_start = t
            self._t_prev = t
        if step.new_edges:
            self._last_edge_t = float(step.edge_times[-1])
        tau = t - (self._last_edge_t if self._last_edge_t is not None else self._t_start)
        if tau < 0.0:
            tau = 0.0
        m = self._method
        valid = False
        omega = 0.0
        if m == 1:
            if not self._m1_started:
                self._m1_started = True
                self._t_ref, self._c_ref = t, step.count
            elif t - self._t_ref >= self.speed_config.period_s - 1e-9:
                self._held = (step.count - self._c_ref) * self._q / (t - self._t_ref)
                self._t_ref, self._c_ref = t, step.count
                self._have = True
            omega, valid = self._held, self._have
        elif m == 2:
            w = self._win
            w.append((t, step.count))
            if len(w) >= 2 and w[-1][0] > w[0][0]:
                omega = (w[-1][1] - w[0][1]) * self._q / (w[-1][0] - w[0][0])
                valid = len(w) == w.maxlen
        else:
            if step.new_edges:
                self._method3(step)
            if self._have:
                omega, valid = self._m3, True
                if self._inverse_time and tau > 2.0 * self._tc:
                    bound = self._q / (tau - self._tc)
                    if abs(omega) > bound:
                        omega = math.copysign(bound, omega)
        if tau > self._timeout or self._last_edge_t is None:
            omega, valid = 0.0, False
        if self._fc > 0.0:
            if not valid:
                self._lp = None
            elif self._lp is None:
                self._lp = omega
            else:
                a = 1.0 - math.exp(-2.0 * math.pi * self._fc * max(t - self._t_prev, 0.0))
                self._lp += a * (omega - self._lp)
                omega = self._lp
        self._t_prev = t
        return SpeedMeasurement(t, omega, valid, m, tau)


def make_speed_sensor(
    speed_config: SpeedConfig | None = None, encoder_config: EncoderConfig | None = None
) -> SpeedSensor:
    """The sensor for a config: IdealSpeedSensor for method 0, else a SpeedCalculator."""
    sc = speed_config if speed_config is not None else SpeedConfig()
    if sc.method == 0:
        return IdealSpeedSensor(sc.noise_rms_rad_s, sc.seed)
    return SpeedCalculator(sc, encoder_config)


__all__ = [
    "Decay",
    "IdealSpeedSensor",
    "SpeedCalculator",
    "SpeedConfig",
    "SpeedMeasurement",
    "SpeedSensor",
    "make_speed_sensor",
]
