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
import os
import shutil
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from readhesion_analysis.campaign import RunOutcome, collect, write_report

DEFAULT_SCENARIOS = tuple(f"S{i}" for i in range(1, 11))
DEFAULT_TIMEOUT_S = 7200.0
"""Per-run limit: the in-process graph runs at 0.03-0.3 x real time on a loaded 2-core machine,
so an 8 s scenario can take several minutes; two hours means 'hung', not 'slow'."""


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


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument(
        "--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), help="S1..S10 or YAML files"
    )
    parser.add_argument(
        "--controllers", nargs="+", metavar="C", help="registered controller names (all)"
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
    from readhesion_controller.registry import controller_names

    args.controllers = args.controllers or list(controller_names())
    for name in args.scenarios:
        for controller in args.controllers:  # one-line ScenarioError before anything starts
            load_scenario(name).with_controller(controller)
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
