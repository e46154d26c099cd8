"""SIGINT and SIGTERM during a run (no rclpy here).

The first signal asks the run to stop: the graph then ends as after its last step (the plant
stops stepping, the recorder drains and finalises the bag, summary.json says ``interrupted``
and how many steps ran) and the verb prints one line. A second signal raises
KeyboardInterrupt at once (the recorder is still closed by the harness's teardown).

    with stop_on_signals():
        ... the harness polls stop_requested() between bounded spins ...
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_STATUS = {"SIGINT": 130, "SIGTERM": 143}
"""Shell convention: 128 + the signal number."""

_requested: list[str] = []
_callbacks: list[Callable[[], None]] = []


def stop_requested() -> str:
    """The name of the signal that asked the run to stop ('' if none)."""
    return _requested[0] if _requested else ""


def request_stop(name: str) -> None:
    """Ask the run to stop as a signal would, and run the stop callbacks."""
    if _requested:
        return
    _requested.append(name)
    for callback in list(_callbacks):
        callback()


@contextmanager
def on_stop(callback: Callable[[], None]) -> Iterator[None]:
    """Within the block, a stop request calls ``callback`` at once. Python runs a signal
    handler in the main thread between two bytecodes, so in a single-threaded executor the
    callback runs between (or inside) node callbacks, as a node's own code would: it may end
    the run (complete the future the harness spins on), it must not block."""
    _callbacks.append(callback)
    try:
        if _requested:
            callback()
        yield
    finally:
        _callbacks.remove(callback)


def _on_signal(signum: int, _frame: FrameType | None) -> None:
    if _requested:
        raise KeyboardInterrupt
    request_stop(signal.Signals(signum).name)


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGINT/SIGTERM request a graceful stop instead of ending the process.

    Outside the main thread (where Python cannot install handlers) the block does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _on_signal) for sig in SIGNALS}
    _requested.clear()
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _requested.clear()
