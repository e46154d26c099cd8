"""Closed loop of the pure cores, no ROS, exactly as the graph runs them: the scenario files
through ``readhesion_bringup.plan.build_plan`` (tuning rules, calibrated threshold) and
``readhesion_bringup.core_loop.run_core_loop`` (the lockstep graph's stages in its order).

Cases (KPIS.md): S1 (60 Hz axle, group-1 curve good then poor at 4 s, 10 km/h, ideal speed),
S2 (the same with the 100 pulses/rev axle encoder, pulse timing, 10 us clock), S10 (no
adhesion change, comprehensive wheelset with track input, switched PWM, encoder).

Run as a script to print the KPI table of docs/readhesion_controller.md (--all: every scenario
S1-S10 and the S2 encoder variants; --thesis: the thesis controller only; --creep: 'none' and
the creep-speed baseline):
    source scripts/env.sh && python tests/test_closed_loop_cores.py [--all] [--thesis|--creep]
"""

from __future__ import annotations

import sys
from functools import cache
from typing import Any

import numpy as np
import pytest

core_loop = pytest.importorskip("readhesion_bringup.core_loop")
from readhesion_analysis.kpis import (  # noqa: E402
    compute_kpis,
    event_time_poor_start,
    ideal_speed_gain,
    rotating_share,
)
from readhesion_bringup.plan import build_plan, equivalent_mass, rotating_inertia  # noqa: E402
from readhesion_bringup.scenario import load_scenario  # noqa: E402
from readhesion_controller.stages import ControllerStage  # noqa: E402

T_DROP = 4.0


def controller_flag(
    plan_controller: dict[str, Any], a: dict[str, np.ndarray], name: str
) -> np.ndarray:
    """The run's slip flag for KPIS.md: the controller's own detection, as `check` judges the
    graph's runs (for 'none' the detector's flag: when the thesis detector would have fired).

    The core loop records the detector's flag only, so a controller's is rebuilt from the
    record: the thesis controller and the disturbance observer are replayed on their recorded
    inputs (deterministic, so their modes are the run's; the replayed command is checked against
    the recorded one), 'reducing' being the flag; the creep-speed controller's flag is 'the
    reduction grew this step' (it grows only while a criterion is exceeded). The thesis
    controller's own flag differs from the detector's since its onset criterion (tuning.
    readhesion_gains): in S2 the detector's flag rises 0.15 s after the drop, when the onset
    cut has already re-adhered the wheel, which the detector flag would count as a false alarm."""
    if name == "none":
        return a["slip"].astype(bool)
    if name == "creep_speed":
        return np.concatenate(([False], np.diff(a["reduction"]) > 1e-9))
    stage = ControllerStage.from_parameters(plan_controller)
    flag = np.zeros(len(a["t"]), dtype=bool)
    for k in range(len(a["t"])):
        out = stage.step(
            float(a["t"][k]),
            float(a["driver_demand"][k]),
            float(a["omega_measured"][k]),
            bool(a["speed_valid"][k]),
            float(a["magnitude"][k]),
            bool(a["slip"][k]),
        )
        flag[k] = out.mode == "reducing"
        assert out.command == a["command"][k], f"replay differs from the run at t = {a['t'][k]}"
    return flag


@cache
def run(scenario: str, controller: str) -> dict[str, np.ndarray]:
    """One run of a scenario file with another controller; the recorded series plus 'flag'."""
    s = load_scenario(scenario).with_controller(controller)
    plan = build_plan(s, record=False)
    a = core_loop.run_core_loop(plan)
    params = {n.name: n.parameters for n in plan.nodes}
    a["flag"] = controller_flag(params["controller"], a, controller)
    plant = params["plant"]
    a["_vehicle"] = np.array(
        [
            float(plant["gear_ratio"]),
            float(plant.get("wheelset.wheel_radius", 0.5)),
            equivalent_mass(plant),
            rotating_inertia(plant),
        ]
    )
    return a


