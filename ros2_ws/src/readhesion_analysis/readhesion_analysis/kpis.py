"""Run figures of KPIS.md computed from named time-series arrays (pure numpy).

The same functions serve the closed-loop tests (arrays collected in memory) and the offline
bag checker (arrays read back from an MCAP). Array names follow the message fields:
WheelsetState (creepage_left, creep_force_right, ...), TorqueCommand (command,
driver_demand) and VibrationStatus (slip). Every figure is a float, an int or None (JSON null);
never NaN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

SIDES = ("left", "right")
RECOVERY_MARGIN = 0.02
"""KPIS.md: recovered when both creepages stay below lambda* + 0.02 ..."""
RECOVERY_HOLD_S = 0.5
"""... for at least 0.5 s."""
SLIP_EPISODE_MIN_S = 0.05
"""KPIS.md: a re-slip after recovery counts when it lasts more than 50 ms."""
MIN_UTILISATION_WINDOW_S = 1.0
"""Adhesion utilisation needs at least 1 s of data after recovery."""

REQUIRED = (
    "t",
    "creepage_left",
    "creepage_right",
    "creepage_at_peak_left",
    "creepage_at_peak_right",
    "vehicle_speed",
    "creep_force_left",
    "creep_force_right",
    "normal_load_left",
    "normal_load_right",
    "adhesion_max_left",
    "adhesion_max_right",
    "shaft_torque",
    "slip",
    "command",
    "driver_demand",
)
"""Arrays compute_kpis needs; wheel surface speeds come from 'surface_speed_<side>' or from
'omega_<side>' times 'rolling_radius_<side>' (or the wheel_radius argument)."""


def _arr(series: Mapping[str, np.ndarray], name: str) -> np.ndarray:
    if name not in series:
        raise ValueError(f"series[{name!r}] missing: compute_kpis needs {', '.join(REQUIRED)}")
    return np.asarray(series[name], dtype=float)


def _clean(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def surface_speeds(
    series: Mapping[str, np.ndarray], wheel_radius: float | None = None
) -> dict[str, np.ndarray]:
    """Wheel surface speeds [m/s] per side."""
    out = {}
    for s in SIDES:
        if f"surface_speed_{s}" in series:
            out[s] = np.asarray(series[f"surface_speed_{s}"], dtype=float)
            continue
        w = _arr(series, f"omega_{s}")
        if f"rolling_radius_{s}" in series:
            r = np.asarray(series[f"rolling_radius_{s}"], dtype=float)
        elif wheel_radius is not None:
            r = np.full_like(w, wheel_radius)
        else:
            raise ValueError(f"series['rolling_radius_{s}'] missing and wheel_radius = None")
        out[s] = w * r
    return out


def rising_edges(flag: np.ndarray) -> np.ndarray:
    """Indices where a boolean series goes False -> True (index 0 counts if True)."""
    f = np.asarray(flag, dtype=bool)
    prev = np.concatenate(([False], f[:-1]))
    return np.flatnonzero(f & ~prev)


def event_time_adhesion_drop(t: np.ndarray, adhesion_max: np.ndarray) -> float | None:
    """First time the available adhesion (max over sides given as a 2-D or 1-D array) falls."""
    a = np.asarray(adhesion_max, dtype=float)
    if a.ndim == 2:
        a = np.min(a, axis=0)
    d = np.flatnonzero(np.diff(a) < -1e-12)
    return float(t[d[0] + 1]) if d.size else None


def event_time_poor_start(
    t: np.ndarray,
    driver_demand: np.ndarray,
    gear_ratio: float,
    wheel_radius: float,
    adhesion_max_left: np.ndarray,
    adhesion_max_right: np.ndarray,
    normal_load_left: np.ndarray,
    normal_load_right: np.ndarray,
) -> float | None:
    """KPIS.md for a run on poor adhesion from the start: the first time the demanded wheel
    torque n T_demand exceeds (mu_max_l N_l + mu_max_r N_r) r."""
    cap = (
        np.asarray(adhesion_max_left) * np.asarray(normal_load_left)
        + np.asarray(adhesion_max_right) * np.asarray(normal_load_right)
    ) * wheel_radius
    over = np.flatnonzero(gear_ratio * np.asarray(driver_demand, dtype=float) > cap)
    return float(t[over[0]]) if over.size else None


def recovery_time(
    t: np.ndarray,
    creepage: dict[str, np.ndarray],
    lambda_star: dict[str, np.ndarray],
    t_event: float,
) -> float | None:
    """From t_event until both wheels stay below lambda* + 0.02 for at least 0.5 s."""
    below = np.ones_like(t, dtype=bool)
    for s in SIDES:
        below &= np.nan_to_num(creepage[s], nan=np.inf) < lambda_star[s] + RECOVERY_MARGIN
    idx = np.flatnonzero(t >= t_event)
    if idx.size == 0:
        return None
    k0 = idx[0]
    bad = np.flatnonzero(~below[k0:]) + k0
    # candidate starts: t_event itself, then each sample after a violation
    starts = np.concatenate(([k0], bad + 1))
    ends = np.concatenate((bad, [len(t)]))  # first violation at or after each start
    for st, en in zip(starts, ends, strict=True):
        if st >= len(t):
            break
        last = en - 1
        if last >= st and t[last] - t[st] >= RECOVERY_HOLD_S - 1e-9:
            return float(t[st] - t_event)
    return None


def compute_kpis(
    series: Mapping[str, np.ndarray],
    t_event: float | None,
    wheel_radius: float | None = None,
    ideal_speed_gain: float | None = None,
    gear_ratio: float | None = None,
    rotating_share: float = 1.0,
) -> dict[str, float | int | None]:
    """All figures of KPIS.md except the recording invariants (see :func:`check_invariants`),
    plus demand_limited_utilisation (:func:`demand_limited_utilisation`).

    ``ideal_speed_gain`` is the speed an ideal controller gains after t_event in the same
    scenario (:func:`ideal_speed_gain`); without it traction_loss_vs_ideal is None. Without
    ``gear_ratio`` and ``wheel_radius`` demand_limited_utilisation is None;
    ``rotating_share`` is 1 + J / (m r^2) of :func:`demand_force`.
    """
    t = _arr(series, "t")
    v = _arr(series, "vehicle_speed")
    lam = {s: _arr(series, f"creepage_{s}") for s in SIDES}
    lam_star = {s: _arr(series, f"creepage_at_peak_{s}") for s in SIDES}
    F = {s: _arr(series, f"creep_force_{s}") for s in SIDES}
    N = {s: _arr(series, f"normal_load_{s}") for s in SIDES}
    mu = {s: _arr(series, f"adhesion_max_{s}") for s in SIDES}
    Ts = _arr(series, "shaft_torque")
    flag = _arr(series, "slip") > 0.5
    cmd = _arr(series, "command")
    dem = _arr(series, "driver_demand")
    vs = surface_speeds(series, wheel_radius)

    tol = 1e-9 * np.maximum(1.0, np.abs(dem))
    violations = int(np.sum(~np.isfinite(cmd) | ~np.isfinite(dem) | (cmd > dem + tol)))
    out: dict[str, float | int | None] = {
        "detection_latency_s": None,
        "peak_creepage": None,
        "peak_slip_velocity_mps": None,
        "recovery_time_s": None,
        "adhesion_utilisation": None,
        "demand_limited_utilisation": None,
        "traction_loss_vs_ideal": None,
        "slip_energy_J": None,
        "peak_torsional_torque_Nm": None,
        "false_alarms": 0,
        "slip_episodes_after_recovery": None,
        "torque_cmd_violations": violations,
    }
    slipping = np.zeros_like(t, dtype=bool)
    for s in SIDES:
        slipping |= lam[s] > lam_star[s]
    edges = rising_edges(flag)
    if t_event is None:
        out["false_alarms"] = int(np.sum(~slipping[edges]))
        return out

    after = t >= t_event
    if not np.any(after):
        out["false_alarms"] = int(np.sum(~slipping[edges]))
        return out
    k0 = int(np.flatnonzero(after)[0])
    if flag[k0]:
        out["detection_latency_s"] = float(t[k0] - t_event)
    else:
        e = edges[edges >= k0]
        out["detection_latency_s"] = float(t[e[0]] - t_event) if e.size else None
    out["peak_creepage"] = _clean(np.nanmax(np.maximum(lam["left"][k0:], lam["right"][k0:])))
    slip_v = {s: vs[s] - v for s in SIDES}
    out["peak_slip_velocity_mps"] = _clean(
        np.nanmax(np.maximum(slip_v["left"][k0:], slip_v["right"][k0:]))
    )
    rec = recovery_time(t, lam, lam_star, t_event)
    out["recovery_time_s"] = _clean(rec)
    power = sum(np.abs(F[s]) * np.maximum(slip_v[s], 0.0) for s in SIDES)
    tt = t[k0:]
    pw = np.nan_to_num(np.asarray(power)[k0:])
    out["slip_energy_J"] = _clean(float(np.sum(0.5 * (pw[1:] + pw[:-1]) * np.diff(tt))))
    out["peak_torsional_torque_Nm"] = _clean(np.nanmax(np.abs(Ts[k0:])))
    if rec is not None:
        over = np.zeros_like(t, dtype=bool)
        for s in SIDES:
            over |= np.nan_to_num(lam[s], nan=np.inf) > lam_star[s] + RECOVERY_MARGIN
        out["slip_episodes_after_recovery"] = slip_episodes(t, over & (t >= t_event + rec))
        w = t >= t_event + rec
        if t[-1] - (t_event + rec) >= MIN_UTILISATION_WINDOW_S - 1e-9:
            cap = mu["left"] * N["left"] + mu["right"] * N["right"]
            util = (F["left"] + F["right"])[w] / cap[w]
            out["adhesion_utilisation"] = _clean(np.nanmean(util))
            if gear_ratio is not None and wheel_radius is not None:
                out["demand_limited_utilisation"] = demand_limited_utilisation(
                    F["left"][w] + F["right"][w],
                    cap[w],
                    demand_force(dem[w], gear_ratio, wheel_radius, rotating_share),
                )
    end_excl = t_event + (rec if rec is not None else math.inf)
    outside = (t[edges] < t_event) | (t[edges] > end_excl)
    out["false_alarms"] = int(np.sum(outside & ~slipping[edges]))
    if ideal_speed_gain is not None and ideal_speed_gain > 0:
        gained = float(v[-1] - np.interp(t_event, t, v))
        out["traction_loss_vs_ideal"] = _clean(1.0 - gained / ideal_speed_gain)
    return out


def rotating_share(rotating_inertia: float, equivalent_mass: float, wheel_radius: float) -> float:
    """s = 1 + J / (m r^2): the force a wheel rolling with the vehicle puts on the rail is the
    driver's through the gearing over s (:func:`demand_force`)."""
    return 1.0 + rotating_inertia / (equivalent_mass * wheel_radius**2)


