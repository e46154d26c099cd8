"""`readhesion demo`: the thesis's headline case with every controller.

S2 (60 Hz axle, sudden adhesion drop at 4 s, 10 km/h, 100 pulses/rev axle encoder) runs
through the ROS 2 graph once per controller (peak_seeking, the default; hybrid; the thesis's
Kalman/vibration scheme as written; the creep-speed and disturbance-observer baselines; no
control) into runs/demo/<controller>/ (each as `readhesion run`: record, check the bag into
kpis.json, plot). Then one KPI table compares them with the thesis's figure (section 6.2:
peak creepage below 70 %, recovery below 1.5 s).
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

DEMO_SCENARIO = "S2"
DEMO_CONTROLLERS = (
    "peak_seeking", "hybrid", "thesis", "creep_speed", "disturbance_observer", "none"
)  # fmt: skip


def _default_out() -> Path:
    return Path(os.environ.get("READHESION_ROOT", ".")) / "runs" / "demo"


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument(
        "--out", type=Path, default=None, help="output directory (default runs/demo)"
    )
    parser.add_argument("--duration", type=float, help="override the 8 s duration [s]")
    parser.add_argument("--jobs", type=int, default=2, help="runs at once (default 2)")


def run(args: argparse.Namespace) -> int:
    """Run both cases, print the table; 0 when both runs pass the checker's invariants."""
    from readhesion_analysis import report
    from readhesion_bringup.sweep.engine import execute
    from readhesion_bringup.sweep.spec import expand
    from readhesion_bringup.verbs.campaign import DEFAULT_TIMEOUT_S, outcome_of, spec_for

    out: Path = args.out or _default_out()
    if args.duration is not None and not 0 < args.duration <= 600:
        raise ValueError(f"--duration {args.duration}: must be in (0, 600] s")
    if not 1 <= args.jobs <= 2:
        raise ValueError(f"--jobs {args.jobs}: must be 1 or 2")
    print(
        f"demo: {DEMO_SCENARIO} (60 Hz axle, adhesion 0.4 -> 0.04 at 4 s, 10 km/h, 100 pulses/rev"
        f" axle encoder) with each controller ({', '.join(DEMO_CONTROLLERS)}), through the ROS 2 "
        "graph "
        f"into {out}/<controller> ...",
        flush=True,
    )
    started = time.monotonic()
    spec = spec_for(
        [DEMO_SCENARIO], list(DEMO_CONTROLLERS), args.duration, DEFAULT_TIMEOUT_S, False
    )
    runs = expand(spec)
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(execute, r, str(out), str(out / r.controller)) for r in runs]
        outcomes = [
            outcome_of(f.result(), r.scenario.description)
            for f, r in zip(futures, runs, strict=True)
        ]
    wall = time.monotonic() - started
    headers = ["controller", "status", *report.kpi_headers(), "run wall s"]
    rows = [
        [
            o.controller,
            o.status,
            *report.kpi_cells(o.kpis),
            report.fmt(o.sim_wall_s, 4),
        ]
        for o in outcomes
    ]
    thesis_row = ["thesis (6.2)", "-"] + ["-"] * len(report.COLUMNS) + ["-"]
    thesis_row[2 + [k for k, _ in report.COLUMNS].index("peak_creepage")] = "< 0.7"
    thesis_row[2 + [k for k, _ in report.COLUMNS].index("recovery_time_s")] = "< 1.5"
    rows.append(thesis_row)
    print()
    print(report.text_table(headers, rows))
    print()
    for o in outcomes:
        # Every controller is judged by the thesis's bound for its headline case (section 6.2).
        _, comparison = report.thesis_comparison(
            o.scenario, "thesis", o.kpis, o.detections_after_event
        )
        if comparison and o.controller != "none":
            print(f"{o.controller} against the thesis's figure: {comparison}")
        if o.plot:
            print(f"plot ({o.controller}): {o.plot}")
        if o.status != "ok":
            print(f"{o.controller}: {o.status} {o.error} (log: {Path(o.out_dir) / 'log.txt'})")
    print(f"demo wall time {wall:.1f} s")
    return 0 if all(o.status == "ok" for o in outcomes) else 1
