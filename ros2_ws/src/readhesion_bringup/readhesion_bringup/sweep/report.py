"""A sweep's report: report.md (what ran, how fast, the KPI table, one summary table per swept
axis) and PNG plots: each KPI against each swept axis (median over the other axes, their range
shaded, one line per controller), and heat maps of two axes."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from readhesion_analysis import report as tables
from readhesion_bringup.sweep.runner import SweepResult
from readhesion_bringup.sweep.spec import SweepSpec

DEFAULT_KPIS = (
    "detection_latency_s",
    "peak_creepage",
    "recovery_time_s",
    "traction_loss_vs_ideal",
    "false_alarms",
    "peak_torsional_torque_Nm",
)
LOG_KPIS = ("peak_creepage", "slip_energy_J", "detector_threshold_Nm")
"""Figures spanning decades (an uncontrolled slip runs to several hundred per cent)."""
MAX_TABLE_ROWS = 2000
TITLES = dict(tables.COLUMNS) | {
    "detections_after_event": "slips caught",
    "detector_latency_s": "detector latency s",
    "detector_false_alarms": "detector false alarms",
    "detector_threshold_Nm": "threshold N m",
}


def _number(x: Any) -> float:
    if x is None or isinstance(x, str):
        return math.nan
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def axis_values(rows: Sequence[dict[str, Any]], axis: str) -> tuple[list[Any], bool]:
    """The distinct values of an axis (sorted when numeric) and whether they are numeric."""
    seen: list[Any] = []
    for r in rows:
        v = r.get(axis)
        if v not in seen:
            seen.append(v)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in seen)
    return (sorted(seen) if numeric else seen), numeric


def _label(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def plot_axis(
    rows: Sequence[dict[str, Any]], axis: str, kpis: Sequence[str], group: str | None, path: Path
) -> Path:
    """Each KPI against one axis: median over the other axes per group, min-max shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values, numeric = axis_values(rows, axis)
    groups = axis_values(rows, group)[0] if group else [None]
    x = np.asarray(values, dtype=float) if numeric else np.arange(len(values), dtype=float)
    ncol = 3 if len(kpis) > 4 else 2
    nrow = math.ceil(len(kpis) / ncol)
    fig, axes = plt.subplots(
        nrow, ncol, figsize=(5.2 * ncol, 3.4 * nrow), squeeze=False, constrained_layout=True
    )
    for ax, kpi in zip(axes.flat, kpis, strict=False):
        for g in groups:
            med, lo, hi = [], [], []
            for v in values:
                ys = np.array(
                    [
                        _number(r.get(kpi))
                        for r in rows
                        if r.get(axis) == v and (group is None or r.get(group) == g)
                    ]
                )
                ys = ys[np.isfinite(ys)]
                med.append(np.median(ys) if ys.size else np.nan)
                lo.append(ys.min() if ys.size else np.nan)
                hi.append(ys.max() if ys.size else np.nan)
            (line,) = ax.plot(x, med, marker="o", ms=4, label=str(g) if g is not None else None)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15, lw=0)
        if kpi in LOG_KPIS:
            finite = [_number(r.get(kpi)) for r in rows]
            if any(np.isfinite(f) and f > 0 for f in finite):
                ax.set_yscale("log")
        ax.set_title(TITLES.get(kpi, kpi), fontsize=10)
        ax.set_xlabel(axis)
        if not numeric:
            ax.set_xticks(x, [_label(v) for v in values], rotation=30 if len(values) > 4 else 0)
        ax.grid(True, alpha=0.3)
        if group and len(groups) > 1:
            ax.legend(fontsize=7, title=group, title_fontsize=7)
    for ax in list(axes.flat)[len(kpis) :]:
        ax.axis("off")
    others = "median over the other axes, their range shaded" if len(rows) > len(values) else ""
    fig.suptitle(f"KPIs against {axis}" + (f" ({others})" if others else ""), fontsize=11)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_heatmap(
    rows: Sequence[dict[str, Any]],
    row_axis: str,
    col_axis: str,
    kpis: Sequence[str],
    group: str | None,
    path: Path,
    title: str,
) -> Path:
    """Heat maps of each KPI (and each group) over two axes, median over the others."""
    from readhesion_analysis.plots import plot_heatmaps

    row_vals = axis_values(rows, row_axis)[0]
    col_vals = axis_values(rows, col_axis)[0]
    groups = axis_values(rows, group)[0] if group else [None]
    panels = []
    for kpi in kpis:
        for g in groups:
            vals = np.full((len(row_vals), len(col_vals)), np.nan)
            texts = [["" for _ in col_vals] for _ in row_vals]
            for i, rv in enumerate(row_vals):
                for j, cv in enumerate(col_vals):
                    ys = np.array(
                        [
                            _number(r.get(kpi))
                            for r in rows
                            if r.get(row_axis) == rv
                            and r.get(col_axis) == cv
                            and (group is None or r.get(group) == g)
                        ]
                    )
                    n = ys.size
                    ys = ys[np.isfinite(ys)]
                    if ys.size:
                        vals[i, j] = float(np.median(ys))
                        texts[i][j] = tables.fmt(vals[i, j], 2)
                    elif n:
                        texts[i][j] = "-"
            name = TITLES.get(kpi, kpi)
            panels.append((f"{g}: {name}" if g is not None else name, vals, texts, kpi in LOG_KPIS))
    return plot_heatmaps(
        panels,
        [_label(v) for v in row_vals],
        [_label(v) for v in col_vals],
        path,
        title,
        xlabel=col_axis,
        ylabel=row_axis,
        ncols=len(groups) if len(groups) > 1 else min(2, len(panels)),
    )


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name)