def demand_force(
    driver_demand: np.ndarray, gear_ratio: float, wheel_radius: float, rotating_share: float = 1.0
) -> np.ndarray:
    """Tractive force the driver's torque demand puts on the rail [N]: n T_demand / (r s), the
    demand through the gearing, with s = 1 + J / (m r^2) the share a wheel rolling with the
    vehicle spends on its own rotation (J the rotating inertia at the wheels, m the
    translating mass: m r dv/dt = F and J dw/dt = n T - r F with r dw/dt = dv/dt give
    F = n T / (r s)); s = 1 is the demand at the gearing alone."""
    return gear_ratio * np.asarray(driver_demand, dtype=float) / (wheel_radius * rotating_share)


def demand_limited_utilisation(
    force: np.ndarray, capacity: np.ndarray, demand_force: np.ndarray
) -> float | None:
    """Mean of F / min(F_demand, mu_max N) over the samples given (KPIS.md's utilisation
    window; F_demand from :func:`demand_force`): the share of what an ideal controller that
    obeys the driver delivers. Equal to adhesion_utilisation where the adhesion limits; where
    the demand does, how much of the demand reached the rail. Samples without a positive bound
    (no demand) are left out; None if none is left."""
    bound = np.minimum(np.asarray(demand_force, dtype=float), np.asarray(capacity, dtype=float))
    ok = np.isfinite(bound) & (bound > 0.0)
    if not np.any(ok):
        return None
    return _clean(np.nanmean(np.asarray(force, dtype=float)[ok] / bound[ok]))


