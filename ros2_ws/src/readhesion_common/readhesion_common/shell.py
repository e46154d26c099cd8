"""The thin ROS shell every stage node shares: validated inputs joined by stamp, one
``on_step`` per simulated millisecond, health counters, guarded stamped outputs.

The pure parts live in readhesion_common.join (the stamp join, the start-up hold, the drop
fault, the settings); this module maps them onto rclpy subscriptions, publishers and timers.
A bad message is rejected and counted (/diagnostics), never raised; an output holding NaN or inf
is never published (counted instead); for fault tests, ``drop_output_probability`` (seeded by
``drop_seed``) drops published messages.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.timer import Timer

from readhesion_common.codec import codec_for
from readhesion_common.diagnostics import HealthSchedule, health_cdr
from readhesion_common.flat import config_from_values
from readhesion_common.join import (
    DropFault,
    ShellConfig,
    StartupHold,
    StepJoiner,
    reader_counts,
)
from readhesion_common.parameters import declare_config
from readhesion_common.publishers import PublisherWatch, parse_expected_publishers
from readhesion_common.topics import DIAGNOSTICS, TopicSpec
from readhesion_common.validation import (
    Check,
    InputValidator,
    first_non_finite,
    float_fields,
)


def step_qos(depth: int) -> QoSProfile:
    """The graph's per-step QoS (reliable, keep last) with a queue of ``depth`` steps."""
    return QoSProfile(
        depth=depth, reliability=QoSReliabilityPolicy.RELIABLE, history=QoSHistoryPolicy.KEEP_LAST
    )


# Publishers keep a second of 1 kHz steps for a slow reader (the recorder) to catch up on;
# lockstep inputs use it too. Real-time inputs are 20 steps deep (topics.REALTIME_INPUT_DEPTH).
STEP_QOS = step_qos(1000)
REPORT_PREFIX = "READHESION_REPORT "
"""A node executable that has a report() prints it as one JSON line after this prefix."""


class ThrottledLog:
    """At most one log line per level and period, with a count of the lines left out.

    rclpy's own ``throttle_duration_sec`` inspects the caller's stack frame on every call,
    throttled or not (about 0.7 ms a call measured with rclpy 9.1), so a flood of bad messages
    at 1 kHz would cost a node more than its steps. This decides before calling the logger."""

    def __init__(self, logger: Any, period_s: float = 1.0) -> None:
        self.logger, self.period_s = logger, period_s
        self._last: dict[str, float] = {}
        self._skipped: dict[str, int] = {}

    def __call__(self, level: str, text: str) -> None:
        """Log ``text`` at ``level`` ('warning', 'error', ...) unless one went out lately."""
        now = time.monotonic()
        if now - self._last.get(level, -math.inf) < self.period_s:
            self._skipped[level] = self._skipped.get(level, 0) + 1
            return
        self._last[level] = now
        skipped = self._skipped.pop(level, 0)
        suffix = f" ({skipped} similar lines left out)" if skipped else ""
        getattr(self.logger, level)(text + suffix)


