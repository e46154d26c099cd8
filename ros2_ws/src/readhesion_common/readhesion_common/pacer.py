"""Deadline pacing of the real-time plant: pure arithmetic on a monotonic clock (no rclpy).

Step k is released at its absolute deadline t0 + (k + slipped) x period. The pacer sleeps to
that deadline (no busy-wait, no drift: each deadline comes from t0, never from the previous
wake-up) and measures how late the release came. A release later than a whole period has
missed the next deadline too; those periods cannot be made up without giving the device
under test no time to answer, so they are given up and counted (slipped steps) and the
schedule moves on by as many periods. Sim time then lags wall time by exactly
``slipped_steps`` periods, never silently.

The command applied when step k is advanced carries a stamp; its age in steps
(:func:`command_age`) is 0 when the device answered inside the step, 1 when it answered one
step late, and so on.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass


def sleep_until_ns(deadline_ns: int, clock: Callable[[], int] = time.monotonic_ns) -> None:
    """Sleep until ``clock()`` reaches ``deadline_ns``: time.sleep on Linux with Python >= 3.11
    is clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) on the deadline it computes, so the only
    drift is the few microseconds between reading the clock and the call; an early return
    (a signal) sleeps again."""
    while True:
        left = deadline_ns - clock()
        if left <= 0:
            return
        time.sleep(left * 1e-9)


@dataclass(frozen=True)
class Release:
    """One released step."""

    step: int
    deadline_ns: int
    """The absolute deadline the step was due at (after the slips before it)."""
    lateness_ns: int
    """Release time minus deadline (>= 0 unless the clock stepped back)."""
    slipped: int
    """Periods given up at this release (the release came that many whole periods late)."""


class DeadlinePacer:
    """Releases steps 0, 1, 2, ... on absolute deadlines of a monotonic clock.

    ``clock`` returns nanoseconds and ``sleep_until`` sleeps to an absolute time of that clock;
    tests inject a fake pair. ``start`` fixes t0 (step 0 is released at t0 itself)."""

    def __init__(
        self,
        period_ns: int,
        clock: Callable[[], int] = time.monotonic_ns,
        sleep_until: Callable[[int], None] | None = None,
    ) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns = {period_ns}: must be > 0")
        self.period_ns = period_ns
        self.clock = clock
        self.sleep_until = sleep_until or (lambda t: sleep_until_ns(t, clock))
        self.t0_ns = 0
        self.next_step = 0
        self.slipped_steps = 0
        """Periods given up so far."""
        self.late_releases = 0
        """Releases that came a whole period or more after their deadline."""
        self.started = False

    def start(self, t0_ns: int | None = None) -> Release:
        """Fix t0 (now by default) and release step 0."""
        self.t0_ns = self.clock() if t0_ns is None else t0_ns
        self.started = True
        self.next_step = 0
        return self.release()

    def deadline_ns(self, step: int) -> int:
        """Absolute deadline of ``step`` under the slips so far."""
        return self.t0_ns + (step + self.slipped_steps) * self.period_ns

    def next_deadline_ns(self) -> int:
        """Deadline of the step to be released next."""
        return self.deadline_ns(self.next_step)

    def remaining_ns(self) -> int:
        """Time left until the next deadline (negative once it has passed)."""
        return self.next_deadline_ns() - self.clock()

    def release(self) -> Release:
        """Sleep to the next step's deadline, then release it; a release a whole period or
        more late gives those periods up (counted) and moves the schedule on."""
        if not self.started:
            raise RuntimeError("DeadlinePacer.release() before start()")
        step = self.next_step
        deadline = self.deadline_ns(step)
        if self.clock() < deadline:
            self.sleep_until(deadline)
        lateness = self.clock() - deadline
        slipped = max(lateness // self.period_ns, 0)
        if slipped:
            self.slipped_steps += slipped
            self.late_releases += 1
        self.next_step = step + 1
        return Release(step, deadline, lateness, slipped)


def command_age(step: int, command_step: int) -> int:
    """Steps between the step being advanced and the stamp of the command applied to it
    (0: answered inside its own step); -1 when no command has arrived yet."""
    if command_step < 0:
        return -1
    return step - command_step


def age_histogram(ages: list[int], top: int = 10) -> dict[str, int]:
    """Counts of command ages, ``-1`` for no command yet and ``>=top`` for the rest."""
    counts: dict[str, int] = {}
    for age in ages:
        key = str(age) if age < top else f">={top}"
        counts[key] = counts.get(key, 0) + 1
    return counts


def percentiles(values: list[float]) -> dict[str, float | None]:
    """p50, p99 and max of ``values`` (the sample at rank floor(q n)); None when empty."""
    ordered = sorted(values)
    if not ordered:
        return {"p50": None, "p99": None, "max": None}
    n = len(ordered)
    return {
        "p50": ordered[min(n - 1, int(0.5 * n))],
        "p99": ordered[min(n - 1, int(0.99 * n))],
        "max": ordered[-1],
    }
