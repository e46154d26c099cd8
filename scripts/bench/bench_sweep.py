#!/usr/bin/env python3
"""Benchmark of the sweep engine (core engine, S2 for 8 s, thesis controller, one seed of the
encoder's pitch error and jitter per row, so every row calibrates and runs anew).

- ``--rows N --workers W``: N rows on a local cluster of W workers, cluster start included;
  prints wall time, runs per minute and the load average before and after.
- ``--scaling R``: R rows on 1 worker, then on 2 workers (each cluster warmed up with one row per
  worker first, so start-up is not counted), alternated ``--repeat`` times; prints each
  throughput and the 2-worker / 1-worker ratio. The machine is shared: read the load average.

    .venv/bin/python scripts/bench/bench_sweep.py --rows 1000 --workers 2 [--json PATH]
    .venv/bin/python scripts/bench/bench_sweep.py --scaling 40 [--repeat 2]
Not a unit test.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path


def make_runs(rows: int, start: int = 0) -> list:
    """rows S2 runs of 8 s, seeds start.. (encoder pitch error 6.3e-4 rad, jitter 2 us)."""
    from readhesion_bringup.sweep.spec import expand, spec_from_dict

    spec = spec_from_dict(
        {
            "name": "bench",
            "scenarios": ["S2"],
            "controllers": ["thesis"],
            "set": {"speed_sensor.pitch_error_rms_rad": 6.3e-4, "speed_sensor.jitter_rms_s": 2e-6},
            "seeds": {"count": rows, "start": start},
        }
    )
    return expand(spec)


def sweep_wall(rows: int, workers: int) -> dict:
    """One cold sweep: cluster start, rows, table."""
    from readhesion_bringup.sweep.runner import run_sweep

    runs = make_runs(rows)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_sweep(runs, Path(tmp), workers=workers, progress=True)
    failed = len(result.failed)
    return {
        "rows": rows,
        "workers": workers,
        "wall_s": result.wall_s,
        "runs_per_min": rows / result.wall_s * 60,
        "failed": failed,
        "sim_s": sum(r.get("sim_s") or 0.0 for r in result.rows),
        "worker_cpu_s": sum(r.get("cpu_s") or 0.0 for r in result.rows),
        "load_before": result.load_before[0],
        "load_after": result.load_after[0],
    }


def warm_throughput(rows: int, workers: int, offset: int) -> tuple[float, float, float]:
    """(rows per second, worker CPU s per row, client + scheduler CPU s per row) on a warmed
    cluster of ``workers`` single-threaded workers."""
    from distributed import Client, LocalCluster

    from readhesion_bringup.sweep.runner import run_sweep

    with (
        LocalCluster(n_workers=workers, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
        tempfile.TemporaryDirectory() as tmp,
    ):
        run_sweep(
            make_runs(workers, 100000 + offset), Path(tmp) / "warm", progress=False, client=client
        )
        t0 = time.monotonic()
        c0 = time.process_time()
        result = run_sweep(make_runs(rows, offset), Path(tmp) / "b", progress=False, client=client)
        wall = time.monotonic() - t0
        client_cpu = time.process_time() - c0
    assert not result.failed, result.failed[0]["error"]
    worker_cpu = sum(r["cpu_s"] for r in result.rows) / rows
    return rows / wall, worker_cpu, client_cpu / rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scaling", type=int, default=0, metavar="R")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args()
    out: dict = {"host": os.uname().nodename, "cpus": os.cpu_count()}
    if args.rows:
        out["sweep"] = r = sweep_wall(args.rows, args.workers)
        print(
            f"{r['rows']} rows on {r['workers']} workers: {r['wall_s']:.1f} s wall "
            f"({r['runs_per_min']:.0f} runs/min), {r['failed']} failed; "
            f"{r['sim_s'] / max(r['worker_cpu_s'], 1e-9):.1f}x real time per worker CPU s; "
            f"load {r['load_before']:.2f} -> {r['load_after']:.2f}"
        )
    if args.scaling:
        pairs = []
        for k in range(args.repeat):
            load = os.getloadavg()[0]
            one, cpu1, client1 = warm_throughput(args.scaling, 1, 1000 * k)
            two, cpu2, client2 = warm_throughput(args.scaling, 2, 1000 * k + 500)
            pairs.append(
                {
                    "one": one,
                    "two": two,
                    "ratio": two / one,
                    "worker_cpu_per_row": [cpu1, cpu2],
                    "client_cpu_per_row": [client1, client2],
                    "load": load,
                    "load_after": os.getloadavg()[0],
                }
            )
            print(
                f"pair {k}: 1 worker {one * 60:.1f} runs/min, 2 workers {two * 60:.1f} runs/min,"
                f" ratio {two / one:.2f}; worker CPU per row {cpu1:.3f} / {cpu2:.3f} s, client "
                f"{client1 * 1e3:.0f} / {client2 * 1e3:.0f} ms; load {load:.2f} -> "
                f"{os.getloadavg()[0]:.2f}"
            )
        out["scaling"] = pairs
        print(f"median ratio {statistics.median(p['ratio'] for p in pairs):.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
