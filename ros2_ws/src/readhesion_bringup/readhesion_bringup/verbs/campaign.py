"""`readhesion campaign`: run a scenario x controller matrix through the ROS 2 graph, report.

Every run is a child process of `readhesion run` (one rclpy context per process, never forked;
each run takes its own ROS domain from readhesion_common.domains), so a crash or a hang in one
run cannot take the others down. ``--jobs`` children run at once. Each run writes
DIR/runs/<scenario>/<controller>/{bag, summary.json, kpis.json, run_overview.png, log.txt};
the campaign then writes DIR/report.md (one KPI row per run, the thesis's figures beside the
matching cases, the plots linked, the wall time) and DIR/report.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from readhesion_bringup.scenario import CONTROLLERS

DEFAULT_SCENARIOS = tuple(f"S{i}" for i in range(1, 11))
DEFAULT_TIMEOUT_S = 7200.0
"""Per-run limit: the in-process graph runs at 0.03-0.3 x real time on a loaded 2-core machine,
so an 8 s scenario can take several minutes; two hours means 'hung', not 'slow'."""


@dataclass
class RunOutcome:
    """One cell of the matrix after its run."""

    scenario: str
    controller: str
    out_dir: str
    exit_code: int | None = None
    status: str = "pending"  # ok | invariants-failed | failed | timeout | skipped-existing
    wall_s: float | None = None
    sim_wall_s: float | None = None
    real_time_factor: float | None = None
    invariants: bool | None = None
    kpis: dict[str, Any] | None = None
    detections_after_event: int | None = None
    plot: str | None = None
    error: str = ""
    thesis_figure: str = ""
    thesis_comparison: str = ""
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def count_detections(bag_dir: Path, t_event: float | None) -> int | None:
    """Slip detections at or after t_event, from the bag (None if unreadable): rising edges of
    the controller's own slip state (TorqueCommand.mode == 'reducing', as `check` judges it),
    or of the detector's flag for a controller that reports no mode."""
    if t_event is None:
        return None
    try:
        import numpy as np

        from readhesion_bringup.bag import BagError, read_bag
        from readhesion_bringup.verbs.check import controller_reducing

        run = read_bag(bag_dir, topics=["/controller/torque_command", "/detector/vibration"])
        reducing = controller_reducing(run)
        if reducing is None:
            data = run.topics["/detector/vibration"]
            stamps, first = np.unique(data.stamp_ns, return_index=True)
            reducing = stamps, np.asarray(data.fields["slip"], dtype=bool)[first]
    except (BagError, KeyError, OSError):
        return None
    stamps, flag = reducing
    t = stamps / 1e9
    prev = np.concatenate(([False], flag[:-1]))
    edges = np.flatnonzero(flag & ~prev)
    return int(np.sum(t[edges] >= t_event - 1e-9))


def collect(outcome: RunOutcome) -> RunOutcome:
    """Fill an outcome from the files its run wrote."""
    from readhesion_bringup import report

    out = Path(outcome.out_dir)
    summary_path, kpis_path = out / "summary.json", out / "kpis.json"
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
        outcome.sim_wall_s = summary.get("wall_s")
        outcome.real_time_factor = summary.get("real_time_factor")
        outcome.description = summary.get("description", "")
        if summary.get("error"):
            outcome.error = str(summary["error"])
    if kpis_path.is_file():
        checked = json.loads(kpis_path.read_text(encoding="utf-8"))
        outcome.invariants = bool(checked.get("invariants"))
        outcome.kpis = checked.get("kpis")
    png = out / "run_overview.png"
    outcome.plot = str(png) if png.is_file() else None
    t_event = outcome.kpis.get("t_event_s") if outcome.kpis else None
    outcome.detections_after_event = count_detections(out / "bag", t_event)
    outcome.thesis_figure, outcome.thesis_comparison = report.thesis_comparison(
        outcome.scenario, outcome.controller, outcome.kpis, outcome.detections_after_event
    )
    if outcome.status == "pending":
        if outcome.exit_code == 0:
            outcome.status = "ok"
        elif outcome.exit_code == 1 and outcome.invariants is False:
            outcome.status = "invariants-failed"
        else:
            outcome.status = "failed"
    return outcome


