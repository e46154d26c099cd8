#!/usr/bin/env python3
"""Benchmark of the sweep engine (core engine, S2 for 8 s, thesis controller, one seed of the
encoder's pitch error and jitter per row, so every row calibrates and runs anew).

- ``--rows N --workers W``: N rows on a local cluster of W workers, cluster start included;
  prints wall time, runs per minute and the load average before and after.
- ``--scaling R``: the same R rows on 1 worker and on 2 workers, ``--repeat`` pairs, the order
  alternating (1-2, 2-1, ...). Each arm starts its own cluster, warms every worker (the sweep's
  WarmUp plugin, then one row per worker) and only then times run_sweep on the R rows, so
  neither arm counts start-up. Prints each arm's throughput, worker CPU per row, how busy the
  workers were, the CPU of this process tree (client, scheduler, nannies, workers) and of every
  other process on the host during the arm, and the 2-worker / 1-worker ratio. The machine may
  be shared: a ratio is only meaningful when the others used next to no CPU. ``--pool`` also
  runs each arm's rows on a plain process pool, the scaling the host gives without Dask.

    .venv/bin/python scripts/bench/bench_sweep.py --rows 1000 --workers 2 [--json PATH]
    .venv/bin/python scripts/bench/bench_sweep.py --scaling 16 [--repeat 3] [--pool]
Not a unit test.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

import psutil

from readhesion_common.host_noise import PROC_STAT, parse_cpu_ticks

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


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


class CpuMeter:
    """CPU seconds used on the host between start() and stop(): by this process and its
    descendants (the cluster: the live ones, and those ended and reaped meanwhile), and by
    every other process (from /proc/stat), plus steal. A descendant alive at start() must not
    end before stop() (it would be counted twice): true of both uses here."""

    def __init__(self) -> None:
        self.me = psutil.Process()

    def _ours(self) -> float:
        ended = resource.getrusage(resource.RUSAGE_CHILDREN)
        total = ended.ru_utime + ended.ru_stime
        for p in [self.me, *self.me.children(recursive=True)]:
            try:
                t = p.cpu_times()
            except psutil.Error:
                continue
            total += t.user + t.system
        return total

    @staticmethod
    def _host() -> tuple[float, float]:
        with open(PROC_STAT, encoding="ascii") as f:
            v = parse_cpu_ticks(f.read())
        busy = v[0] + v[1] + v[2] + v[5] + v[6]
        return busy * TICK_S, v[7] * TICK_S

    def start(self) -> None:
        self.t0, self.ours0, (self.host0, self.steal0) = (
            time.monotonic(),
            self._ours(),
            self._host(),
        )
        self.load0 = os.getloadavg()[0]

    def stop(self) -> dict:
        wall = time.monotonic() - self.t0
        ours = self._ours() - self.ours0
        host, steal = self._host()
        return {
            "wall_s": wall,
            "ours_cores": ours / wall,
            "others_cores": max(0.0, (host - self.host0) - ours) / wall,
            "steal_cores": (steal - self.steal0) / wall,
            "load_before": self.load0,
            "load_after": os.getloadavg()[0],
        }


def sweep_wall(rows: int, workers: int) -> dict:
    """One cold sweep: cluster start, rows, table."""
    from readhesion_bringup.sweep.runner import run_sweep

    runs = make_runs(rows)
    meter = CpuMeter()
    meter.start()
    with tempfile.TemporaryDirectory() as tmp:
        result = run_sweep(runs, Path(tmp), workers=workers, progress=True)
    cpu = meter.stop()
    return {
        "rows": rows,
        "workers": workers,
        "wall_s": result.wall_s,
        "runs_per_min": rows / result.wall_s * 60,
        "failed": len(result.failed),
        "sim_s": sum(r.get("sim_s") or 0.0 for r in result.rows),
        "worker_cpu_s": sum(r.get("cpu_s") or 0.0 for r in result.rows),
        "ours_cores": cpu["ours_cores"],
        "others_cores": cpu["others_cores"],
        "steal_cores": cpu["steal_cores"],
        "load_before": result.load_before[0],
        "load_after": result.load_after[0],
    }


def warm_arm(runs: list, workers: int, warm_start: int) -> dict:
    """run_sweep of ``runs`` on a fresh, warmed cluster of ``workers`` worker processes, the
    one run_sweep starts itself (runner.local_cluster); the figures of the timed part only."""
    from distributed import Client

    from readhesion_bringup.sweep.runner import local_cluster, run_sweep
    from readhesion_bringup.sweep.warm import WarmUp

    with (
        local_cluster(workers, dashboard=False) as cluster,
        Client(cluster) as client,
        tempfile.TemporaryDirectory() as tmp,
    ):
        client.register_plugin(WarmUp())
        run_sweep(make_runs(workers, warm_start), Path(tmp) / "warm", progress=False, client=client)
        meter = CpuMeter()
        meter.start()
        c0 = time.process_time()
        result = run_sweep(runs, Path(tmp) / "timed", progress=False, client=client)
        client_cpu = time.process_time() - c0
        cpu = meter.stop()
    assert not result.failed, result.failed[0]["error"]
    return {
        **arm_figures(workers, result.rows, cpu),
        "client_scheduler_cpu_per_row_ms": client_cpu / len(runs) * 1e3,
    }


def pool_arm(runs: list, workers: int) -> dict:
    """The same rows on a plain process pool (multiprocessing, spawned, each process warmed by
    engine.warm_up, one row at a time): the scaling the host gives without Dask, as a yardstick
    for the Dask arms."""
    import functools
    import multiprocessing

    from readhesion_bringup.sweep.engine import execute, warm_up

    with (
        tempfile.TemporaryDirectory() as tmp,
        multiprocessing.get_context("spawn").Pool(workers, initializer=warm_up) as pool,
    ):
        pool.map(abs, range(workers), chunksize=1)
        meter = CpuMeter()
        meter.start()
        rows = pool.map(functools.partial(execute, out_dir=tmp), runs, chunksize=1)
        cpu = meter.stop()
    return arm_figures(workers, rows, cpu)


def arm_figures(workers: int, rows: list[dict], cpu: dict) -> dict:
    """Throughput and worker CPU of one arm's timed rows (``cpu``: CpuMeter.stop())."""
    worker_cpu = sum(r["cpu_s"] for r in rows)
    return {
        "workers": workers,
        "rows": len(rows),
        "runs_per_min": len(rows) / cpu["wall_s"] * 60,
        "worker_cpu_per_row_s": worker_cpu / len(rows),
        "worker_busy": worker_cpu / (cpu["wall_s"] * workers),
        "rows_per_worker": rows_per_worker(rows),
        **cpu,
    }


