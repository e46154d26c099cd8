"""Tests of the comprehensive (lateral/yaw) wheelset functions, thesis sections 3.1 and 6.3."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numba import njit
from scipy.linalg import expm

from traction_plant.comprehensive import (
    ComprehensiveParameters,
    ComprehensiveWheelset,
    combined_creepage,
    comprehensive_contact,
    contact_radii,
    kinematic_wavelength,
    lateral_creepage,
    lateral_yaw_accelerations,
    longitudinal_creepages,
    split_creep_force,
    yaw_natural_frequency,
)
from traction_plant.distributed import DistributedWheelset
from traction_plant.spectrum import dominant_frequency
from traction_plant.track import TrackIrregularity, generate_track
from traction_plant.wheelset import (
    KINEMATICS_COMPREHENSIVE,
    N_KINEMATICS_PARAMS,
    LumpedWheelset,
    TorsionalStateSpace,
)

P = ComprehensiveParameters()
R0 = 0.5
NORMAL = 62.4e3
"""Normal load per wheel, N: (2714 kg + 40 t / 4) g / 2 (docs/PHYSICS_AND_PARAMETERS.md)."""


def _peaked_curve(lam: float) -> float:
    """A creep curve with a peak of 0.4 at lambda = 0.01 (thesis group 1 shape)."""
    return 0.4 * 2.0 * lam * 0.01 / (lam * lam + 1e-4)


def _linear_creep(lam: float) -> float:
    """Linear creep law (Kalker's linear region), 3.1 MN creep coefficient at 62.4 kN."""
    return 50.0 * lam


def _lateral_yaw_jacobian(
    v: float,
    creepage: float,
    mu: Callable[[float], float],
    params: ComprehensiveParameters,
    lateral_sign: float = 1.0,
) -> np.ndarray:
    """Numerical Jacobian of (y, y', psi, psi') about the centred wheelset running at
    longitudinal creepage `creepage` (both wheels, omega = v (1 + creepage) / r0)."""
    omega = v * (1.0 + creepage) / R0

    def f(x: np.ndarray) -> np.ndarray:
        y, yd, psi, psid = x
        lam_l, lam_r, lxl, lxr, ly, _, _ = comprehensive_contact(
            omega, omega, v, v, y, yd, psi, psid, 0.0, 0.0, R0, params.conicity, params.half_gauge
        )
        flx, fly = split_creep_force(mu(lam_l) * NORMAL, lxl, ly)
        frx, fry = split_creep_force(mu(lam_r) * NORMAL, lxr, ly)
        ydd, psidd = lateral_yaw_accelerations(
            flx,
            frx,
            lateral_sign * fly,
            lateral_sign * fry,
            psi,
            params.mass,
            params.yaw_inertia,
            params.yaw_stiffness,
            params.half_gauge,
        )
        return np.array([yd, ydd, psid, psidd])

    h = 1e-7
    J = np.zeros((4, 4))
    for i in range(4):
        dx = np.zeros(4)
        dx[i] = h
        J[:, i] = (f(dx) - f(-dx)) / (2.0 * h)
    return J


def test_centred_wheelset_reduces_to_lumped_creepages() -> None:
    """With y_w = y_t, no yaw and no lateral motion, eqs 3.9-3.10 reduce to the simplified
    (omega r0 - v)/v of section 3.1.4, the combined creepage to |lambda_x|, and the whole
    creep force is longitudinal."""
    v, wl, wr = 2.78, 5.6, 5.9
    lam_l, lam_r, lxl, lxr, ly, rl, rr = comprehensive_contact(
        wl, wr, v, v, 0.003, 0.0, 0.0, 0.0, 0.003, 0.0, R0, 0.2, 0.7175
    )
    assert (rl, rr) == (R0, R0)
    assert lxl == pytest.approx((wl * R0 - v) / v, rel=1e-14)
    assert lxr == pytest.approx((wr * R0 - v) / v, rel=1e-14)
    assert ly == 0.0
    assert (lam_l, lam_r) == (pytest.approx(abs(lxl)), pytest.approx(abs(lxr)))
    assert split_creep_force(1000.0, lxl, ly) == (pytest.approx(math.copysign(1000.0, lxl)), 0.0)


def test_contact_radii_follow_conicity() -> None:
    """Eqs 3.1-3.2: the wheelset displaced left (y > 0) rolls on a larger left radius, the
    difference is 2 gamma (y_w - y_t) and the mean stays r0."""
    rl, rr = contact_radii(R0, 0.2, 0.004)
    assert rl - rr == pytest.approx(2.0 * 0.2 * 0.004, rel=1e-12)
    assert 0.5 * (rl + rr) == pytest.approx(R0, rel=1e-15)
    assert rl > rr


def test_yaw_rate_changes_creepages_in_opposite_directions() -> None:
    """Eqs 3.7-3.8: yawing anticlockwise moves the left wheel back (more creep) and the right
    forward, by +-L_g psi'/v."""
    v = 10.0
    lxl0, lxr0 = longitudinal_creepages(20.0, 20.0, R0, R0, v, v, 0.7175, 0.0)
    lxl, lxr = longitudinal_creepages(20.0, 20.0, R0, R0, v, v, 0.7175, 0.1)
    assert lxl - lxl0 == pytest.approx(0.7175 * 0.1 / v, rel=1e-12)
    assert lxr - lxr0 == pytest.approx(-0.7175 * 0.1 / v, rel=1e-12)


def test_lateral_creepage_eq_3_13_and_3_14() -> None:
    """lambda_y = y'/v - psi, and the track term -y_t'/v of eq 3.13 when it is passed."""
    assert lateral_creepage(0.02, 0.0, 0.001, 10.0) == pytest.approx(0.002 - 0.001)
    assert lateral_creepage(0.02, 0.01, 0.001, 10.0) == pytest.approx(0.001 - 0.001)


def test_force_split_keeps_magnitude_and_opposes_lateral_sliding() -> None:
    """Eqs 3.17-3.21: the components add up to F, F_x has the sign of lambda_x, F_y opposes
    the lateral sliding lambda_y (friction), and zero creepage gives zero force, not NaN."""
    for lx, ly in ((0.01, 0.003), (-0.02, 0.01), (0.0, -0.004), (0.3, -0.001)):
        fx, fy = split_creep_force(5000.0, lx, ly)
        assert math.hypot(fx, fy) == pytest.approx(5000.0, rel=1e-12)
        assert combined_creepage(lx, ly) == pytest.approx(math.hypot(lx, ly), rel=1e-15)
        assert fx * lx >= 0.0
        assert fy * ly <= 0.0
    assert split_creep_force(5000.0, 0.0, 0.0) == (0.0, 0.0)


def test_lateral_yaw_accelerations_eqs_3_22_3_23() -> None:
    """Eq 3.22: yaw torque (F_rx - F_lx) L_g - k_w psi; eq 3.23: sum of lateral forces."""
    ydd, psidd = lateral_yaw_accelerations(
        100.0, 300.0, 50.0, 70.0, 1e-4, 2714.0, 1397.0, 5e6, 0.7175
    )
    assert ydd == pytest.approx(120.0 / 2714.0)
    assert psidd == pytest.approx((200.0 * 0.7175 - 500.0) / 1397.0)


def test_kinematic_oscillation_has_klingel_wavelength() -> None:
    """A free wheelset (k_w = 0) with a rigid axle and linear creep, at low speed where the
    inertial terms (~v^2) are negligible, oscillates with Klingel's wavelength
    2 pi sqrt(r0 L_g / gamma) = 8.415 m. Checks the sign of every lateral/yaw coupling:
    with any one reversed the centring is lost and the mode is not oscillatory."""
    free = ComprehensiveParameters(yaw_stiffness=0.0)
    expected = kinematic_wavelength(R0, free.conicity, free.half_gauge)
    assert expected == pytest.approx(8.415, abs=0.001)
    for v in (1.0, 2.0, 5.0):
        ev = np.linalg.eigvals(_lateral_yaw_jacobian(v, 1e-3, _linear_creep, free))
        slow = ev[np.argmin(np.abs(ev.real))]
        assert abs(slow.imag) > 0.0
        assert 2.0 * math.pi * v / abs(slow.imag) == pytest.approx(expected, rel=0.005)


def test_printed_lateral_force_sign_would_be_unstable() -> None:
    """With the lateral force sign printed in eqs 3.19/3.21 the centred wheelset has a fast
    real unstable pole (negative lateral damping); with the friction sign it has none."""
    ev_printed = np.linalg.eigvals(_lateral_yaw_jacobian(2.78, 1e-3, _linear_creep, P, -1.0))
    ev = np.linalg.eigvals(_lateral_yaw_jacobian(2.78, 1e-3, _linear_creep, P))
    assert ev_printed.real.max() > 100.0
    assert ev.real.max() < 0.0


def test_yaw_frequency_when_adhesion_is_lost_is_9_5_hz() -> None:
    """Table 6.1: sqrt(k_w/I_ws)/2pi = 9.52 Hz. At the peak of the creep curve (zero slope)
    the creep forces give the yaw mode neither stiffness nor damping, so it oscillates at
    9.52 Hz (thesis section 6.3.1 reports 9.5 Hz); in the adhesion region at 10 km/h it is
    heavily damped, and on the falling side it is unstable (the thesis's sustained lateral
    and yaw oscillation)."""
    assert yaw_natural_frequency(P) == pytest.approx(9.5, rel=0.01)
    v = 10.0 / 3.6
    ev_peak = np.linalg.eigvals(_lateral_yaw_jacobian(v, 0.01, _peaked_curve, P))
    f_peak = np.abs(ev_peak.imag).max() / (2.0 * math.pi)
    assert f_peak == pytest.approx(yaw_natural_frequency(P), rel=0.005)
    ev_adhesion = np.linalg.eigvals(_lateral_yaw_jacobian(v, 0.002, _peaked_curve, P))
    assert ev_adhesion.real.max() < 0.0
    assert np.abs(ev_adhesion.imag).max() / (2.0 * math.pi) < 1.0
    ev_slip = np.linalg.eigvals(_lateral_yaw_jacobian(v, 0.05, _peaked_curve, P))
    unstable = ev_slip[ev_slip.real > 0.0]
    assert unstable.size and np.abs(unstable.imag).max() / (2.0 * math.pi) == pytest.approx(
        9.5, rel=0.1
    )


def test_functions_compile_inside_a_numba_kernel() -> None:
    """The hook functions are callable from inside @njit code with plain floats."""

    @njit
    def kernel(y: float) -> float:
        lam_l, lam_r, lxl, _lxr, ly, rl, rr = comprehensive_contact(
            5.6, 5.6, 2.78, 2.78, y, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.2, 0.7175
        )
        fx, fy = split_creep_force(1000.0, lxl, ly)
        ydd, psidd = lateral_yaw_accelerations(fx, fx, fy, fy, 0.0, 2714.0, 1397.0, 5e6, 0.7175)
        return lam_l - lam_r + ydd + psidd + rl - rr

    assert math.isfinite(kernel(0.001))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"mass": 0.0}, "comprehensive.mass"),
        ({"yaw_inertia": -1.0}, "comprehensive.yaw_inertia"),
        ({"yaw_stiffness": float("inf")}, "comprehensive.yaw_stiffness"),
        ({"conicity": 1.5}, "comprehensive.conicity"),
        ({"half_gauge": 0.0}, "comprehensive.half_gauge"),
    ],
)
def test_bad_parameters_raise(kwargs: dict[str, float], name: str) -> None:
    """Bad parameters raise ValueError naming the parameter."""
    with pytest.raises(ValueError, match=name):
        ComprehensiveParameters(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kinematic_wavelength"):
        kinematic_wavelength(0.5, 0.0, 0.7175)


# --------------------------------------------------------------------------------------------
# Behind the plant interface, and in the time domain with a track input (section 6.3)


def test_comprehensive_wheelset_plugs_into_the_kernel_slots() -> None:
    """Flag 1, the documented slot layout, and the torsional part delegated unchanged."""
    torsional = LumpedWheelset.from_frequency(60.0)
    model = ComprehensiveWheelset(
        torsional,
        ComprehensiveParameters(include_track_velocity=True),
        initial_lateral=(0.001, 0.0, 0.0, 0.0),
    )
    assert model.kinematics_flag == KINEMATICS_COMPREHENSIVE
    kp = model.kinematics_params()
    assert kp.shape == (N_KINEMATICS_PARAMS,)
    np.testing.assert_array_equal(kp[:6], [0.2, 0.7175, 2714.0, 1397.0, 5e6, 1.0])
    assert not np.any(kp[6:])
    np.testing.assert_array_equal(model.initial_lateral_state(), [0.001, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(model.state_space().A, torsional.state_space().A)
    assert model.natural_frequency_hz == pytest.approx(60.0)
    assert (model.inertia_left, model.inertia_right, model.wheel_radius) == (62.8, 133.2, 0.5)
    dist = ComprehensiveWheelset(DistributedWheelset(n_torsional_modes=2))
    assert dist.state_space().n_states == 6
    with pytest.raises(ValueError, match="initial_lateral"):
        ComprehensiveWheelset(initial_lateral=(0.0, 0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="torsional"):
        ComprehensiveWheelset(ComprehensiveWheelset())


def _lumped_60hz() -> TorsionalStateSpace:
    """Eq 3.97 (plant I/O convention) with k_s for 60 Hz by eq 3.98, no shaft damping."""
    il, ir = 62.8, 133.2
    k = (2.0 * math.pi * 60.0) ** 2 * il * ir / (il + ir)
    A = np.array(
        [[0, 0, 1, 0], [0, 0, 0, 1], [-k / il, k / il, 0, 0], [k / ir, -k / ir, 0, 0]], float
    )
    B = np.array([[0, 0, 0], [0, 0, 0], [0, 1 / il, 0], [1 / ir, 0, 1 / ir]], float)
    C = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-k, k, 0, 0]], float)
    return TorsionalStateSpace(A, B, C)


def test_sudden_drop_with_track_input_shows_yaw_and_torsional_oscillations() -> None:
    """Thesis Figs 6.20-6.23 (60 Hz wheelset, 10 km/h, sudden change, ORE B176 low track
    input): before the drop the longitudinal creepage disturbance is very small; after it,
    the longitudinal creepage pulsates at the lateral/yaw frequency (thesis: 9.5 Hz;
    sqrt(k_w/I_ws)/2pi = 9.52 Hz, within 5 %) and the shaft torque oscillates at f_n = 60 Hz
    (within 2 %). Simulated with a 50 us fixed step (torsional part exact, creep forces
    held, semi-implicit Euler for the lateral/yaw states: 0.07 of their creep time scale)."""
    dt, t_drop, t_end = 5e-5, 1.5, 2.5
    ss = _lumped_60hz()
    n = ss.n_states
    M = np.zeros((n + 3, n + 3))
    M[:n, :n] = ss.A * dt
    M[:n, n:] = ss.B * dt
    E = expm(M)
    phi, gam = E[:n, :n], E[:n, n:]
    track = generate_track(TrackIrregularity(seed=1))
    v, s = 10.0 / 3.6, 0.0
    x = np.array([0.0, 0.0, v / R0, v / R0])
    lat = np.zeros(4)
    steps = round(t_end / dt)
    out = np.empty((4, steps))
    for k in range(steps):
        tk = k * dt
        y = ss.C @ x
        yt, _ = track.at(s)
        lam_l, lam_r, lxl, lxr, ly, rl, rr = comprehensive_contact(
            y[2], y[3], v, v, lat[0], lat[1], lat[2], lat[3], float(yt), 0.0, R0, 0.2, 0.7175
        )
        peak = 0.4 if tk < t_drop else 0.05
        flx, fly = split_creep_force(peak / 0.4 * _peaked_curve(lam_l) * NORMAL, lxl, ly)
        frx, fry = split_creep_force(peak / 0.4 * _peaked_curve(lam_r) * NORMAL, lxr, ly)
        ydd, psidd = lateral_yaw_accelerations(
            flx, frx, fly, fry, lat[2], P.mass, P.yaw_inertia, P.yaw_stiffness, P.half_gauge
        )
        u = np.array([6000.0 * min(tk / 0.5, 1.0), -flx * rl, -frx * rr])
        out[:, k] = (lxl, y[4], lat[2], float(yt))
        x = phi @ x + gam @ u
        lat[1] += dt * ydd
        lat[3] += dt * psidd
        lat[0] += dt * lat[1]
        lat[2] += dt * lat[3]
        v += dt * (flx + frx) / 12714.0
        s += dt * v
    t = np.arange(steps) * dt
    before = (t > 1.0) & (t < t_drop)
    after = (t > t_drop) & (t < t_end)
    assert np.ptp(out[3]) > 1e-3
    trend = np.polyval(np.polyfit(t[before], out[0, before], 2), t[before])
    assert np.std(out[0, before] - trend) < 1e-3
    assert np.max(out[0, after]) > 0.3
    f_creep = dominant_frequency(t[after], out[0, after], 2.0, 30.0)
    assert f_creep == pytest.approx(yaw_natural_frequency(P), rel=0.05)
    assert dominant_frequency(t[after], out[2, after], 2.0, 30.0) == pytest.approx(f_creep)
    assert dominant_frequency(t[after], out[1, after], 20.0, 200.0) == pytest.approx(60.0, rel=0.02)


def test_comprehensive_model_with_track_runs_in_the_traction_plant() -> None:
    """Through the full TractionPlant with a seeded ORE B176 track: the sample reports y_t at
    the travelled distance; the wheelset follows the track with a lag (creep steering against
    the yaw spring: correlation of y_w with y_t above 0.8 after 1 s), yawing towards the track
    centre (psi (y_w - y_t) < 0 on average); the rolling radii differ by 2 gamma (y_w - y_t)."""
    from traction_plant.params import PlantConfig
    from traction_plant.plant import TractionPlant
    from traction_plant.track import sampled_track

    irr = TrackIrregularity(seed=1)
    profile = generate_track(irr)
    plant = TractionPlant(
        PlantConfig(wheelset=ComprehensiveWheelset(), track=sampled_track(irr, 100.0))
    )
    rows = []
    for _ in range(3000):
        s = plant.step(0.0)
        rows.append(
            (
                s.vehicle_position,
                s.track_irregularity,
                s.lateral_displacement,
                s.yaw_angle,
                s.rolling_radius_left,
                s.rolling_radius_right,
            )
        )
    x = np.array(rows)
    assert np.all(np.isfinite(x))
    yt, _ = profile.at(x[:, 0])
    np.testing.assert_allclose(x[:, 1], yt, atol=1e-9)
    late = slice(1000, None)
    assert np.ptp(x[late, 1]) > 1e-3
    assert np.corrcoef(x[late, 1], x[late, 2])[0, 1] > 0.8
    assert np.mean(x[late, 3] * (x[late, 2] - x[late, 1])) < 0.0
    np.testing.assert_allclose(x[:, 4] - x[:, 5], 2 * 0.2 * (x[:, 2] - x[:, 1]), atol=1e-12)