def event_time(scenario: str, a: dict[str, np.ndarray]) -> float | None:
    """KPIS.md t_event: the scenario's contact change, else (poor adhesion from the start, S7
    and S8) the first time the demanded wheel torque exceeds what the adhesion can carry, as
    `check` takes it; None when neither happens (S10)."""
    t_change = load_scenario(scenario).event_time_s
    if t_change is not None:
        return t_change
    gear, radius, _, _ = (float(x) for x in a["_vehicle"])
    return event_time_poor_start(
        a["t"],
        a["driver_demand"],
        gear,
        radius,
        a["adhesion_max_left"],
        a["adhesion_max_right"],
        a["normal_load_left"],
        a["normal_load_right"],
    )


@cache
def kpis(scenario: str, controller: str) -> dict[str, float | int | None]:
    """KPIS.md figures of one run (cached: the tests share runs)."""
    a = run(scenario, controller)
    t_event = event_time(scenario, a)
    ideal = None
    gear, radius, mass, inertia = (float(x) for x in a["_vehicle"])
    share = rotating_share(inertia, mass, radius)
    if t_event is not None:
        ideal = ideal_speed_gain(
            a["t"],
            t_event,
            a["driver_demand"],
            a["adhesion_max_left"],
            a["adhesion_max_right"],
            a["normal_load_left"],
            a["normal_load_right"],
            gear,
            radius,
            mass,
            share,
        )
    return compute_kpis(
        {**a, "slip": a["flag"]},
        t_event,
        ideal_speed_gain=ideal,
        gear_ratio=gear,
        wheel_radius=radius,
        rotating_share=share,
    )


def test_hybrid_controller_ideal_sensor_beats_thesis() -> None:
    """S1 (ideal speed): thesis 6.1.2 reports about 70 % creepage and 1.6 s recovery; the
    controller must detect the slip, cut and restore, and do at least as well (< 0.7, < 1.6 s),
    without command violations."""
    k = kpis("S1", "hybrid")
    assert k["detection_latency_s"] is not None and k["detection_latency_s"] < 0.2
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.7
    assert k["recovery_time_s"] is not None and k["recovery_time_s"] < 1.6
    assert k["torque_cmd_violations"] == 0


def test_hybrid_controller_encoder_detects_cuts_restores() -> None:
    """S2 (100 pulses/rev, method 3): slip detected, torque cut, then restored towards the
    demand; recovery below the thesis's 1.5 s (6.2); no command violation."""
    a = run("S2", "hybrid")
    k = kpis("S2", "hybrid")
    assert k["detection_latency_s"] is not None
    after = a["t"] > T_DROP
    assert np.min(a["command"][after]) < 0.5 * np.max(a["driver_demand"])  # cut
    i_min = int(np.argmin(np.where(after, a["command"], np.inf)))
    assert a["command"][-1] > a["command"][i_min] + 100.0  # restored (ramp) afterwards
    assert k["recovery_time_s"] is not None and k["recovery_time_s"] < 1.5
    assert k["torque_cmd_violations"] == 0


def test_hybrid_controller_encoder_peak_creepage_below_thesis() -> None:
    """S2: thesis 6.2 reports peak creepage below 0.7 with the 100 pulses/rev encoder.

    Met only with the onset acceleration criterion (a hybrid, tuning.readhesion_gains): the
    vibration flag alone rises 0.278 s after the drop at 0.765 creepage, the PI then cuts to 0
    within 2 ms and the peak is 0.773 (the 10 us capture clock at 10 km/h sets the threshold,
    docs/readhesion_controller.md). With the criterion: cut at 0.054 s, peak 0.136."""
    k = kpis("S2", "hybrid")
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.7


