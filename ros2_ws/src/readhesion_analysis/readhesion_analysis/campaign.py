"""Campaign tables: one outcome per scenario x controller run, filled from the files the run
wrote (summary.json, kpis.json, the bag), and the campaign's report.md / report.json."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any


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

        from readhesion_analysis.check import controller_reducing
        from readhesion_analysis.reader import read_bag
        from readhesion_recording.bag import BagError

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
    from readhesion_analysis import report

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
    from readhesion_analysis import report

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
