"""`readhesion detection_map`: where the thesis's slip detection stops working.

Beyond the thesis (section 5.3 and PHYSICS_AND_PARAMETERS.md 'Low-speed caution'): S2's case
(60 Hz axle, adhesion 0.4 -> 0.04 at 4 s, thesis controller) run from initial speeds of 5 to
150 km/h, with a 60, 100 or 200 pulses/rev encoder on the axle or on the motor shaft (n = 4 times
more pulses per wheel revolution), plus an ideal speed sensor as the reference row. The map is a
sweep spec (:func:`spec_for`: one case per sensor row, the speeds as the grid) run by the sweep
engine on Dask's core engine (readhesion_bringup.core_loop: the same stages as the ROS graph,
no DDS), every case with its threshold calibrated by the plan's tuning rule for that very sensor
and speed. The thesis detector's flag is judged alone here (the row's detector_* figures).

Verdict per cell (the thesis's figures as the yardstick):
- ``ok``: slip detected within 0.5 s (5.1.1: "indicated within 0.5 s") and peak creepage < 0.7
  (6.2's bound);
- ``late``: detected, but later than 0.5 s or the peak reached 0.7;
- ``missed``: a wheel slipped (creepage above lambda*) and the flag never rose;
- ``no slip``: the demand never exceeded the poor adhesion (constant power above base speed),
  nothing to detect;
- ``false alarm``: the flag rose before the drop (the cell's other figures are still shown).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SPEEDS_KMH = (5.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 150.0)
RESOLUTIONS = (60, 100, 200)
MOUNTINGS = ("axle", "motor")
DETECTION_WINDOW_S = 0.5
"""Thesis 5.1.1: slip is indicated within 0.5 s."""
PEAK_CREEPAGE_BOUND = 0.7
"""Thesis 6.2: peak creepage below 70 % with the 100 pulses/rev encoder."""


@dataclass(frozen=True)
class Cell:
    """One case of the map."""

    speed_kmh: float
    sensor: str  # 'ideal' or 'encoder'
    pulses_per_rev: int | None
    mounting: str | None

    @property
    def row(self) -> str:
        """Row label of the map."""
        if self.sensor == "ideal":
            return "ideal sensor"
        return f"{self.pulses_per_rev} p/rev {self.mounting}"


def cells(
    speeds: tuple[float, ...] = SPEEDS_KMH,
    resolutions: tuple[int, ...] = RESOLUTIONS,
    mountings: tuple[str, ...] = MOUNTINGS,
    ideal: bool = True,
) -> list[Cell]:
    """The grid: the ideal reference row first, then mounting x resolution."""
    rows: list[tuple[str, int | None, str | None]] = [("ideal", None, None)] if ideal else []
    rows += [("encoder", n, m) for m in mountings for n in resolutions]
    return [Cell(v, s, n, m) for s, n, m in rows for v in speeds]


def _case(cell: Cell) -> dict[str, Any]:
    if cell.sensor == "ideal":
        return {"label": cell.row, "speed_sensor.type": "ideal"}
    return {
        "label": cell.row,
        "speed_sensor.pulses_per_rev": cell.pulses_per_rev,
        "speed_sensor.mounting": cell.mounting,
    }


def spec_for(grid: list[Cell], duration_s: float | None = None) -> Any:
    """The map as a sweep spec: S2 with the thesis controller, one case per sensor row, the
    cells' speeds as the grid (rows in the order of ``grid``, speeds inner)."""
    from readhesion_bringup.sweep.spec import SweepSpec

    rows: list[Cell] = []
    for c in grid:
        if all(r.row != c.row for r in rows):
            rows.append(c)
    speeds = sorted({c.speed_kmh for c in grid})
    return SweepSpec(
        name="detection_map",
        description="thesis detector + controller on S2 against speed and speed sensor",
        scenarios=["S2"],
        controllers=["thesis"],
        duration_s=duration_s,
        cases=[_case(r) for r in rows],
        grid={"initial_speed_kmh": speeds},
    )


def scenario_for(cell: Cell, duration_s: float | None = None) -> Any:
    """S2 with the cell's speed and sensor (thesis controller), as the map runs it."""
    from readhesion_bringup.sweep.spec import expand

    return expand(spec_for([cell], duration_s))[0].scenario