@pytest.mark.parametrize("scenario", ["S2", "S2_200ppr"])
def test_hybrid_controller_restores_traction_after_recovery(scenario: str) -> None:
    """After re-adhesion the command must come back towards the adhesion peak: the one-rate restore
    held it cut (S2 utilisation 0.22, S2_200ppr 0.006 with the flag latched up by noise-level
    magnitude). With the probe restore: utilisation > 0.5 and a traction loss against the ideal
    controller (kpis.ideal_speed_gain) below the 0.495 of no control (measured 0.70/0.71 and
    0.30/0.29 with the onset criterion, 0.61/0.62 and 0.41/0.40 without; one-rate restore
    0.69/0.85); the guarded re-slips stay below 0.3 creepage after the first recovery."""
    a = run(scenario, "hybrid")
    k = kpis(scenario, "hybrid")
    assert k["adhesion_utilisation"] is not None and k["adhesion_utilisation"] > 0.5
    assert k["traction_loss_vs_ideal"] is not None and k["traction_loss_vs_ideal"] < 0.495
    assert k["recovery_time_s"] is not None
    late = a["t"] > T_DROP + k["recovery_time_s"]
    lam = np.maximum(a["creepage_left"], a["creepage_right"])
    assert np.max(lam[late]) < 0.3


def test_hybrid_controller_pulls_at_100_kmh_on_poor_adhesion() -> None:
    """S8 (poor adhesion from the start, 100 km/h, encoder): the 100 pulses/rev encoder's
    quantum (0.49 rad/s at 55.6 rad/s) made the first-order re-slip guard peak at 3.1 m/s^2
    while adhering, above its 1.89 m/s^2 limit: it re-triggered through every restore and the
    train barely pulled (traction loss 0.82-0.97, 184 false alarms). Bound from the
    no-control baseline: a controller that catches the slip must gain more speed than the
    wheel that runs away on the falling branch of the creep curve (the 'none' run, traction
    loss 0.41); and no alarm while no wheel slips, peak creepage within the thesis's ~0.14
    (measured 0.195 / 0 / 0.028)."""
    _pulls_on_poor_adhesion_at_100_kmh("hybrid")


def test_creep_speed_baseline_pulls_at_100_kmh_on_poor_adhesion() -> None:
    """S8 (poor adhesion from the start, 100 km/h, 100 pulses/rev encoders on the wheel and the
    trailer axle): each pulse-timed speed steps by q = omega^2 T_c / dphi = 0.49 rad/s, so the
    measured creep speed was off by up to 0.25 m/s (above the 0.14 m/s threshold) and the 5 Hz
    differentiator read 7.5 m/s^2 (limit 1.89): 197 false alarms, traction loss 0.999. With the
    noise floor from both quanta: the same bounds as the thesis controller's S8 test,
    a controller that catches the slip gains more speed than the runaway wheel without control
    (the 'none' run, 0.411), no alarm while no wheel slips, peak within the thesis's ~0.14
    (measured 0.272 / 0 / 0.0147)."""
    _pulls_on_poor_adhesion_at_100_kmh("creep_speed")


def _pulls_on_poor_adhesion_at_100_kmh(controller: str) -> None:
    """S8's bounds: more traction than the runaway wheel without control, no false alarm, peak
    creepage within the thesis's ~0.14."""
    k = kpis("S8", controller)
    none = kpis("S8", "none")
    assert none["traction_loss_vs_ideal"] is not None and k["traction_loss_vs_ideal"] is not None
    assert k["traction_loss_vs_ideal"] < none["traction_loss_vs_ideal"]
    assert k["false_alarms"] == 0
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.14


def test_hybrid_controller_no_false_alarm_on_dwelling_quantisation_noise() -> None:
    """S4 (80 Hz axle, encoder): after a guarded re-slip the wheel was held at a constant
    9.9 rad/s and the clock quantisation pattern, dwelling there, raised the magnitude to 127 >
    126 N m (the ideal-route magnitude of the true shaft torque: 5 N m): the vibration flag cut
    the adhering wheel at 7.32 s (false alarm, utilisation 0.55). With the hybrid's
    corroboration (a flag counts only while the wheel outruns the vehicle): no false alarm, and
    the thesis's S4 figures hold (second slip caught, recovery < 2 s; measured 0 / 0.135 s)."""
    k = kpis("S4", "hybrid")
    assert k["false_alarms"] == 0
    assert k["recovery_time_s"] is not None and k["recovery_time_s"] < 2.0
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.7


