"""The bare message ring: H nodes relaying one readhesion_msgs message around a loop.

It is the middleware floor of the lockstep graph (the same number of hops with no physics) and
the smallest honest proof that nodes exchange real rosidl messages, in one process or several.
Node j subscribes ring/hop_j and publishes ring/hop_{j+1 mod H}; node 0 originates step k + 1
when step k has come back, and checks every field it gets back against what it sent.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy

from readhesion_common.executors import executor_kind, make_executor
from readhesion_msgs.msg import WheelSpeed

RING_QOS = QoSProfile(
    depth=10, reliability=QoSReliabilityPolicy.RELIABLE, history=QoSHistoryPolicy.KEEP_LAST
)
WARMUP = 255
DATA = 3


def expected_message(step: int) -> tuple[float, bool, float]:
    """Deterministic payload of step ``step``: (omega, valid, time_since_last_edge)."""
    return 100.0 * math.sin(step) + step, step % 2 == 0, step * 1e-3


@dataclass
class RingReport:
    """What the originating node measured."""

    hops: int
    steps: int
    received: int = 0
    mismatches: int = 0
    wall_s: float = 0.0
    cpu_s: float = 0.0
    """CPU time of the originating process over the steps (in-process: the whole ring)."""
    executor: str = ""
    round_trip_us: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float | int | str]:
        """Counts and round-trip percentiles (microseconds)."""
        trips = sorted(self.round_trip_us)

        def pct(q: float) -> float:
            return trips[min(len(trips) - 1, int(q * len(trips)))] if trips else math.nan

        data = {k: v for k, v in asdict(self).items() if k != "round_trip_us"}
        data.update(
            rate_hz=self.received / self.wall_s if self.wall_s > 0 else 0.0,
            per_step_us=1e6 * self.wall_s / max(self.received, 1),
            round_trip_p50_us=pct(0.5),
            round_trip_p99_us=pct(0.99),
            round_trip_max_us=trips[-1] if trips else math.nan,
        )
        return data


class RingNode(Node):
    """One node of the ring; index 0 originates and measures."""

    def __init__(self, index: int = 0, hops: int = 2, steps: int = 1000, **kwargs: object) -> None:
        super().__init__(f"ring_{index}", **kwargs)  # type: ignore[arg-type]
        index = int(self.declare_parameter("index", index).value)
        hops = int(self.declare_parameter("hops", hops).value)
        steps = int(self.declare_parameter("steps", steps).value)
        self.wait_subscribers = int(self.declare_parameter("wait_subscribers", 1).value)
        """The originator starts only when its output has this many matched subscriptions
        (a listener beside the ring must be matched before step 0, not just discovered)."""
        if hops < 2:
            raise ValueError(f"hops = {hops}: a ring needs at least 2 nodes")
        if not 0 <= index < hops:
            raise ValueError(f"index = {index}: must be in 0..{hops - 1}")
        self.index, self.hops, self.steps = index, hops, steps
        self.done = False
        self.report = RingReport(hops=hops, steps=steps)
        self._pub = self.create_publisher(WheelSpeed, f"ring/hop_{(index + 1) % hops}", RING_QOS)
        self.create_subscription(WheelSpeed, f"ring/hop_{index}", self._on_message, RING_QOS)
        self._warm = False
        self._sent_at = 0.0
        self._t_start = 0.0
        self._cpu_start = 0.0
        if index == 0:
            self._warmup_timer = self.create_timer(0.05, self._send_warmup)

    def _send_warmup(self) -> None:
        if self._pub.get_subscription_count() < self.wait_subscribers:
            return
        msg = WheelSpeed()
        msg.method = WARMUP
        self._pub.publish(msg)

    def _send(self, step: int) -> None:
        msg = WheelSpeed()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(step * 1_000_000, 1_000_000_000)
        msg.omega, msg.valid, msg.time_since_last_edge = expected_message(step)
        msg.method = DATA
        self._sent_at = time.perf_counter()
        self._pub.publish(msg)

    def _on_message(self, msg: WheelSpeed) -> None:
        if self.index != 0:
            self._pub.publish(msg)
            step = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000
            if msg.method == DATA and step == self.steps - 1:
                self.done = True
            return
        if msg.method == WARMUP:
            if not self._warm:
                self._warm = True
                self._warmup_timer.cancel()
                self._t_start = time.perf_counter()
                self._cpu_start = time.process_time()
                self._send(0)
            return
        now = time.perf_counter()
        step = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000
        self.report.round_trip_us.append(1e6 * (now - self._sent_at))
        self.report.received += 1
        if (msg.omega, msg.valid, msg.time_since_last_edge) != expected_message(step):
            self.report.mismatches += 1
        if step + 1 < self.steps:
            self._send(step + 1)
        else:
            self.report.wall_s = now - self._t_start
            self.report.cpu_s = time.process_time() - self._cpu_start
            self.done = True


def run_ring_in_process(hops: int, steps: int, timeout_s: float = 120.0) -> dict:
    """Run the whole ring in this process on one executor; return the originator's summary."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        executor = make_executor(context)
        nodes = [RingNode(i, hops, steps, context=context) for i in range(hops)]
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + timeout_s
        while not nodes[0].done and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        nodes[0].report.executor = executor_kind(executor)
        summary = nodes[0].report.summary()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        return summary
    finally:
        rclpy.shutdown(context=context)


def main(argv: list[str] | None = None) -> int:
    """Executable `ring_node`: one ring node per process (parameters index, hops, steps)."""
    rclpy.init(args=argv if argv is not None else sys.argv)
    node = None
    try:
        node = RingNode()
        executor = make_executor()
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
        if node.index == 0:
            node.report.executor = executor_kind(executor)
            print(json.dumps(node.report.summary()), flush=True)
        else:
            # Let the last relayed message leave before the process exits.
            end = time.monotonic() + 0.5
            while rclpy.ok() and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
