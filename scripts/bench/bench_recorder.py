"""Cost of recording, per message, in-process (docs/recording.md).

    source scripts/env.sh && python scripts/bench/bench_recorder.py [--steps 2000]

Payloads are every graph topic's synthetic message (the real types and sizes, about 1.2 kB per
1 ms step). Times are CPU time of this process (all its threads, Fast DDS's included), so other
load on the machine inflates them far less than wall time would. Prints, in microseconds of
CPU per message:
  writer      BagWriter.write alone (chunking, indexes, file writes); rosbags_writer and
              mcap_writer: the installed libraries' writers on the same payloads (one run)
  callback    the recorder's raw-subscription callback called directly (stamp parse, lock,
              wall clock, write): the recorder's own cost
  dds_null    a burst through Fast DDS to a raw subscriber that does nothing (take + dispatch
              on the EventsExecutor: rclpy's share, paid by any subscriber)
  dds_record  the same burst to the BagRecorder (what the graph pays per recorded message)
The burst publishes every step of every topic first (queues deep enough: nothing may drop,
checked), then spins until everything has arrived; only the spin is timed.

    python scripts/bench/bench_recorder.py --graph S1 --duration 2 --repeat 3

also runs the whole in-process graph (the lead's runner) on that scenario alternately with and
without the recorder and prints the wall time per step of each (real_time_factor = sim/wall).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import serialize_message

from readhesion_common.cdr import message_class
from readhesion_common.domains import acquire_domain
from readhesion_common.executors import make_executor
from readhesion_common.graph import wait_for_endpoints
from readhesion_common.topics import ALL_TOPICS
from readhesion_recording.bag import BagWriter
from readhesion_recording.recorder import BagRecorder, synthetic_message


def payloads(steps: int) -> list[tuple[str, bytes]]:
    return [
        (t.name, serialize_message(synthetic_message(t.type, k)))
        for k in range(steps)
        for t in ALL_TOPICS
    ]


def bench_writer(data: list[tuple[str, bytes]], tmp: Path) -> float:
    writer = BagWriter(tmp / "writer")
    ids = {t.name: writer.add_channel(t.name, t.type) for t in ALL_TOPICS}
    rows = [(ids[name], raw) for name, raw in data]
    t0 = time.process_time()
    for k, (cid, raw) in enumerate(rows):
        writer.write(cid, k * 83_333, raw, 0)
    dt = time.process_time() - t0
    writer.close()
    return 1e6 * dt / len(rows)


def bench_libraries(data: list[tuple[str, bytes]], tmp: Path) -> dict[str, float]:
    """The two installed writers on the same payloads (why bag.py has its own, see docs)."""
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter
    from rosbags.rosbag2 import StoragePlugin, Writer

    from readhesion_recording.bag import message_definition, type_hash

    out = {}
    writer = Writer(tmp / "rosbags", version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conns = {
        t.name: writer.add_connection(
            t.name, t.type, msgdef=message_definition(t.type), rihs01=type_hash(t.type)
        )
        for t in ALL_TOPICS
    }
    rows = [(conns[name], raw) for name, raw in data]
    t0 = time.process_time()
    for k, (conn, raw) in enumerate(rows):
        writer.write(conn, k * 83_333, raw)
    out["rosbags_writer_us"] = 1e6 * (time.process_time() - t0) / len(rows)
    writer.close()
    with open(tmp / "mcap.mcap", "wb") as f:
        mw = McapWriter(f, chunk_size=1 << 20, compression=CompressionType.NONE)
        mw.start("ros2", "bench")
        ids = {}
        for t in ALL_TOPICS:
            sid = mw.register_schema(t.type, "ros2msg", message_definition(t.type).encode())
            ids[t.name] = mw.register_channel(t.name, "cdr", sid, {})
        mrows = [(ids[name], raw) for name, raw in data]
        t0 = time.process_time()
        for k, (cid, raw) in enumerate(mrows):
            mw.add_message(cid, k * 83_333, raw, k * 83_333)
        out["mcap_writer_us"] = 1e6 * (time.process_time() - t0) / len(mrows)
        mw.finish()
    return out


def bench_callback(data: list[tuple[str, bytes]], tmp: Path, context: rclpy.Context) -> float:
    recorder = BagRecorder(tmp / "callback", context=context)
    callbacks: dict[str, Any] = {
        name: sub.callback for name, (_t, sub) in recorder._subscriptions_by_topic.items()
    }
    rows = [(callbacks[name], raw) for name, raw in data]
    for cb, raw in rows[: len(ALL_TOPICS)]:  # channel registration happens on first use
        cb(raw)
    t0 = time.process_time()
    for cb, raw in rows[len(ALL_TOPICS) :]:
        cb(raw)
    dt = time.process_time() - t0
    recorder.destroy_node()
    return 1e6 * dt / (len(rows) - len(ALL_TOPICS))


def bench_dds(
    data: list[tuple[str, bytes]], tmp: Path, context: rclpy.Context, record: bool
) -> tuple[float, int]:
    steps = len(data) // len(ALL_TOPICS)
    qos = QoSProfile(
        depth=steps, reliability=QoSReliabilityPolicy.RELIABLE, history=QoSHistoryPolicy.KEEP_LAST
    )
    executor = make_executor(context)
    node = rclpy.create_node("bench_publisher", context=context)
    executor.add_node(node)
    received = [0]
    sink: Any
    if record:
        sink = BagRecorder(tmp / "dds", depth=steps, context=context)
    else:
        sink = rclpy.create_node("bench_null", context=context)

        def null(_raw: bytes) -> None:
            received[0] += 1

        for t in ALL_TOPICS:
            sink.create_subscription(message_class(t.type), t.name, null, qos, raw=True)
    executor.add_node(sink)
    pubs: dict[str, Any] = {
        t.name: node.create_publisher(message_class(t.type), t.name, qos) for t in ALL_TOPICS
    }
    for t in ALL_TOPICS:
        wait_for_endpoints(node, executor, t.name, publishers=1, subscriptions=1)

    def count() -> int:
        return sink.writer.message_count if record else received[0]  # type: ignore[union-attr]

    for name, raw in data:
        pubs[name].publish(raw)
    t0 = time.process_time()
    deadline = time.monotonic() + 120
    while count() < len(data) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    dt = time.process_time() - t0
    got = count()
    if record:
        sink.close()  # type: ignore[union-attr]
    executor.shutdown()
    sink.destroy_node()
    node.destroy_node()
    return 1e6 * dt / len(data), got


def bench_graph(name: str, duration_s: float, repeat: int) -> None:
    """Whole graph in one process, recording on and off alternately (wall us per step)."""
    from dataclasses import replace

    from readhesion_bringup.runner import run_scenario
    from readhesion_bringup.scenario import load_scenario

    scenario = replace(load_scenario(name), duration_s=duration_s)
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    per_step: dict[bool, list[float]] = {True: [], False: []}
    try:
        for i in range(repeat):
            for record in (True, False):
                summary = run_scenario(scenario, tmp / f"{i}_{record}", record=record)
                per_step[record].append(1e6 * summary["wall_s"] / summary["steps"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    result = {
        f"graph_{'record' if rec else 'norecord'}_us_per_step_{stat.__name__}": stat(values)
        for rec, values in per_step.items()
        for stat in (min, statistics.median)
    }
    for key, value in result.items():
        print(f"{key:>40}: {value:.1f}")
    print(json.dumps(result))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5, help="runs of each; min and median")
    parser.add_argument("--graph", metavar="SCENARIO", help="also time the whole graph")
    parser.add_argument("--duration", type=float, default=2.0, help="graph run length [s]")
    args = parser.parse_args()
    if args.graph:
        bench_graph(args.graph, args.duration, args.repeat)
        return
    data = payloads(args.steps)
    tmp = Path(tempfile.mkdtemp(prefix="bench_recorder_"))
    lease = acquire_domain("bench_recorder")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    try:
        result: dict[str, float | int] = {
            "messages": len(data),
            "topics": len(ALL_TOPICS),
            "bytes_per_step": sum(len(r) for _, r in data[: len(ALL_TOPICS)]),
        }
        runs: dict[str, list[float]] = {
            k: [] for k in ("writer", "callback", "dds_null", "dds_record")
        }
        for i in range(args.repeat):
            sub = tmp / str(i)
            sub.mkdir()
            runs["writer"].append(bench_writer(data, sub))
            runs["callback"].append(bench_callback(data, sub, context))
            us, got = bench_dds(data, sub, context, False)
            runs["dds_null"].append(us)
            result["dds_null_received_min"] = min(
                got, int(result.get("dds_null_received_min", got))
            )
            us, got = bench_dds(data, sub, context, True)
            runs["dds_record"].append(us)
            result["dds_record_received_min"] = min(
                got, int(result.get("dds_record_received_min", got))
            )
        result.update(bench_libraries(data, tmp))
        for key, values in runs.items():
            result[f"{key}_us_min"] = min(values)
            result[f"{key}_us_median"] = statistics.median(values)
    finally:
        rclpy.shutdown(context=context)
        lease.release()
        shutil.rmtree(tmp, ignore_errors=True)
    for key, value in result.items():
        print(f"{key:>20}: {value:.2f}" if isinstance(value, float) else f"{key:>20}: {value}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
