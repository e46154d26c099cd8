"""`readhesion check BAG`: invariants and KPI figures of a recorded run, from the bag alone.

Exit status: 0 all invariants hold, 1 an invariant failed, 2 the bag cannot be read (missing,
not a bag, corrupted, truncated, an expected topic absent) with a one-line reason.
The KPI figures (KPIS.md) come from readhesion_bringup.kpis; the
scenario facts they need and the bag cannot know are read from the bag's custom_data:
t_event_s, gear_ratio, wheel_radius, equivalent_mass (see docs/recording.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from readhesion_bringup import kpis

# What compute_kpis needs (kpis.REQUIRED), by the topic that carries it; the wheel speeds and
# rolling radii give the surface speeds.
_OTHER_KPI_TOPICS = {
    "/detector/vibration": ("slip",),
    "/controller/torque_command": ("command", "driver_demand"),
}
KPI_TOPICS = {
    "/plant/wheelset_state": (
        *(
            name
            for name in kpis.REQUIRED
            if name != "t" and all(name not in v for v in _OTHER_KPI_TOPICS.values())
        ),
        "omega_left",
        "omega_right",
        "rolling_radius_left",
        "rolling_radius_right",
    ),
    **_OTHER_KPI_TOPICS,
}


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


def _float(custom: dict[str, str], key: str) -> float | None:
    try:
        value = float(custom[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


def controller_reducing(run: Any) -> tuple[Any, Any] | None:
    """(stamps [ns], reducing) of each step's first TorqueCommand: the controller's own slip
    state, mode 'reducing' (KPIS.md's "controller's slip flag"); None if it reports no mode."""
    import numpy as np

    command = run.topics.get("/controller/torque_command")
    modes = command.strings.get("mode") if command is not None else None
    if modes is None or len(modes) != len(command.stamp_ns) or not len(modes):
        return None
    stamps, first = np.unique(command.stamp_ns, return_index=True)
    return stamps, np.array([modes[i] == "reducing" for i in first], dtype=bool)


def kpi_figures(run: Any) -> dict[str, Any] | None:
    """KPIS.md figures of a RecordedRun via readhesion_bringup.kpis (None if the run lacks the
    topics); the three per-step topics are joined on equal stamps."""
    import numpy as np

    if any(topic not in run.topics or len(run.topics[topic]) == 0 for topic in KPI_TOPICS):
        return None
    stamps = None
    for topic in KPI_TOPICS:
        s = np.unique(run.topics[topic].stamp_ns)
        stamps = s if stamps is None else np.intersect1d(stamps, s)
    assert stamps is not None
    if stamps.size < 2:
        return None
    series: dict[str, np.ndarray] = {"t": stamps / 1e9}
    for topic, names in KPI_TOPICS.items():
        data = run.topics[topic]
        _, first = np.unique(data.stamp_ns, return_index=True)
        rows = first[np.searchsorted(data.stamp_ns[first], stamps)]
        for name in names:
            if name in data.fields:
                series[name] = np.asarray(data.fields[name], dtype=float)[rows]
    # KPIS.md judges "the controller's slip flag": a controller's own state, not the thesis
    # detector's (which runs beside every controller). A controller flags slip while its
    # mode is 'reducing'; the detector's flag is kept as detector_slip.
    reducing = controller_reducing(run)
    if reducing is not None:
        command_stamps, state = reducing
        series["detector_slip"] = series["slip"]
        series["slip"] = state[np.searchsorted(command_stamps, stamps)].astype(float)
    custom = run.custom_data
    t = series["t"]
    t_event = _float(custom, "t_event_s")
    gear, radius = _float(custom, "gear_ratio"), _float(custom, "wheel_radius")
    if t_event is None:
        t_event = kpis.event_time_adhesion_drop(
            t, np.vstack([series["adhesion_max_left"], series["adhesion_max_right"]])
        )
    if t_event is None and gear is not None and radius is not None:
        t_event = kpis.event_time_poor_start(
            t,
            series["driver_demand"],
            gear,
            radius,
            series["adhesion_max_left"],
            series["adhesion_max_right"],
            series["normal_load_left"],
            series["normal_load_right"],
        )
    ideal = None
    mass = _float(custom, "equivalent_mass")
    if t_event is not None and gear is not None and radius is not None and mass is not None:
        ideal = kpis.ideal_speed_gain(
            t,
            t_event,
            series["driver_demand"],
            series["adhesion_max_left"],
            series["adhesion_max_right"],
            series["normal_load_left"],
            series["normal_load_right"],
            gear,
            radius,
            mass,
        )
    figures = dict(kpis.compute_kpis(series, t_event, radius, ideal))
    figures["t_event_s"] = t_event
    return figures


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
    from readhesion_bringup.bag import BagError, read_bag
    from readhesion_bringup.invariants import check_invariants, expected_topics_of

    bag = Path(args.bag)
    try:
        recorded = read_bag(bag)
        recorded.require(expected_topics_of(recorded, args.expected_topics))
    except BagError as exc:
        print(f"readhesion check: {exc}", file=sys.stderr)
        return 2
    report = check_invariants(recorded, args.expected_topics)
    figures = kpi_figures(recorded)
    counts = recorded.counts()
    out: dict[str, Any] = {
        "bag": str(bag),
        "invariants": report.passed,
        "torque_cmd_violations": report.torque_cmd_violations,
        "message_counts": counts,
        "invariant_details": report.to_json(),
    }
    if figures is not None:
        out["kpis"] = figures
    from readhesion_bringup.robustness import robustness_summary, summary_lines

    gaps = {name: step.gaps for name, step in report.per_step.items()}
    out["robustness"] = robustness_summary(recorded, gaps)
    _print_table(bag, counts, report, figures)
    for line in summary_lines(out["robustness"]):
        print(line)
    target = Path(args.json) if args.json else (bag if bag.is_dir() else bag.parent) / "kpis.json"
    target.write_text(json.dumps(out, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return 0 if report.passed else 1