def child_environment() -> dict[str, str]:
    """This process's environment with its import path, so the child `readhesion run` imports
    the very same modules (pytest's pythonpath, a source tree, or the installed workspace)."""
    env = dict(os.environ)
    paths = [p for p in sys.path if p and Path(p).is_dir()]
    old = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = os.pathsep.join(paths + ([old] if old else []))
    return env


def run_one(
    scenario: str,
    controller: str,
    out_dir: Path,
    duration: float | None,
    timeout_s: float,
    processes: bool = False,
) -> RunOutcome:
    """`readhesion run` in a child process (output to out_dir/log.txt)."""
    outcome = RunOutcome(scenario, controller, str(out_dir))
    if out_dir.exists():
        shutil.rmtree(out_dir)
    out_dir.mkdir(parents=True)
    cmd = [
        sys.executable,
        "-m",
        "readhesion_bringup.cli",
        "run",
        scenario,
        "--controller",
        controller,
        "--out",
        str(out_dir),
    ]
    if duration is not None:
        cmd += ["--duration", repr(duration)]
    if processes:
        cmd.append("--processes")
    started = time.monotonic()
    with open(out_dir / "log.txt", "w", encoding="utf-8") as log:
        try:
            proc = subprocess.run(
                cmd,
                stdout=log,
                stderr=subprocess.STDOUT,
                timeout=timeout_s,
                check=False,
                env=child_environment(),
            )
            outcome.exit_code = proc.returncode
        except subprocess.TimeoutExpired:
            outcome.status = "timeout"
            outcome.error = f"no result within {timeout_s:g} s"
    outcome.wall_s = time.monotonic() - started
    collect(outcome)
    if outcome.status == "failed" and not outcome.error:
        tail = (out_dir / "log.txt").read_text(encoding="utf-8", errors="replace").strip()
        outcome.error = tail.splitlines()[-1] if tail else f"exit code {outcome.exit_code}"
    return outcome


def _rel(path: str | None, base: Path) -> str | None:
    if path is None:
        return None
    try:
        return os.path.relpath(path, base)
    except ValueError:
        return path


def write_report(
    out: Path, outcomes: list[RunOutcome], wall_s: float, args_text: str, jobs: int
) -> tuple[Path, Path]:
    """DIR/report.md and DIR/report.json."""
    from readhesion_bringup import report

    headers = [
        "scenario",
        "controller",
        "status",
        "invariants",
        *report.kpi_headers(),
        "detections",
        "run wall s",
        "RTF",
        "thesis",
        "vs thesis",
        "plot",
    ]
    rows = []
    for o in outcomes:
        plot = _rel(o.plot, out)
        rows.append(
            [
                o.scenario,
                o.controller,
                o.status,
                report.fmt(o.invariants),
                *report.kpi_cells(o.kpis),
                report.fmt(o.detections_after_event),
                report.fmt(o.sim_wall_s, 4),
                report.fmt(o.real_time_factor, 2),
                o.thesis_figure,
                o.thesis_comparison,
                f"[png]({plot})" if plot else "-",
            ]
        )
    descriptions = sorted({(o.scenario, o.description) for o in outcomes})
    counts = {s: sum(1 for o in outcomes if o.status == s) for s in {o.status for o in outcomes}}
    lines = [
        "# Campaign report",
        "",
        f"Command: `readhesion campaign {args_text}`",
        "",
        f"Campaign wall time: **{wall_s:.1f} s** ({wall_s / 60:.1f} min) for {len(outcomes)} "
        f"runs, {jobs} at a time; host {os.uname().nodename}, {os.cpu_count()} CPUs. "
        "Status: " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) + ".",
        "",
        "Figures as defined in KPIS.md, from each run's kpis.json (the checker reads only the "
        "bag). 'detections' = rising edges of the controller's slip state (mode 'reducing') "
        "after t_event. 'run wall s' is the "
        "graph run alone, 'RTF' its real-time factor (simulated / wall time). 'thesis' is the "
        "thesis's figure for the case (PHYSICS_AND_PARAMETERS.md), shown on the thesis "
        "controller's rows; '<' bounds are judged PASS / FAIL, 'about' values shown as a ratio.",
        "",
        report.markdown_table(headers, rows),
        "",
        "## Scenarios",
        "",
        *[f"- **{s}**: {d}" for s, d in descriptions],
    ]
    failures = [o for o in outcomes if o.status not in ("ok",)]
    if failures:
        lines += ["", "## Runs that did not pass", ""]
        lines += [f"- {o.scenario}/{o.controller}: {o.status} {o.error}".rstrip() for o in failures]
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n", encoding="utf-8")
    js = out / "report.json"
    js.write_text(
        json.dumps(
            {
                "command": f"readhesion campaign {args_text}",
                "wall_s": wall_s,
                "jobs": jobs,
                "runs": [asdict(o) for o in outcomes],
            },
            indent=2,
            allow_nan=False,
        )
        + "\n",
        encoding="utf-8",
    )
    return md, js


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument(
        "--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="S1..S10 or YAML files"
    )
    parser.add_argument(
        "--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS, metavar="C"
    )
    parser.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 2) // 2))
    parser.add_argument("--out", type=Path, default=Path("runs/campaign"))
    parser.add_argument("--duration", type=float, help="override every scenario's duration [s]")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S, help="per run [s]")
    parser.add_argument(
        "--resume", action="store_true", help="keep runs that already have a kpis.json"
    )
    parser.add_argument("--processes", action="store_true", help="one process per node")


