"""A node's input health as the standard diagnostic_msgs/DiagnosticArray on /diagnostics, the
message Foxglove's diagnostics panels, rqt_robot_monitor and the diagnostic aggregator read.

Each node sends an array with one DiagnosticStatus of its own (name = node name): level OK
while every input was accepted, WARN once an input was rejected, ERROR while an output could
not be published or a step failed; key/values ``accepted``, ``rejected``,
``last_rejection_reason`` and ``steps``. A node sends it on the first step of every simulated
second from 1 s on (at 0 s a reader the graph just discovered may not be matched yet, and a
lost message would make lockstep recordings differ) and on its first rejection and every
100th after it (``HealthSchedule``).
"""

from __future__ import annotations

from typing import Any

PERIOD_NS = 1_000_000_000
"""1 Hz of sim time: a diagnostic aggregator's usual rate; counts in between are in report()."""
REJECTION_EVERY = 100
"""Besides every second, the first rejection and every 100th after it go out at once (a flood
of bad messages must not flood /diagnostics too)."""
ACCEPTED, REJECTED, LAST_REASON, STEPS = "accepted", "rejected", "last_rejection_reason", "steps"


class HealthSchedule:
    """When a node sends its health: first step of each sim second from 1 s on, first rejection
    and every ``REJECTION_EVERY``-th after it (deterministic in lockstep: stamps and counts
    only)."""

    def __init__(self) -> None:
        self._second = 0
        self._rejections = 0

    def on_step(self, stamp_ns: int) -> bool:
        """True if the step stamped ``stamp_ns`` opens a new simulated second (not the 0th)."""
        second = stamp_ns // PERIOD_NS
        if second == self._second:
            return False
        self._second = second
        return True

    def on_rejection(self, rejected: int) -> bool:
        """True if ``rejected`` (the count so far) is the first or REJECTION_EVERY more."""
        if rejected == 1 or rejected - self._rejections >= REJECTION_EVERY:
            self._rejections = rejected
            return True
        return False


def health_array(
    stamp_ns: int,
    node: str,
    accepted: int,
    rejected: int,
    last_reason: str,
    steps: int,
    problem: str = "",
) -> Any:
    """The DiagnosticArray (one status) of ``node`` at sim time ``stamp_ns``; ``problem`` is an
    output or step failure (level ERROR), else a rejection makes it WARN."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    status = DiagnosticStatus()
    status.name = node
    if problem:
        status.level, status.message = DiagnosticStatus.ERROR, problem
    elif rejected:
        status.level = DiagnosticStatus.WARN
        status.message = f"{rejected} input(s) rejected, last: {last_reason}"
    else:
        status.level, status.message = DiagnosticStatus.OK, f"{accepted} inputs accepted"
    status.values = [
        KeyValue(key=ACCEPTED, value=str(accepted)),
        KeyValue(key=REJECTED, value=str(rejected)),
        KeyValue(key=LAST_REASON, value=problem or last_reason),
        KeyValue(key=STEPS, value=str(steps)),
    ]
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.status = [status]
    return msg


def status_values(status: Any) -> dict[str, str]:
    """A DiagnosticStatus's key/values as a dict (works on rclpy and rosbags messages)."""
    return {kv.key: kv.value for kv in status.values}
