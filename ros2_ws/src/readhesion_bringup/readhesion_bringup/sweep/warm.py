"""The Dask worker plugin that warms every worker up before its first row (its own module: the
engine runs without Dask too)."""

from __future__ import annotations

import asyncio
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from readhesion_bringup.sweep.engine import warm_up


class WarmUp(WorkerPlugin):
    """Runs engine.warm_up() on every worker of the cluster, also on one that joins or restarts
    later (idempotent: registering it again on the same cluster does nothing)."""

    idempotent = True
    name = "readhesion-warm-up"

    async def setup(self, worker: Any) -> None:
        """Warm up in a thread, so the worker keeps answering the scheduler meanwhile."""
        await asyncio.to_thread(warm_up)