def test_hybrid_controller_poor_start_recovers_within_thesis() -> None:
    """S7 (poor adhesion from the start, 10 km/h, encoder): the thesis reports about 0.2 peak
    creepage and recovery in a fraction of a second. The demand ramps past the 624 N m the poor
    contact carries and the onset criterion fires at 873 N m; with that command as the learned
    level the fast restore re-slipped 0.4 s after the recovery (0.25 / 1.45 s). With the level
    from the rigid balance (ReadhesionConfig.learned_level_from_balance): measured 0.207 /
    0.43 s; bounds 0.25 (the old peak) and the thesis's 1 s."""
    k = kpis("S7", "hybrid")
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.25
    assert k["recovery_time_s"] is not None and k["recovery_time_s"] < 1.0
    assert k["false_alarms"] == 0


def test_thesis_scheme_as_written_vibration_only() -> None:
    """'thesis' is the thesis's scheme alone (Kalman -> band-pass -> rectifier -> low-pass ->
    threshold -> PI of eq 6.1, hold, restore; no acceleration criterion): with the ideal
    sensor (S1) it meets 6.1.2 (< 0.7 creepage, < 1.6 s); with the 100 pulses/rev encoder
    (S2) its first detection is the vibration flag, 0.278 s after the drop (the calibrated
    157 N m threshold above the 10 us clock's no-slip magnitude), so the peak creepage is set
    by the creepage growth until then (~3 /s x 0.28 s: 0.77, above the thesis's < 0.7), and it
    still recovers within 6.2's 1.5 s."""
    k1 = kpis("S1", "thesis")
    assert k1["peak_creepage"] is not None and k1["peak_creepage"] < 0.7
    assert k1["recovery_time_s"] is not None and k1["recovery_time_s"] < 1.6
    k2 = kpis("S2", "thesis")
    assert k2["detection_latency_s"] is not None and 0.2 < k2["detection_latency_s"] < 0.35
    assert k2["recovery_time_s"] is not None and k2["recovery_time_s"] < 1.5
    assert k2["peak_creepage"] is not None and 0.5 < k2["peak_creepage"] < 1.0


PEAK_CASES = ["S1", "S2", "S3", "S4", "S5", "S6", "S7", "S8", "S9"]


@pytest.mark.parametrize("scenario", PEAK_CASES)
def test_peak_seeking_holds_the_peak(scenario: str) -> None:
    """Targets at constant adhesion after the event (S1-S9): adhesion utilisation >= 0.95
    after recovery, traction loss against the ideal lambda*-holding controller <= 0.05, no
    re-slip after recovery (creepage above lambda* + 0.02 for more than 50 ms), no command
    violation. Physics of the margin: held 3 % under the learned peak on the rising branch
    2x / (1 + x^2) (x = lambda / lambda*) the wheel carries > 0.99 of the peak, and the probe
    cycle back-offs cost the rest."""
    k = kpis(scenario, "peak_seeking")
    assert k["adhesion_utilisation"] is not None and k["adhesion_utilisation"] >= 0.95
    assert k["demand_limited_utilisation"] is not None
    assert k["demand_limited_utilisation"] >= 0.95
    assert k["traction_loss_vs_ideal"] is not None and k["traction_loss_vs_ideal"] <= 0.05
    assert k["slip_episodes_after_recovery"] == 0
    assert k["torque_cmd_violations"] == 0


@pytest.mark.parametrize("scenario", ["S1", "S2", "S3", "S4"])
def test_peak_seeking_detects_fast_and_keeps_creepage_low(scenario: str) -> None:
    """Detection latency <= 0.03 s (S1-S4) and, with the 100 pulses/rev encoder at 10 km/h
    (S2-S4), peak creepage <= 0.06: the creepage grows at r n (T_dem - T_adh) / (J v) ~ 3-4 /s
    after the drop, so the cut must start within ~12 ms (one 11.4 ms pulse interval plus the
    5 Hz differentiator's 3 ms to cross 2 a_max) and take the torque off within a quarter of
    the torsional period."""
    k = kpis(scenario, "peak_seeking")
    assert k["detection_latency_s"] is not None and k["detection_latency_s"] <= 0.03
    if scenario != "S1":
        assert k["peak_creepage"] is not None and k["peak_creepage"] <= 0.06


