"""KPI tables of several runs (campaign report, demo), with the thesis's figures beside the
matching cases (PHYSICS_AND_PARAMETERS.md, 'Thesis results to compare against').

Pure: dicts of figures in (the `kpis` object of a run's kpis.json), text out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ThesisFigure:
    """What the thesis reports for a case (chapter 6, Appendix C) and how to compare.

    ``relation`` '<' is a bound the run must meet; '~' an approximate value (the run is shown as
    a ratio to it, not judged, since 'about 70 %' admits no pass/fail line).
    """

    case: str
    peak_creepage: tuple[str, float] | None = None
    recovery_s: tuple[str, float] | None = None
    note: str = ""
    second_detection: bool = False
    """The thesis's 80 Hz case: a second, small slip is caught after the first."""


THESIS: dict[str, ThesisFigure] = {
    "S1": ThesisFigure(
        "60 Hz, sudden drop at 4 s, 10 km/h, ideal speed",
        ("~", 0.70),
        ("~", 1.6),
        "about 70 % within 0.4 s, recovery about 1.6 s (6.1.2)",
    ),
    "S2": ThesisFigure(
        "same, 100 pulses/rev encoder",
        ("<", 0.70),
        ("<", 1.5),
        "below 70 %, recovery below 1.5 s (6.2)",
    ),
    "S3": ThesisFigure(
        "40 Hz, sudden drop",
        ("~", 1.20),
        None,
        "about 120 %, re-adhesion 0.8 s after enough reduction",
    ),
    "S4": ThesisFigure(
        "80 Hz, sudden drop",
        None,
        ("<", 2.0),
        "second small slip caught, below 2 s",
        second_detection=True,
    ),
    "S7": ThesisFigure(
        "low adhesion from start, 10 km/h",
        ("~", 0.20),
        None,
        "about 20 %, recovery a fraction of a second",
    ),
    "S8": ThesisFigure(
        "low adhesion from start, 100 km/h",
        ("~", 0.14),
        None,
        "about 14 %, recovery longer",
    ),
    "S9": ThesisFigure(
        "comprehensive model with track input",
        ("<", 0.70),
        ("<", 2.0),
        "below 70 %, recovery below 2 s",
    ),
}
"""Thesis figures by scenario; they apply to the thesis controller's runs."""

COLUMNS: tuple[tuple[str, str], ...] = (
    ("detection_latency_s", "latency s"),
    ("peak_creepage", "peak creepage"),
    ("peak_slip_velocity_mps", "peak slip m/s"),
    ("recovery_time_s", "recovery s"),
    ("adhesion_utilisation", "utilisation"),
    ("demand_limited_utilisation", "demand-limited utilisation"),
    ("traction_loss_vs_ideal", "traction loss"),
    ("slip_energy_J", "slip energy J"),
    ("peak_torsional_torque_Nm", "peak shaft N m"),
    ("false_alarms", "false alarms"),
    ("slip_episodes_after_recovery", "re-slips"),
    ("torque_cmd_violations", "cmd violations"),
)
"""KPIS.md figures in report order, with their column headings."""


def fmt(value: Any, digits: int = 3) -> str:
    """A figure for a table cell: None as '-', floats to ``digits`` significant digits."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.{digits}g}"
    return str(value)


def _judge(relation: str, bound: float, value: float | None, what: str) -> tuple[str, bool | None]:
    if relation == "<":
        if value is None and what == "recovery":
            return f"{what} never (thesis < {bound:g})", False
        if value is None:
            return f"{what} - (thesis < {bound:g})", None
        ok = value < bound
        return f"{what} {value:.3g} {'<' if ok else '>='} {bound:g}", ok
    if value is None:
        return f"{what} - (thesis ~{bound:g})", None
    return f"{what} {value:.3g} = {value / bound:.2g} x thesis ~{bound:g}", None


def thesis_comparison(
    scenario: str, controller: str, kpis: Mapping[str, Any] | None, detections: int | None = None
) -> tuple[str, str]:
    """(thesis's figure, comparison) for a run; empty strings when the thesis has no figure for
    this case. The comparison ends in PASS / FAIL when the thesis gives a bound."""
    ref = THESIS.get(scenario)
    if ref is None or controller != "thesis":
        return "", ""
    if not kpis:
        return ref.note, "no KPIs"
    parts: list[str] = []
    verdicts: list[bool] = []
    for what, spec, key in (
        ("peak", ref.peak_creepage, "peak_creepage"),
        ("recovery", ref.recovery_s, "recovery_time_s"),
    ):
        if spec is None:
            continue
        text, ok = _judge(spec[0], spec[1], kpis.get(key), what)
        parts.append(text)
        if ok is not None:
            verdicts.append(ok)
    if ref.second_detection and detections is not None:
        ok = detections >= 2
        parts.append(f"{detections} detection(s) after t_event")
        verdicts.append(ok)
    text = "; ".join(parts)
    if verdicts:
        text += " -> " + ("PASS" if all(verdicts) else "FAIL")
    return ref.note, text


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured markdown table ('|' in cells escaped)."""

    def cell(x: str) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in headers) + " |"]
    lines.append("|" + "|".join("---" for _ in headers) + "|")
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def text_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A fixed-width console table."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    out = ["  ".join(str(h).ljust(w) for h, w in zip(headers, widths, strict=True))]
    out.append("  ".join("-" * w for w in widths))
    out += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(out)


def kpi_cells(kpis: Mapping[str, Any] | None) -> list[str]:
    """The COLUMNS cells of a run's figures."""
    if not kpis:
        return ["-"] * len(COLUMNS)
    return [fmt(kpis.get(key)) for key, _ in COLUMNS]


def kpi_headers() -> list[str]:
    """The COLUMNS headings."""
    return [title for _, title in COLUMNS]
