"""`readhesion bench`: where the time goes, measured in one run and reported as ratios.

Rows: the plant core alone (switched and averaged inverter), the bare message ring with as
many hops as the lockstep loop (plant -> encoder -> estimator -> detector -> controller ->
plant: 5), the full graph in lockstep in one process with recording, and the same with every
node in its own process. Every row runs the same number of 1 ms steps of the same scenario, so
per-step costs compare directly; machines here are shared, so trust the ratios of one run more
than any absolute figure. The ring and the one-process graph run ``--repeat`` times, alternated,
and the table gives each row's median (the pairs' ratios are printed too); so does the
one-process graph with the live view on (``--foxglove``) and a viewer process subscribed to
the topics the Foxglove layout shows, and to every topic: the cost a running Foxglove app adds.
The one-process rows also give their CPU time (this process, all threads), which another
program on the machine disturbs far less than wall time; the multi-process row has wall time
only (its CPU is spread over seven processes).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

LOOP_HOPS = 5
LIVE_ROW_LAYOUT = "graph, lockstep, one process, + live view (layout's topics)"
LIVE_ROW_ALL = "graph, lockstep, one process, + live view (every topic)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument(
        "--scenario", help="scenario to run (default S1; with --realtime S2, for its KPIs)"
    )
    parser.add_argument(
        "--seconds",
        type=float,
        help="simulated seconds per row (default 3; with --realtime the scenario's duration)",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="instead: each placement in real time (lateness, command ages, latency, slips, "
        "CPU, KPIs beside lockstep); see docs/realtime.md",
    )
    parser.add_argument(
        "--placements",
        default="in-process,rig-dut,processes",
        help="--realtime: placements to run, comma-separated (default all three)",
    )
    parser.add_argument(
        "--hog", type=int, metavar="CPU", help="--realtime: a busy loop pinned to this CPU"
    )
    parser.add_argument(
        "--rt-priority",
        type=int,
        metavar="N",
        help="--realtime: SCHED_FIFO priority N and mlockall (as `run --rt-priority`)",
    )
    parser.add_argument("--cpus", help="--realtime: CPU affinity of the runs, e.g. 0-1")
    parser.add_argument(
        "--floor-work-ms",
        type=float,
        default=0.5,
        help="--realtime: CPU work per step of the host-floor loop when no in-process run "
        "gives it (default 0.5; otherwise the in-process run's CPU per step)",
    )
    parser.add_argument(
        "--no-floor",
        action="store_true",
        help="--realtime: leave out the host-floor loop (the pacer alone, no ROS)",
    )
    parser.add_argument("--json", type=Path, help="write the figures here as JSON")
    parser.add_argument("--skip-processes", action="store_true", help="skip the multi-process row")
    parser.add_argument(
        "--repeat",
        type=int,
        default=None,
        help="ring and one-process graph runs, alternated; medians reported (default 3); "
        "--realtime: runs of each placement (default 1)",
    )


def plant_alone(scenario: Any, inverter: str, steps: int) -> tuple[float, float]:
    """Wall and CPU seconds for ``steps`` plant steps with the scenario's plant, no ROS."""
    from readhesion_bringup.core_loop import plant_from_parameters
    from readhesion_bringup.plan import plant_node_parameters

    values = plant_node_parameters(replace(scenario, inverter=inverter))
    plant = plant_from_parameters(values)
    plant.step(0.0)  # compile / load the numba cache outside the timing
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        plant.step(1000.0)
    return time.perf_counter() - t0, time.process_time() - c0


