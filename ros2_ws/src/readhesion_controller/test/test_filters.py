"""readhesion_controller.filters against scipy.signal: the same analog prototype through
scipy.signal.bilinear (prewarped corner), run with lfilter and evaluated with freqz.

Tolerance: 1e-9 absolute on outputs of order 1 (a few hundred float64 roundings per
sample on 2000 samples stay far below it), 1e-12 on the frequency responses."""

import math

import numpy as np
import pytest
from scipy import signal

from readhesion_controller.filters import (
    BiquadBandPass,
    FilteredDerivative,
    LowPass,
    SecondOrderLowPass,
    prewarped,
)

DT = 1e-3
FS = 1.0 / DT
N = 2000


def _input(seed: int = 3) -> np.ndarray:
    """Seeded white noise plus a ramp and an offset (an offset tests the start-up rule)."""
    rng = np.random.default_rng(seed)
    return 5.0 + 0.002 * np.arange(N) + rng.normal(0.0, 1.0, N)


def _run(f: object, x: np.ndarray) -> np.ndarray:
    return np.array([f.update(float(v)) for v in x])  # type: ignore[attr-defined]


def _digital(num: list[float], den: list[float]) -> tuple[np.ndarray, np.ndarray]:
    b, a = signal.bilinear(num, den, fs=FS)
    return np.atleast_1d(b), np.atleast_1d(a)


@pytest.mark.parametrize("pole", ["ratio", "complement"])
@pytest.mark.parametrize("f_c", [1.0, 2.0, 6.0, 50.0])
def test_low_pass_is_the_prewarped_bilinear_first_order(f_c: float, pole: str) -> None:
    """1 / (1 + s/wc), wc = (2/T) tan(pi f_c T): at rest from 0 it is lfilter of the bilinear
    transform; started at its first sample x0 it is x0 plus that of x - x0 (DC gain 1); its
    gain at f_c is exactly 1/sqrt(2)."""
    wc = prewarped(f_c, DT)
    b, a = _digital([1.0], [1.0 / wc, 1.0])
    x = _input()
    at_rest = _run(LowPass(f_c, DT, initial=0.0, pole=pole), x)  # type: ignore[arg-type]
    assert np.max(np.abs(at_rest - signal.lfilter(b, a, x))) < 1e-9
    started = _run(LowPass(f_c, DT, pole=pole), x)  # type: ignore[arg-type]
    assert np.max(np.abs(started - (x[0] + signal.lfilter(b, a, x - x[0])))) < 1e-9
    lp = LowPass(f_c, DT, pole=pole)  # type: ignore[arg-type]
    _, h = signal.freqz(b, a, worN=[f_c], fs=FS)
    assert abs(lp.frequency_response(np.array([f_c]), DT)[0] - h[0]) < 1e-12
    assert abs(h[0]) == pytest.approx(1.0 / math.sqrt(2.0), abs=1e-12)


def test_second_order_low_pass_is_the_squared_first_order() -> None:
    """1 / (1 + s/wc)^2 at 2 Hz: lfilter of the bilinear (1 + s/wc)^-2, started at x0."""
    f_c = 2.0
    wc = prewarped(f_c, DT)
    b, a = _digital([1.0], [1.0 / wc**2, 2.0 / wc, 1.0])
    x = _input(5)
    lp2 = SecondOrderLowPass(f_c, DT)
    y = _run(lp2, x)
    assert np.max(np.abs(y - (x[0] + signal.lfilter(b, a, x - x[0])))) < 1e-9
    b1, a1 = _digital([1.0], [1.0 / wc, 1.0])
    assert lp2.first == pytest.approx(x[0] + signal.lfilter(b1, a1, x - x[0])[-1], abs=1e-9)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("f_c", [2.0, 5.0])
def test_filtered_derivative_is_the_bilinear_band_limited_s(f_c: float, order: int) -> None:
    """s / (1 + s/wc)^order, starting at rest on its first sample: lfilter of x - x0; a ramp
    of slope 3 /s reads 3 once the filter has settled (20 time constants 1/wc: the start-up
    error e^(-wc t) (1 + wc t)^(order - 1) is then below 1e-6), the step peak is
    the documented g (order 1) or wc / e (order 2, to the 1 ms sampling)."""
    wc = prewarped(f_c, DT)
    den = [1.0 / wc, 1.0] if order == 1 else [1.0 / wc**2, 2.0 / wc, 1.0]
    b, a = _digital([1.0, 0.0], den)
    x = _input(7)
    d = FilteredDerivative(f_c, DT, order)
    assert np.max(np.abs(_run(d, x) - signal.lfilter(b, a, x - x[0]))) < 1e-9
    ramp = 3.0 * DT * np.arange(int(20.0 / wc / DT))
    assert _run(FilteredDerivative(f_c, DT, order), ramp)[-1] == pytest.approx(3.0, rel=1e-6)
    step = _run(FilteredDerivative(f_c, DT, order), np.r_[0.0, np.ones(N)])
    expected = d.step_peak
    assert np.max(step) == pytest.approx(expected, rel=1e-9 if order == 1 else 2e-3)


@pytest.mark.parametrize("f0", [40.0, 60.0, 80.0])
def test_band_pass_is_eq_4_11_with_exact_centre_and_bandwidth(f0: float) -> None:
    """G beta s / (s^2 + beta s + w0^2) through scipy's bilinear with fs = c / 2 (the map
    s = c (z - 1)/(z + 1), c = w0 / tan(w0 T / 2), which sends w0 to itself): same output as
    lfilter; gain G at f0 and 1/sqrt(2) G at the two -3 dB edges, 3 Hz apart (freqz)."""
    gain, bw = 2.0, 3.0
    bp = BiquadBandPass(f0, bw, gain, DT)
    w0 = 2 * math.pi * f0
    t0 = math.tan(w0 * DT / 2.0)
    c = w0 / t0
    beta = w0 * (1.0 + t0 * t0) / t0 * math.tan(math.pi * bw * DT)
    b, a = signal.bilinear([gain * beta, 0.0], [1.0, beta, w0 * w0], fs=c / 2.0)
    x = _input(9)
    assert np.max(np.abs(_run(bp, x) - signal.lfilter(b, a, x))) < 1e-9
    _, h0 = signal.freqz(b, a, worN=[f0], fs=FS)
    assert abs(h0[0]) == pytest.approx(gain, rel=1e-12)
    f = np.linspace(f0 - 3 * bw, f0 + 3 * bw, 20001)
    _, h = signal.freqz(b, a, worN=f, fs=FS)
    inside = f[np.abs(h) >= gain / math.sqrt(2.0)]
    assert inside[-1] - inside[0] == pytest.approx(bw, abs=2 * (f[1] - f[0]))
    assert np.max(np.abs(bp.frequency_response(f, DT) - h)) < 1e-12
