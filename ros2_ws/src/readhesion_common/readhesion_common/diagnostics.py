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

import struct
from typing import Any

from readhesion_common.cdr import ENCAPSULATION, HEADER, padding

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


OK, WARN, ERROR = 0, 1, 2
"""diagnostic_msgs/DiagnosticStatus levels."""


def health_fields(
    node: str,
    accepted: int,
    rejected: int,
    last_reason: str,
    steps: int,
    problem: str = "",
) -> tuple[int, str, list[tuple[str, str]]]:
    """(level, message, key/values) of ``node``'s status: ``problem`` is an output or step
    failure (level ERROR), else a rejection makes it WARN."""
    if problem:
        level, message = ERROR, problem
    elif rejected:
        level, message = WARN, f"{rejected} input(s) rejected, last: {last_reason}"
    else:
        level, message = OK, f"{accepted} inputs accepted"
    values = [
        (ACCEPTED, str(accepted)),
        (REJECTED, str(rejected)),
        (LAST_REASON, problem or last_reason),
        (STEPS, str(steps)),
    ]
    return level, message, values


def health_array(
    stamp_ns: int,
    node: str,
    accepted: int,
    rejected: int,
    last_reason: str,
    steps: int,
    problem: str = "",
) -> Any:
    """The DiagnosticArray (one status) of ``node`` at sim time ``stamp_ns``, as an rclpy
    message (see health_fields)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    level, message, values = health_fields(node, accepted, rejected, last_reason, steps, problem)
    status = DiagnosticStatus()
    status.name = node
    status.level, status.message = bytes([level]), message
    status.values = [KeyValue(key=k, value=v) for k, v in values]
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.status = [status]
    return msg


_U32 = struct.Struct("<I")


def _cdr_uint32(out: bytearray, value: int) -> None:
    """Append a 4-aligned CDR uint32 (a length), zero padding before it."""
    out += bytes(padding(len(out) - HEADER, 4))
    out += _U32.pack(value)


def _cdr_string(out: bytearray, text: str) -> None:
    """Append a CDR string (uint32 length with the NUL; bytes; NUL)."""
    data = text.encode("utf-8")
    _cdr_uint32(out, len(data) + 1)
    out += data
    out += b"\x00"


def health_cdr(
    stamp_ns: int,
    node: str,
    accepted: int,
    rejected: int,
    last_reason: str,
    steps: int,
    problem: str = "",
) -> bytes:
    """health_array() serialised (CDR, little endian), byte for byte what rclpy would send for
    it, without building the message: a tenth of the cost, so the whole-second step on which
    every node reports stays inside its deadline in real time."""
    level, message, values = health_fields(node, accepted, rejected, last_reason, steps, problem)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    out = bytearray(ENCAPSULATION)
    out += struct.pack("<iI", sec, nanosec)
    _cdr_string(out, "")  # header.frame_id
    _cdr_uint32(out, 1)  # one status
    out.append(level)
    _cdr_string(out, node)
    _cdr_string(out, message)
    _cdr_string(out, "")  # hardware_id
    _cdr_uint32(out, len(values))
    for key, value in values:
        _cdr_string(out, key)
        _cdr_string(out, value)
    out += bytes(padding(len(out), 4))  # trailing padding, as a payload between processes has
    return bytes(out)


def status_values(status: Any) -> dict[str, str]:
    """A DiagnosticStatus's key/values as a dict (works on rclpy and rosbags messages)."""
    return {kv.key: kv.value for kv in status.values}
