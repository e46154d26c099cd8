"""Kalman torsion estimator (thesis 5.2.2-5.2.3)."""

import math

import numpy as np
import pytest

from readhesion_common.axle import stiffness_for_frequency
from readhesion_controller.kalman import (
    KalmanConfig,
    OperatingPointRemover,
    TorsionKalmanEstimator,
    small_signal_model,
    stationary_gain,
)


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0])
def test_model_has_the_axle_torsional_frequency(f_n: float) -> None:
    """With k1 = k2 = 0 eq 4.25 is the free two-inertia axle: eigenvalues 0 and +-j 2 pi f_n
    (eq 3.98), to solver precision (1e-9 relative)."""
    cfg = KalmanConfig(natural_frequency_hz=f_n, k1=0.0, k2=0.0)
    ev = np.linalg.eigvals(small_signal_model(cfg).A)
    assert np.max(np.abs(ev.imag)) == pytest.approx(2 * math.pi * f_n, rel=1e-9)
    assert np.min(np.abs(ev)) < 1e-6


def test_stiffness_matches_physics_note() -> None:
    """PHYSICS_AND_PARAMETERS.md: about 2.70e6, 6.07e6, 1.08e7 N m/rad for 40, 60, 80 Hz
    (quoted to 3 digits, so 0.5 %)."""
    for f, ks in ((40, 2.70e6), (60, 6.07e6), (80, 1.08e7)):
        assert stiffness_for_frequency(f, 62.8, 133.2) == pytest.approx(ks, rel=5e-3)


@pytest.mark.parametrize("f_n", [40.0, 60.0, 80.0])
def test_stationary_gain_is_limit_of_filterpy_gain(f_n: float) -> None:
    """The time-varying filter's gain converges to the Riccati gain. The error contracts by
    about the squared closed-loop pole modulus (0.984^2) per step, so after 4000 steps it is far
    below the 1e-8 relative tolerance, which only leaves room for the DARE solver's rounding."""
    est = TorsionKalmanEstimator(KalmanConfig(natural_frequency_hz=f_n, variant="filterpy"))
    for _ in range(4000):
        est.update(0.0)
    np.testing.assert_allclose(est.current_gain, est.gain, rtol=1e-8, atol=0)


def test_both_variants_agree_after_convergence() -> None:
    """Once the gains have converged the two variants are the same linear filter: a torsional
    input gives the same torque estimate to 1e-6 of its amplitude."""
    st = TorsionKalmanEstimator(KalmanConfig())
    fp = TorsionKalmanEstimator(KalmanConfig(variant="filterpy"))
    t = np.arange(6000) * 1e-3
    y = 0.01 * np.sin(2 * np.pi * 60 * t) * (t > 3.0)
    a = np.array([st.update(float(v)).torsional_torque for v in y])
    b = np.array([fp.update(float(v)).torsional_torque for v in y])
    assert np.max(np.abs(a[3000:] - b[3000:])) < 1e-6 * np.max(np.abs(a))


def test_estimate_converges_to_true_torsion_of_the_model() -> None:
    """Fed the noiseless output of its own model (a free torsional oscillation, no operating
    point), the observer error decays like the slowest Riccati closed-loop pole (|0.9839| per
    ms, ~16/s): after 1 s the torque error is below 1e-5 of the 1000 N m initial twist torque.
    The trend removal is disabled by a 1e-3 Hz corner (its own decay then is negligible)."""
    cfg = KalmanConfig(trend_cutoff_hz=1e-3, trend_method="highpass1")
    m = small_signal_model(cfg)
    K, _ = stationary_gain(m)
    slow = np.max(np.abs(np.linalg.eigvals((np.eye(3) - K @ m.C) @ m.Ad)))
    assert slow < 0.99
    est = TorsionKalmanEstimator(cfg)
    x = np.array([0.0, 0.0, 1000.0 / m.stiffness])
    est.update(0.0)  # trend initialised at 0 rad/s: the measurement is all small signal
    for _ in range(1000):
        x = m.Ad @ x
        e = est.update(float(x[0]))
    assert abs(e.torsional_torque - m.stiffness * x[2]) < 1e-2


def test_operating_point_ramp_rejection() -> None:
    """A constant-acceleration ramp (2 rad/s^2): s^2/(s+a)^2 leaves no steady output; the
    first-order s/(s+a) leaves rate/a (exact in the bilinear discretisation up to O((aT)^2))."""
    a = 2 * math.pi * 6.0
    hp2, hp1 = OperatingPointRemover(6.0, 1e-3, 2), OperatingPointRemover(6.0, 1e-3, 1)
    for k in range(3000):
        w = 5.0 + 2.0 * k * 1e-3
        y2, y1 = hp2.update(w), hp1.update(w)
    assert abs(y2) < 1e-9
    assert y1 == pytest.approx(2.0 / a, rel=1e-3)


def test_trend_passes_the_torsional_frequency() -> None:
    """The f_n / 10 rule: the 2nd-order high-pass gain at f_n is 1/(1 + 0.1^2) = 0.990 (analog),
    within 0.5 %."""
    hp = OperatingPointRemover(6.0, 1e-3, 2)
    assert abs(hp.frequency_response(np.array([60.0]), 1e-3)[0]) == pytest.approx(0.990, rel=5e-3)


def test_non_finite_sample_is_skipped_and_output_finite() -> None:
    """A NaN speed sample runs the prediction only: every output field stays finite."""
    est = TorsionKalmanEstimator(KalmanConfig())
    est.update(5.0)
    e = est.update(float("nan"))
    assert not e.measurement_used
    assert all(math.isfinite(x) for x in (e.torsional_torque, e.innovation, e.small_signal_speed))


def test_torque_input_drives_the_model() -> None:
    """The optional dT_m input (zero by default, thesis 5.2.4) enters through B = [1/I_r, 0, 0]:
    one step of 100 N m with a zero measurement moves d_omega_r by (1 - K1) B_d1 * 100."""
    est = TorsionKalmanEstimator(KalmanConfig())
    est.update(0.0)
    e = est.update(0.0, torque_variation=100.0)
    expected = (1 - est.gain[0, 0]) * est.model.Bd[0, 0] * 100.0
    assert e.d_omega_r == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"inertia_left": -1.0}, "kalman.inertia_left"),
        ({"q": 0.0}, "kalman.q"),
        ({"variant": "ekf"}, "kalman.variant"),
        ({"natural_frequency_hz": None}, "kalman.natural_frequency_hz"),
        ({"shaft_stiffness": 1e6}, "kalman.shaft_stiffness"),
        ({"dt": float("nan")}, "kalman.dt"),
    ],
)
def test_bad_parameters_raise_one_line(kwargs: dict, field: str) -> None:
    """Each bad parameter raises a one-line ValueError naming it."""
    with pytest.raises(ValueError, match=field) as ei:
        KalmanConfig(**kwargs)
    assert "\n" not in str(ei.value)
