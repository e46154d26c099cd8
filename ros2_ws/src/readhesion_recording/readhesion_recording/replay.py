"""Replay a recorded bag into the graph in simulated time.

`ReplayNode` publishes the bag's messages (raw CDR, as recorded) step by step in log-time
order together with /clock, either paced by the wall clock (rate 'realtime'), as fast as
possible ('max'), or in lockstep with a topic the replayed graph answers on (each step waits
for that topic's message stamped t_k, as the plant does in a live run). `canonical_payloads`
gives a bag's messages in canonical CDR, to compare recordings byte for byte
(readhesion_bringup.rerun re-runs the controllers against a bag that way).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.task import Future
from rclpy.timer import Timer

from readhesion_common.cdr import canonical, message_class
from readhesion_common.shell import STEP_QOS
from readhesion_common.topics import STEP_NS
from readhesion_common.validation import stamp_ns


@dataclass
class BagSteps:
    """A bag's messages grouped by their sim-time stamp."""

    types: dict[str, str]
    steps: list[tuple[int, list[tuple[str, bytes]]]]
    custom_data: dict[str, str] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    """Damaged chunks or a cut-short file left out (load_steps with skip_damaged)."""


def load_steps(
    bag: Path, topics: Iterable[str] | None = None, skip_damaged: bool = False
) -> BagSteps:
    """Read the chosen topics (default: all) of a bag folder or .mcap file, checking every
    chunk's CRC (recovery.iter_mcap_messages). A damaged chunk or a file cut short is refused
    with one line (BagCorruptedError), or with ``skip_damaged`` left out and listed in
    ``warnings``."""
    from readhesion_recording.bag import BagCorruptedError, BagError
    from readhesion_recording.recovery import ScanResult, iter_mcap_messages

    wanted = set(topics) if topics is not None else None
    files = sorted(bag.glob("*.mcap")) if bag.is_dir() else [bag]
    if not files:
        raise FileNotFoundError(f"{bag}: no .mcap file")
    types: dict[str, str] = {}
    by_stamp: dict[int, list[tuple[str, bytes]]] = {}
    custom: dict[str, str] = {}
    warnings: list[str] = []
    for path in files:
        result = ScanResult(path, complete=False)
        for message in iter_mcap_messages(path, result):
            channel = result.channels[message.channel_id]
            if wanted is not None and channel.topic not in wanted:
                continue
            schema = result.schemas.get(channel.schema_id)
            types[channel.topic] = schema.name if schema is not None else ""
            by_stamp.setdefault(message.log_time, []).append((channel.topic, bytes(message.data)))
        if result.reason == "no MCAP magic":
            raise BagError(f"{path}: not an MCAP file")
        for meta in result.metadata.values():
            custom.update(meta)
        problems = []
        if result.bad_chunks:
            problems.append(f"{result.bad_chunks} damaged chunk(s) (CRC or size mismatch)")
        if not result.complete:
            problems.append(f"cut short ({result.reason})")
        if problems and not skip_damaged:
            raise BagCorruptedError(
                f"{path}: {' and '.join(problems)}: refused (--skip-damaged replays the "
                "readable rest; `readhesion recover` rewrites a cut bag)"
            )
        if problems:
            warnings.append(f"{path}: {' and '.join(problems)}: skipped")
    if wanted is not None:
        missing = sorted(wanted - set(types))
        if missing:
            raise ValueError(f"{bag}: topic {missing[0]} not in the bag")
    return BagSteps(types, sorted(by_stamp.items()), custom, warnings)


def parse_remaps(remaps: Iterable[str]) -> dict[str, str]:
    """'from:=to' entries."""
    out = {}
    for entry in remaps:
        source, sep, target = entry.partition(":=")
        if not sep or not source.startswith("/") or not target.startswith("/"):
            raise ValueError(f"--remap {entry!r}: must be /from:=/to")
        out[source] = target
    return out


class ReplayNode(Node):
    """Publishes a bag's steps; owns simulated time like the plant does."""

    def __init__(
        self,
        steps: BagSteps,
        rate: str = "max",
        remap: dict[str, str] | None = None,
        wait_for: str | None = None,
        wait_for_type: str | None = None,
        node_name: str = "replay",
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        if rate not in ("realtime", "max"):
            raise ValueError(f"rate = {rate!r}: must be realtime or max")
        from rosgraph_msgs.msg import Clock

        self.steps, self.rate, self.remap = steps, rate, remap or {}
        self.clock_pub = self.create_publisher(Clock, "/clock", STEP_QOS)
        self.pubs = {
            topic: self.create_publisher(
                message_class(type_name), self.remap.get(topic, topic), STEP_QOS
            )
            for topic, type_name in steps.types.items()
            if topic != "/clock"
        }
        self._clock_type = Clock
        self.index = 0
        self.published = 0
        self.done: Future[int] = Future()
        self.wait_for = wait_for
        self._answered = -1
        if wait_for is not None:
            type_name = wait_for_type or steps.types.get(wait_for)
            if not type_name:
                raise ValueError(f"--wait-for {wait_for}: its type is not known from the bag")
            self.create_subscription(message_class(type_name), wait_for, self._on_answer, STEP_QOS)
        self._timer: Timer | None = None

    def start(self) -> None:
        """Begin publishing."""
        if self.rate == "realtime":
            self._timer = self.create_timer(STEP_NS * 1e-9, self._publish_next)
        else:
            self._publish_next()
            if self.wait_for is None:
                self._timer = self.create_timer(0.0, self._publish_burst)

    def _publish_burst(self) -> None:
        for _ in range(100):
            if self.done.done():
                return
            self._publish_next()

    def _on_answer(self, msg: Any) -> None:
        self._answered = stamp_ns(msg)
        if self.index > 0 and self._answered >= self.steps.steps[self.index - 1][0]:
            self._publish_next()

    def _publish_next(self) -> None:
        if self.index >= len(self.steps.steps):
            if not self.done.done():
                self.done.set_result(self.published)
            if self._timer is not None:
                self._timer.cancel()
            return
        stamp, messages = self.steps.steps[self.index]
        self.index += 1
        clock = self._clock_type()
        clock.clock.sec, clock.clock.nanosec = divmod(stamp, 1_000_000_000)
        self.clock_pub.publish(clock)
        for topic, data in messages:
            if topic in self.pubs:
                self.pubs[topic].publish(data)
                self.published += 1
        if self.index >= len(self.steps.steps) and self.wait_for is None:
            self._publish_next()


def canonical_payloads(bag: Path, topics: Iterable[str]) -> dict[str, dict[int, bytes]]:
    """stamp -> canonical payload for each topic."""
    steps = load_steps(bag, topics)
    out: dict[str, dict[int, bytes]] = {t: {} for t in topics}
    for stamp, messages in steps.steps:
        for topic, data in messages:
            out[topic][stamp] = canonical(steps.types[topic], data)
    return out
