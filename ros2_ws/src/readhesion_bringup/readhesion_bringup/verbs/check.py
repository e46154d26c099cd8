"""`readhesion check BAG`: invariants and KPI figures of a recorded run, from the bag alone
(readhesion_analysis.check).

Exit status: 0 all invariants hold, 1 an invariant failed (also: the run was dominated by
fail-safe, or a publisher the plan does not have was reported), 2 the bag cannot be read
(missing, not a bag, corrupted, truncated, an expected topic absent) with a one-line reason,
7 the run is incomplete (fewer steps recorded than planned: its KPIs are marked partial).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("bag", help="bag folder (metadata.yaml + .mcap) or a bare .mcap file")
    parser.add_argument(
        "--json",
        metavar="PATH",
        help="where to write the figures "
        "(default: kpis.json in the bag folder, or next to a bare .mcap)",
    )
    parser.add_argument(
        "--expected-topics",
        nargs="+",
        metavar="TOPIC",
        help="topics that must be present (default: the bag's custom_data expected_topics, "
        "else every per-step topic but the trailer encoder)",
    )


def _print_table(bag: Path, counts: dict[str, int], report: Any, figures: Any) -> None:
    print(f"bag: {bag}")
    span = ""
    if report.span_start_ns is not None:
        span = f" over {report.span_start_ns / 1e9:.3f}..{report.span_end_ns / 1e9:.3f} s"
    print(f"{'topic':<32} {'messages':>9}  per-step check{span}")
    for topic in sorted(counts):
        step = report.per_step.get(topic)
        if step is None:
            text = "-"
        elif step.ok:
            text = f"ok ({step.messages} steps)"
        else:
            text = (
                f"FAIL gaps={step.gaps} dup={step.duplicates} off_grid={step.off_grid} "
                f"order={step.out_of_order}"
            )
        print(f"{topic:<32} {counts[topic]:>9}  {text}")
    for topic in report.missing_topics:
        print(f"{topic:<32} {'-':>9}  FAIL missing")
    if figures is not None:
        print("KPIs")
        for key, value in figures.items():
            text = f"{value:.6g}" if isinstance(value, float) else str(value)
            print(f"  {key:<28} {text}")
    if report.passed:
        print("invariants: PASS")
    else:
        print("invariants: FAIL")
        for problem in report.problems:
            print(f"  - {problem}")


def run(args: argparse.Namespace) -> int:
    """Read the bag, check, print the table, write the JSON; status as the module says."""
    from readhesion_analysis.check import check_run
    from readhesion_analysis.invariants import expected_topics_of
    from readhesion_analysis.reader import read_bag
    from readhesion_analysis.robustness import summary_lines
    from readhesion_recording.bag import BagError

    bag = Path(args.bag)
    try:
        recorded = read_bag(bag)
        recorded.require(expected_topics_of(recorded, args.expected_topics))
    except BagError as exc:
        print(f"readhesion check: {exc}", file=sys.stderr)
        return 2
    report, out = check_run(recorded, args.expected_topics)
    _print_table(bag, out["message_counts"], report, out.get("kpis"))
    for line in summary_lines(out["robustness"]):
        print(line)
    target = Path(args.json) if args.json else (bag if bag.is_dir() else bag.parent) / "kpis.json"
    target.write_text(json.dumps(out, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    health = out["run"]
    if not health["complete"]:
        print(
            f"run: INCOMPLETE, {health['recorded_steps']} of {health['planned_steps']} planned "
            "steps recorded (interrupted or cut short): the KPIs are partial"
        )
    if not report.passed:
        return 1
    return 0 if health["complete"] else 7