def graph_row(scenario: Any, placement: str, live: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Run the recorded lockstep graph; the plant's own step-loop wall time. ``live``: with the
    live view on and a viewer subscribed to these topics (() = every topic); the summary gets
    ``viewer_messages``, what it received."""
    from readhesion_bringup.runner import run_scenario
    from readhesion_recording.live import free_port

    with tempfile.TemporaryDirectory(prefix="readhesion_bench_") as tmp:
        if live is None:
            summary = run_scenario(scenario, Path(tmp), placement=placement)
        else:
            port = free_port()
            # The viewer is a process of its own, as the Foxglove app is.
            viewer = subprocess.Popen(
                [sys.executable, "-m", "readhesion_recording.live", str(port), *live],
                stdout=subprocess.PIPE,
                text=True,
            )
            assert viewer.stdout is not None
            viewer.stdout.readline()  # "watching PORT": it handles SIGINT from now on
            try:
                summary = run_scenario(scenario, Path(tmp), placement=placement, live_port=port)
            finally:
                viewer.send_signal(signal.SIGINT)
                out, _ = viewer.communicate(timeout=30)
            lines = out.strip().splitlines()
            got = json.loads(lines[-1]) if lines else {"error": "the viewer printed nothing"}
            if got["error"]:
                raise RuntimeError(f"bench live view: {got['error']}")
            summary["viewer_messages"] = got["messages"]
    if summary["error"]:
        raise RuntimeError(f"bench {placement}: {summary['error']}")
    return summary


def run(args: argparse.Namespace) -> int:
    """Measure every row, print the table, write JSON."""
    from readhesion_bringup.ring import run_ring_in_process
    from readhesion_bringup.scenario import load_scenario

    if args.seconds is not None and not 0.1 <= args.seconds <= 60:
        raise ValueError(f"--seconds {args.seconds}: must be in [0.1, 60]")
    if args.repeat is None:
        args.repeat = 1 if args.realtime else 3
    if not 1 <= args.repeat <= 20:
        raise ValueError(f"--repeat {args.repeat}: must be in [1, 20]")
    if args.realtime:
        from readhesion_bringup.rt_bench import run_realtime_bench

        if args.hog is not None and not 0 <= args.hog < (os.cpu_count() or 1):
            raise ValueError(f"--hog {args.hog}: no such CPU")
        args.scenario = args.scenario or "S2"
        return run_realtime_bench(args)
    args.seconds = 3.0 if args.seconds is None else args.seconds
    scenario = replace(load_scenario(args.scenario or "S1"), duration_s=args.seconds)
    steps = round(args.seconds * 1000)
    rows: dict[str, dict[str, Any]] = {}
    for inverter in ("switched", "averaged"):
        wall, cpu = plant_alone(scenario, inverter, steps)
        rows[f"plant core, {inverter} inverter"] = {"wall_s": wall, "cpu_s": cpu}
    from readhesion_bringup.foxglove_layout import layout_topics

    viewers = {LIVE_ROW_LAYOUT: tuple(layout_topics()), LIVE_ROW_ALL: ()}
    rings, graphs = [], []
    lives: dict[str, list[dict[str, Any]]] = {name: [] for name in viewers}
    for _ in range(args.repeat):  # alternated, so a slow spell of the machine hits every row
        rings.append(run_ring_in_process(LOOP_HOPS, steps))
        graphs.append(graph_row(scenario, "in-process"))
        for name, topics in viewers.items():
            lives[name].append(graph_row(scenario, "in-process", live=topics))
    ring = {key: statistics.median(r[key] for r in rings) for key in ("wall_s", "cpu_s")}
    rows[f"bare ring, {LOOP_HOPS} hops, one process"] = {
        **ring,
        "runs_wall_s": [r["wall_s"] for r in rings],
    }
    rows["graph, lockstep, one process, recording"] = {
        "wall_s": statistics.median(g["wall_s"] for g in graphs),
        "cpu_s": statistics.median(g["cpu_s"] for g in graphs),
        "runs_wall_s": [g["wall_s"] for g in graphs],
        "x_ring_per_pair": [g["wall_s"] / r["wall_s"] for g, r in zip(graphs, rings, strict=True)],
        "messages": sum(graphs[-1]["message_counts"].values()),
    }
    for name, runs in lives.items():
        rows[name] = {
            "wall_s": statistics.median(g["wall_s"] for g in runs),
            "cpu_s": statistics.median(g["cpu_s"] for g in runs),
            "runs_wall_s": [g["wall_s"] for g in runs],
            "x_graph_per_pair": [
                v["wall_s"] / g["wall_s"] for v, g in zip(runs, graphs, strict=True)
            ],
            "messages": sum(runs[-1]["message_counts"].values()),
            "viewer_topics": list(viewers[name]) or "all",
            "viewer_messages": runs[-1]["viewer_messages"],
        }
    if not args.skip_processes:
        summary = graph_row(scenario, "processes")
        rows["graph, lockstep, one process per node, recording"] = {
            "wall_s": summary["wall_s"],
            "messages": sum(summary["message_counts"].values()),
        }
    for row in rows.values():
        row["per_step_us"] = 1e6 * row["wall_s"] / steps
        row["real_time_factor"] = args.seconds / row["wall_s"]
        row["x_ring"] = row["wall_s"] / ring["wall_s"]
        if "cpu_s" in row:
            row["cpu_per_step_us"] = 1e6 * row["cpu_s"] / steps
            row["cpu_x_ring"] = row["cpu_s"] / ring["cpu_s"]
    print(f"{steps} steps of {scenario.name}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    print(
        f"{'row':<58} {'us/step':>8} {'x real time':>11} {'x ring':>7}"
        f" {'CPU us/step':>11} {'CPU x ring':>10}"
    )
    for name, row in rows.items():
        cpu_text = (
            f" {row['cpu_per_step_us']:>11.1f} {row['cpu_x_ring']:>10.2f}"
            if "cpu_s" in row
            else f" {'-':>11} {'-':>10}"
        )
        print(
            f"{name:<58} {row['per_step_us']:>8.1f} {row['real_time_factor']:>11.2f} "
            f"{row['x_ring']:>7.2f}{cpu_text}"
        )
    pairs = rows["graph, lockstep, one process, recording"]["x_ring_per_pair"]
    print(
        f"one-process graph / ring, each of {args.repeat} alternated pairs: "
        + ", ".join(f"{x:.2f}" for x in pairs)
        + " (the table: medians of each row)"
    )
    for name in viewers:
        live = rows[name]
        print(
            f"{name} / without, each pair: "
            + ", ".join(f"{x:.2f}" for x in live["x_graph_per_pair"])
            + f"; the viewer received {live['viewer_messages']} messages"
            f" (recorded: {live['messages']})"
        )
    if args.json:
        args.json.write_text(
            json.dumps(
                {"scenario": scenario.name, "steps": steps, "load": os.getloadavg(), "rows": rows},
                indent=2,
            )
        )
    return 0