def slip_episodes(t: np.ndarray, over: np.ndarray) -> int:
    """Runs of ``over`` lasting more than SLIP_EPISODE_MIN_S (KPIS.md)."""
    o = np.concatenate(([False], np.asarray(over, dtype=bool), [False]))
    d = np.diff(o.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return int(np.sum(t[ends] - t[starts] > SLIP_EPISODE_MIN_S + 1e-9))


def ideal_speed_gain(
    t: np.ndarray,
    t_event: float,
    driver_demand: np.ndarray,
    adhesion_max_left: np.ndarray,
    adhesion_max_right: np.ndarray,
    normal_load_left: np.ndarray,
    normal_load_right: np.ndarray,
    gear_ratio: float,
    wheel_radius: float,
    equivalent_mass: float,
    rotating_share: float = 1.0,
) -> float:
    """Speed gained after t_event by a controller that holds each wheel at lambda*: the
    tractive force is min(F_demand, sum mu_max N) on the equivalent mass (running resistance
    neglected, as the plant's vehicle equation). F_demand (:func:`demand_force`) is what the
    demand puts on the rail once the wheelset's own rotation is spun up with the vehicle:
    n T = F r + J a / r with a = F / m gives F = n T / (r (1 + J / (m r^2))), so
    ``rotating_share`` = 1 + J / (m r^2); with 1 the ideal would obey the driver with 5.8 %
    more force than a wheel rolling with the vehicle can deliver."""
    cap = np.asarray(adhesion_max_left) * np.asarray(normal_load_left) + np.asarray(
        adhesion_max_right
    ) * np.asarray(normal_load_right)
    f = np.minimum(demand_force(driver_demand, gear_ratio, wheel_radius, rotating_share), cap)
    w = t >= t_event
    a = f[w] / equivalent_mass
    tt = t[w]
    return float(np.sum(0.5 * (a[1:] + a[:-1]) * np.diff(tt)))


def check_invariants(
    t: np.ndarray, arrays: Mapping[str, np.ndarray], dt: float = 1e-3
) -> dict[str, int | bool]:
    """Recording completeness on the 1 kHz grid: gaps, duplicate stamps, non-finite values."""
    t = np.asarray(t, dtype=float)
    d = np.diff(t)
    gaps = int(np.sum(d > 1.5 * dt))
    dups = int(np.sum(d <= 0.5 * dt))
    nonfinite = 0
    for a in arrays.values():
        x = np.asarray(a)
        if np.issubdtype(x.dtype, np.number):
            nonfinite += int(np.sum(~np.isfinite(x.astype(float))))
    return {
        "gaps": gaps,
        "duplicates": dups,
        "non_finite": nonfinite,
        "complete": gaps == 0 and dups == 0 and nonfinite == 0,
    }
