"""The results table of a sweep: one row per run, as Parquet (pyarrow) and CSV, plus a journal
(JSON lines, one per finished run, flushed at once) so an interrupted sweep can resume.

Column order: identity (index, run_id, scenario, controller, case, seed), the overrides, status
and error, the KPIs and extra figures, invariants, times, then traceability (engine,
code_version, scenario_hash, worker, run_dir).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from readhesion_bringup.sweep.engine import EXTRA_NAMES, KPI_NAMES

TABLE = "sweep.parquet"
CSV = "sweep.csv"
JOURNAL = "rows.jsonl"
HEAD = ("index", "run_id", "scenario", "controller", "case", "seed")
STATUS = ("status", "error")
FIGURES = (*KPI_NAMES, *EXTRA_NAMES, "invariants", "invariant_problems")
TIMES = ("wall_s", "cpu_s", "sim_s", "graph_wall_s", "real_time_factor", "exit_code")
TRACE = ("engine", "code_version", "scenario_hash", "worker", "run_dir")


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Every column of these rows in table order."""
    known = set(HEAD) | set(STATUS) | set(FIGURES) | set(TIMES) | set(TRACE)
    overrides: list[str] = []
    for r in rows:
        for k in r:
            if k not in known and k not in overrides:
                overrides.append(k)
    return [*HEAD, *overrides, *STATUS, *FIGURES, *TIMES, *TRACE]


def _cell(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _arrow_table(rows: Sequence[dict[str, Any]]) -> Any:
    import pyarrow as pa

    names = columns(rows)
    arrays = []
    for name in names:
        values = [_cell(r.get(name)) for r in rows]
        kinds = {type(v) for v in values if v is not None}
        if kinds == {int, float}:
            values = [None if v is None else float(v) for v in values]
        elif len(kinds) > 1:
            values = [None if v is None else str(v) for v in values]
        arrays.append(pa.array(values) if kinds else pa.nulls(len(values)))
    return pa.table(arrays, names=names)


def write_table(rows: Sequence[dict[str, Any]], out: Path) -> tuple[Path, Path]:
    """out/sweep.parquet and out/sweep.csv (written to a temporary name, then renamed)."""
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    ordered = sorted(rows, key=lambda r: r["index"])
    table = _arrow_table(ordered)
    out.mkdir(parents=True, exist_ok=True)
    paths = (out / TABLE, out / CSV)
    tmp = [p.with_suffix(p.suffix + ".tmp") for p in paths]
    pq.write_table(table, tmp[0])
    pcsv.write_csv(table, tmp[1])
    for t, p in zip(tmp, paths, strict=True):
        os.replace(t, p)
    return paths


def read_table(path: Path) -> list[dict[str, Any]]:
    """The rows of a sweep.parquet."""
    import pyarrow.parquet as pq

    return [dict(r) for r in pq.read_table(path).to_pylist()]


class Journal:
    """Append-only JSON lines of finished rows (one write + flush per row)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.handle = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed by close()

    def add(self, row: dict[str, Any]) -> None:
        """Record one finished row."""
        clean = {k: _cell(v) for k, v in row.items()}
        self.handle.write(json.dumps(clean, allow_nan=False, default=str) + "\n")
        self.handle.flush()

    def close(self) -> None:
        """Close the file."""
        self.handle.close()


def read_journal(path: Path) -> list[dict[str, Any]]:
    """The rows of a journal (a torn last line, from a killed client, is skipped)."""
    rows: list[dict[str, Any]] = []
    if not path.is_file():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def previous_rows(out: Path) -> list[dict[str, Any]]:
    """Rows of an earlier sweep into ``out``: the table, then the journal's newer rows."""
    rows: list[dict[str, Any]] = []
    if (out / TABLE).is_file():
        rows += read_table(out / TABLE)
    rows += read_journal(out / JOURNAL)
    return rows


def reusable(rows: Iterable[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Finished rows by (scenario_hash, engine); failed rows are run again, the last wins."""
    found: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:
        if r.get("status") in ("ok", "invariants-failed") and r.get("scenario_hash"):
            found[(str(r["scenario_hash"]), str(r.get("engine")))] = r
    return found
