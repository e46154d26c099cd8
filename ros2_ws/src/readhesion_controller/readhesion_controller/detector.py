"""Torsional vibration detector (thesis 5.1.1-5.1.2, 5.2.5, appendix A 3.2-3.3).

Filter-combination route (Fig 5.3): a second-order band-pass (eq 4.11)
H(s) = H0 beta s / (s^2 + beta s + w0^2) centred on f_n with a 3 Hz bandwidth, a full-wave
rectifier and a 1 Hz first-order low-pass. Both filters are discretised with the bilinear
transform prewarped at their characteristic frequency, so the band-pass gain at f_n is exactly
H0 (and its digital -3 dB bandwidth exactly 3 Hz) and the low-pass is exactly -3 dB at its cutoff.

The magnitude is the thesis's quantity: the low-passed rectified signal, which for a steady sine
of amplitude A is (2/pi) A. The running-FFT route (0.2 s window every 0.05 s, section 5.1.1)
reports the same quantity ((2/pi) times the DFT amplitude at f_n) so one threshold serves both.

The slip flag with its hysteresis lives here (the ROS VibrationStatus carries magnitude,
threshold, flag and method): it rises when magnitude > threshold and falls when
magnitude < release_ratio * threshold.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from readhesion_common.flat import check_fields, spec

from . import _validate as v
from .filters import BiquadBandPass, LowPass

DetectorInput = Literal["kalman", "torque_sensor", "speed_difference"]


@dataclass(frozen=True)
class DetectorConfig:
    """Parameters of :class:`VibrationDetector`. Units of threshold follow the input:
    N m for 'kalman' and 'torque_sensor', rad/s for 'speed_difference'."""

    natural_frequency_hz: float = spec(60.0, "Hz")
    """Band-pass centre / FFT bin f_n [Hz]: the axle's first torsional frequency."""
    bandwidth_hz: float = spec(3.0, "Hz")
    """Band-pass -3 dB bandwidth beta / 2 pi [Hz] (thesis 5.1.2)."""
    gain: float = spec(1.0, "", 0.0, low_open=True)
    """Band-pass peak gain H0 (thesis)."""
    lowpass_cutoff_hz: float = spec(1.0, "Hz")
    """Magnitude low-pass cutoff [Hz] (thesis 5.1.2)."""
    method: Literal["bandpass", "fft"] = "bandpass"
    """'bandpass': band-pass at f_n then magnitude low-pass (5.1.2); 'fft': running FFT bin
    at f_n (5.1.1)."""
    input: DetectorInput = "kalman"
    """What the detector is fed; informational here (the caller routes the signal)."""
    dt: float = spec(1.0e-3, "s", 1e-5, 1e-2)
    """Sampling period [s]."""
    fft_window_s: float = spec(0.2, "s")
    """Running FFT window [s] (thesis 5.1.1)."""
    fft_update_s: float = spec(0.05, "s")
    """Running FFT update period [s] (thesis 5.1.1)."""
    threshold: float = spec(10.0, "", 0.0, low_open=True)
    """Slip threshold on the magnitude; 10 N m is the thesis's ideal-sensor value (6.1.2). Use
    :func:`readhesion_controller.tuning.detector_threshold` for other sensors."""
    release_ratio: float = spec(0.5, "", 0.0, 1.0, low_open=True)
    """The flag falls when magnitude < release_ratio * threshold (hysteresis; the thesis only
    says 'hysteresis'. 0.5 keeps the flag from chattering on the ~+-50 % envelope ripple of
    narrow-band noise)."""

    def __post_init__(self) -> None:
        check_fields(self, "detector.")
        nyq = 0.5 / self.dt
        v.in_range(
            "detector.natural_frequency_hz",
            self.natural_frequency_hz,
            0.0,
            0.9 * nyq,
            "Hz",
            lo_open=True,
        )
        v.in_range(
            "detector.bandwidth_hz",
            self.bandwidth_hz,
            0.0,
            self.natural_frequency_hz,
            "Hz",
            lo_open=True,
        )
        v.in_range(
            "detector.lowpass_cutoff_hz",
            self.lowpass_cutoff_hz,
            0.0,
            0.5 * self.natural_frequency_hz,
            "Hz",
            lo_open=True,
        )
        v.one_of("detector.method", self.method, ("bandpass", "fft"))
        v.one_of("detector.input", self.input, ("kalman", "torque_sensor", "speed_difference"))
        v.in_range(
            "detector.fft_window_s", self.fft_window_s, 4.0 / self.natural_frequency_hz, 10.0, "s"
        )
        v.in_range("detector.fft_update_s", self.fft_update_s, self.dt, self.fft_window_s, "s")


@dataclass(slots=True)
class VibrationResult:
    """One detector output (fields mirror readhesion_msgs/VibrationStatus). A slots
    dataclass, cheaper to build every step than a frozen one; treat as read-only."""

    magnitude: float
    threshold: float
    slip: bool
    method: str
    input_source: str
    bandpassed: float
    """Band-pass output this step (0 for the FFT method)."""


