"""The discrete filters of the estimator, the detector and the controllers, in one place.

All are analog prototypes discretised with the bilinear transform s = (2/T)(z - 1)/(z + 1),
prewarped so that the characteristic frequency maps exactly (wc = (2/T) tan(pi f_c T)):

* :class:`LowPass`: 1 / (1 + s/wc), exactly -3 dB at f_c (detector magnitude, thesis 5.1.2;
  operating-point trend of the Kalman input; the learned level's command low-pass).
* :class:`SecondOrderLowPass`: two of them in cascade, 1 / (1 + s/wc)^2.
* :class:`FilteredDerivative`: s / (1 + s/wc)^order, order 1 or 2 (acceleration criteria).
* :class:`BiquadBandPass`: eq 4.11, prewarped at the centre with the -3 dB bandwidth exact.

tests/test_filters.py checks each against scipy.signal (bilinear, lfilter, freqz).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

Pole = Literal["ratio", "complement"]


def prewarped(cutoff_hz: float, dt: float) -> float:
    """Analog corner [rad/s] that the bilinear transform maps onto ``cutoff_hz``:
    wc = (2/T) tan(pi f_c T)."""
    return 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)


class LowPass:
    """1 / (1 + s/wc) by the prewarped bilinear transform: y_k = g (x_k + x_{k-1}) + p y_{k-1}
    with g = wc T / (2 + wc T).

    ``pole`` 'ratio' computes p = (2 - wc T) / (2 + wc T), 'complement' p = 1 - 2 g: equal in
    exact arithmetic, they can differ in the last bit, and each caller keeps the rounding its
    recorded runs were made with (the controllers 'ratio', the detector and the Kalman trend
    'complement'). ``initial`` None starts the filter at its first sample (output = input, no
    start-up step); a number starts it at rest at that value.
    """

    def __init__(
        self, cutoff_hz: float, dt: float, initial: float | None = None, pole: Pole = "ratio"
    ) -> None:
        wc = prewarped(cutoff_hz, dt)
        self.gain = wc * dt / (2.0 + wc * dt)
        self.pole = (2.0 - wc * dt) / (2.0 + wc * dt) if pole == "ratio" else 1.0 - 2.0 * self.gain
        self._x1: float | None = initial
        self.value = 0.0 if initial is None else initial

    def update(self, x: float) -> float:
        """Low-passed ``x``."""
        if self._x1 is None:
            self._x1 = x
            self.value = x
            return x
        self.value = self.gain * (x + self._x1) + self.pole * self.value
        self._x1 = x
        return self.value

    def frequency_response(self, f_hz: np.ndarray, dt: float) -> np.ndarray:
        """Complex gain g (1 + z^-1) / (1 - p z^-1) at ``f_hz``."""
        zi = np.exp(-1j * 2 * np.pi * np.asarray(f_hz, dtype=float) * dt)
        return self.gain * (1 + zi) / (1 - self.pole * zi)


class SecondOrderLowPass:
    """1 / (1 + s/wc)^2: two :class:`LowPass` in cascade, both starting at the first sample;
    ``first`` is the first stage's output (1 / (1 + s/wc))."""

    def __init__(self, cutoff_hz: float, dt: float) -> None:
        self._stages = (LowPass(cutoff_hz, dt), LowPass(cutoff_hz, dt))
        self.first = 0.0
        self.value = 0.0

    def update(self, x: float) -> float:
        """Twice low-passed ``x``."""
        self.first = self._stages[0].update(x)
        self.value = self._stages[1].update(self.first)
        return self.value


class FilteredDerivative:
    """s / (1 + s/wc)^order by the prewarped bilinear transform; starts at rest on the first
    sample.

    Order 1 is flat above wc (a component at frequency f reads 2 pi f x amplitude attenuated only
    to wc x amplitude); order 2 adds a low-pass at the same corner, so it falls as wc^2 / (2 pi f)
    above it (a factor f / f_c better at a torsional mode f far above the corner). The pole is
    :class:`LowPass`'s ('ratio'), so LowPass(s x) equals the order-1 derivative of x."""

    def __init__(self, cutoff_hz: float, dt: float, order: int = 1) -> None:
        if order not in (1, 2):
            raise ValueError(f"FilteredDerivative.order = {order!r}: must be 1 or 2")
        wc = prewarped(cutoff_hz, dt)
        self._g = 2.0 * wc / (2.0 + wc * dt)
        self._p = (2.0 - wc * dt) / (2.0 + wc * dt)
        self._g_lp = wc * dt / (2.0 + wc * dt)
        self._order = order
        self.corner = wc
        """Prewarped analog corner wc [rad/s]."""
        self.step_peak = self._g if order == 1 else wc / math.e
        """Largest output for a unit step of the input: g = 2 wc / (2 + wc dt) at once for
        order 1; wc^2 t e^(-wc t), at most wc / e, for order 2."""
        self._x1: float | None = None
        self._d = 0.0
        self.value = 0.0

    def update(self, x: float) -> float:
        """Derivative estimate of ``x``."""
        if self._x1 is None:
            self._x1 = x
        d = self._g * (x - self._x1) + self._p * self._d
        self._x1 = x
        if self._order == 1:
            self.value = d
        else:
            self.value = self._g_lp * (d + self._d) + self._p * self.value
        self._d = d
        return self.value


class BiquadBandPass:
    """Eq 4.11, G beta s / (s^2 + beta s + w0^2), by the bilinear transform prewarped at w0:
    exact centre, gain and -3 dB bandwidth; starts at rest."""

    def __init__(self, f0_hz: float, bandwidth_hz: float, gain: float, dt: float) -> None:
        w0 = 2.0 * math.pi * f0_hz
        t0 = math.tan(w0 * dt / 2.0)
        c = w0 / t0
        # The bilinear map keeps the band-pass's edges geometric in tan(w T / 2); choosing the
        # analog bandwidth as below makes the digital -3 dB bandwidth exactly bandwidth_hz.
        beta = w0 * (1.0 + t0 * t0) / t0 * math.tan(math.pi * bandwidth_hz * dt)
        a0 = c * c + beta * c + w0 * w0
        self.b = np.array([gain * beta * c, 0.0, -gain * beta * c]) / a0
        self.a = np.array([1.0, 2.0 * (w0 * w0 - c * c) / a0, (c * c - beta * c + w0 * w0) / a0])
        self._coefficients = (*self.b.tolist(), *self.a[1:].tolist())
        self._x1 = self._x2 = self._y1 = self._y2 = 0.0

    def update(self, x: float) -> float:
        """Filter one sample (direct form I)."""
        b0, b1, b2, a1, a2 = self._coefficients
        y = b0 * x + b1 * self._x1 + b2 * self._x2 - a1 * self._y1 - a2 * self._y2
        self._x2, self._x1 = self._x1, x
        self._y2, self._y1 = self._y1, y
        return y

    def frequency_response(self, f_hz: np.ndarray, dt: float) -> np.ndarray:
        """Complex gain at ``f_hz``."""
        zi = np.exp(-1j * 2 * np.pi * np.asarray(f_hz, dtype=float) * dt)
        return (self.b[0] + self.b[1] * zi + self.b[2] * zi**2) / (
            self.a[0] + self.a[1] * zi + self.a[2] * zi**2
        )
