"""The ROS side of PublisherGate (validation.py): which publisher sent a message, and which
publishers the graph lists on an input topic.

Per message, rclpy's MessageInfo carries ``publisher_gid`` from rclpy 9 (Kilted) on, not on
Humble or Jazzy; then an unexpected publisher's messages are ignored one by one, under either
executor. The gated callback declares two parameters, so rclpy takes each message with its
info, and accepts both ways an executor hands them over: ``(msg, info)`` (the
SingleThreadedExecutor) and one ``(msg, info)`` tuple (the EventsExecutor of rclpy 9.x, which
raises SystemError on a plain two-argument callback). Without ``publisher_gid``, or with an
executor that delivers no info, the node watches the graph (every 0.25 s) and reports an
unexpected publisher there; the node decides what to do (the plant stops the run: it cannot
tell the intruder's commands from the controller's).
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from readhesion_common.validation import UNNAMED_POLLS, PublisherGate

GRAPH_POLL_S = 0.25
NAME_WAIT_S = 5.0
"""How long a sender's first message waits for the graph to name its node (validation.py,
UNNAMED_POLLS: the same 5 s). It blocks this node's executor once per new sender: harmless in
lockstep, before the clock starts in real time, and bounded for a sender that never names itself."""
FULL_POLL_EVERY = 16
"""Every 16th poll (4 s) reads the full endpoint list even if the publisher count has not
changed (one publisher leaving and another joining between two polls)."""
UNKNOWN_NODE_NAME = "_NODE_NAME_UNKNOWN_"


def message_info_has_gid() -> bool:
    """True if this rclpy's MessageInfo has ``publisher_gid`` (rclpy 9, Kilted, and later)."""
    try:
        from rclpy.subscription import MessageInfo
    except ImportError:
        return False
    return "publisher_gid" in getattr(MessageInfo, "__annotations__", {})


def per_message_gids() -> bool:
    """True if subscriptions get the sender's GID with each message (rclpy's MessageInfo has
    it; PublisherWatch.wrap takes it from either executor)."""
    return message_info_has_gid()


_WITH_INFO = inspect.Signature(
    [inspect.Parameter(name, inspect.Parameter.POSITIONAL_ONLY) for name in ("msg", "info")]
)
"""What a gated callback declares: rclpy then takes each message with its MessageInfo."""


def _gid(raw: Any) -> bytes:
    if isinstance(raw, dict):
        raw = raw.get("data", b"")
    return bytes(raw)


def parse_expected_publishers(entries: list[str]) -> dict[str, tuple[str, ...]]:
    """``topic=/node`` entries (one per planned publisher) to topic -> node names."""
    out: dict[str, tuple[str, ...]] = {}
    for entry in entries:
        if not entry:
            continue
        topic, sep, node = entry.partition("=")
        if not sep or not topic.startswith("/") or not node.startswith("/"):
            raise ValueError(f"expected_publishers entry {entry!r}: must be /topic=/node")
        out[topic] = (*out.get(topic, ()), node)
    return out


class PublisherWatch:
    """Gates one input topic of ``node``; ``report`` is called once per unexpected publisher
    with a one-line text (the node logs it, publishes it on /diagnostics, keeps it for its
    exit report)."""

    def __init__(
        self,
        node: Node,
        topic: str,
        planned: tuple[str, ...],
        report: Callable[[str], None],
    ) -> None:
        self.node = node
        self.topic = node.resolve_topic_name(topic)
        self.gate = PublisherGate(self.topic, planned)
        self.report = report
        self.per_message = per_message_gids()
        self._polls = 0
        self._listed = -1
        """Publishers in the last full endpoint list (-1: none read yet)."""
        self._asked: set[bytes] = set()
        from rclpy.clock import Clock, ClockType

        self._timer = node.create_timer(
            GRAPH_POLL_S, self.poll, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def graph_publishers(self) -> dict[bytes, str]:
        """The graph's publishers of the topic: GID -> fully qualified node name."""
        out = {}
        for info in self.node.get_publishers_info_by_topic(self.topic):
            namespace = info.node_namespace.rstrip("/")
            # rmw names an endpoint whose node it has not discovered yet _NODE_NAME_UNKNOWN_
            known = info.node_name != UNKNOWN_NODE_NAME
            out[_gid(info.endpoint_gid)] = f"{namespace}/{info.node_name}" if known else ""
        return out

    def _name_of(self, gid: bytes) -> str:
        """The node of a publisher not let in ('' once judged unexpected: its name no longer
        matters). Discovery may lag a publisher's first message, so for that message the
        graph is asked again every 5 ms for up to NAME_WAIT_S, for later ones once."""
        if gid in self.gate.unexpected:
            return ""
        first = gid not in self._asked
        self._asked.add(gid)
        end = time.monotonic() + (NAME_WAIT_S if first else 0.0)
        while True:
            name = self.graph_publishers().get(gid)
            if name or time.monotonic() >= end:
                return name or ""
            time.sleep(0.005)

    def poll(self) -> None:
        """Check the graph's publisher list (timer). The full endpoint list costs about 0.1 ms
        (a real-time step has 1 ms), the publisher count 4 us: the list is read only when the
        count changed, a publisher is still unnamed, or every FULL_POLL_EVERY-th poll."""
        self._polls += 1
        unchanged = self.node.count_publishers(self.topic) == self._listed
        if unchanged and self._polls % FULL_POLL_EVERY and not self.gate.undecided():
            return
        publishers = self.graph_publishers()
        self._listed = len(publishers)
        for line in self.gate.update(publishers):
            self.report(line)

    def final(self) -> None:
        """Judge what is still pending (the run ends): poll the graph until it names every
        publisher of the topic (at most UNNAMED_POLLS more polls, 2.6 s, and only while one
        is unnamed), then report every ignored sender the graph never named."""
        for _ in range(UNNAMED_POLLS + 1):
            self.poll()
            if all(self.graph_publishers().values()):
                break
            time.sleep(GRAPH_POLL_S / 2)
        for line in self.gate.pending():
            self.report(line)

    def wrap(self, on_message: Callable[[Any], None]) -> Callable[..., None]:
        """The subscription callback: ``on_message`` for admitted messages only."""
        if not self.per_message:
            return on_message
        gate = self.gate
        allowed = gate.allowed

        def gated(msg: Any, info: Any = None) -> None:
            if info is None:
                if not isinstance(msg, tuple):  # an executor that delivers no info
                    self._no_info()
                    on_message(msg)
                    return
                msg, info = msg
            sender = info.get("publisher_gid")
            try:
                if sender["data"] in allowed:
                    on_message(msg)
                    return
            except TypeError:  # no sender, or its GID not given as bytes
                pass
            gid = _gid(sender) if sender else b""
            if gid in allowed:
                on_message(msg)
                return
            ok, line = gate.admit(gid, self._name_of(gid))
            if line is not None:
                self.report(line)
            if ok:
                on_message(msg)

        gated.__signature__ = _WITH_INFO  # type: ignore[attr-defined]
        return gated

    def _no_info(self) -> None:
        """Fall back to the graph: the executor calls the gated callback without info."""
        if self.per_message:
            self.per_message = False
            self.node.get_logger().warning(
                f"{self.topic}: the executor delivers no message info; publishers are "
                "checked on the graph only"
            )