class RunningFFT:
    """Amplitude at f_n over a sliding window, recomputed every ``update`` samples (5.1.1).

    Each frame removes the window's mean and linear trend (the torque carries a large, slowly
    varying operating point), applies a Hann window and evaluates the DFT at exactly f_n (a
    single-bin transform, so f_n need not fall on a bin). Output is held between frames and is 0
    until the first full window.
    """

    def __init__(self, f0_hz: float, window_s: float, update_s: float, dt: float) -> None:
        self.n = max(8, round(window_s / dt))
        self.m = max(1, round(update_s / dt))
        k = np.arange(self.n)
        self._w = np.hanning(self.n)
        self._kernel = self._w * np.exp(-1j * 2 * np.pi * f0_hz * dt * k)
        self._norm = 2.0 / float(np.sum(self._w))
        tc = k - k.mean()
        self._tc = tc / float(np.dot(tc, tc))
        self._buf: deque[float] = deque(maxlen=self.n)
        self._count = 0
        self._amp = 0.0

    def update(self, x: float) -> float:
        """Push one sample; return the held amplitude."""
        self._buf.append(x)
        self._count += 1
        if len(self._buf) == self.n and self._count % self.m == 0:
            s = np.fromiter(self._buf, dtype=float, count=self.n)
            s = s - s.mean()
            s = s - np.dot(self._tc, s) * (np.arange(self.n) - (self.n - 1) / 2.0)
            self._amp = float(abs(np.dot(self._kernel, s)) * self._norm)
        return self._amp


class HysteresisFlag:
    """Rises above ``threshold``, falls below ``release_ratio * threshold``."""

    def __init__(self, threshold: float, release_ratio: float) -> None:
        self.on_level = threshold
        self.off_level = threshold * release_ratio
        self.state = False

    def update(self, x: float) -> bool:
        """Update with a magnitude sample."""
        if self.state:
            if x < self.off_level:
                self.state = False
        elif x > self.on_level:
            self.state = True
        return self.state


class VibrationDetector:
    """Magnitude of the f_n component of its input, and the slip flag (Figs 5.3, 6.1)."""

    def __init__(self, cfg: DetectorConfig) -> None:
        self.cfg = cfg
        self.bandpass = BiquadBandPass(cfg.natural_frequency_hz, cfg.bandwidth_hz, cfg.gain, cfg.dt)
        self.lowpass = LowPass(cfg.lowpass_cutoff_hz, cfg.dt, initial=0.0, pole="complement")
        self.fft = RunningFFT(cfg.natural_frequency_hz, cfg.fft_window_s, cfg.fft_update_s, cfg.dt)
        self.flag = HysteresisFlag(cfg.threshold, cfg.release_ratio)
        self._bandpass_method = cfg.method == "bandpass"

    def update(self, x: float) -> VibrationResult:
        """Process one sample of the selected input (non-finite samples count as 0)."""
        x = float(x) if math.isfinite(x) else 0.0
        bp = 0.0
        if self._bandpass_method:
            bp = self.bandpass.update(x)
            mag = self.lowpass.update(abs(bp))
        else:
            mag = (2.0 / math.pi) * self.fft.update(x)
        if not math.isfinite(mag):
            mag = 0.0
        cfg = self.cfg
        return VibrationResult(mag, cfg.threshold, self.flag.update(mag), cfg.method, cfg.input, bp)


@dataclass(frozen=True)
class TorqueSensorConfig:
    """Shaft torque sensor for the 'torque_sensor' detector input (thesis 5.1, appendix C 4.1)."""

    noise_std: float = spec(20.0, "N m", 0.0)
    """White noise std [N m] per 1 ms sample. Assumed: about 1 % of the ~2 kN m the axle carries
    at the 1500 N m motor demand (a SAW or strain-gauge torque sensor, thesis 5.1)."""
    resolution: float = spec(0.0, "N m", 0.0)
    """Quantisation step [N m], 0 for none."""
    seed: int = spec(0, "", 0)
    """Seed of the sensor noise."""

    def __post_init__(self) -> None:
        check_fields(self, "torque_sensor.")


class TorqueSensor:
    """True shaft torque plus seeded Gaussian noise and optional quantisation."""

    def __init__(self, cfg: TorqueSensorConfig) -> None:
        self.cfg = cfg
        self._rng = np.random.default_rng(cfg.seed)

    def measure(self, true_torque: float) -> float:
        """One noisy sample [N m]."""
        y = float(true_torque) + self.cfg.noise_std * float(self._rng.standard_normal())
        if self.cfg.resolution > 0:
            y = self.cfg.resolution * round(y / self.cfg.resolution)
        return y if math.isfinite(y) else 0.0