def set_stamp(stamp: Any, ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time."""
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


class GuardedPublisher:
    """A publisher that never sends a message with a NaN or inf field (it counts it instead),
    holds its first messages until the expected readers are matched and, for fault injection,
    drops messages with the node's seeded drop fault."""

    def __init__(self, node: StageNode, publisher: Any, topic: str, msg_type: Any) -> None:
        self.node, self.publisher, self.topic = node, publisher, topic
        self.codec = codec_for(msg_type)
        self._fields = float_fields(msg_type)
        is_sequence = dict(self._fields)
        self._float_index = tuple(
            (i, is_sequence[name])
            for i, name in enumerate(self.codec.field_names)
            if name in is_sequence
        )
        """(position in publish_fields' values, is a sequence) of every float field."""
        self.suppressed = 0
        self.dropped = 0
        self.hold: StartupHold[Any] = StartupHold(0, self.get_subscription_count)
        """Holds messages until the readers the graph expects (set by the node) are matched."""

    def flush(self) -> bool:
        """Send what start-up held back once every expected reader is matched; True if
        nothing is held any more."""
        for data in self.hold.release():
            self.publisher.publish(data)
        return not self.hold.held

    def publish_fields(self, stamp: int, values: tuple[Any, ...]) -> None:
        """Publish the message stamped ``stamp`` [ns] whose top-level fields (header left out)
        take ``values`` in declaration order, unless a float field holds NaN/inf or the drop
        fault takes it (no message object in between: half the cost of filling one)."""
        total = 0.0
        for i, is_sequence in self._float_index:
            total += sum(values[i]) if is_sequence else values[i]
        if not math.isfinite(total):
            named = SimpleNamespace(**dict(zip(self.codec.field_names, values, strict=True)))
            self._suppress(first_non_finite(named, self._fields))
            return
        self._send(self.codec.encode_fields(stamp, values))

    def _suppress(self, name: str | None) -> None:
        self.suppressed += 1
        self.node.output_problem = f"{self.topic}: not published, {name or 'a field'} is not finite"
        self.node.log("error", self.node.output_problem)

    def _send(self, data: Any) -> None:
        if self.node.drop.takes():
            self.dropped += 1
            return
        if self.hold.admit(data):
            self.publisher.publish(data)
        else:
            self.node.hold_outputs()

    def get_subscription_count(self) -> int:
        """Subscriptions matched to the underlying publisher."""
        return int(self.publisher.get_subscription_count())


class StageNode(Node):
    """A graph stage: subclasses add inputs and outputs and implement ``on_step``."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.inputs: dict[str, InputValidator] = {}
        """The validator of each input, by key."""
        self._outputs: list[GuardedPublisher] = []
        self.steps_done = 0
        self.output_problem = ""
        self.step_errors = 0
        self._health = HealthSchedule()
        self.log = ThrottledLog(self.get_logger())
        self.settings: ShellConfig = config_from_values(
            ShellConfig(), declare_config(self, ShellConfig())
        )
        self.joiner = StepJoiner(self.settings.input_wait_steps)
        self._input_qos = step_qos(self.settings.input_queue_depth)
        self.drop = DropFault(self.settings.drop_output_probability, self.settings.drop_seed)
        self._health_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, STEP_QOS)
        self.expected_readers = self._expected_readers_parameter()
        self._flush_timer: Timer | None = None
        self.expected_publishers = expected_publishers_parameter(self)
        self.unexpected_publishers: list[str] = []
        self._watches: list[PublisherWatch] = []

    def _expected_readers_parameter(self) -> dict[str, int]:
        entries: list[str] = self.declare_parameter(
            "expected_readers",
            [""],
            ParameterDescriptor(
                description="topic=N: hold this node's first messages on topic until N readers "
                "are matched (set by the runner from the graph plan)",
                read_only=True,
            ),
        ).value
        return reader_counts(entries or [])

    def hold_outputs(self) -> None:
        """Start the flush timer while some output is held back at start-up."""
        if self._flush_timer is None:
            from rclpy.clock import Clock, ClockType

            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._flush_timer = self.create_timer(0.005, self._flush_outputs, clock=steady)

    def _flush_outputs(self) -> None:
        if all(out.flush() for out in self._outputs) and self._flush_timer is not None:
            self._flush_timer.cancel()
            self.destroy_timer(self._flush_timer)
            self._flush_timer = None

    def add_input(
        self,
        key: str,
        spec: TopicSpec,
        msg_type: type,
        checks: tuple[Check, ...] = (),
        topic: str | None = None,
        may_miss: bool = False,
    ) -> None:
        """Subscribe to ``spec`` (or a remapped ``topic``); every input gates each step,
        except a ``may_miss`` one once it is late (on_step then gets no entry for it)."""
        name = topic or spec.name
        validator = InputValidator(name, msg_type, checks, now_ns=self._now_ns)
        self.inputs[key] = validator
        self.joiner.expect(key, may_miss)
        on_message = self.on_message(key)
        decode = codec_for(msg_type).decode
        watch = PublisherWatch(
            self,
            name,
            self.expected_publishers.get(self.resolve_topic_name(name), ()),
            self._on_unexpected_publisher,
        )
        self._watches.append(watch)
        self.create_subscription(
            msg_type,
            name,
            watch.wrap(lambda data: on_message(decode(data))),
            self._input_qos,
            raw=True,
        )

    def _on_unexpected_publisher(self, line: str) -> None:
        """Report a publisher the plan does not have at once (log, /diagnostics, exit report);
        where messages carry their sender, its messages are ignored (publishers.py)."""
        self.unexpected_publishers.append(line)
        self.get_logger().warning(line)
        self.publish_health(max(self.joiner.last_step, 0))

    def _now_ns(self) -> int:
        """The node's sim time: its /clock when it runs with use_sim_time, otherwise the newest
        stamp it has accepted on any input (the graph's stages are clocked by their inputs)."""
        clock = self.get_clock()
        if getattr(clock, "ros_time_is_active", False):
            return int(clock.now().nanoseconds)
        return max((v.last_stamp for v in self.inputs.values()), default=-1)

    def add_output(self, spec: TopicSpec, msg_type: type, topic: str | None = None) -> Any:
        """A (guarded) publisher for one of the graph's topics."""
        name = topic or spec.name
        pub = GuardedPublisher(
            self, self.create_publisher(msg_type, name, STEP_QOS), name, msg_type
        )
        pub.hold.expected_readers = self.expected_readers.get(self.resolve_topic_name(name), 0)
        self._outputs.append(pub)
        return pub

    @property
    def suppressed_outputs(self) -> int:
        """Messages not published because a field was NaN or inf."""
        return sum(p.suppressed for p in self._outputs)

    @property
    def dropped_outputs(self) -> int:
        """Messages the drop fault took."""
        return sum(p.dropped for p in self._outputs)

    def on_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        """Compute and publish the outputs stamped ``stamp`` (ns) from inputs of that stamp."""
        raise NotImplementedError

    @property
    def rejected(self) -> int:
        """Messages rejected on all inputs."""
        return sum(v.rejected for v in self.inputs.values())

    def on_message(self, key: str) -> Callable[[Any], None]:
        """The handler of input ``key``'s decoded messages (its subscription's callback)."""
        validator = self.inputs[key]
        accept = validator.accept
        offer = self.joiner.offer
        run_step = self._run_step

        def on_message(msg: Any) -> None:
            stamp = accept(msg)
            if stamp < 0:
                self._on_rejected(validator)
                return
            for step, inputs in offer(key, stamp, msg):
                run_step(step, inputs)

        return on_message

    def _on_rejected(self, validator: InputValidator) -> None:
        self.log("warning", f"rejected: {validator.last_reason}")
        if self._health.on_rejection(self.rejected):
            self.publish_health(max(self.joiner.last_step, 0))

    def _run_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        try:
            self.on_step(stamp, inputs)
        except (ValueError, ArithmeticError, IndexError, MemoryError) as exc:
            # Last line of defence: a message that passed validation but broke the stage.
            self.step_errors += 1
            self.output_problem = f"step t = {stamp * 1e-9:.3f} s failed: {exc}"
            self.log("error", self.output_problem)
        self.steps_done += 1
        if self._health.on_step(stamp):
            self.publish_health(stamp)

    def publish_health(self, stamp: int) -> None:
        """Publish this node's DiagnosticStatus (each sim second and on rejections)."""
        reasons = [v.last_reason for v in self.inputs.values() if v.last_reason]
        # an unexpected publisher is an ERROR status (its text in last_rejection_reason)
        problem = self.output_problem or "".join(self.unexpected_publishers[-1:])
        self._health_pub.publish(
            health_cdr(
                stamp,
                self.get_name(),
                sum(v.accepted for v in self.inputs.values()),
                self.rejected,
                reasons[-1] if reasons else "",
                self.steps_done,
                problem,
            )
        )

    def report(self) -> dict[str, Any]:
        """Input and output counters (the executable prints them as JSON at exit)."""
        return {
            "node": self.get_name(),
            "steps": self.steps_done,
            "accepted": sum(v.accepted for v in self.inputs.values()),
            "rejected": self.rejected,
            "incomplete_steps": self.joiner.incomplete_steps,
            "steps_without": dict(self.joiner.steps_without),
            "step_errors": self.step_errors,
            "suppressed_outputs": self.suppressed_outputs,
            "dropped_outputs": self.dropped_outputs,
            "unexpected_publishers": list(self.unexpected_publishers),
            "ignored_messages": self.ignored_messages,
        }

    @property
    def ignored_messages(self) -> int:
        """Input messages ignored as an unexpected publisher's (PublisherGate)."""
        return sum(w.gate.ignored for w in self._watches)


def expected_publishers_parameter(node: Node) -> dict[str, tuple[str, ...]]:
    """The ``expected_publishers`` parameter (set by the runner from the graph plan)."""
    entries: list[str] = node.declare_parameter(
        "expected_publishers",
        [""],
        ParameterDescriptor(
            description="topic=/node: only this node may publish to this input (one entry per "
            "planned publisher); an input without an entry is claimed by its first publisher",
            read_only=True,
        ),
    ).value
    return parse_expected_publishers(list(entries or []))


def copy_fields(msg: Any, source: Any, names: tuple[str, ...]) -> Any:
    """Set each of ``names`` on ``msg`` from the same-named attribute of ``source``."""
    for name in names:
        setattr(msg, name, getattr(source, name))
    return msg


EXIT_ACK_WAIT_S = 5.0
"""A node process waits at most this long, before it exits, for its last messages to be
acknowledged by its reliable readers: a recorder in another process can lag the loop by a
hundred steps under load, and what a writer has not delivered when its process ends is lost."""


def wait_for_acks(node: Node, timeout_s: float = EXIT_ACK_WAIT_S) -> None:
    """Block until every reader has acknowledged ``node``'s messages, or the timeout."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    for pub in list(node.publishers):
        left = max(deadline - time.monotonic(), 0.0)
        try:
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except Exception:  # a context already shut down: nothing more can be delivered
            return


def run_node(factory: Callable[..., Node], argv: list[str] | None = None) -> int:
    """The ``main`` of a node executable: init, build (a bad parameter ends the process with a
    one-line error and exit 2), spin until shutdown, SIGINT or SIGTERM, clean up."""
    import json
    import signal
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.task import Future

    from readhesion_common.executors import make_executor
    from readhesion_common.rt_sched import settle_heap

    rclpy.init(args=argv if argv is not None else sys.argv)
    # SIGINT/SIGTERM end the spin after the callback under way (a step is never cut in half):
    # the handler only completes a future, the loop below then returns.
    stop: Future[None] = Future()

    def on_signal(*_: object) -> None:
        if not stop.done():
            stop.set_result(None)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    node = None
    try:
        try:
            node = factory()
        except (ValueError, TypeError, ParameterException) as exc:
            text = " ".join(str(exc).split())
            print(f"{getattr(factory, '__name__', 'node')}: {text}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        settle_heap()
        drive = getattr(node, "drive", None)
        if drive is not None:  # a node that paces its own steps (the plant)
            request_stop = getattr(node, "request_stop", None)
            if request_stop is not None:  # a signal ends the run after the step under way
                stop.add_done_callback(lambda _: request_stop())
            drive(executor)
            return int(getattr(node, "exit_code", 0))
        # spin() of rclpy 9.1's EventsExecutor neither returns on shutdown nor idles (it
        # busy-waits); bounded spin_until_future_complete calls do both, on every executor.
        done = getattr(node, "done", None) or stop

        def end_run(_: Future[None]) -> None:
            if not done.done():
                done.set_result(None)

        if done is not stop:
            stop.add_done_callback(end_run)
        while rclpy.ok() and not done.done() and not stop.done():
            executor.spin_until_future_complete(done, timeout_sec=0.5)
        return int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        report = getattr(node, "report", None)
        if report is not None:
            print(REPORT_PREFIX + json.dumps(report()), flush=True)
        if node is not None:
            wait_for_acks(node)
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
