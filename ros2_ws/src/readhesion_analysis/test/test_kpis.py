"""KPIS.md figures on synthetic series whose answers are known by construction."""

import math

import numpy as np
import pytest

from readhesion_analysis.kpis import (
    check_invariants,
    compute_kpis,
    demand_force,
    demand_limited_utilisation,
    event_time_adhesion_drop,
    event_time_poor_start,
    ideal_speed_gain,
    recovery_time,
    rotating_share,
)

DT = 1e-3


def _series(n: int = 8000) -> dict[str, np.ndarray]:
    """8 s at 1 kHz, v = 3 m/s, a triangular slip bump of peak 0.5 creepage on [4, 4.6] s,
    lambda* = 0.1, the flag up on [4.2, 4.8] s plus one spurious pulse at 6.0 s."""
    t = np.arange(n) * DT
    lam = np.full(n, 0.05)
    bump = (t >= 4.0) & (t <= 4.6)
    lam[bump] = 0.05 + 0.45 * (1 - np.abs(t[bump] - 4.3) / 0.3)
    v = np.full(n, 3.0)
    slip = ((t >= 4.2) & (t < 4.8)) | ((t >= 6.0) & (t < 6.01))
    F = np.full(n, 2000.0)
    return {
        "t": t,
        "creepage_left": lam,
        "creepage_right": lam.copy(),
        "creepage_at_peak_left": np.full(n, 0.1),
        "creepage_at_peak_right": np.full(n, 0.1),
        "vehicle_speed": v,
        "surface_speed_left": v * (1 + lam),
        "surface_speed_right": v * (1 + lam),
        "creep_force_left": F,
        "creep_force_right": F.copy(),
        "normal_load_left": np.full(n, 62000.0),
        "normal_load_right": np.full(n, 62000.0),
        "adhesion_max_left": np.where(t < 4.0, 0.4, 0.04),
        "adhesion_max_right": np.where(t < 4.0, 0.4, 0.04),
        "shaft_torque": np.where(bump, 800.0 * np.sin(2 * np.pi * 60 * t), 100.0),
        "slip": slip,
        "command": np.full(n, 1000.0),
        "driver_demand": np.full(n, 1500.0),
    }


def test_figures_of_a_constructed_run() -> None:
    """Latency 0.2 s (flag edge at 4.2); peak creepage 0.5; peak slip velocity 0.5 x 3 m/s;
    recovery when lambda < 0.12 for good: the bump is above 0.12 until
    4.3 + 0.3 (1 - 0.07/0.45) = 4.5533 s; utilisation 4000 / (0.04 x 124000) = 0.806;
    slip energy = sum F x slip velocity: 2 x 2000 x 3 x integral of (lam) over [4, 8] s with
    lam = 0.05 off the bump plus the bump area; peak torsional torque 800 N m (a 60 Hz sine
    sampled at 1 kHz peaks between 800 cos(pi 60 dt) and 800); the pulse at 6 s is a false
    alarm; no command violation."""
    s = _series()
    k = compute_kpis(s, t_event=4.0)
    assert k["detection_latency_s"] == pytest.approx(0.2, abs=DT)
    assert k["peak_creepage"] == pytest.approx(0.5, abs=1e-3)
    assert k["peak_slip_velocity_mps"] == pytest.approx(1.5, abs=3e-3)
    assert k["recovery_time_s"] == pytest.approx(0.5533, abs=2 * DT)
    assert k["adhesion_utilisation"] == pytest.approx(4000 / (0.04 * 124000), rel=1e-9)
    t = s["t"]
    w = t >= 4.0
    lam_int = np.trapezoid(s["creepage_left"][w], t[w])
    assert k["slip_energy_J"] == pytest.approx(2 * 2000 * 3 * lam_int, rel=1e-6)
    assert 800.0 * math.cos(math.pi * 60 * DT) <= k["peak_torsional_torque_Nm"] <= 800.0
    assert k["false_alarms"] == 1
    assert k["torque_cmd_violations"] == 0
    assert k["traction_loss_vs_ideal"] is None


def test_demand_limited_utilisation_where_the_adhesion_limits() -> None:
    """On the constructed run the demand's force n T_dem / r = 4 x 1500 / 0.5 = 12 kN is above
    the poor contact's 0.04 x 124 kN = 4.96 kN, so the bound is the adhesion and the figure is
    KPIS.md's utilisation, 4000 / 4960."""
    k = compute_kpis(_series(), t_event=4.0, wheel_radius=0.5, gear_ratio=4.0)
    assert k["demand_limited_utilisation"] == pytest.approx(4000 / (0.04 * 124000), rel=1e-9)
    assert k["demand_limited_utilisation"] == pytest.approx(k["adhesion_utilisation"], rel=1e-12)


