"""Input validation of received messages (no rclpy here): finite numbers, stamps that do not
go backwards, plausible ranges. A rejected message is counted with its reason, never raised."""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

Check = Callable[[Any], str | None]

# Plausibility limits of the input checks: beyond them a message is corrupt, not physics.
PLAUSIBLE_OMEGA = 1000.0
"""Wheel angular speed [rad/s]: 1800 km/h on a 0.5 m wheel."""
PLAUSIBLE_VEHICLE_SPEED = 1000.0
"""Vehicle speed [m/s]: the bound the wheel speed has, in m/s (3600 km/h)."""
PLAUSIBLE_ROTOR_SPEED = 4000.0
"""Motor rotor speed [rad/s]: 4 x the wheel's limit through the n = 4 gearbox."""
PLAUSIBLE_TORQUE = 6000.0
"""Motor-side torque demand or command [N m]: four times the 1500 N m rated demand
(PHYSICS_AND_PARAMETERS.md)."""

MAX_STAMP_AHEAD_NS = 1_000_000_000
"""A stamp more than 1 s (1000 steps) ahead of both the previous accepted stamp and the node's
clock is implausible: accepting it would make every genuine message after it look like a stamp
going backwards. A real jump (a publisher restarted after a gap longer than 1 s) is accepted
from its second message: one that continues the first within 1 s confirms the new timeline,
while a single corrupt stamp is followed by messages on the old one."""


def stamp_ns(msg: Any) -> int:
    """Integer nanoseconds of a message's header stamp (or a Clock's clock field)."""
    stamp = msg.header.stamp if hasattr(msg, "header") else msg.clock
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def float_fields(msg_type: Any) -> tuple[tuple[str, bool], ...]:
    """(name, is_sequence) of every float field of a rosidl message type, header excluded."""
    names = []
    for name, kind in msg_type.get_fields_and_field_types().items():
        if kind in ("double", "float"):
            names.append((name, False))
        elif kind.startswith(("sequence<double", "sequence<float")) or kind.startswith(
            ("double[", "float[")
        ):
            names.append((name, True))
    return tuple(names)


def all_finite_getter(fields: tuple[tuple[str, bool], ...]) -> Callable[[Any], bool]:
    """A fast test that every float field of a message is finite: the sum of finite floats is
    finite unless it overflows past 1.8e308, which no plausible field reaches."""
    scalars = [name for name, is_sequence in fields if not is_sequence]
    sequences = [name for name, is_sequence in fields if is_sequence]
    get = operator.attrgetter(*scalars) if len(scalars) > 1 else None

    def all_finite(msg: Any) -> bool:
        if get is not None:
            total = sum(get(msg))
        elif scalars:
            total = getattr(msg, scalars[0])
        else:
            total = 0.0
        for name in sequences:
            total += sum(getattr(msg, name))
        return math.isfinite(total)

    return all_finite


def first_non_finite(msg: Any, fields: Iterable[tuple[str, bool]]) -> str | None:
    """Name of the first float field of ``msg`` holding NaN or inf, else None."""
    for name, is_sequence in fields:
        value = getattr(msg, name)
        if is_sequence:
            if not all(math.isfinite(v) for v in value):
                return name
        elif not math.isfinite(value):
            return name
    return None


def in_range(name: str, low: float, high: float) -> Check:
    """A check that field ``name`` lies in [low, high]."""

    def check(msg: Any) -> str | None:
        value = getattr(msg, name)
        if low <= value <= high:
            return None
        return f"{name} = {value:g} outside [{low:g}, {high:g}]"

    return check


@dataclass
class InputValidator:
    """Validates one input topic's messages and counts what it accepts and rejects."""

    topic: str
    msg_type: Any
    checks: tuple[Check, ...] = ()
    allow_equal_stamps: bool = False
    now_ns: Callable[[], int] | None = None
    """The node's (sim) clock, consulted only for a stamp far ahead of the previous one."""
    accepted: int = 0
    rejected: int = 0
    last_reason: str = ""
    _last_stamp: int = -1
    _jump_candidate: int = -1
    """The last stamp rejected as far ahead (a possible new timeline), -1 if none."""
    _fields: tuple[tuple[str, bool], ...] = field(default=(), init=False)
    _all_finite: Callable[[Any], bool] = field(default=bool, init=False)

    def __post_init__(self) -> None:
        self._fields = float_fields(self.msg_type)
        self._all_finite = all_finite_getter(self._fields)

    @property
    def last_stamp(self) -> int:
        """Stamp of the last accepted message [ns], -1 before the first."""
        return self._last_stamp

    def validate(self, msg: Any) -> bool:
        """True if ``msg`` is acceptable; otherwise count it and remember why."""
        return self.accept(msg) >= 0

    def accept(self, msg: Any) -> int:
        """The stamp [ns] of ``msg`` if it is acceptable, else -1 (counted, reason kept)."""
        reason = self._reason(msg)
        if reason is None:
            self.accepted += 1
            return self._last_stamp
        self.rejected += 1
        self.last_reason = f"{self.topic}: {reason}"
        return -1

    def _reason(self, msg: Any) -> str | None:
        if not self._all_finite(msg):
            return f"{first_non_finite(msg, self._fields) or 'a field'} is not finite"
        stamp = stamp_ns(msg)
        if stamp < 0:
            return "negative stamp"
        if stamp < self._last_stamp or (stamp == self._last_stamp and not self.allow_equal_stamps):
            return f"stamp {stamp} ns not after the previous {self._last_stamp} ns"
        if stamp > max(self._last_stamp, 0) + MAX_STAMP_AHEAD_NS:
            now = self.now_ns() if self.now_ns is not None else 0
            reference = max(self._last_stamp, now)
            # A node that has accepted nothing and whose sim clock has not started (no /clock
            # yet, e.g. just restarted mid-run) has nothing to judge "far ahead" against.
            judged = self._last_stamp >= 0 or now > 0
            if judged and stamp > reference + MAX_STAMP_AHEAD_NS:
                jump = self._jump_candidate
                if not (0 <= jump < stamp <= jump + MAX_STAMP_AHEAD_NS):
                    self._jump_candidate = stamp
                    return f"stamp {stamp} ns more than 1 s ahead of {reference} ns"
        for check in self.checks:
            reason = check(msg)
            if reason is not None:
                return reason
        self._last_stamp = stamp
        self._jump_candidate = -1
        return None