def cell_result(cell: Cell, row: dict[str, Any]) -> dict[str, Any]:
    """A map cell's figures and verdict from its sweep row."""
    if row.get("status") == "failed":
        raise RuntimeError(f"detection_map: {cell.row} at {cell.speed_kmh:g} km/h: {row['error']}")
    latency = row["detector_latency_s"]
    peak = row["peak_creepage"]
    if not row["slipped"]:
        verdict = "no slip"
    elif latency is None:
        verdict = "missed"
    elif latency <= DETECTION_WINDOW_S and peak is not None and peak < PEAK_CREEPAGE_BOUND:
        verdict = "ok"
    else:
        verdict = "late"
    wheel_rate = cell.speed_kmh / 3.6 / 0.5 / (2 * math.pi)
    edges = None
    if cell.sensor == "encoder":
        assert cell.pulses_per_rev is not None
        edges = wheel_rate * cell.pulses_per_rev * (4.0 if cell.mounting == "motor" else 1.0)
    return {
        "speed_kmh": cell.speed_kmh,
        "sensor": cell.sensor,
        "pulses_per_rev": cell.pulses_per_rev,
        "mounting": cell.mounting,
        "row": cell.row,
        "edges_per_s": edges,
        "threshold_Nm": _clean(row["detector_threshold_Nm"]),
        "slipped": bool(row["slipped"]),
        "false_alarm_before_event": bool(row["detector_false_alarm_before_event"]),
        "verdict": verdict,
        "detection_latency_s": latency,
        "peak_creepage": peak,
        "recovery_time_s": row["recovery_time_s"],
        "false_alarms": row["detector_false_alarms"],
        "peak_torsional_torque_Nm": row["peak_torsional_torque_Nm"],
        "wall_s": row["wall_s"],
    }


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def evaluate_cell(cell: Cell, duration_s: float | None = None) -> dict[str, Any]:
    """Run one cell through the core loop here (no cluster); its KPIs, threshold, verdict."""
    import tempfile

    from readhesion_bringup.sweep.engine import execute
    from readhesion_bringup.sweep.spec import expand

    run = expand(spec_for([cell], duration_s))[0]
    with tempfile.TemporaryDirectory() as tmp:
        return cell_result(cell, execute(run, tmp))


def _cell_text(r: dict[str, Any], key: str, digits: int = 2) -> str:
    value = r.get(key)
    if r["verdict"] == "missed" and key == "detection_latency_s":
        return "missed"
    if r["verdict"] == "no slip" and key == "detection_latency_s":
        return "no slip" + (f" (flag {value:.2g} s)" if value is not None else "")
    if value is None:
        return "-" if r["verdict"] != "missed" else "missed"
    text = f"{value:.{digits}g}" if isinstance(value, float) else str(value)
    if r["false_alarm_before_event"]:
        text += "*"
    return text


def write_outputs(results: list[dict[str, Any]], out: Path, wall_s: float) -> list[Path]:
    """map.md, map.json, detection_map.png."""
    import numpy as np

    from readhesion_analysis import plots, report

    speeds = sorted({r["speed_kmh"] for r in results})
    rows: list[str] = []
    for r in results:
        if r["row"] not in rows:
            rows.append(r["row"])
    grid = {(r["row"], r["speed_kmh"]): r for r in results}

    def matrix(key: str) -> tuple[np.ndarray, list[list[str]]]:
        vals = np.full((len(rows), len(speeds)), np.nan)
        texts = [["" for _ in speeds] for _ in rows]
        for i, row in enumerate(rows):
            for j, v in enumerate(speeds):
                r = grid.get((row, v))
                if r is None:
                    continue
                x = r.get(key)
                if key == "detection_latency_s" and r["verdict"] == "no slip":
                    x = None
                if isinstance(x, (int, float)) and not isinstance(x, bool):
                    vals[i, j] = float(x)
                texts[i][j] = _cell_text(r, key)
        return vals, texts

    lat, lat_t = matrix("detection_latency_s")
    peak, peak_t = matrix("peak_creepage")
    thr, thr_t = matrix("threshold_Nm")
    col_labels = [f"{v:g}" for v in speeds]
    png = plots.plot_heatmaps(
        [
            ("detection latency after the drop [s]", lat, lat_t, False),
            ("peak creepage [1] (log colour)", peak, peak_t, True),
            ("calibrated detection threshold [N m] (log colour)", thr, thr_t, True),
        ],
        rows,
        col_labels,
        out / "detection_map.png",
        "Thesis detector + controller on S2 (60 Hz axle, adhesion 0.4 -> 0.04 at 4 s) against\n"
        "initial speed and speed sensor (core loop); grey = nothing measured, * = false alarm "
        "before the drop",
    )
    md_rows = []
    for row in rows:
        cells_md = []
        for v in speeds:
            c = grid.get((row, v))
            if c is None:
                cells_md.append("")
                continue
            lat_s = report.fmt(c["detection_latency_s"])
            cells_md.append(
                f"{c['verdict']}{' (false alarm)' if c['false_alarm_before_event'] else ''}: "
                f"{lat_s} s / {report.fmt(c['peak_creepage'])}"
            )
        md_rows.append([row, *cells_md])
    thr_rows = [
        [row, *[report.fmt(grid[(row, v)]["threshold_Nm"]) for v in speeds]] for row in rows
    ]
    verdicts = {
        k: sum(1 for r in results if r["verdict"] == k) for k in ("ok", "late", "missed", "no slip")
    }
    lines = [
        "# Detection map: thesis controller on S2 against speed, encoder resolution, mounting",
        "",
        f"{len(results)} core-loop runs in {wall_s:.1f} s wall. Verdicts: "
        + ", ".join(f"{n} {k}" for k, n in verdicts.items())
        + f"; {sum(r['false_alarm_before_event'] for r in results)} with a false alarm before"
        " the drop.",
        "",
        f"Cell: verdict: detection latency / peak creepage. ok = detected within "
        f"{DETECTION_WINDOW_S} s and peak creepage < {PEAK_CREEPAGE_BOUND} (thesis 5.1.1, 6.2); "
        "late = detected but not both; missed = slipped, never detected; no slip = nothing "
        "to detect.",
        "",
        report.markdown_table(["sensor", *[f"{v:g} km/h" for v in speeds]], md_rows),
        "",
        "Calibrated detection threshold [N m] (plan.calibrated_threshold for the sensor and "
        "speed):",
        "",
        report.markdown_table(["sensor", *[f"{v:g} km/h" for v in speeds]], thr_rows),
        "",
        "![detection map](detection_map.png)",
    ]
    md = out / "map.md"
    md.write_text("\n".join(lines) + "\n", encoding="utf-8")
    js = out / "map.json"
    js.write_text(
        json.dumps({"wall_s": wall_s, "cells": results}, indent=2, allow_nan=False) + "\n",
        encoding="utf-8",
    )
    return [md, js, png]