def test_demand_limited_utilisation_where_the_demand_limits() -> None:
    """Good adhesion after the event (mu 0.4: 49.6 kN available) and a force of 0.9 of what the
    demand puts through the gearing: 1500 N m x 4 / 0.5 m = 12 kN, F = 10.8 kN in all. KPIS.md's
    utilisation is 10.8 / 49.6 = 0.218 (it cannot reach 1 while obeying the driver); the
    demand-limited one is 0.9. Without the gear ratio it is None."""
    s = _series()
    s["adhesion_max_left"] = np.full_like(s["t"], 0.4)
    s["adhesion_max_right"] = np.full_like(s["t"], 0.4)
    s["creep_force_left"] = np.full_like(s["t"], 0.45 * 12000.0)
    s["creep_force_right"] = np.full_like(s["t"], 0.45 * 12000.0)
    k = compute_kpis(s, t_event=4.0, wheel_radius=0.5, gear_ratio=4.0)
    assert k["adhesion_utilisation"] == pytest.approx(10800 / (0.4 * 124000), rel=1e-9)
    assert k["demand_limited_utilisation"] == pytest.approx(0.9, rel=1e-9)
    assert compute_kpis(s, t_event=4.0, wheel_radius=0.5)["demand_limited_utilisation"] is None


def test_demand_limited_utilisation_switches_bound_and_skips_no_demand() -> None:
    """Half the samples demand-limited (bound 12 kN, F 6 kN: 0.5), half adhesion-limited
    (bound 4.96 kN, F 4.96 kN: 1), mean 0.75; samples without demand have no bound and are left
    out, so adding them changes nothing."""
    n = 10
    cap = np.where(np.arange(n) < 5, 0.4, 0.04) * 124000.0
    fd = demand_force(np.full(n, 1500.0), 4.0, 0.5)
    force = np.where(np.arange(n) < 5, 6000.0, 4960.0)
    assert demand_limited_utilisation(force, cap, fd) == pytest.approx(0.75)
    f2 = np.concatenate((force, [100.0, 100.0]))
    c2 = np.concatenate((cap, [cap[0], cap[0]]))
    d2 = np.concatenate((fd, demand_force(np.array([0.0, -10.0]), 4.0, 0.5)))
    assert demand_limited_utilisation(f2, c2, d2) == pytest.approx(0.75)
    assert demand_limited_utilisation(force, cap, np.zeros(n)) is None


def test_rolling_wheel_under_full_demand_scores_one() -> None:
    """A wheel rolling with the vehicle (no creep change) under the full demand T on good
    adhesion: m dv/dt = F, J dw/dt = n T - r F, r dw/dt = dv/dt, so F = n T / (r (1 + J /
    (m r^2))). With J = 196 kg m^2, m = 12714 kg, r = 0.5 m, n = 4, T = 1500 N m: F = 12 kN /
    1.0617 = 11.30 kN. Against the demand at the gearing alone (12 kN) that is 0.9419, below a
    0.95 target however perfect the controller; with the rotating share in the bound it is 1."""
    j, m, r, n, torque = 196.0, 12714.0, 0.5, 4.0, 1500.0
    share = 1.0 + j / (m * r * r)
    s = _series()
    f = n * torque / (r * share)
    s["adhesion_max_left"] = np.full_like(s["t"], 0.4)
    s["adhesion_max_right"] = np.full_like(s["t"], 0.4)
    s["creep_force_left"] = np.full_like(s["t"], 0.5 * f)
    s["creep_force_right"] = np.full_like(s["t"], 0.5 * f)
    plain = compute_kpis(s, 4.0, wheel_radius=r, gear_ratio=n)["demand_limited_utilisation"]
    assert plain == pytest.approx(1.0 / share, rel=1e-9)
    assert plain == pytest.approx(0.9419, abs=1e-4)
    k = compute_kpis(s, 4.0, wheel_radius=r, gear_ratio=n, rotating_share=share)
    assert k["demand_limited_utilisation"] == pytest.approx(1.0, rel=1e-9)


def test_violations_counted() -> None:
    """Three bad samples: one above the demand, one NaN, one inf."""
    s = _series()
    s["command"] = s["command"].copy()
    s["command"][[10, 20, 30]] = [1500.1, math.nan, math.inf]
    assert compute_kpis(s, 4.0)["torque_cmd_violations"] == 3


