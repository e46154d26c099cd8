"""The bag recorder: a node that writes every topic of the graph to a rosbag2/MCAP bag folder.

``BagRecorder`` runs in-process on a shared executor (the runner's) or alone as the executable
``recorder_node``. Subscriptions are ``raw=True`` (CDR bytes, never deserialised); the log time
of a message is its own sim-time stamp read from the bytes (as ``bag.stamp_ns``), the publish time
is the wall time at reception (time.time_ns), so a bag can also tell how late messages arrived.
The format and the crash-safety bound are in docs/recording.md. With ``foxglove_port`` >= 0 it
also serves every message it records to the Foxglove app (readhesion_recording.live).
"""

from __future__ import annotations

import argparse
import json
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    QoSDurabilityPolicy,
    QoSHistoryPolicy,
    QoSProfile,
    QoSReliabilityPolicy,
)
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import remove_ros_args

from readhesion_common.cdr import message_class
from readhesion_common.executors import make_executor
from readhesion_common.topics import ALL_TOPICS, BY_NAME, STEP_NS
from readhesion_recording.bag import (
    DEFAULT_CHUNK_BYTES,
    DEFAULT_CHUNK_PERIOD_NS,
    BagWriter,
    stamp_ns,
)

LIVE_RATE_HZ = 250.0
"""The live view sends every 4th step of the 1 kHz topics: a viewer draws at most a few tens of
frames a second, 250 Hz still shows the 60 Hz torsional oscillation (above its Nyquist rate),
and each message sent costs the SDK's threads about 30 us of CPU (``readhesion bench``); the
bag keeps every step. Topics that are not per-step (/diagnostics) go out in full."""
DEFAULT_DEPTH = 1000
"""KEEP_LAST depth of every subscription: 1 s of a 1 kHz topic may queue before anything drops."""
DEFAULT_FLUSH_WALL_S = 0.5
"""Also close the open chunk every 0.5 s of wall time, so a stalled sim loses at most that."""
IGNORED_TOPICS = ("/rosout", "/parameter_events")

_STAMP_LE = struct.Struct("<iI").unpack_from
_STAMP_BE = struct.Struct(">iI").unpack_from


def recorder_qos(depth: int = DEFAULT_DEPTH) -> QoSProfile:
    """RELIABLE, KEEP_LAST(depth), VOLATILE: matches the graph's reliable publishers."""
    return QoSProfile(
        depth=depth,
        history=QoSHistoryPolicy.KEEP_LAST,
        reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.VOLATILE,
    )