def _floats(text: str, name: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"{name} {text!r}: must be comma-separated numbers") from None
    return values


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("--out", type=Path, default=Path("runs/detection_map"))
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    parser.add_argument(
        "--speeds", default=",".join(f"{v:g}" for v in SPEEDS_KMH), help="km/h, comma-separated"
    )
    parser.add_argument(
        "--resolutions", default=",".join(map(str, RESOLUTIONS)), help="pulses/rev, comma-sep."
    )
    parser.add_argument("--mountings", default=",".join(MOUNTINGS), help="axle,motor")
    parser.add_argument("--duration", type=float, help="override S2's 8 s [s] (drop at 4 s)")
    parser.add_argument("--no-ideal", action="store_true", help="leave out the ideal-sensor row")


def run(args: argparse.Namespace) -> int:
    """Run the grid in worker processes, write the table, JSON and heat map."""
    speeds = _floats(args.speeds, "--speeds")
    for v in speeds:
        if not 0.5 <= v <= 400:
            raise ValueError(f"--speeds {v:g}: must be in [0.5, 400] km/h")
    resolutions = tuple(int(x) for x in _floats(args.resolutions, "--resolutions"))
    for n in resolutions:
        if not 1 <= n <= 100000:
            raise ValueError(f"--resolutions {n}: must be in [1, 100000] pulses/rev")
    mountings = tuple(x.strip() for x in args.mountings.split(",") if x.strip())
    for m in mountings:
        if m not in MOUNTINGS:
            raise ValueError(f"--mountings {m!r}: must be axle or motor")
    if not 1 <= args.jobs <= 64:
        raise ValueError(f"--jobs {args.jobs}: must be in [1, 64]")
    if args.duration is not None and not 4.0 < args.duration <= 600:
        raise ValueError(f"--duration {args.duration}: must be in (4, 600] s (the drop is at 4 s)")
    grid = cells(speeds, resolutions, mountings, ideal=not args.no_ideal)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"detection_map: {len(grid)} core-loop runs, {args.jobs} worker(s), into {out}", flush=True
    )
    from readhesion_bringup.sweep.runner import run_sweep
    from readhesion_bringup.sweep.spec import expand

    runs = expand(spec_for(grid, args.duration))
    by_index = {r.index: c for r, c in zip(runs, _cells_in_run_order(grid, runs), strict=True)}
    started = time.monotonic()

    def progress(row: dict[str, Any], k: int, n: int) -> None:
        r = cell_result(by_index[row["index"]], row)
        print(
            f"[{k}/{n}] {r['speed_kmh']:g} km/h, {r['row']}: {r['verdict']}, "
            f"latency {r['detection_latency_s']}, peak creepage "
            f"{report_fmt(r['peak_creepage'])}, threshold {report_fmt(r['threshold_Nm'])} N m"
            f" ({r['wall_s']:.1f} s)",
            flush=True,
        )

    sweep = run_sweep(runs, out / "sweep", workers=args.jobs, progress=False, on_row=progress)
    results = [cell_result(by_index[row["index"]], row) for row in sweep.rows]
    wall = time.monotonic() - started
    for path in write_outputs(results, out, wall):
        print(f"wrote {path}")
    print(f"detection_map wall time {wall:.1f} s")
    return 0


def _cells_in_run_order(grid: list[Cell], runs: list[Any]) -> list[Cell]:
    """The cell of each run (the spec's rows x speeds order)."""
    by_key = {(c.row, c.speed_kmh): c for c in grid}
    cells_ = []
    for run in runs:
        cells_.append(by_key[(run.case, float(run.axes["initial_speed_kmh"]))])
    return cells_


def report_fmt(x: Any) -> str:
    """Short number for the progress line."""
    from readhesion_analysis.report import fmt

    return fmt(x)
