"""Cost of the per-message publisher gate, per message (docs/robustness.md, "Who may publish").

    source scripts/env.sh && python scripts/bench/bench_publisher_gate.py [--messages 20000]

Raw TorqueCommand messages through Fast DDS to one subscriber, whose callback is either a
plain one-argument callback or the same callback behind PublisherWatch.wrap (rclpy takes each
message with its MessageInfo, the gate checks the sender's GID). Bursts of 2000 are published
first (a queue deep enough that nothing drops, checked), then the executor spins until all
have arrived; only the spin is timed, in CPU time of this process (all threads), so
it is rclpy's take + dispatch plus the gate. Plain and gated runs alternate; prints min and
median of each in microseconds per message, and their difference. The executor is
make_executor()'s (READHESION_EXECUTOR=single for the SingleThreadedExecutor).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import serialize_message

from readhesion_common.domains import acquire_domain
from readhesion_common.executors import executor_kind, make_executor
from readhesion_common.graph import wait_for_endpoints
from readhesion_common.publishers import PublisherWatch, per_message_gids
from readhesion_msgs.msg import TorqueCommand

TOPIC = "/controller/torque_command"
BATCH = 2000
"""Messages published before each spin (Fast DDS keeps at most 5000 samples a reader)."""


def burst(context: rclpy.Context, messages: int, gated: bool) -> tuple[float, int, str]:
    """(CPU us per message, messages received, executor) for one burst."""
    qos = QoSProfile(
        depth=BATCH,
        reliability=QoSReliabilityPolicy.RELIABLE,
        history=QoSHistoryPolicy.KEEP_LAST,
    )
    executor = make_executor(context)
    sender = rclpy.create_node("controller", context=context)
    sink = rclpy.create_node("bench_gate", context=context)
    received = [0]

    def on_message(_raw: bytes) -> None:
        received[0] += 1

    callback: Callable[..., None] = on_message
    if gated:
        watch = PublisherWatch(sink, TOPIC, ("/controller",), lambda line: print(line))
        callback = watch.wrap(on_message)
    sink.create_subscription(TorqueCommand, TOPIC, callback, qos, raw=True)
    pub = sender.create_publisher(TorqueCommand, TOPIC, qos)
    executor.add_node(sender)
    executor.add_node(sink)
    wait_for_endpoints(sender, executor, TOPIC, publishers=1, subscriptions=1)
    raw = serialize_message(TorqueCommand())
    pub.publish(raw)  # the first message: the gate asks the graph for its sender once
    while received[0] < 1:
        executor.spin_once(timeout_sec=0.1)
    dt = 0.0
    deadline = time.monotonic() + 120
    for start in range(0, messages, BATCH):
        for _ in range(min(BATCH, messages - start)):
            pub.publish(raw)
        t0 = time.process_time()
        while received[0] < min(start + BATCH, messages) + 1 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        dt += time.process_time() - t0
    kind = executor_kind(executor)
    executor.shutdown()
    sink.destroy_node()
    sender.destroy_node()
    return 1e6 * dt / messages, received[0] - 1, kind


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=6, help="runs of each; min and median")
    args = parser.parse_args()
    if not per_message_gids():
        raise SystemExit("this rclpy's MessageInfo has no publisher_gid: nothing to measure")
    lease = acquire_domain("bench_publisher_gate")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    runs: dict[str, list[float]] = {"plain": [], "gated": []}
    result: dict[str, Any] = {"messages": args.messages}
    try:
        for _ in range(args.repeat):
            for mode in runs:
                us, got, kind = burst(context, args.messages, mode == "gated")
                if got != args.messages:
                    raise SystemExit(f"{mode}: {got} of {args.messages} messages arrived")
                runs[mode].append(us)
                result["executor"] = kind
    finally:
        rclpy.shutdown(context=context)
        lease.release()
    for mode, values in runs.items():
        result[f"{mode}_us_min"] = min(values)
        result[f"{mode}_us_median"] = statistics.median(values)
        print(f"{mode:>6}: min {min(values):.2f} us, median {statistics.median(values):.2f} us")
    result["gate_us_median"] = result["gated_us_median"] - result["plain_us_median"]
    pairs = [g - p for g, p in zip(runs["gated"], runs["plain"], strict=True)]
    print(
        f"gate: {result['gate_us_median']:+.2f} us per message (median of each; pairs "
        f"{', '.join(f'{d:+.2f}' for d in pairs)}) on the {result['executor']}"
    )
    print(json.dumps(result))


if __name__ == "__main__":
    main()
