"""The stage shell's pure logic (no rclpy here): its settings, inputs joined by step stamp,
outputs held at start-up until their readers are matched, and the seeded drop fault.

Lockstep determinism comes from the join: a stage computes step t_k only from inputs stamped
t_k, whatever order or timing they arrive in, so a run gives the same numbers under any CPU load
and in any process placement.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from readhesion_common.flat import check_fields, spec
from readhesion_common.topics import STEP_NS

Step = tuple[int, dict[str, Any]]
"""A step ready to run: its stamp [ns] and the inputs of that stamp by key."""
NO_STEPS: tuple[Step, ...] = ()
MAX_OPEN_STEPS = 1000
"""Steps that may wait for a missing input at once: a second of 1 kHz steps, the history every
publisher keeps (shell.STEP_QOS). Beyond, the oldest is given up (counted as incomplete), so an
input that never arrives costs bounded memory."""

T = TypeVar("T")


@dataclass(frozen=True)
class ShellConfig:
    """Every stage's robustness settings (ROS parameters of each stage node)."""

    input_wait_steps: int = spec(20, "steps", 1, 100_000)
    """Steps a may-miss input may be late before a step runs without it: 20 ms, above the few
    milliseconds a healthy real-time graph lags and below the watchdog's 50 ms timeout, so the
    watchdog sees a loss in time."""
    drop_output_probability: float = spec(0.0, "", 0.0, 1.0, high_open=True)
    """Fault injection: probability a publish is lost."""
    drop_seed: int = spec(0, "", 0)
    """Seed of the drop fault."""
    input_queue_depth: int = spec(1000, "steps", 1, 100_000)
    """Steps each input subscription queues (real time: 20, older inputs are dropped)."""

    def __post_init__(self) -> None:
        check_fields(self)


class StepJoiner:
    """Joins a stage's expected inputs by stamp; ``offer`` returns the steps that became ready.

    A step runs once every expected input stamped t_k is in. An input declared ``may_miss`` stops
    gating the steps once it is ``wait_steps`` steps late (real time: a lost message or a dead
    publisher): the steps it holds back run without it (their inputs lack its key) until it is
    offered again. Lockstep is unaffected: no later stamp arrives while a step is open. A message
    whose step has run (or was given up) is dropped; one offered twice for an open step replaces
    the first.
    """

    def __init__(
        self, wait_steps: int, step_ns: int = STEP_NS, max_open_steps: int = MAX_OPEN_STEPS
    ) -> None:
        self.wait_ns = wait_steps * step_ns
        self.max_open_steps = max_open_steps
        self._may_miss: dict[str, bool] = {}
        self._count = 0
        self._pending: dict[int, dict[str, Any]] = {}
        self._stalled: set[str] = set()
        self._closed = -1
        self.last_step = -1
        """Stamp of the last step returned [ns], -1 before the first."""
        self.incomplete_steps = 0
        """Open steps left behind without running (a later step ran first, or given up)."""
        self.steps_without: dict[str, int] = {}
        """Steps run without a ``may_miss`` input, per input key."""

    def expect(self, key: str, may_miss: bool = False) -> None:
        """Make input ``key`` part of every step."""
        self._may_miss[key] = may_miss
        self._count = len(self._may_miss)

    @property
    def inputs(self) -> tuple[str, ...]:
        """Keys of the expected inputs."""
        return tuple(self._may_miss)

    @property
    def open_steps(self) -> int:
        """Steps waiting for an input."""
        return len(self._pending)

    def offer(self, key: str, stamp: int, msg: Any) -> tuple[Step, ...]:
        """Take the accepted message ``msg`` of input ``key`` stamped ``stamp`` [ns]; return
        the steps it makes ready, oldest first."""
        stalled = self._stalled
        if stalled:
            stalled.discard(key)
        if stamp <= self._closed:
            return NO_STEPS
        pending = self._pending
        slot = pending.get(stamp)
        if slot is None:
            slot = pending[stamp] = {}
            if len(pending) > self.max_open_steps:
                self._give_up_oldest()
                if stamp not in pending:
                    return NO_STEPS
        slot[key] = msg
        if self._complete(slot):
            return (self._release(stamp, slot),)
        if stalled or len(pending) > 1:
            return self._overdue(stamp)
        return NO_STEPS

    def _complete(self, slot: dict[str, Any]) -> bool:
        if len(slot) == self._count:
            return True
        stalled = self._stalled
        return all(k in slot or k in stalled for k in self._may_miss)

    def _give_up_oldest(self) -> None:
        oldest = min(self._pending)
        del self._pending[oldest]
        self.incomplete_steps += 1
        self._closed = max(self._closed, oldest)

    def _overdue(self, newest: int) -> tuple[Step, ...]:
        """The open steps a may-miss input has left ``wait_steps`` behind, then every step
        the stalled inputs no longer hold back."""
        pending = self._pending
        limit = newest - self.wait_ns
        ready = []
        for stamp in sorted(s for s in pending if s <= limit):
            slot = pending.get(stamp)
            if slot is None:
                continue
            missing = [k for k in self._may_miss if k not in slot]
            if all(self._may_miss[k] for k in missing):
                self._stalled.update(missing)
                ready.append(self._release(stamp, slot))
        if self._stalled:
            for stamp in sorted(pending):
                slot = pending.get(stamp)
                if slot is not None and self._complete(slot):
                    ready.append(self._release(stamp, slot))
        return tuple(ready)

    def _release(self, stamp: int, slot: dict[str, Any]) -> Step:
        pending = self._pending
        for old in [s for s in pending if s <= stamp]:
            if old != stamp:
                self.incomplete_steps += 1
            del pending[old]
        self.last_step = self._closed = stamp
        for key in self._stalled:
            if key not in slot:
                self.steps_without[key] = self.steps_without.get(key, 0) + 1
        return stamp, slot