def qos_to_rosbag2(qos: QoSProfile) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) writes it."""

    def duration(d: Any) -> dict[str, int]:
        sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
        return {"sec": sec, "nsec": nsec}

    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": duration(qos.deadline),
        "lifespan": duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def parse_topics(entries: Sequence[str]) -> list[tuple[str, str]]:
    """Topic entries ``NAME`` (from readhesion_common.topics) or ``NAME:pkg/msg/Type``."""
    out = []
    for entry in entries:
        name, _, type_name = entry.partition(":")
        if not type_name:
            if name not in BY_NAME:
                raise ValueError(f"topics entry {entry!r}: unknown topic, give NAME:pkg/msg/Type")
            type_name = BY_NAME[name].type
        out.append((name, type_name))
    return out


_INTS = ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "octet")


def synthetic_message(type_name: str, step: int) -> Any:
    """A correctly typed message of ``type_name`` for step ``step`` (tests and benchmarks):
    stamped step x 1 ms (header.stamp or Clock.clock), every other field a deterministic,
    step-dependent value (floats 100 + step x 1e-3 - 0.25 x field index, so a later field is
    smaller: TorqueCommand.command < driver_demand); sequences get step % 3 elements."""
    msg = message_class(type_name)()
    sec, nsec = divmod(step * STEP_NS, 1_000_000_000)
    for i, (name, kind) in enumerate(msg.get_fields_and_field_types().items()):
        if kind == "builtin_interfaces/Time":
            getattr(msg, name).sec, getattr(msg, name).nanosec = sec, nsec
        elif kind == "std_msgs/Header":
            getattr(msg, name).stamp.sec, getattr(msg, name).stamp.nanosec = sec, nsec
            getattr(msg, name).frame_id = "bench"
        elif kind in ("double", "float"):
            setattr(msg, name, 100.0 + step * 1e-3 - 0.25 * i)
        elif kind in _INTS:
            setattr(msg, name, (step + i) % 100)
        elif kind == "boolean":
            setattr(msg, name, (step + i) % 2 == 0)
        elif kind == "string":
            setattr(msg, name, f"{name}-{step % 7}")
        elif kind in ("sequence<double>", "sequence<float>"):
            setattr(msg, name, [step * 1e-3 + 1e-5 * j for j in range(step % 3)])
        elif kind.startswith("sequence<") and kind[9:-1] in _INTS:
            setattr(msg, name, [(-1) ** j for j in range(step % 3)] if "int8" in kind else [])
    return msg


REGISTER_POLL_S = 0.05
"""How often the recorder looks for publishers of topics it has no channel for yet."""


class BagRecorder(Node):
    """Records topics to ``output`` (a new bag folder) until ``close()``.

    Parameters (ROS parameters override the constructor's values): ``output``, ``topics``
    (string array, see parse_topics; default every topic of ALL_TOPICS), ``discover`` (also
    subscribe to topics that appear in the graph), ``depth``, ``chunk_bytes``,
    ``chunk_period_ms`` (sim time), ``flush_wall_s``, ``foxglove_port`` (-1: no live view;
    0: any free port) and ``foxglove_rate_hz`` (the live view's rate of the per-step topics).
    """

    def __init__(
        self,
        output: str | Path = "",
        topics: Sequence[str] | None = None,
        *,
        discover: bool = False,
        depth: int = DEFAULT_DEPTH,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        chunk_period_ms: float = DEFAULT_CHUNK_PERIOD_NS / 1e6,
        flush_wall_s: float = DEFAULT_FLUSH_WALL_S,
        foxglove_port: int = -1,
        foxglove_rate_hz: float = LIVE_RATE_HZ,
        custom_data: Mapping[str, str] | None = None,
        node_name: str = "recorder",
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        self._closed = True  # until the writer exists: destroy_node() must not try to close it
        default_topics = list(topics) if topics is not None else [t.name for t in ALL_TOPICS]
        output = str(self.declare_parameter("output", str(output)).value)
        entries: list[str] = list(
            self.declare_parameter(
                "topics",
                default_topics,
                ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY),
            ).value
            or []
        )
        self.discover = bool(self.declare_parameter("discover", discover).value)
        depth = int(self.declare_parameter("depth", depth).value)
        chunk_bytes = int(self.declare_parameter("chunk_bytes", chunk_bytes).value)
        period_ms = float(self.declare_parameter("chunk_period_ms", float(chunk_period_ms)).value)
        flush_wall_s = float(self.declare_parameter("flush_wall_s", float(flush_wall_s)).value)
        foxglove_port = int(self.declare_parameter("foxglove_port", int(foxglove_port)).value)
        rate = float(self.declare_parameter("foxglove_rate_hz", float(foxglove_rate_hz)).value)
        if not 0 < rate <= 1e9 / STEP_NS:
            raise ValueError(f"foxglove_rate_hz = {rate}: must be in (0, {1e9 / STEP_NS:g}] Hz")
        self._live_every_ns = STEP_NS * max(1, round(1e9 / STEP_NS / rate))
        if not output:
            raise ValueError("recorder output = '': give the bag folder to create")
        if depth < 1:
            raise ValueError(f"recorder depth = {depth}: must be >= 1")
        if period_ms <= 0 or flush_wall_s <= 0:
            raise ValueError(
                f"recorder chunk_period_ms = {period_ms}, flush_wall_s = {flush_wall_s}: "
                "must be > 0"
            )
        self.qos = recorder_qos(depth)
        self.live = None
        if foxglove_port >= 0:
            from readhesion_recording.live import LiveView

            self.live = LiveView(foxglove_port)
            self.get_logger().info(f"live view: ws://localhost:{self.live.port} (Foxglove)")
        try:
            self.writer = BagWriter(
                output,
                chunk_bytes=chunk_bytes,
                chunk_period_ns=int(period_ms * 1e6),
                custom_data=custom_data,
            )
        except BaseException:
            if self.live is not None:
                self.live.close()
            raise
        self.path = self.writer.path
        # Every callback of the recorder (subscriptions, timers) is in this one mutually
        # exclusive group, so even a multi-threaded executor never runs two at once and the
        # per-message path needs no lock; the lock guards close() against a running timer.
        self.callback_group = MutuallyExclusiveCallbackGroup()
        self._lock = threading.Lock()
        self._closed = False
        self.failed = ""
        """Why recording stopped early (a write failed), '' while it works."""
        self._subscriptions_by_topic: dict[str, tuple[str, Subscription]] = {}
        self._chunks_at_last_tick = -1
        for name, type_name in parse_topics(entries):
            self.subscribe(name, type_name)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(
            flush_wall_s, self._flush_stale, callback_group=self.callback_group, clock=steady
        )
        # Registering a channel reads the graph's publishers (their offered QoS) and writes
        # the schema: about 1 ms, too long for a real-time step. It is done as soon as a
        # topic has a publisher (at once if it has one already), before the plant starts; a
        # topic first heard from later is registered on its first message.
        self._register_timer = self.create_timer(
            REGISTER_POLL_S,
            self._register_published,
            callback_group=self.callback_group,
            clock=steady,
        )
        self._discover_timer = (
            self.create_timer(
                0.25, self._discover_tick, callback_group=self.callback_group, clock=steady
            )
            if self.discover
            else None
        )

    # -- subscriptions ---------------------------------------------------------------------
    def subscribe(self, topic: str, type_name: str) -> None:
        """Record ``topic`` from now on (raw CDR; no-op if already recorded)."""
        if topic in self._subscriptions_by_topic:
            return
        sub = self.create_subscription(
            message_class(type_name),
            topic,
            self._callback(topic, type_name),
            self.qos,
            callback_group=self.callback_group,
            raw=True,
        )
        self._subscriptions_by_topic[topic] = (type_name, sub)
        if not self._closed and self.count_publishers(topic) > 0:
            self._register(topic, type_name)

    def discover_topics(self) -> list[str]:
        """Subscribe to every topic in the graph not yet recorded; returns the new ones."""
        new = []
        for name, types in self.get_topic_names_and_types():
            if name in self._subscriptions_by_topic or name in IGNORED_TOPICS or not types:
                continue
            try:
                self.subscribe(name, types[0])
            except ValueError as exc:
                self.get_logger().warning(f"not recording {name}: {exc}")
                continue
            new.append(name)
        return new

    def _discover_tick(self) -> None:
        self.discover_topics()

    def topics(self) -> list[str]:
        """Topics subscribed to."""
        return list(self._subscriptions_by_topic)

    def _callback(self, topic: str, type_name: str) -> Callable[[bytes], None]:
        write = self.writer.write
        now = time.time_ns
        cid = 0  # channel ids start at 1; registered on the first message (offered QoS known)

        def on_raw(data: bytes) -> None:
            nonlocal cid
            if self._closed:
                return
            if not cid:
                cid = self._register(topic, type_name)
            sec, nsec = (_STAMP_LE if data[1] & 1 else _STAMP_BE)(data, 4)
            stamp = sec * 1_000_000_000 + nsec
            try:
                write(cid, stamp if stamp > 0 else 0, data, now())
            except OSError as exc:
                self._fail(exc)

        if self.live is None:
            return on_raw
        send = self.live.channel(topic, type_name)
        spec = BY_NAME.get(topic)
        every = self._live_every_ns if spec is not None and spec.per_step else 1

        def on_raw_live(data: bytes) -> None:
            on_raw(data)
            stamp = stamp_ns(data)
            if not self._closed and stamp % every == 0:
                send(data, stamp)

        return on_raw_live

    def _fail(self, exc: OSError) -> None:
        """A write failed (disk full, read-only): say so once, record nothing more; the bag
        keeps its complete chunks (`readhesion recover` makes it whole); the run reports it."""
        self._closed = True
        where = exc.filename or self.path
        self.failed = f"recording to {where} failed: {exc.strerror or exc}"

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        try:
            infos = self.get_publishers_info_by_topic(topic)
        except Exception:  # graph query failure must not lose the message
            return []
        return [qos_to_rosbag2(info.qos_profile) for info in infos]

    def _register(self, topic: str, type_name: str) -> int:
        with self._lock:
            existing = self.writer.channel_id(topic)
            if existing is not None:
                return existing
            qos = self._offered_qos(topic)
            return self.writer.add_channel(topic, type_name, offered_qos_profiles=qos)

    def _register_published(self) -> None:
        """Register every recorded topic that has a publisher now; stop once all are."""
        pending = [
            (topic, type_name)
            for topic, (type_name, _) in self._subscriptions_by_topic.items()
            if self.writer.channel_id(topic) is None
        ]
        for topic, type_name in pending:
            if not self._closed and self.count_publishers(topic) > 0:
                self._register(topic, type_name)
        if not pending or self._closed:
            self._register_timer.cancel()

    def _flush_stale(self) -> None:
        """Close the open chunk if no chunk was closed during the last wall period."""
        with self._lock:
            chunks = self.writer.chunk_count
            if not self._closed and chunks == self._chunks_at_last_tick:
                try:
                    self.writer.flush_chunk()
                except OSError as exc:
                    self._fail(exc)
            self._chunks_at_last_tick = self.writer.chunk_count

    # -- results ---------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        """Messages recorded per subscribed topic (0 for a topic that had none)."""
        written = self.writer.counts()
        return {topic: written.get(topic, 0) for topic in self._subscriptions_by_topic}

    def count(self, topic: str) -> int:
        """Messages recorded on ``topic``."""
        cid = self.writer.channel_id(topic)
        return 0 if cid is None else self.writer.count(cid)

    def close(self) -> dict[str, int]:
        """Stop recording and finalise the bag (idempotent); returns counts(). Call it from the
        executor's thread or after spinning stopped (a message callback takes no lock)."""
        if not hasattr(self, "writer"):  # the constructor failed before the bag existed
            return {}
        if getattr(self, "failed", ""):
            if self.live is not None:
                self.live.close()
            return self.counts()
        if not self._closed:
            for _type_name, sub in self._subscriptions_by_topic.values():
                self.destroy_subscription(sub)
            with self._lock:
                self._closed = True
                for topic, (type_name, _sub) in self._subscriptions_by_topic.items():
                    if self.writer.channel_id(topic) is None:
                        self.writer.add_channel(
                            topic, type_name, offered_qos_profiles=self._offered_qos(topic)
                        )
                try:
                    self.writer.close()
                except OSError as exc:
                    self._fail(exc)
            if self.live is not None:
                self.live.close()
        return self.counts()

    def destroy_node(self) -> None:
        """Finalise the bag, then destroy the node."""
        self.close()
        super().destroy_node()


def _arguments(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="recorder_node",
        description="Record the readhesion graph's topics to a rosbag2/MCAP bag folder.",
    )
    parser.add_argument("output", nargs="?", default="", help="bag folder to create")
    parser.add_argument("--topics", nargs="*", help="NAME or NAME:pkg/msg/Type (default: all)")
    parser.add_argument("--discover", action="store_true", help="also record new graph topics")
    parser.add_argument("--meta", action="append", default=[], metavar="KEY=VALUE")
    return parser.parse_args(list(argv))


DRAIN_IDLE_S = 0.3
DRAIN_MAX_S = 10.0


def drain(executor: Any, node: BagRecorder) -> None:
    """Record what the middleware still holds after a stop request: spin until no message has
    arrived for ``DRAIN_IDLE_S`` (at most ``DRAIN_MAX_S``), so a recorder that lags behind a
    loaded real-time run writes its backlog instead of losing it."""
    deadline = time.monotonic() + DRAIN_MAX_S
    last_total, idle_since = -1, time.monotonic()
    while rclpy.ok() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
        total = sum(node.counts().values())
        if total != last_total:
            last_total, idle_since = total, time.monotonic()
        elif time.monotonic() - idle_since > DRAIN_IDLE_S:
            return


def main(argv: list[str] | None = None) -> int:
    """Executable ``recorder_node [OUTPUT] [--topics ...] [--discover] [--ros-args ...]``.

    Records until SIGINT or SIGTERM, then drains what is queued, finalises the bag and prints
    the per-topic counts as one JSON line.
    """
    args_in = list(sys.argv if argv is None else argv)
    rclpy.init(args=args_in, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    node = None
    try:
        args = _arguments(remove_ros_args(args_in)[1:])
        meta = dict(item.partition("=")[::2] for item in args.meta)
        node = BagRecorder(
            args.output, args.topics, discover=args.discover, custom_data=meta or None
        )
        executor = make_executor()
        executor.add_node(node)
        print(f"recorder_node: recording {len(node.topics())} topics to {node.path}", flush=True)
        while not stop.is_set() and rclpy.ok() and not node.failed:
            executor.spin_once(timeout_sec=0.1)
        drain(executor, node)
        counts = node.close()
        if node.failed:
            print(f"recorder_node: {node.failed}", file=sys.stderr)
            return 5
        print(json.dumps({"bag": str(node.path), "counts": counts}), flush=True)
        return 0
    except (ValueError, FileExistsError) as exc:
        print(f"recorder_node: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    sys.exit(main())