def make_plots(spec: SweepSpec, rows: Sequence[dict[str, Any]], out: Path) -> list[Path]:
    """kpi_vs_<axis>.png for each swept axis and heatmap_<a>_<b>.png for a pair."""
    kpis = list(spec.report_kpis or DEFAULT_KPIS)
    done = [r for r in rows if r.get("status") != "failed"]
    if not done:
        return []
    axes = [a for a in spec.axis_names() if len(axis_values(done, a)[0]) > 1]
    group = "controller" if "controller" in axes and len(axes) > 1 else None
    plotted = [a for a in axes if a != group]
    paths = [
        plot_axis(done, a, kpis, group, out / "plots" / f"kpi_vs_{_safe(a)}.png") for a in plotted
    ]
    pair = spec.heatmap
    if pair is None:
        grid_axes = [a for a in plotted if a not in ("seed",)]
        pair = grid_axes[:2] if len(grid_axes) >= 2 else None
    if pair is not None:
        others = [a for a in plotted if a not in pair]
        title = f"{spec.name}: KPIs over {pair[0]} x {pair[1]}"
        if others:
            title += f" (median over {', '.join(others)})"
        paths.append(
            plot_heatmap(
                done,
                pair[0],
                pair[1],
                kpis,
                group,
                out / "plots" / f"heatmap_{_safe(pair[0])}_{_safe(pair[1])}.png",
                title,
            )
        )
    return paths


def _axis_summary(rows: Sequence[dict[str, Any]], axis: str, kpis: Sequence[str]) -> str:
    values, _ = axis_values(rows, axis)
    out_rows = []
    for v in values:
        sel = [r for r in rows if r.get(axis) == v]
        ok = [r for r in sel if r.get("status") != "failed"]
        cells = [_label(v), str(len(sel)), str(len(sel) - len(ok))]
        for kpi in kpis:
            ys = np.array([_number(r.get(kpi)) for r in ok])
            ys = ys[np.isfinite(ys)]
            if kpi.endswith("false_alarms"):
                cells.append(f"{int(ys.sum())} (max {int(ys.max())})" if ys.size else "-")
            else:
                cells.append(tables.fmt(float(np.median(ys))) if ys.size else "-")
        out_rows.append(cells)
    heads = [axis, "runs", "failed", *(TITLES.get(k, k) for k in kpis)]
    return tables.markdown_table(heads, out_rows)