class StartupHold(Generic[T]):
    """An output's messages held back, in order, until ``expected_readers`` readers are matched
    (a reader the graph has discovered may not be matched to the writer yet, and a message sent
    now would miss it); once matched, everything passes straight through."""

    def __init__(self, expected_readers: int, matched: Callable[[], int]) -> None:
        self.expected_readers = expected_readers
        self._matched = matched
        self._held: list[T] = []

    @property
    def held(self) -> int:
        """Messages held back."""
        return len(self._held)

    def _ready(self) -> bool:
        if not self.expected_readers:
            return True
        if self._matched() >= self.expected_readers:
            self.expected_readers = 0
            return True
        return False

    def admit(self, item: T) -> bool:
        """True if ``item`` may be sent now; otherwise it is held (behind any held before)."""
        if not self._held and self._ready():
            return True
        self._held.append(item)
        return False

    def release(self) -> list[T]:
        """The held items, oldest first, once the readers are matched (else none)."""
        if not self._held or not self._ready():
            return []
        items, self._held = self._held, []
        return items


def reader_counts(entries: list[str]) -> dict[str, int]:
    """``topic=N`` entries (the ``expected_readers`` parameter; empty ones skipped) as
    {topic: N}."""
    out = {}
    for entry in entries:
        if not entry:
            continue
        topic, sep, count = entry.partition("=")
        if not sep or not count.isdigit():
            raise ValueError(f"expected_readers entry {entry!r}: must be topic=N")
        out[topic] = int(count)
    return out


class DropFault:
    """Fault injection: each publish is lost with ``probability``, drawn from one seeded
    generator shared by a node's outputs (the same seed drops the same messages)."""

    def __init__(self, probability: float, seed: int) -> None:
        self.probability = probability
        self._rng = np.random.default_rng(seed)

    def takes(self) -> bool:
        """True if this publish is lost."""
        return self.probability > 0.0 and self._rng.random() < self.probability