@pytest.mark.parametrize("scenario", ["S1", "S2", "S3", "S4", "S5", "S6", "S9"])
def test_peak_seeking_does_not_load_the_axle(scenario: str) -> None:
    """Peak shaft torque after the drop no higher than the no-control run's before the drop
    (the full demand's steady share at the shaft), within 0.5 % (the plant's PWM ripple). The
    cut ramps over a quarter of the torsional period, which leaves |sin(pi/4)/(pi/4)| = 0.9
    of the swing a step would excite. S5 (group 2): without control the drop's own transient
    peaks at 4.016 s, 3.02 kN m; a ramped cut commanded by 4.012 s keeps it below, and the
    first pulse-timed reading wholly after the drop ends at 4.009 s."""
    a = run(scenario, "none")
    before = float(np.max(np.abs(a["shaft_torque"][a["t"] < T_DROP])))
    k = kpis(scenario, "peak_seeking")
    assert k["peak_torsional_torque_Nm"] is not None
    assert k["peak_torsional_torque_Nm"] <= 1.005 * before


def test_peak_seeking_at_100_kmh_holds_without_cutting_again() -> None:
    """S13 (the drop at 100 km/h): the slip is cut once and the peak is then held by the creep
    test's back-offs, not by repeated cuts (the cut-restore cycle every 0.55 s came from a creep
    threshold of one whole speed quantum, 0.38 m/s, above the poor curve's 0.28 m/s slip
    velocity at lambda*). Utilisation above 0.93 (the cut and the climb from its unresolved
    estimate cost ~5 % of the 4 s window), no re-slip."""
    a = run("S13", "peak_seeking")
    k = kpis("S13", "peak_seeking")
    after = a["t"] >= T_DROP
    reducing = np.concatenate(([0], (a["reducing"] > 0.5).astype(int), [0]))
    starts = np.flatnonzero(np.diff(reducing) == 1)
    ends = np.flatnonzero(np.diff(reducing) == -1)
    cuts = [
        i
        for i, j in zip(starts, ends, strict=True)
        if after[i] and np.min(a["command"][i:j]) < 0.1 * a["driver_demand"][i]
    ]
    assert len(cuts) == 1
    assert k["adhesion_utilisation"] is not None and k["adhesion_utilisation"] > 0.93
    assert k["slip_episodes_after_recovery"] == 0


@pytest.mark.parametrize("scenario", ["S11", "S14"])
def test_peak_seeking_climbs_back_to_the_demand(scenario: str) -> None:
    """S11 (good again at 6 s) and S14 (a slow decline): demand-limited utilisation (F against
    min(n T_dem / (r (1 + J/(m r^2))), mu_max N), the ideal controller's force) >= 0.95, where
    KPIS.md's utilisation is below 0.75 for any controller that obeys the driver (the
    1500 N m demand uses 0.24 of good adhesion), and traction loss <= 0.05 against the
    ideal that spins the wheelset up with the vehicle (kpis.ideal_speed_gain). S11: the
    command is back at the demand within the fall-back test's window 2.5 x 2 / g
    (g = 2 pi f_n / 10) plus the climb at the probe's cap, (T_dem - T_cmd(6 s)) / T_rated per
    second."""
    a = run(scenario, "peak_seeking")
    k = kpis(scenario, "peak_seeking")
    assert k["adhesion_utilisation"] is not None and k["adhesion_utilisation"] < 0.75
    assert k["demand_limited_utilisation"] is not None
    assert k["demand_limited_utilisation"] >= 0.95
    assert k["traction_loss_vs_ideal"] is not None and k["traction_loss_vs_ideal"] <= 0.05
    if scenario == "S11":
        t, cmd, demand = a["t"], a["command"], a["driver_demand"]
        good = np.flatnonzero(t >= 6.0)[0]
        window = 2.5 * 2.0 / (2.0 * np.pi * 60.0 / 10.0)
        climb = (demand[good] - cmd[good]) / 1500.0
        back = np.flatnonzero((t >= 6.0) & (cmd >= demand))[0]
        assert t[back] - 6.0 <= window + climb + 1e-3
        assert cmd[-1] == demand[-1]


