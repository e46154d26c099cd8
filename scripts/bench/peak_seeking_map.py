"""Where the peak-seeking controller holds the peak: S2's sudden drop (group 1 good -> poor at
4 s) over the axle's f_n, the initial speed and the encoder's pulses/rev, on the core loop
(the graph's figures). One JSON line per cell with the KPIS.md figures and the verdict
against the targets; `--seeds N` instead counts false alarms over N seeds of S10 and of S2's
first 4 s with encoder pitch error and jitter.

    .venv/bin/python scripts/bench/peak_seeking_map.py [--controller peak_seeking] [--seeds N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

import test_closed_loop_cores as cl

from readhesion_analysis.kpis import compute_kpis, ideal_speed_gain, rotating_share
from readhesion_bringup.core_loop import run_core_loop
from readhesion_bringup.plan import build_plan, equivalent_mass, rotating_inertia
from readhesion_bringup.scenario import Scenario, load_scenario

PITCH_ERROR_RMS_RAD = 2e-4
"""0.3 % of a 100 pulses/rev tooth pitch (62.8 mrad): a toothed wheel machined to about
+-0.05 mm on a 0.1 m radius, 3 sigma."""
JITTER_RMS_S = 2e-6
"""Edge-time jitter of the pick-up and its comparator, a fifth of the 10 us capture clock."""


MAP_KEYS = (
    "detection_latency_s",
    "peak_creepage",
    "adhesion_utilisation",
    "traction_loss_vs_ideal",
    "slip_episodes_after_recovery",
    "peak_torsional_torque_Nm",
    "shaft_before_drop_Nm",
    "false_alarms",
)


def figures(s: Scenario, controller: str) -> dict[str, float | int | None]:
    """KPIS.md figures of one core-loop run (the controller's own 'reducing' flag)."""
    plan = build_plan(s, record=False)
    a = run_core_loop(plan)
    p = {n.name: n.parameters for n in plan.nodes}
    flag = cl.controller_flag(p["controller"], a, controller)
    t_event = s.event_time_s
    ideal = None
    if t_event is not None:
        plant = p["plant"]
        radius, mass = float(plant.get("wheelset.wheel_radius", 0.5)), equivalent_mass(plant)
        ideal = ideal_speed_gain(
            a["t"], t_event, a["driver_demand"], a["adhesion_max_left"], a["adhesion_max_right"],
            a["normal_load_left"], a["normal_load_right"], float(plant["gear_ratio"]),
            radius, mass, rotating_share(rotating_inertia(plant), mass, radius),
        )  # fmt: skip
    k = compute_kpis({**a, "slip": flag}, t_event, ideal_speed_gain=ideal)
    if t_event is not None:
        before = a["t"] < t_event
        k["shaft_before_drop_Nm"] = float(np.max(np.abs(a["shaft_torque"][before])))
    return k


def verdict(k: dict, cell: dict) -> list[str]:
    """The issue's targets a cell misses."""
    miss = []
    u, tl = k["adhesion_utilisation"], k["traction_loss_vs_ideal"]
    if u is None or u < 0.95:
        miss.append(f"utilisation {u if u is None else round(u, 3)}")
    if tl is None or tl > 0.05:
        miss.append(f"traction loss {tl if tl is None else round(tl, 3)}")
    if k["slip_episodes_after_recovery"]:
        miss.append(f"re-slips {k['slip_episodes_after_recovery']}")
    lat = k["detection_latency_s"]
    if lat is None or lat > 0.03:
        miss.append(f"latency {lat}")
    if cell["speed_kmh"] <= 10 and (k["peak_creepage"] or 0.0) > 0.06:
        miss.append(f"peak creepage {round(k['peak_creepage'], 3)}")
    if (k["peak_torsional_torque_Nm"] or 0.0) > 1.005 * k.get("shaft_before_drop_Nm", np.inf):
        miss.append(f"shaft {round(k['peak_torsional_torque_Nm'])} N m")
    return miss


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="peak_seeking")
    parser.add_argument("--seeds", type=int, default=0)
    args = parser.parse_args()
    if args.seeds:
        total = {"S10": 0, "S2_4s": 0}
        for seed in range(args.seeds):
            for name, duration in (("S10", None), ("S2", 4.0)):
                s = load_scenario(name).with_controller(args.controller)
                sensor = dataclasses.replace(
                    s.speed_sensor, pitch_error_rms_rad=PITCH_ERROR_RMS_RAD,
                    jitter_rms_s=JITTER_RMS_S,
                )  # fmt: skip
                s = dataclasses.replace(
                    s, seed=seed, speed_sensor=sensor, duration_s=duration or s.duration_s,
                    track_seed=seed if s.track_irregularity else s.track_seed,
                    contact_left=s.contact_left[:1], contact_right=s.contact_right[:1],
                )  # fmt: skip
                fa = figures(s, args.controller)["false_alarms"]
                total["S10" if name == "S10" else "S2_4s"] += int(fa or 0)
            print(json.dumps({"seed": seed, **total}), flush=True)
        return 0
    for f_n in (40.0, 60.0, 80.0):
        for kmh in (10.0, 40.0, 100.0):
            for ppr in (60, 100, 200):
                s = load_scenario("S2").with_controller(args.controller)
                sensor = dataclasses.replace(s.speed_sensor, pulses_per_rev=ppr)
                s = dataclasses.replace(
                    s, natural_frequency_hz=f_n, initial_speed_mps=kmh / 3.6, speed_sensor=sensor
                )
                cell = {"f_n_hz": f_n, "speed_kmh": kmh, "ppr": ppr}
                k = figures(s, args.controller)
                row = {**cell, **{x: k.get(x) for x in MAP_KEYS}, "misses": verdict(k, cell)}
                print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