def rows_per_worker(rows: list[dict]) -> list[int]:
    """How many rows each worker process ran (the ``worker`` column), fewest first."""
    count: dict[str, int] = {}
    for r in rows:
        count[r["worker"]] = count.get(r["worker"], 0) + 1
    return sorted(count.values())


def _arm_line(a: dict) -> str:
    return (
        f"{a['workers']} worker{'s' if a['workers'] > 1 else ' '}: "
        f"{a['runs_per_min']:6.1f} runs/min"
        f" ({a['rows']} rows in {a['wall_s']:.2f} s, per worker {a['rows_per_worker']}), worker "
        f"CPU {a['worker_cpu_per_row_s']:.3f} s/row, workers busy {a['worker_busy']:.0%}"
        + (
            f", client+scheduler {a['client_scheduler_cpu_per_row_ms']:.1f} ms/row"
            if "client_scheduler_cpu_per_row_ms" in a
            else ""
        )
        + f"; cores used: this sweep "
        f"{a['ours_cores']:.2f}, other processes {a['others_cores']:.2f}, steal "
        f"{a['steal_cores']:.2f}; load {a['load_before']:.2f} -> {a['load_after']:.2f}"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scaling", type=int, default=0, metavar="R")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument(
        "--pool",
        action="store_true",
        help="--scaling: also run each arm on a plain process pool (the host's own scaling)",
    )
    ap.add_argument("--json", metavar="PATH")
    args = ap.parse_args()
    out: dict = {"host": os.uname().nodename, "cpus": os.cpu_count()}
    if args.rows:
        out["sweep"] = r = sweep_wall(args.rows, args.workers)
        print(
            f"{r['rows']} rows on {r['workers']} workers: {r['wall_s']:.1f} s wall "
            f"({r['runs_per_min']:.0f} runs/min), {r['failed']} failed; "
            f"{r['sim_s'] / max(r['worker_cpu_s'], 1e-9):.1f}x real time per worker CPU s; "
            f"cores used: this sweep {r['ours_cores']:.2f}, other processes "
            f"{r['others_cores']:.2f}, steal {r['steal_cores']:.2f}; "
            f"load {r['load_before']:.2f} -> {r['load_after']:.2f}"
        )
    if args.scaling:
        runs = make_runs(args.scaling)
        pairs = []
        for k in range(args.repeat):
            order = (1, 2) if k % 2 == 0 else (2, 1)
            arms = {w: warm_arm(runs, w, 100000 + 1000 * k + 100 * w) for w in order}
            ratio = arms[2]["runs_per_min"] / arms[1]["runs_per_min"]
            pair = {"order": list(order), "one": arms[1], "two": arms[2], "ratio": ratio}
            print(f"pair {k} (order {order[0]}-{order[1]}): ratio {ratio:.2f}")
            for w in order:
                print("  Dask " + _arm_line(arms[w]))
            if args.pool:
                pool = {w: pool_arm(runs, w) for w in order}
                pair["pool"] = {str(w): a for w, a in pool.items()}
                pair["pool_ratio"] = pool[2]["runs_per_min"] / pool[1]["runs_per_min"]
                for w in order:
                    print("  pool " + _arm_line(pool[w]))
                print(f"  plain process pool ratio {pair['pool_ratio']:.2f}")
            pairs.append(pair)
        out["scaling"] = pairs
        ratios = [p["ratio"] for p in pairs]
        others = [max(p["one"]["others_cores"], p["two"]["others_cores"]) for p in pairs]
        print(
            f"median ratio {statistics.median(ratios):.2f} "
            f"(pairs {', '.join(f'{r:.2f}' for r in ratios)});"
            f" other processes used up to {max(others):.2f} cores during an arm "
            f"(of {os.cpu_count()})"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
