"""A sweep's rows on Dask (dask.distributed): an embedded LocalCluster sized to the machine, or
an existing cluster by its scheduler address. One task per row, one thread per worker process
(the loop is Python-bound: processes, not threads, give the parallelism). Before the first core
row every worker warms up (sweep.warm.WarmUp: imports and compiled kernels), so each row's wall
and CPU time are its own.

A worker that dies takes only its running rows with it: the scheduler hands them to another
worker (Dask's own retries, ``distributed.scheduler.allowed-failures``). A row whose task still
fails becomes a row with its error. Finished rows go to the journal at once, and the table is
written at the end (also on Ctrl-C, with the rows finished so far).
"""

from __future__ import annotations

import importlib.util
import logging
import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from readhesion_bringup.sweep import table
from readhesion_bringup.sweep.engine import execute, identity_row
from readhesion_bringup.sweep.spec import RunSpec

RowCallback = Callable[[dict[str, Any], int, int], None]


@dataclass
class SweepResult:
    """What a sweep produced."""

    rows: list[dict[str, Any]]
    wall_s: float
    workers: int
    ran: int
    resumed: int
    paths: tuple[Path, Path]
    scheduler: str
    dashboard: str | None = None
    load_before: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_after: tuple[float, float, float] = (0.0, 0.0, 0.0)
    failed: list[dict[str, Any]] = field(default_factory=list)


def _has_bokeh() -> bool:
    """The dashboard needs bokeh, which the lock leaves out (a cluster's scheduler may have it)."""
    return importlib.util.find_spec("bokeh") is not None


def open_client(scheduler: str | None, workers: int | None) -> tuple[Any, Any, str | None]:
    """(client, local cluster or None, dashboard link or None)."""
    from distributed import Client

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        return client, None, client.dashboard_link
    cluster = local_cluster(workers or os.cpu_count() or 1)
    client = Client(cluster)
    return client, cluster, client.dashboard_link if _has_bokeh() else None


LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "200ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.scheduler.worker-saturation": 1.0,
}
"""Dask settings of the embedded cluster. Its housekeeping shares the cores with the rows: the
statistical profiler samples each worker's task thread every 10 ms, and the event-loop tick
(20 ms) and system monitor (0.5 s) run in every process. Measured idle on 2 workers: 0.08 of a
core with Dask's defaults, 0.03 with these. Saturation 1.0: a worker gets its next row when it
finishes one (a few ms of round trip on a row of a few hundred ms) instead of holding a second
one in its queue, so the last rows go to whichever worker is free and none waits behind another."""


def local_cluster(workers: int, dashboard: bool = True) -> Any:
    """The embedded cluster: ``workers`` worker processes of one thread each (the loop is
    Python-bound), with LOCAL_CLUSTER_CONFIG."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0" if dashboard else None,
            silence_logs=logging.ERROR,
        )


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def failed_row(run: RunSpec, error: str) -> dict[str, Any]:
    """The row of a run whose task never returned (its worker died too often, or similar)."""
    return {
        **identity_row(run),
        "status": "failed",
        "error": error.splitlines()[0] if error else "task failed",
    }


def run_sweep(
    runs: Sequence[RunSpec],
    out: Path,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
    on_row: RowCallback | None = None,
    client: Any = None,
) -> SweepResult:
    """Run every row not already in ``out`` (with --resume), write the table; see the module."""
    from distributed import as_completed

    out.mkdir(parents=True, exist_ok=True)
    previous = table.reusable(table.previous_rows(out)) if resume else {}
    rows: dict[int, dict[str, Any]] = {}
    todo: list[RunSpec] = []
    for run in runs:
        old = previous.get(run.key)
        if old is not None:
            kept = dict(old)
            kept.update(index=run.index, run_id=run.run_id)
            rows[run.index] = kept
        else:
            todo.append(run)
    resumed = len(rows)
    journal_path = out / table.JOURNAL
    if not resume and journal_path.exists():
        journal_path.unlink()
    journal = table.Journal(journal_path)
    for r in rows.values():
        journal.add(r)
    load_before = os.getloadavg()
    started = time.monotonic()
    own = client is None
    cluster = None
    dashboard = None
    previous_handler = None
    if threading.current_thread() is threading.main_thread():
        # SIGTERM ends the sweep like Ctrl-C: the table is written, the local cluster closed.
        previous_handler = signal.signal(signal.SIGTERM, _interrupt)
    if own and todo:
        client, cluster, dashboard = open_client(scheduler, workers)
    n_workers = len(client.scheduler_info().get("workers", {})) if client is not None else 0
    address = client.scheduler.address if client is not None else "-"
    bar = None
    try:
        if todo:
            if dashboard:
                print(f"sweep: Dask dashboard {dashboard}", flush=True)
            if any(run.engine == "core" for run in todo):
                from readhesion_bringup.sweep.warm import WarmUp

                client.register_plugin(WarmUp())
            token = uuid.uuid4().hex[:8]
            futures = {
                client.submit(
                    execute, run, str(out), key=f"row-{run.index}-{token}", pure=False
                ): run
                for run in todo
            }
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(todo), unit="run", dynamic_ncols=True, smoothing=0.05)
            failed = 0
            for done, future in enumerate(as_completed(futures), 1):
                run = futures[future]
                if future.status == "finished":
                    row = future.result()
                else:
                    exc = future.exception()
                    row = failed_row(run, f"{type(exc).__name__}: {exc}")
                future.release()
                rows[run.index] = row
                journal.add(row)
                failed += row.get("status") == "failed"
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(failed=failed, refresh=False)
                if on_row is not None:
                    on_row(row, done, len(todo))
    finally:
        if bar is not None:
            bar.close()
        journal.close()
        ordered = [rows[i] for i in sorted(rows)]
        paths = table.write_table(ordered, out) if ordered else (out / table.TABLE, out / table.CSV)
        if own and client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        if previous_handler is not None:
            signal.signal(signal.SIGTERM, previous_handler)
    wall = time.monotonic() - started
    return SweepResult(
        rows=ordered,
        wall_s=wall,
        workers=n_workers,
        ran=len(todo),
        resumed=resumed,
        paths=paths,
        scheduler=address,
        dashboard=dashboard,
        load_before=load_before,
        load_after=os.getloadavg(),
        failed=[r for r in ordered if r.get("status") == "failed"],
    )