def write_report(
    spec: SweepSpec, result: SweepResult, out: Path, command: str, plots: Sequence[Path]
) -> Path:
    """out/report.md."""
    rows = result.rows
    kpis = list(spec.report_kpis or DEFAULT_KPIS)
    axes = spec.axis_names()
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r.get("status"))] = counts.get(str(r.get("status")), 0) + 1
    sim = sum(_number(r.get("sim_s")) for r in rows if np.isfinite(_number(r.get("sim_s"))))
    cpu = sum(_number(r.get("cpu_s")) for r in rows if np.isfinite(_number(r.get("cpu_s"))))
    versions = sorted({str(r.get("code_version")) for r in rows})
    ran = [r for r in rows if np.isfinite(_number(r.get("sim_s")))]
    lines = [
        f"# Sweep: {spec.name}",
        "",
        spec.description,
        "",
        f"Command: `{command}`",
        "",
        f"{len(rows)} runs ({result.ran} run now, {result.resumed} kept from an earlier sweep), "
        f"engine `{spec.engine}`, status: "
        + ", ".join(f"{n} {s}" for s, n in sorted(counts.items()))
        + ".",
        "",
        f"Wall time **{result.wall_s:.1f} s** on {result.workers} worker(s) "
        f"(scheduler {result.scheduler}); host {os.uname().nodename}, {os.cpu_count()} CPUs, "
        f"load average {result.load_before[0]:.2f} before, {result.load_after[0]:.2f} after. "
        f"Simulated {sim:.0f} s in {cpu:.0f} s of worker CPU "
        f"({sim / cpu if cpu > 0 else 0:.1f}x real time per core, startup included)"
        + (f"; {result.ran / result.wall_s * 60:.0f} runs/min." if result.wall_s > 0 else "."),
        "",
        f"Code version(s): {', '.join(versions)}. Table: `sweep.parquet`, `sweep.csv` (one row "
        "per run: every override, every KPI, invariants, wall and CPU time, seed, code version, "
        "scenario hash).",
        "",
    ]
    if not ran and rows:
        lines += ["No run produced figures.", ""]
    for axis in axes:
        if len(axis_values(rows, axis)[0]) > 1:
            lines += [f"## By {axis}", "", _axis_summary(rows, axis, kpis), ""]
    if plots:
        lines += ["## Plots", ""]
        lines += [f"![{p.stem}]({os.path.relpath(p, out)})" for p in plots]
        lines.append("")
    shown = [a for a in axes if a not in ("scenario", "controller")]
    heads = ["scenario", "controller", *shown, "status", "invariants"]
    heads += [*tables.kpi_headers(), "slips caught", "wall s"]
    body = []
    for r in rows[:MAX_TABLE_ROWS]:
        body.append(
            [
                str(r.get("scenario")),
                str(r.get("controller")),
                *(_label(r.get(a)) for a in shown),
                str(r.get("status")),
                tables.fmt(r.get("invariants")),
                *tables.kpi_cells(r),
                tables.fmt(r.get("detections_after_event")),
                tables.fmt(r.get("wall_s"), 3),
            ]
        )
    lines += ["## Runs", "", tables.markdown_table(heads, body), ""]
    if len(rows) > MAX_TABLE_ROWS:
        lines += [f"({len(rows) - MAX_TABLE_ROWS} more rows in sweep.csv)", ""]
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        lines += ["## Runs that did not pass", ""]
        for r in failed:
            why = r.get("error") or r.get("invariant_problems")
            lines.append(f"- {r.get('run_id')}: {r.get('status')} {why}")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
