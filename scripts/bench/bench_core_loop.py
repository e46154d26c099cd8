#!/usr/bin/env python3
"""Benchmark of the core loop (readhesion_bringup.core_loop: the graph's stages in one plain
loop) on S2 for 8 s, per controller: CPU seconds of this thread per run (median of --repeats,
after one warm-up run that loads the numba kernels) and the real-time factor per core
(simulated s / CPU s). The plan (with its threshold calibration) is built outside the timing.
``--stages`` also times each stage alone on the loop's recorded inputs (stage_costs).
Optionally checks that the loop's arrays equal a reference .npz bit for bit (--check) or writes
one (--save). Not a unit test.

    .venv/bin/python scripts/bench/bench_core_loop.py [--repeats 5] [--stages] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from encoder_emulator.stage import EncoderStage
from readhesion_bringup.core_loop import I_THETA_R, plant_from_parameters, run_core_loop
from readhesion_bringup.driver import DriverStage
from readhesion_bringup.graph import GraphPlan
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import load_scenario
from readhesion_controller.registry import controller_names
from readhesion_controller.stages import ControllerStage, DetectorStage, EstimatorStage


def stage_costs(plan: GraphPlan, out: dict[str, np.ndarray], repeats: int) -> dict[str, float]:
    """Thread CPU per step of each stage fed alone with what it saw in the loop (``out``): the
    plant with the recorded commands, the encoder(s) with the plant's states, the estimator
    and the detector with the recorded encoder and estimator outputs, the controller with the
    recorded demand, speed and detector outputs; the rest of a loop step is the loop's own.
    Each stage's result is checked against the loop's, so the replay is the loop's work."""
    p = {n.name: n.parameters for n in plan.nodes}
    n = len(out["t"])
    col = {k: v.tolist() for k, v in out.items()}
    t = col["t"]
    best: dict[str, float] = {}

    def timed(name: str, work: Callable[[], list]) -> list:
        result: list = []
        for _ in range(repeats):
            c0 = time.thread_time()
            result = work()
            cost = (time.thread_time() - c0) / n * 1e6
            best[name] = min(best.get(name, math.inf), cost)
        return result

    def plant_run() -> list:
        plant = plant_from_parameters(p["plant"])
        return [plant.advance(c)[I_THETA_R] for c in col["command"][:-1]]

    assert timed("plant", plant_run) == col["theta_right"][1:]
    sources = [("encoder", p["encoder"])]
    if "trailer_encoder" in p:
        sources.append(("trailer", p["trailer_encoder"]))
    replayed: dict[str, list] = {}
    for name, params in sources:
        replayed[name] = timed(
            name,
            lambda params=params: [
                e.step(t[k], th, om, x, v)
                for e in [EncoderStage.from_parameters(params)]
                for k, th, om, x, v in zip(
                    range(n),
                    col["theta_right"],
                    col["omega_right"],
                    col["vehicle_position"],
                    col["vehicle_speed"],
                    strict=True,
                )
            ],
        )
    enc = replayed["encoder"]
    assert [o.speed.omega for o in enc] == col["omega_measured"]
    driver = DriverStage.from_parameters(p["driver"])
    timed(
        "driver", lambda: [driver.torque(a, w) for a, w in zip(t, col["rotor_speed"], strict=True)]
    )
    est = timed(
        "estimator",
        lambda: [
            s.step(o.speed.omega, o.speed.valid, o.fresh)
            for s in [EstimatorStage.from_parameters(p["estimator"])]
            for o in enc
        ],
    )
    assert [e.torsional_torque for e in est] == col["torsional_torque"]
    det_stage = DetectorStage.from_parameters(p["detector"])
    if det_stage.uses_plant_state:
        inputs = [
            {"shaft_torque": a, "omega_right": b, "omega_left": c}
            for a, b, c in zip(
                col["shaft_torque"], col["omega_right"], col["omega_left"], strict=True
            )
        ]
    else:
        inputs = [{"estimated_torque": e.torsional_torque} for e in est]
    vib = timed(
        "detector",
        lambda: [
            d.step(**x) for d in [DetectorStage.from_parameters(p["detector"])] for x in inputs
        ],
    )
    assert [v.magnitude for v in vib] == col["magnitude"]
    ref = [(math.nan, False)] * n
    if "trailer" in replayed:
        ref = [(r.speed.omega, r.speed.valid) for r in replayed["trailer"]]
    demand = col["driver_demand"]
    cmds = timed(
        "controller",
        lambda: [
            c.step(
                t[k],
                demand[k],
                enc[k].speed.omega,
                enc[k].speed.valid,
                vib[k].magnitude,
                vib[k].slip,
                ref[k][0],
                ref[k][1],
                time_since_last_edge=enc[k].speed.time_since_last_edge_s,
            )
            for c in [ControllerStage.from_parameters(p["controller"])]
            for k in range(n)
        ],
    )
    assert [c.command for c in cmds] == col["command"]
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="S2")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--controllers", nargs="+", default=list(controller_names()))
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument(
        "--stages", action="store_true", help="also time each stage alone (see stage_costs)"
    )
    ap.add_argument("--save", metavar="NPZ", help="write every controller's arrays")
    ap.add_argument("--check", metavar="NPZ", help="compare with arrays written by --save")
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    rows = []
    arrays = {}
    for controller in args.controllers:
        scenario = load_scenario(args.scenario).with_controller(controller)
        plan = build_plan(scenario, record=False)
        out = run_core_loop(plan)
        cpus = []
        for _ in range(args.repeats):
            plan = build_plan(scenario, record=False)
            c0 = time.thread_time()
            out = run_core_loop(plan)
            cpus.append(time.thread_time() - c0)
        cpu = statistics.median(cpus)
        rows.append(
            {
                "controller": controller,
                "cpu_s": cpu,
                "us_per_step": cpu / len(out["t"]) * 1e6,
                "x_real_time_per_core": scenario.duration_s / cpu,
                "cpu_s_all": cpus,
            }
        )
        if args.stages:
            rows[-1]["stages_us_per_step"] = stage_costs(plan, out, args.repeats)
        arrays.update({f"{controller}/{k}": v for k, v in out.items()})
    load_after = os.getloadavg()[0]
    print(f"{args.scenario}, {args.repeats} runs each, CPU time of this thread (median)")
    print(f"{'controller':<22} {'CPU s':>7} {'us/step':>8} {'x real time/core':>17}")
    for r in rows:
        print(
            f"{r['controller']:<22} {r['cpu_s']:7.3f} {r['us_per_step']:8.1f} "
            f"{r['x_real_time_per_core']:17.1f}"
        )
    if args.stages:
        print("per stage, us/step (each stage alone on the loop's recorded inputs, best of runs)")
        names = list(dict.fromkeys(n for r in rows for n in r["stages_us_per_step"]))
        print(f"{'controller':<22} " + " ".join(f"{n:>10}" for n in names))
        for r in rows:
            cost = r["stages_us_per_step"]
            cells = (f"{cost[n]:10.2f}" if n in cost else f"{'-':>10}" for n in names)
            print(f"{r['controller']:<22} " + " ".join(cells))
    print(f"load average {load_before:.2f} -> {load_after:.2f}")
    status = 0
    if args.save:
        np.savez(args.save, **arrays)
    if args.check:
        ref = np.load(args.check)
        bad = [k for k in ref.files if k in arrays and not np.array_equal(ref[k], arrays[k])]
        missing = [k for k in ref.files if k not in arrays]
        print(
            f"bit-identical to {args.check}: {not bad} ({len(ref.files)} arrays; differ: "
            f"{bad[:5]}; missing: {missing[:5]})"
        )
        status = 1 if bad else 0
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {"rows": rows, "load_before": load_before, "load_after": load_after}, indent=2
            )
            + "\n",
            encoding="utf-8",
        )
    return status


if __name__ == "__main__":
    raise SystemExit(main())
