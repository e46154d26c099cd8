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


UNNAMED_POLLS = 20
"""Graph polls (0.25 s each, so 5 s) a publisher may stay without a node name (rmw's
_NODE_NAME_UNKNOWN_, while its node's discovery is under way) before it is judged unnamed.
Node names travel on their own discovery topic and can lag a publisher's endpoint by more than
a second on a busy host: at 4 polls the encoder of a one-process-per-node start judged the
plant's own publisher unexpected and the lockstep run stalled."""
UNEXPECTED_PUBLISHER = "unexpected publisher"
"""Start of every report of a publisher the plan does not have (check.py looks for it)."""


@dataclass
class PublisherGate:
    """Who may feed one input topic: the plan's publisher nodes (any publisher of that node
    name, so a restarted node is taken back), or, with none planned (an external controller),
    the first publisher, exclusively, for as long as it stays in the graph, as a ros2_control
    controller claims its interfaces. Every other publisher is reported once and ignored.

    Publishers are told apart by their GID (message info, or the graph's endpoint list); node
    names come from the graph. A node that takes a planned node's name is let in: only DDS
    security (SROS2 enclaves) authenticates a publisher.
    """

    topic: str
    planned: tuple[str, ...] = ()
    """Fully qualified node names (``/controller``) of the planned publishers; () = claim."""
    claimed: bytes | None = None
    allowed: set[bytes] = field(default_factory=set)
    unexpected: dict[bytes, str] = field(default_factory=dict)
    ignored: int = 0
    """Messages not let in (from an unexpected publisher)."""

    def _may_claim(self, name: str) -> bool:
        return name in self.planned if self.planned else self.claimed is None

    def _see(self, gid: bytes, name: str) -> str | None:
        if self._may_claim(name):
            self.allowed.add(gid)
            if not self.planned:
                self.claimed = gid
            return None
        self.unexpected[gid] = name or "(unnamed)"
        who = ", ".join(self.planned) if self.planned else f"the claimer {self.claimed_name}"
        return f"{UNEXPECTED_PUBLISHER} {self.unexpected[gid]} on {self.topic} (expected {who})"

    @property
    def claimed_name(self) -> str:
        """Node name of the claimer, for reports."""
        return self._names.get(self.claimed, "?") if self.claimed is not None else "none"

    def __post_init__(self) -> None:
        self._names: dict[bytes, str] = {}
        self._unnamed: dict[bytes, int] = {}
        self._held: set[bytes] = set()
        """Senders whose messages were ignored before the graph named them."""

    def admit(self, gid: bytes, name: str) -> tuple[bool, str | None]:
        """(let in?, a report if this publisher is newly unexpected) for one message from
        ``gid`` (``name``: its node from the graph, '' if the graph does not list it yet)."""
        if gid in self.allowed:
            return True, None
        if gid in self.unexpected or (self.planned and not name):
            self.ignored += 1  # (a publisher the graph does not list yet: judged once it does)
            if gid not in self.unexpected:
                self._unnamed.setdefault(gid, 0)
                self._held.add(gid)
            return False, None
        self._names[gid] = name
        report = self._see(gid, name)
        if report is not None:
            self.ignored += 1
            return False, report
        return True, None

    def undecided(self) -> bool:
        """True while some publisher seen on the topic is neither allowed nor reported (the
        graph has not named its node yet): the next polls must look again."""
        return any(g not in self.allowed and g not in self.unexpected for g in self._unnamed)

    def pending(self) -> list[str]:
        """Reports for senders whose messages were ignored but who were not judged yet (at
        the end of a run)."""
        return [
            self._see(gid, "") or ""
            for gid in sorted(self._held)
            if gid not in self.unexpected and gid not in self.allowed
        ]

    def update(self, publishers: dict[bytes, str]) -> list[str]:
        """Reports of newly unexpected publishers in the graph's list (gid -> node name, ''
        while the graph does not know the node) of this topic's publishers; a claimer that
        left the graph frees the claim."""
        self._names.update(publishers)
        if self.claimed is not None and self.claimed not in publishers:
            self.allowed.discard(self.claimed)
            self.claimed = None
        reports = []
        for gid in list(self._unnamed):  # ignored senders the graph has not listed at all
            if gid not in publishers and gid not in self.unexpected and gid not in self.allowed:
                self._unnamed[gid] += 1
                if self._unnamed[gid] >= UNNAMED_POLLS:
                    reports.append(self._see(gid, "") or "")
        for gid in sorted(publishers):
            if gid in self.allowed or gid in self.unexpected:
                continue
            if not publishers[gid]:  # the graph does not name its node (yet)
                self._unnamed[gid] = self._unnamed.get(gid, 0) + 1
                if self._unnamed[gid] < UNNAMED_POLLS:
                    continue
            report = self._see(gid, publishers[gid])
            if report is not None:
                reports.append(report)
        return reports


def not_after(limit_ns: Callable[[], int], what: str) -> Check:
    """A check that a message's stamp is not after ``limit_ns()`` (a command for a step
    that has not been published cannot be genuine, and would block the real one)."""

    def check(msg: Any) -> str | None:
        stamp = stamp_ns(msg)
        limit = limit_ns()
        if stamp <= limit:
            return None
        return f"stamp {stamp} ns after the {what} {limit} ns"

    return check
