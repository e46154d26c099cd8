"""`readhesion campaign`: run a scenario x controller matrix through the ROS 2 graph, report.

The matrix is a sweep spec (:func:`spec_for`) run by the sweep engine's graph engine on a local
Dask cluster of ``--jobs`` workers: every run is a child process of `readhesion run` (one rclpy
context per process, never forked; each run takes its own ROS domain from
readhesion_common.domains), so a crash or a hang in one run cannot take the others down. The
sweep table lands in DIR/sweep.parquet and DIR/sweep.csv. Each run writes
DIR/runs/<scenario>/<controller>/{bag, summary.json, kpis.json, run_overview.png, log.txt};
the campaign then writes DIR/report.md (one KPI row per run, the thesis's figures beside the
matching cases, the plots linked, the wall time) and DIR/report.json.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

from readhesion_analysis.campaign import RunOutcome, write_report

DEFAULT_SCENARIOS = tuple(f"S{i}" for i in range(1, 15))
DEFAULT_TIMEOUT_S = 7200.0
"""Per-run limit: the in-process graph runs at 0.03-0.3 x real time on a loaded 2-core machine,
so an 8 s scenario can take several minutes; two hours means 'hung', not 'slow'."""


def spec_for(
    scenarios: list[str],
    controllers: list[str],
    duration: float | None,
    timeout_s: float,
    processes: bool,
) -> Any:
    """The matrix as a sweep spec: graph engine, bags and plots kept."""
    from readhesion_bringup.sweep.spec import SweepSpec

    return SweepSpec(
        name="campaign",
        description="scenario x controller matrix through the ROS 2 graph",
        scenarios=list(scenarios),
        controllers=list(controllers),
        engine="graph",
        keep="bags",
        plots=True,
        placement="processes" if processes else "in-process",
        duration_s=duration,
        timeout_s=timeout_s,
    )


def outcome_of(row: dict[str, Any], description: str) -> RunOutcome:
    """A matrix cell from its sweep row (the figures `readhesion check` gives its bag)."""
    from readhesion_analysis import report
    from readhesion_bringup.sweep.engine import KPI_NAMES

    out_dir = str(row.get("run_dir") or "")
    o = RunOutcome(str(row["scenario"]), str(row["controller"]), out_dir)
    o.exit_code = row.get("exit_code")
    o.wall_s = row.get("wall_s")
    o.sim_wall_s = row.get("graph_wall_s")
    o.real_time_factor = row.get("real_time_factor")
    o.invariants = row.get("invariants")
    if row.get("t_event_s") is not None or row.get("peak_torsional_torque_Nm") is not None:
        o.kpis = {k: row.get(k) for k in KPI_NAMES}
        o.kpis["t_event_s"] = row.get("t_event_s")
    o.detections_after_event = row.get("detections_after_event")
    png = Path(out_dir) / "run_overview.png"
    o.plot = str(png) if out_dir and png.is_file() else None
    o.error = str(row.get("error") or "")
    o.description = description
    o.thesis_figure, o.thesis_comparison = report.thesis_comparison(
        o.scenario, o.controller, o.kpis, o.detections_after_event
    )
    o.status = "timeout" if o.error.startswith("no result within") else str(row.get("status"))
    return o


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument(
        "--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="S1..S14 or YAML files"
    )
    parser.add_argument(
        "--controllers", nargs="+", metavar="C", help="registered controller names (all)"
    )
    parser.add_argument(
        "--jobs", type=int, default=max(1, (os.cpu_count() or 2) // 2), help="Dask workers"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/campaign"))
    parser.add_argument("--duration", type=float, help="override every scenario's duration [s]")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, help="per run [s]")
    parser.add_argument(
        "--resume", action="store_true", help="keep runs already in DIR/sweep.parquet"
    )
    parser.add_argument("--processes", action="store_true", help="one process per node")


def _label(scenario: str) -> str:
    return Path(scenario).stem if Path(scenario).suffix else scenario


def run(args: argparse.Namespace) -> int:
    """Run the matrix, report; exit 0 when every run passed its checks, else 1."""
    from readhesion_bringup.scenario import load_scenario
    from readhesion_bringup.sweep.runner import run_sweep
    from readhesion_bringup.sweep.spec import expand

    if not 1 <= args.jobs <= 64:
        raise ValueError(f"--jobs {args.jobs}: must be in [1, 64]")
    if args.duration is not None and not 0 < args.duration <= 600:
        raise ValueError(f"--duration {args.duration}: must be in (0, 600] s")
    from readhesion_controller.registry import controller_names

    args.controllers = args.controllers or list(controller_names())
    for name in args.scenarios:
        for controller in args.controllers:  # one-line ScenarioError before anything starts
            load_scenario(name).with_controller(controller)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    matrix = [(_label(s), c) for s in args.scenarios for c in args.controllers]
    print(
        f"campaign: {len(matrix)} runs ({len(args.scenarios)} scenarios x "
        f"{len(args.controllers)} controllers), {args.jobs} at a time, into {out}",
        flush=True,
    )
    runs = expand(
        spec_for(args.scenarios, args.controllers, args.duration, args.timeout, args.processes)
    )
    descriptions = {r.index: r.scenario.description for r in runs}
    started = time.monotonic()

    def report_progress(row: dict[str, Any], done: int, total: int) -> None:
        o = outcome_of(row, "")
        k = o.kpis or {}
        peak = k.get("peak_creepage")
        rec = k.get("recovery_time_s")
        elapsed = time.monotonic() - started
        print(
            f"[{done}/{total}] {o.scenario}/{o.controller}: {o.status}"
            f" in {o.wall_s or 0:.0f} s; peak creepage "
            f"{'-' if peak is None else f'{peak:.3g}'}, recovery "
            f"{'-' if rec is None else f'{rec:.3g} s'}; campaign {elapsed:.0f} s",
            flush=True,
        )

    sweep = run_sweep(
        runs, out, workers=args.jobs, resume=args.resume, progress=False, on_row=report_progress
    )
    outcomes = {
        (o.scenario, o.controller): o
        for o in (outcome_of(r, descriptions[r["index"]]) for r in sweep.rows)
    }
    wall = time.monotonic() - started
    ordered = [outcomes[m] for m in matrix]
    text = (
        f"--scenarios {' '.join(args.scenarios)} --controllers {' '.join(args.controllers)} "
        f"--jobs {args.jobs} --out {out}"
        + (f" --duration {args.duration:g}" if args.duration is not None else "")
    )
    md, js = write_report(out, ordered, wall, text, args.jobs)
    print(f"campaign wall time {wall:.1f} s; report: {md} and {js}")
    return 0 if all(o.status == "ok" for o in ordered) else 1