def _clock_run(scenario: str, clock_s: float) -> dict[str, float | int | None]:
    """KPIS.md figures of a scenario with another capture clock on its encoder."""
    import dataclasses

    s = load_scenario(scenario).with_controller("peak_seeking")
    sensor = dataclasses.replace(s.speed_sensor, counter_clock_s=clock_s)
    s = dataclasses.replace(s, speed_sensor=sensor)
    t_event = s.event_time_s if s.event_time_s is not None else T_DROP
    plan = build_plan(s, record=False)
    a = core_loop.run_core_loop(plan)
    params = {n.name: n.parameters for n in plan.nodes}
    plant = params["plant"]
    gear, radius = float(plant["gear_ratio"]), float(plant.get("wheelset.wheel_radius", 0.5))
    mass = equivalent_mass(plant)
    share = rotating_share(rotating_inertia(plant), mass, radius)
    ideal = ideal_speed_gain(
        a["t"], t_event, a["driver_demand"], a["adhesion_max_left"], a["adhesion_max_right"],
        a["normal_load_left"], a["normal_load_right"], gear, radius, mass, share,
    )  # fmt: skip
    flag = controller_flag(params["controller"], a, "peak_seeking")
    return compute_kpis(
        {**a, "slip": flag}, t_event, ideal_speed_gain=ideal, gear_ratio=gear,
        wheel_radius=radius, rotating_share=share,
    )  # fmt: skip


@pytest.mark.parametrize("clock_s", [1e-6, 1e-7])
@pytest.mark.parametrize("scenario", ["S11", "S13"])
def test_peak_seeking_finer_capture_clock_meets_the_targets(scenario: str, clock_s: float) -> None:
    """A finer capture clock (1 us, 0.1 us against the default 10 us) must not make the
    controller worse: S11 and S13 meet the demand-limited utilisation (>= 0.95) and traction
    loss (<= 0.05) targets with no re-slip. Two rules once scaled wrongly with the quantum
    (S11 0.760 / 0.20 and S13 0.819 / 0.18 with 1 us): the onset estimate passed as resolved
    once two quanta over its span were small, while the earlier pulse-timed reading averages
    over its interval and so holds up to a share tau_1 / (2 span) of the force before the
    drop (S11: 2873 N m against the poor peak's 2494, the restore above the peak slid the wheel
    to 0.11 creepage); and after a detection the first-order differentiator, chosen while its
    quantum floor is within a_max (0.77 m/s^2 at 100 km/h with 1 us), left too little of the
    2 a_max limit for the wheel's creep acceleration while the probe climbs the stable side
    (S13: 14 cuts on an adhering wheel)."""
    k = _clock_run(scenario, clock_s)
    assert k["demand_limited_utilisation"] is not None
    assert k["demand_limited_utilisation"] >= 0.95
    assert k["traction_loss_vs_ideal"] is not None and k["traction_loss_vs_ideal"] <= 0.05
    assert k["slip_episodes_after_recovery"] == 0


@pytest.mark.parametrize("clock_s", [1e-6, 1e-7])
def test_peak_seeking_finer_capture_clock_does_not_load_the_axle(clock_s: float) -> None:
    """S12 (wet-leaf patches) with a 1 us / 0.1 us capture clock: peak shaft torque within
    0.5 % of the no-control run's before the first patch (the full demand's steady share at
    the shaft, 2.94 kN m), no re-slip. With the onset estimate taken as resolved while it held
    the force before the drop the restore stepped above the poor peak and the slide loaded the
    shaft to 5.7 / 6.6 kN m."""
    k = _clock_run("S12", clock_s)
    a = run("S12", "none")
    before = float(np.max(np.abs(a["shaft_torque"][a["t"] < T_DROP])))
    assert k["peak_torsional_torque_Nm"] is not None
    assert k["peak_torsional_torque_Nm"] <= 1.005 * before
    assert k["slip_episodes_after_recovery"] == 0