def _label(scenario: str) -> str:
    return Path(scenario).stem if Path(scenario).suffix else scenario


def run(args: argparse.Namespace) -> int:
    """Run the matrix, report; exit 0 when every run passed its checks, else 1."""
    from readhesion_bringup.scenario import load_scenario

    if not 1 <= args.jobs <= 64:
        raise ValueError(f"--jobs {args.jobs}: must be in [1, 64]")
    if args.duration is not None and not 0 < args.duration <= 600:
        raise ValueError(f"--duration {args.duration}: must be in (0, 600] s")
    for name in args.scenarios:
        load_scenario(name)  # one-line ScenarioError before anything starts
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    matrix = [(s, c) for s in args.scenarios for c in args.controllers]
    print(
        f"campaign: {len(matrix)} runs ({len(args.scenarios)} scenarios x "
        f"{len(args.controllers)} controllers), {args.jobs} at a time, into {out}",
        flush=True,
    )
    started = time.monotonic()
    lock = threading.Lock()
    done = 0
    outcomes: dict[tuple[str, str], RunOutcome] = {}

    def report_progress(o: RunOutcome) -> None:
        nonlocal done
        with lock:
            done += 1
            k = o.kpis or {}
            peak = k.get("peak_creepage")
            rec = k.get("recovery_time_s")
            elapsed = time.monotonic() - started
            print(
                f"[{done}/{len(matrix)}] {o.scenario}/{o.controller}: {o.status}"
                f" in {o.wall_s or 0:.0f} s; peak creepage "
                f"{'-' if peak is None else f'{peak:.3g}'}, recovery "
                f"{'-' if rec is None else f'{rec:.3g} s'}; campaign {elapsed:.0f} s",
                flush=True,
            )

    todo = []
    for s, c in matrix:
        run_dir = out / "runs" / _label(s) / c
        if args.resume and (run_dir / "kpis.json").is_file():
            o = collect(RunOutcome(s, c, str(run_dir), exit_code=0, status="pending"))
            o.status = "ok" if o.invariants else "invariants-failed"
            outcomes[(s, c)] = o
            report_progress(o)
        else:
            todo.append((s, c, run_dir))
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = {
            pool.submit(run_one, s, c, d, args.duration, args.timeout, args.processes): (s, c)
            for s, c, d in todo
        }
        for fut in as_completed(futures):
            o = fut.result()
            outcomes[futures[fut]] = o
            report_progress(o)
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