def test_no_detection_and_no_recovery_give_null() -> None:
    """A flag that never rises and a creepage that never returns: latency, recovery and
    utilisation are None (JSON null), never NaN."""
    s = _series()
    s["slip"] = np.zeros_like(s["slip"])
    s["creepage_left"] = np.where(s["t"] >= 4.0, 0.6, 0.05)
    k = compute_kpis(s, 4.0)
    assert k["detection_latency_s"] is None
    assert k["recovery_time_s"] is None
    assert k["adhesion_utilisation"] is None


def test_recovery_needs_half_a_second_below() -> None:
    """Below for 0.4 s, above again, then below for good from 5.5 s: recovery = 1.5 s."""
    t = np.arange(7000) * DT
    lam = np.where((t >= 4.0) & (t < 4.6), 0.5, 0.05)
    lam = np.where((t >= 5.0) & (t < 5.5), 0.5, lam)
    c = {"left": lam, "right": lam}
    ls = {"left": np.full_like(t, 0.1), "right": np.full_like(t, 0.1)}
    assert recovery_time(t, c, ls, 4.0) == pytest.approx(1.5, abs=DT)


def test_event_times_and_ideal_gain() -> None:
    """Adhesion drop found at 4 s; poor start: demand ramp 0..1500 N m over 2 s crosses
    0.04 x 124000 x 0.5 / 4 = 620 N m at t = 620/750 s; ideal gain with a capacity below the
    demand is cap / m x duration = 4960 / 12714 x 4 s."""
    s = _series()
    assert event_time_adhesion_drop(s["t"], s["adhesion_max_left"]) == pytest.approx(4.0)
    t = np.arange(3000) * DT
    dem = np.minimum(750.0 * t, 1500.0)
    mu = np.full_like(t, 0.04)
    N = np.full_like(t, 62000.0)
    assert event_time_poor_start(t, dem, 4.0, 0.5, mu, mu, N, N) == pytest.approx(620 / 750, abs=DT)
    g = ideal_speed_gain(
        s["t"],
        4.0,
        s["driver_demand"],
        s["adhesion_max_left"],
        s["adhesion_max_right"],
        s["normal_load_left"],
        s["normal_load_right"],
        4.0,
        0.5,
        12714.0,
    )
    assert g == pytest.approx(4960.0 / 12714.0 * (s["t"][-1] - 4.0), rel=1e-9)


def test_ideal_gain_where_the_demand_limits_spins_up_the_wheelset() -> None:
    """A demand of 1500 N m through n = 4 and r = 0.5 below a 49.6 kN adhesion capacity: the
    ideal wheel rolls with the vehicle, so n T = F r + J a / r with a = F / m and the rail
    takes F = n T / (r (1 + J / (m r^2))) = 12 kN / 1.0617 for m = 12714 kg, J = 196 kg m^2;
    the speed gained over 2 s is F / m x 2 s (and 12 kN / m x 2 s without the share)."""
    t = np.arange(2001) * DT
    dem = np.full_like(t, 1500.0)
    mu, load = np.full_like(t, 0.4), np.full_like(t, 62000.0)
    m, j, r, n = 12714.0, 196.0, 0.5, 4.0
    share = rotating_share(j, m, r)
    assert share == pytest.approx(1.0617, abs=1e-4)
    args = (t, 0.0, dem, mu, mu, load, load, n, r, m)
    assert ideal_speed_gain(*args, share) == pytest.approx(12000.0 / share / m * 2.0, rel=1e-9)
    assert ideal_speed_gain(*args) == pytest.approx(12000.0 / m * 2.0, rel=1e-9)


def test_invariants() -> None:
    """One gap, one duplicate and one NaN are each counted."""
    t = np.arange(100) * DT
    t = np.delete(t, 50)
    t = np.insert(t, 10, t[10])
    x = np.ones_like(t)
    x[3] = np.nan
    r = check_invariants(t, {"x": x})
    assert (r["gaps"], r["duplicates"], r["non_finite"], r["complete"]) == (1, 1, 1, False)


def test_slip_episodes_count_runs_longer_than_50_ms() -> None:
    """KPIS.md: a re-slip counts when the creepage stays above lambda* + 0.02 for more than
    50 ms: runs of 60 ms and 100 ms count, 40 ms does not."""
    from readhesion_analysis.kpis import slip_episodes

    t = np.arange(0.0, 1.0, 1e-3)
    over = np.zeros_like(t, dtype=bool)
    over[100:161] = True
    over[300:340] = True
    over[899:] = True
    assert slip_episodes(t, over) == 2
    assert slip_episodes(t, np.zeros_like(over)) == 0
