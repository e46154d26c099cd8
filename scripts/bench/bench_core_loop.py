#!/usr/bin/env python3
"""Benchmark of the core loop (readhesion_bringup.core_loop: the graph's stages in one plain
loop) on S2 for 8 s, per controller: CPU seconds of this thread per run (median of --repeats,
after one warm-up run that loads the numba kernels) and the real-time factor per core
(simulated s / CPU s). The plan (with its threshold calibration) is built outside the timing.
Optionally checks that the loop's arrays equal a reference .npz bit for bit (--check) or writes
one (--save). Not a unit test.

    .venv/bin/python scripts/bench/bench_core_loop.py [--repeats 5] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from readhesion_bringup.core_loop import run_core_loop
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import load_scenario
from readhesion_controller.registry import controller_names


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="S2")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--controllers", nargs="+", default=list(controller_names()))
    ap.add_argument("--json", metavar="PATH")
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
            c0 = time.thread_time()
            out = run_core_loop(build_plan(scenario, record=False))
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
        arrays.update({f"{controller}/{k}": v for k, v in out.items()})
    load_after = os.getloadavg()[0]
    print(f"{args.scenario}, {args.repeats} runs each, CPU time of this thread (median)")
    print(f"{'controller':<22} {'CPU s':>7} {'us/step':>8} {'x real time/core':>17}")
    for r in rows:
        print(
            f"{r['controller']:<22} {r['cpu_s']:7.3f} {r['us_per_step']:8.1f} "
            f"{r['x_real_time_per_core']:17.1f}"
        )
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
