"""The thin ROS shell every stage node shares: validated inputs joined by stamp, one
``on_step`` per simulated millisecond, health counters, stamped outputs.

Lockstep determinism comes from here: a stage computes step t_k only from inputs stamped t_k,
whatever order or timing they arrive in, so a run gives the same numbers under any CPU load and
in any process placement.

Robustness (issue 10): a bad message is rejected and counted (/diagnostics), never raised; an
output holding NaN or inf is never published (counted instead); an input declared
``may_miss`` stops gating the steps once it is ``input_wait_steps`` steps late (real time: a
lost message or a dead publisher), so the stage runs on without it and its watchdog can see
the loss; lockstep is unaffected (no later stamp can arrive while a step is open). For fault
tests, ``drop_output_probability`` (seeded by ``drop_seed``) drops published messages.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

from readhesion_common.codec import codec_for
from readhesion_common.diagnostics import HealthSchedule, health_array
from readhesion_common.topics import DIAGNOSTICS, STEP_NS, TopicSpec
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
DEFAULT_INPUT_WAIT_STEPS = 20
"""A ``may_miss`` input this many steps late no longer holds the step back: 20 ms, above the
few milliseconds a healthy real-time graph lags and below the watchdog's 50 ms timeout, so
the watchdog sees a loss in time."""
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


@dataclass
class _Input:
    validator: InputValidator
    required: bool
    may_miss: bool = False


class GuardedPublisher:
    """A publisher that never sends a message with a NaN or inf field (it counts it instead)
    and, for fault injection, drops messages with a seeded probability."""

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
        self.expected_readers = 0
        """Readers this output must have matched before anything leaves (start-up)."""
        self._held: list[Any] = []

    def _ready(self) -> bool:
        if not self.expected_readers:
            return True
        if self.publisher.get_subscription_count() >= self.expected_readers:
            self.expected_readers = 0  # matched once: from now on publish straight through
            return True
        return False

    def flush(self) -> bool:
        """Send what start-up held back once every expected reader is matched; True if
        nothing is held any more."""
        if self._held and self._ready():
            for data in self._held:
                self.publisher.publish(data)
            self._held.clear()
        return not self._held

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
        node = self.node
        if node.drop_probability > 0.0 and node.drop_rng.random() < node.drop_probability:
            self.dropped += 1
            return
        if self._held or not self._ready():
            # A reader the graph has discovered may not be matched to this writer yet; a
            # message sent now would miss it. Hold it (in order) until it is.
            self._held.append(data)
            self.node.hold_outputs()
            return
        self.publisher.publish(data)

    def get_subscription_count(self) -> int:
        """Subscriptions matched to the underlying publisher."""
        return int(self.publisher.get_subscription_count())


class StageNode(Node):
    """A graph stage: subclasses add inputs and outputs and implement ``on_step``."""

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._inputs: dict[str, _Input] = {}
        self._required_count = 0
        self._pending: dict[int, dict[str, Any]] = {}
        self._latest: dict[str, Any] = {}
        self._stalled: set[str] = set()
        self._outputs: list[GuardedPublisher] = []
        self._last_step = -1
        self.steps_done = 0
        self.incomplete_steps = 0
        self.steps_without: dict[str, int] = {}
        """Steps run without a ``may_miss`` input, per input key."""
        self.output_problem = ""
        self.step_errors = 0
        self._health = HealthSchedule()
        self.log = ThrottledLog(self.get_logger())
        (
            self.input_wait_steps,
            self.drop_probability,
            drop_seed,
            self.input_queue_depth,
        ) = self._robustness_parameters()
        self._input_qos = step_qos(self.input_queue_depth)
        self.drop_rng = np.random.default_rng(drop_seed)
        self._health_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, STEP_QOS)
        self.expected_readers = self._expected_readers_parameter()
        self._flush_timer: Any = None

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
        out = {}
        for entry in entries or []:
            if not entry:
                continue
            topic, sep, count = entry.partition("=")
            if not sep or not count.isdigit():
                raise ValueError(f"expected_readers entry {entry!r}: must be topic=N")
            out[topic] = int(count)
        return out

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

    def _robustness_parameters(self) -> tuple[int, float, int, int]:
        def declare(name: str, default: Any, text: str) -> Any:
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text, read_only=True)
            ).value

        wait = declare(
            "input_wait_steps",
            DEFAULT_INPUT_WAIT_STEPS,
            "steps a may-miss input may be late before a step runs without it",
        )
        drop = declare(
            "drop_output_probability", 0.0, "fault injection: probability a publish is lost"
        )
        seed = declare("drop_seed", 0, "seed of the drop fault")
        depth = declare(
            "input_queue_depth",
            STEP_QOS.depth,
            "steps each input subscription queues (real time: 20, older inputs are dropped)",
        )
        if isinstance(wait, bool) or not isinstance(wait, int) or not 1 <= wait <= 100_000:
            raise ValueError(f"input_wait_steps = {wait!r}: must be an int in [1, 100000]")
        if not (isinstance(drop, float) and 0.0 <= drop < 1.0):
            raise ValueError(f"drop_output_probability = {drop!r}: must be in [0, 1)")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"drop_seed = {seed!r}: must be an int >= 0")
        if isinstance(depth, bool) or not isinstance(depth, int) or not 1 <= depth <= 100_000:
            raise ValueError(f"input_queue_depth = {depth!r}: must be an int in [1, 100000]")
        return wait, drop, seed, depth

    def add_input(
        self,
        key: str,
        spec: TopicSpec,
        msg_type: type,
        checks: tuple[Check, ...] = (),
        required: bool = True,
        topic: str | None = None,
        may_miss: bool = False,
    ) -> None:
        """Subscribe to ``spec`` (or a remapped ``topic``); required inputs gate each step,
        except a ``may_miss`` one once it is late (on_step then gets no entry for it)."""
        name = topic or spec.name
        validator = InputValidator(name, msg_type, checks, now_ns=self._now_ns)
        self._inputs[key] = _Input(validator, required, may_miss and required)
        self._required_count = sum(i.required for i in self._inputs.values())
        on_message = self._callback(key)
        decode = codec_for(msg_type).decode
        self.create_subscription(
            msg_type, name, lambda data: on_message(decode(data)), self._input_qos, raw=True
        )

    def _now_ns(self) -> int:
        """The node's sim time: its /clock when it runs with use_sim_time, otherwise the newest
        stamp it has accepted on any input (the graph's stages are clocked by their inputs)."""
        clock = self.get_clock()
        if getattr(clock, "ros_time_is_active", False):
            return int(clock.now().nanoseconds)
        return max((i.validator.last_stamp for i in self._inputs.values()), default=-1)

    def add_output(self, spec: TopicSpec, msg_type: type, topic: str | None = None) -> Any:
        """A (guarded) publisher for one of the graph's topics."""
        name = topic or spec.name
        pub = GuardedPublisher(
            self, self.create_publisher(msg_type, name, STEP_QOS), name, msg_type
        )
        pub.expected_readers = self.expected_readers.get(self.resolve_topic_name(name), 0)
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

    def latest(self, key: str) -> Any:
        """The newest accepted message of an optional input, or None."""
        return self._latest.get(key)

    @property
    def rejected(self) -> int:
        """Messages rejected on all inputs."""
        return sum(i.validator.rejected for i in self._inputs.values())

    def _callback(self, key: str) -> Callable[[Any], None]:
        entry = self._inputs[key]

        accept = entry.validator.accept
        required = entry.required

        def on_message(msg: Any) -> None:
            stamp = accept(msg)
            if stamp < 0:
                self._on_rejected(entry.validator)
                return
            if not required:
                self._latest[key] = msg
                return
            stalled = self._stalled
            if stalled:
                stalled.discard(key)
            if stamp <= self._last_step:
                return
            slot = self._pending.get(stamp)
            if slot is None:
                slot = self._pending[stamp] = {}
            slot[key] = msg
            if self._complete(slot):
                self._run_step(stamp, slot)
            elif self._stalled or len(self._pending) > 1:
                self._run_overdue(stamp)

        return on_message

    def _complete(self, slot: dict[str, Any]) -> bool:
        # A slot holds required inputs only, so a full one is complete.
        if len(slot) == self._required_count:
            return True
        return all(k in slot or k in self._stalled for k, i in self._inputs.items() if i.required)

    def _run_overdue(self, newest: int) -> None:
        """Run (or drop) the open steps a may-miss input has left behind by wait steps."""
        limit = newest - self.input_wait_steps * STEP_NS
        for stamp in sorted(s for s in self._pending if s <= limit):
            if stamp not in self._pending:
                continue
            slot = self._pending[stamp]
            missing = [k for k, i in self._inputs.items() if i.required and k not in slot]
            if all(self._inputs[k].may_miss for k in missing):
                self._stalled.update(missing)
                self._run_step(stamp, slot)
        if self._stalled:
            for stamp in sorted(self._pending):
                if stamp in self._pending and self._complete(self._pending[stamp]):
                    self._run_step(stamp, self._pending[stamp])

    def _on_rejected(self, validator: InputValidator) -> None:
        self.log("warning", f"rejected: {validator.last_reason}")
        if self._health.on_rejection(self.rejected):
            self.publish_health(self._last_step if self._last_step >= 0 else 0)

    def _run_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        for old in [s for s in self._pending if s <= stamp]:
            if old != stamp:
                self.incomplete_steps += 1
            del self._pending[old]
        self._last_step = stamp
        if self._stalled:
            for key in self._stalled:
                if key not in inputs:
                    self.steps_without[key] = self.steps_without.get(key, 0) + 1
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
        reasons = [
            i.validator.last_reason for i in self._inputs.values() if i.validator.last_reason
        ]
        self._health_pub.publish(
            health_array(
                stamp,
                self.get_name(),
                sum(i.validator.accepted for i in self._inputs.values()),
                self.rejected,
                reasons[-1] if reasons else "",
                self.steps_done,
                self.output_problem,
            )
        )

    def report(self) -> dict[str, Any]:
        """Input and output counters (the executable prints them as JSON at exit)."""
        return {
            "node": self.get_name(),
            "steps": self.steps_done,
            "accepted": sum(i.validator.accepted for i in self._inputs.values()),
            "rejected": self.rejected,
            "incomplete_steps": self.incomplete_steps,
            "steps_without": dict(self.steps_without),
            "step_errors": self.step_errors,
            "suppressed_outputs": self.suppressed_outputs,
            "dropped_outputs": self.dropped_outputs,
        }


def copy_fields(msg: Any, source: Any, names: tuple[str, ...]) -> Any:
    """Set each of ``names`` on ``msg`` from the same-named attribute of ``source``."""
    for name in names:
        setattr(msg, name, getattr(source, name))
    return msg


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

    rclpy.init(args=argv if argv is not None else sys.argv)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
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
        # spin() of rclpy 9.1's EventsExecutor neither returns on shutdown nor idles (it
        # busy-waits); bounded spin_until_future_complete calls do both, on every executor.
        done = getattr(node, "done", None) or Future()
        while rclpy.ok() and not done.done():
            executor.spin_until_future_complete(done, timeout_sec=0.5)
        return int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        report = getattr(node, "report", None)
        if report is not None:
            print(REPORT_PREFIX + json.dumps(report()), flush=True)
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