def test_no_control_slips_away() -> None:
    """Without control the wheel runs away after the drop (thesis Fig 4.9): creepage > 1 and
    never recovers. The thesis's detector would still have flagged it (latency not None)."""
    k = kpis("S2", "none")
    assert k["peak_creepage"] is not None and k["peak_creepage"] > 1.0
    assert k["recovery_time_s"] is None
    assert k["detection_latency_s"] is not None


@pytest.mark.parametrize("scenario", ["S1", "S2"])
def test_disturbance_observer_recovers_without_false_alarm(scenario: str) -> None:
    """The disturbance-observer baseline (thesis 1.4.2) must be a working anti-slip control:
    it catches the sudden drop, keeps the creepage below the thesis's 0.7, re-adheres within
    the thesis's 1.6 s (6.1.2) and raises no alarm while no wheel slips."""
    k = kpis(scenario, "disturbance_observer")
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.7
    assert k["recovery_time_s"] is not None and k["recovery_time_s"] < 1.6
    assert k["false_alarms"] == 0
    assert k["torque_cmd_violations"] == 0


def test_disturbance_observer_does_not_excite_the_axle() -> None:
    """S2: the disturbance observer must not load the axle more than driving without control.

    Bound from the no-control run: its peak shaft torque (2.94 kN m) is the full demand's steady
    share at the shaft (n T_rated / 2 at the left wheel's contact), the largest torque a controller
    that only lowers the demand transmits in steady state; 10 % above it covers the modal overshoot
    of the cut itself. With the 'decelerating' release the observer held the command just under the
    poor contact's peak while the wheel was still on the falling branch of the creep curve (it
    declared re-adhesion when the deceleration began), where the contact's negative damping makes
    the torsional mode grow (thesis 4.2): 13.7 kN m, 4.7 x the bound. Now it holds once the
    deceleration has passed its trough (measured 2.96 kN m), and the peak creepage and recovery stay
    below the 'decelerating' release's 0.184 / 0.708 s (measured 0.082 / 0.123 s)."""
    k = kpis("S2", "disturbance_observer")
    none = kpis("S2", "none")
    assert k["peak_torsional_torque_Nm"] is not None and none["peak_torsional_torque_Nm"]
    assert k["peak_torsional_torque_Nm"] < 1.1 * none["peak_torsional_torque_Nm"]
    assert k["peak_creepage"] is not None and k["peak_creepage"] < 0.184
    assert k["recovery_time_s"] is not None and k["recovery_time_s"] < 0.708


@pytest.mark.parametrize(
    "controller", ["thesis", "hybrid", "creep_speed", "disturbance_observer", "peak_seeking"]
)
def test_no_false_alarm_without_adhesion_change(controller: str) -> None:
    """S10 (encoder, high adhesion all along, track input, 8 s): no slip flag at all, and the
    command equals the demand throughout."""
    a = run("S10", controller)
    assert not np.any(a["flag"])
    assert np.array_equal(a["command"], a["driver_demand"])


FAULT_RUNS = [("S10", seed) for seed in (28, 33, 40, 41, 56, 60, 77)] + [("S2", 33)]
"""The seeds of the false_alarms sweep spec where the onset criterion once read up to 2.04
m/s^2 on an adhering wheel against 2 a_max = 1.89 m/s^2."""


