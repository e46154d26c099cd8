"""Eq 3.98: shaft stiffness <-> torsional natural frequency of two inertias."""

import math

import numpy as np
import pytest

from readhesion_common.axle import frequency_for_stiffness, stiffness_for_frequency


@pytest.mark.parametrize("f_n", [40.0, 58.6, 60.0, 80.0])
def test_stiffness_rings_at_f_n(f_n: float) -> None:
    """The free two-inertia axle [[0, 0, -k/I_r], [0, 0, k/I_l], [1, -1, 0]] (states w_r, w_l,
    twist) with k from eq 3.98 has eigenvalues +-j 2 pi f_n (to 1e-9); the inverse returns f_n."""
    il, ir = 62.8, 133.2
    k = stiffness_for_frequency(f_n, il, ir)
    a = np.array([[0.0, 0.0, -k / ir], [0.0, 0.0, k / il], [1.0, -1.0, 0.0]])
    w = np.max(np.abs(np.linalg.eigvals(a).imag))
    assert w == pytest.approx(2.0 * math.pi * f_n, rel=1e-9)
    assert frequency_for_stiffness(k, il, ir) == pytest.approx(f_n, rel=1e-12)


def test_bad_input_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match=r"natural_frequency_hz = 0.0 Hz: must be finite and > 0"):
        stiffness_for_frequency(0.0, 62.8, 133.2)
    with pytest.raises(ValueError, match=r"shaft_stiffness = nan"):
        frequency_for_stiffness(math.nan, 62.8, 133.2)
