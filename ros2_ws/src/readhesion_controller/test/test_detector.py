"""Vibration detector (thesis 5.1.1-5.1.2)."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from readhesion_controller.detector import (
    DetectorConfig,
    HysteresisFlag,
    TorqueSensor,
    TorqueSensorConfig,
    VibrationDetector,
)
from readhesion_controller.filters import BiquadBandPass

DT = 1e-3


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0])
def test_bandpass_unit_gain_at_fn_and_3db_points(f_n: float) -> None:
    """Eq 4.11 with H0 = 1, beta = 3 Hz: |H(f_n)| = 1 (prewarped bilinear, exact to rounding)
    and the -3 dB points at f_n -+ 1.5 Hz within 5 % of 1.5 Hz (the analog edges are
    geometric about f_n, offsets 1.5 -+ 1.5^2 / (2 f_n), at most 1.9 % off at 40 Hz)."""
    bp = BiquadBandPass(f_n, 3.0, 1.0, DT)

    def g(f: float) -> float:
        return float(abs(bp.frequency_response(np.array([f]), DT)[0]))

    assert g(f_n) == pytest.approx(1.0, abs=1e-9)
    lo = brentq(lambda f: g(f) - 2**-0.5, f_n - 10, f_n)
    hi = brentq(lambda f: g(f) - 2**-0.5, f_n, f_n + 10)
    assert f_n - lo == pytest.approx(1.5, rel=0.05)
    assert hi - f_n == pytest.approx(1.5, rel=0.05)


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0])
def test_bandpass_time_domain_gain(f_n: float) -> None:
    """Cross-check by simulation: after 3 s (30 envelope time constants 2/beta) a unit sine at
    f_n comes out with amplitude 1 within 0.2 % (sampling of the peak at 1 kHz)."""
    bp = BiquadBandPass(f_n, 3.0, 1.0, DT)
    t = np.arange(4000) * DT
    y = np.array([bp.update(float(x)) for x in np.sin(2 * np.pi * f_n * t)])
    amp = math.sqrt(2.0 * np.mean(y[3000:] ** 2))
    assert amp == pytest.approx(1.0, rel=2e-3)


def _expected_detection_time(amplitude: float, threshold: float, bw_hz: float, lp_hz: float):
    """Envelope of a resonant 2nd-order band-pass driven at f_n: A (1 - exp(-t/tb)),
    tb = 2 / beta; rectified mean (2/pi) x envelope; then the first-order low-pass (tl):
    m(t) = (2A/pi) [1 - (tl e^{-t/tl} - tb e^{-t/tb}) / (tl - tb)]. Solve m(t) = threshold."""
    tb = 2.0 / (2 * math.pi * bw_hz)
    tl = 1.0 / (2 * math.pi * lp_hz)

    def m(t: float) -> float:
        return (2 * amplitude / math.pi) * (
            1 - (tl * math.exp(-t / tl) - tb * math.exp(-t / tb)) / (tl - tb)
        )

    return brentq(lambda t: m(t) - threshold, 1e-6, 10.0)


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0])
def test_sine_burst_at_fn_detected_in_derived_time(f_n: float) -> None:
    """A 50 N m burst at f_n (steady magnitude (2/pi) 50 = 31.8 N m) lifts the magnitude over
    the 10 N m threshold at the time derived from the two lags (~0.115 s). Tolerance 10 % + 5 ms:
    the envelope is exactly first order only for an infinitely narrow band, and the rectifier
    ripple at 2 f_n (about 1 % after the low-pass) shifts the crossing a little."""
    A, thr, t0 = 50.0, 10.0, 0.5
    det = VibrationDetector(DetectorConfig(natural_frequency_hz=f_n, threshold=thr))
    t_expect = _expected_detection_time(A, thr, 3.0, 1.0)
    t_hit = None
    for k in range(3000):
        t = k * DT
        x = A * math.sin(2 * math.pi * f_n * (t - t0)) if t >= t0 else 0.0
        r = det.update(x)
        if r.slip and t_hit is None:
            t_hit = t - t0
    assert t_hit is not None
    assert t_hit == pytest.approx(t_expect, rel=0.10, abs=5e-3)
    assert 0.08 < t_expect < 0.16


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0])
@pytest.mark.parametrize("ratio", [0.25, 3.0])
@pytest.mark.parametrize("method", ["bandpass", "fft"])
def test_offband_burst_not_detected(f_n: float, ratio: float, method: str) -> None:
    """The same 50 N m burst at f_n/4 or 3 f_n: the band-pass gain there is 0.010-0.027, so the
    steady magnitude is under 1 N m; the onset transient rings at f_n with an amplitude of the
    same order. The flag must stay down (threshold 10 N m) for 3 s, and the magnitude stay
    below a quarter of the threshold. The FFT route (Hann window) leaks even less."""
    A = 50.0
    det = VibrationDetector(DetectorConfig(natural_frequency_hz=f_n, threshold=10.0, method=method))
    peak = 0.0
    for k in range(3500):
        t = k * DT
        x = A * math.sin(2 * math.pi * ratio * f_n * (t - 0.5)) if t >= 0.5 else 0.0
        r = det.update(x)
        assert not r.slip
        peak = max(peak, r.magnitude)
    assert peak < 2.5


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0, 57.3])
def test_fft_magnitude_matches_bandpass_convention(f_n: float) -> None:
    """Running FFT (0.2 s window, every 0.05 s): a steady sine of amplitude A reads (2/pi) A,
    the band-pass route's steady value, within 1 % (Hann window, single-bin DFT at exactly f_n,
    so 57.3 Hz works off the 5 Hz bin grid too); a DC offset and a ramp are removed first."""
    A = 40.0
    det = VibrationDetector(DetectorConfig(natural_frequency_hz=f_n, method="fft"))
    out = []
    for k in range(1000):
        t = k * DT
        out.append(det.update(2000.0 + 500.0 * t + A * math.sin(2 * math.pi * f_n * t)).magnitude)
    out_a = np.array(out)
    assert out_a[198] == 0.0  # no full window yet
    assert out_a[-1] == pytest.approx(2 * A / math.pi, rel=0.01)
    # held between updates: changes only when the sample count is a multiple of 50
    changes = np.flatnonzero(np.diff(out_a[300:]) != 0) + 301
    assert np.all((changes + 1) % 50 == 0)


def test_hysteresis_flag() -> None:
    """Rises strictly above the threshold, falls strictly below release_ratio x threshold."""
    f = HysteresisFlag(10.0, 0.5)
    seq = [9.0, 10.5, 7.0, 5.1, 4.9, 9.9, 10.1]
    assert [f.update(x) for x in seq] == [False, True, True, True, False, False, True]


def test_torque_sensor_seeded() -> None:
    """Same seed, same samples; the noise has the configured std (20 N m, 2 % on 1e4 samples,
    ~3 sigma of the std estimator)."""
    a = TorqueSensor(TorqueSensorConfig(noise_std=20.0, seed=3))
    b = TorqueSensor(TorqueSensorConfig(noise_std=20.0, seed=3))
    xa = np.array([a.measure(100.0) for _ in range(10000)])
    xb = np.array([b.measure(100.0) for _ in range(10000)])
    assert np.array_equal(xa, xb)
    assert np.std(xa) == pytest.approx(20.0, rel=0.02)


def test_non_finite_input_gives_finite_output() -> None:
    """NaN/inf samples count as zero; the magnitude stays finite."""
    det = VibrationDetector(DetectorConfig())
    for x in (1.0, float("nan"), float("inf"), -float("inf")):
        assert math.isfinite(det.update(x).magnitude)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"natural_frequency_hz": 600.0}, "detector.natural_frequency_hz"),
        ({"bandwidth_hz": 0.0}, "detector.bandwidth_hz"),
        ({"method": "wavelet"}, "detector.method"),
        ({"input": "current"}, "detector.input"),
        ({"threshold": -1.0}, "detector.threshold"),
        ({"release_ratio": 1.5}, "detector.release_ratio"),
    ],
)
def test_bad_parameters_raise_one_line(kwargs: dict, field: str) -> None:
    """Each bad parameter raises a one-line ValueError naming it."""
    with pytest.raises(ValueError, match=field) as ei:
        DetectorConfig(**kwargs)
    assert "\n" not in str(ei.value)