@pytest.mark.parametrize(("scenario", "seed"), FAULT_RUNS)
def test_peak_seeking_no_false_alarm_with_encoder_faults(scenario: str, seed: int) -> None:
    """The false_alarms sweep spec's encoder faults (0.63 mrad rms pitch error, 1 % of the
    tooth pitch; 2 us rms jitter) on S10 and S2's first 4 s, both seeded: no slip flag. Each
    edge's displacement reaches the second-order onset criterion within r (2 + 2/e^2) wc^2 E
    (2.1 m/s^2 here), which its limit now carries, where 2 a_max alone left 0.94 m/s^2."""
    import dataclasses

    s = load_scenario(scenario).with_controller("peak_seeking")
    sensor = dataclasses.replace(s.speed_sensor, pitch_error_rms_rad=6.3e-4, jitter_rms_s=2e-6)
    s = dataclasses.replace(
        s, seed=seed, speed_sensor=sensor, duration_s=4.0 if scenario == "S2" else s.duration_s,
        track_seed=seed if s.track_irregularity else s.track_seed,
    )  # fmt: skip
    plan = build_plan(s, record=False)
    a = core_loop.run_core_loop(plan)
    params = {n.name: n.parameters for n in plan.nodes}
    assert not np.any(controller_flag(params["controller"], a, "peak_seeking"))
    assert np.array_equal(a["command"], a["driver_demand"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_peak_seeking_catches_a_slide_with_encoder_faults(seed: int) -> None:
    """S2 with the drop and the same encoder faults: the wheel does not end in macro-slip.
    The second-order criterion's raised limit (a_max + the edge-error bound, 3.1 m/s^2 here)
    applies at full demand only; after a detection it is 2 a_max again, since a slide at
    2-3 m/s^2 there runs the wheel to ~0.55 creepage where it stays (the creep test's
    pitch-error bound is 4 % creepage). Final creepage within KPIS.md's re-slip margin,
    lambda* + 0.02."""
    import dataclasses

    s = load_scenario("S2").with_controller("peak_seeking")
    sensor = dataclasses.replace(s.speed_sensor, pitch_error_rms_rad=6.3e-4, jitter_rms_s=2e-6)
    s = dataclasses.replace(s, seed=seed, speed_sensor=sensor)
    a = core_loop.run_core_loop(build_plan(s, record=False))
    end = a["t"] > a["t"][-1] - 0.1
    margin = a["creepage_at_peak_left"][end] + 0.02
    assert np.all(a["creepage_left"][end] <= margin)


def test_deterministic() -> None:
    """Same scenario, same controller: bit-identical series (seeded encoders, deterministic
    plant); the cached run is compared with a fresh one."""
    a = run("S2", "hybrid")
    s = load_scenario("S2").with_controller("hybrid")
    b = core_loop.run_core_loop(build_plan(s, record=False))
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in b)


if __name__ == "__main__":
    names = ["S1", "S2"]
    controllers: tuple[str, ...] = (
        "none", "thesis", "hybrid", "creep_speed", "disturbance_observer", "peak_seeking"
    )  # fmt: skip
    if "--all" in sys.argv[1:]:
        names += ["S2_60ppr", "S2_200ppr", *(f"S{i}" for i in range(3, 15))]
    if "--thesis" in sys.argv[1:]:
        controllers = ("thesis", "hybrid")
    if "--peak" in sys.argv[1:]:
        controllers = ("none", "peak_seeking")
    if "--creep" in sys.argv[1:]:
        controllers = ("none", "creep_speed")
    keys = ("detection_latency_s", "peak_creepage", "peak_slip_velocity_mps", "recovery_time_s",
            "adhesion_utilisation", "demand_limited_utilisation", "traction_loss_vs_ideal",
            "slip_energy_J",
            "peak_torsional_torque_Nm", "false_alarms", "slip_episodes_after_recovery",
            "torque_cmd_violations")  # fmt: skip
    print("| case | controller | thr N m | " + " | ".join(keys) + " |")
    for name in names:
        for ctl in controllers:
            k = kpis(name, ctl)
            thr = float(run(name, ctl)["threshold"][0])
            cells = [
                "-" if k[x] is None else (f"{k[x]:.3g}" if isinstance(k[x], float) else str(k[x]))
                for x in keys
            ]
            print(f"| {name} | {ctl} | {thr:.0f} | " + " | ".join(cells) + " |")
