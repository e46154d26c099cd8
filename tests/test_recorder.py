"""The recorder on real rclpy + Fast DDS: in-process on a shared executor, and recorder_node as
its own process stopped by SIGINT, SIGTERM and kill -9 (then recovered).

Each message is a synthetic but correctly typed message of its topic's type, stamped step x
1 ms. The lockstep test publishes the bytes rclpy.serialization.serialize_message produced
(a serialised publish) and requires the very same bytes in the bag: comparing against a second
serialisation would be wrong, since the CDR alignment padding serialize_message leaves is
uninitialised memory (seen here: 4 random bytes before the first float64 after a string)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from ament_index_python.packages import get_package_prefix
from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message

from readhesion_analysis.reader import read_bag
from readhesion_bringup.cli import main as cli_main
from readhesion_common.cdr import message_class
from readhesion_common.executors import make_executor
from readhesion_common.graph import wait_for_endpoints
from readhesion_common.topics import ALL_TOPICS, MOTOR_STATE, STEP_NS, WHEELSET_STATE
from readhesion_recording.bag import BagTruncatedError
from readhesion_recording.recorder import BagRecorder, synthetic_message
from readhesion_recording.recovery import scan_mcap

pytestmark = pytest.mark.ros
STEPS = 2000
RECORDER_EXE = (
    Path(get_package_prefix("readhesion_recording")) / "lib/readhesion_recording/recorder_node"
)


def publisher_qos(depth: int) -> QoSProfile:
    return QoSProfile(
        depth=depth, reliability=QoSReliabilityPolicy.RELIABLE, history=QoSHistoryPolicy.KEEP_LAST
    )


class Ros:
    """One rclpy context with a shared executor and a publisher node."""

    def __init__(self, domain_id: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = make_executor(self.context)
        self.node = rclpy.create_node("synthetic_graph", context=self.context)
        self.executor.add_node(self.node)

    def publishers(self, topics: list[tuple[str, str]], depth: int) -> dict[str, object]:
        return {
            name: self.node.create_publisher(message_class(t), name, publisher_qos(depth))
            for name, t in topics
        }

    def spin_until(self, done, timeout_s: float = 20.0) -> None:  # type: ignore[no-untyped-def]
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError("condition not reached")
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def ros(ros_domain) -> Iterator[Ros]:  # type: ignore[no-untyped-def]
    r = Ros(ros_domain.domain_id)
    yield r
    r.close()


def raw_messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """(log time, raw CDR) per topic through rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([bag]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def test_in_process_lockstep_records_every_message_byte_exact(ros: Ros, tmp_path: Path) -> None:
    """Every topic of the graph x 2000 steps in lockstep (publish a step, spin until the
    recorder has it): counts equal, stamps contiguous on the 1 ms grid, payloads byte-equal
    to what serialize_message produced."""
    topics = [(t.name, t.type) for t in ALL_TOPICS]
    bag = tmp_path / "lockstep"
    recorder = BagRecorder(bag, context=ros.context)
    ros.executor.add_node(recorder)
    pubs = ros.publishers(topics, depth=10)
    for name, _ in topics:
        wait_for_endpoints(ros.node, ros.executor, name, publishers=1, subscriptions=1)
    expected: dict[str, list[bytes]] = {name: [] for name, _ in topics}
    for step in range(STEPS):
        for name, type_name in topics:
            raw = serialize_message(synthetic_message(type_name, step))
            expected[name].append(raw)
            pubs[name].publish(raw)  # type: ignore[attr-defined]
        target = len(topics) * (step + 1)
        ros.spin_until(lambda t=target: sum(recorder.counts().values()) >= t)
    counts = recorder.close()
    ros.executor.remove_node(recorder)
    recorder.destroy_node()
    assert counts == {name: STEPS for name, _ in topics}

    meta = (bag / "metadata.yaml").read_text()
    assert "version: 9" in meta and "storage_identifier: mcap" in meta
    got = raw_messages(bag)
    assert set(got) == {name for name, _ in topics}
    for name, _ in topics:
        stamps = [t for t, _ in got[name]]
        assert stamps == [k * STEP_NS for k in range(STEPS)], name
        assert [raw for _, raw in got[name]] == expected[name], name

    cls = message_class(WHEELSET_STATE.type)
    last: Any = deserialize_message(got[WHEELSET_STATE.name][-1][1], cls)
    assert last == synthetic_message(WHEELSET_STATE.type, STEPS - 1)
    run = read_bag(bag)
    ws = run[WHEELSET_STATE.name]
    assert np.array_equal(ws.stamp_ns, np.arange(STEPS) * STEP_NS)
    # synthetic_message: omega_left is field 2 -> 100 + step * 1e-3 - 0.5 (same float ops)
    assert np.array_equal(ws.fields["omega_left"], 100.0 + np.arange(STEPS) * 1e-3 - 0.25 * 2)
    assert cli_main(["check", str(bag), "--expected-topics", *[n for n, _ in topics]]) == 0


def test_bag_schemas_and_channel_metadata_are_rosbag2s(ros: Ros, tmp_path: Path) -> None:
    """Checked with the independent mcap reader (CRCs validated): ros2 profile, ros2msg schemas
    with their dependencies, cdr channels, the offered QoS discovered for the real publisher,
    Statistics."""
    from mcap.reader import make_reader

    bag = tmp_path / "meta"
    recorder = BagRecorder(bag, [MOTOR_STATE.name], context=ros.context)
    ros.executor.add_node(recorder)
    pub = ros.publishers([(MOTOR_STATE.name, MOTOR_STATE.type)], depth=7)[MOTOR_STATE.name]
    wait_for_endpoints(ros.node, ros.executor, MOTOR_STATE.name, publishers=1, subscriptions=1)
    for step in range(50):
        pub.publish(synthetic_message(MOTOR_STATE.type, step))  # type: ignore[attr-defined]
    ros.spin_until(lambda: recorder.count(MOTOR_STATE.name) >= 50)
    recorder.close()
    ros.executor.remove_node(recorder)
    recorder.destroy_node()
    with open(bag / "meta_0.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 50
        (schema,) = summary.schemas.values()
        (channel,) = summary.channels.values()
        assert schema.name == "readhesion_msgs/msg/MotorState" and schema.encoding == "ros2msg"
        text = schema.data.decode()
        assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
        assert "\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in text
        assert channel.message_encoding == "cdr"
        qos = channel.metadata["offered_qos_profiles"]
        # DDS discovery carries reliability/durability/deadline..., not history or depth:
        # rosbag2 records the same "history: unknown, depth: 0" for a discovered publisher.
        assert qos.startswith("- history: unknown\n  depth: 0\n  reliability: reliable\n")
        assert "durability: volatile" in qos
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        assert sum(1 for _ in reader.iter_messages()) == 50


def start_recorder(bag: Path, topics: list[str], *extra: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(RECORDER_EXE), str(bag), "--topics", *topics, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def publish_steps(ros: Ros, pubs: dict[str, object], topics: list[tuple[str, str]], steps: range):
    for step in steps:
        for name, type_name in topics:
            pubs[name].publish(synthetic_message(type_name, step))  # type: ignore[attr-defined]
        ros.executor.spin_once(timeout_sec=0)


def wait_until_on_disk(ros: Ros, mcap: Path, messages: int) -> None:
    """Poll the growing file (the recorder closes a chunk at least every 0.5 s wall)."""
    ros.spin_until(lambda: mcap.exists() and scan_mcap(mcap).messages >= messages, 20.0)


PROCESS_TOPICS = [(WHEELSET_STATE.name, WHEELSET_STATE.type), (MOTOR_STATE.name, MOTOR_STATE.type)]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_recorder_node_process_finalises_on_signal(ros: Ros, tmp_path: Path, sig: int) -> None:
    """recorder_node in its own process, 500 steps, then SIGINT/SIGTERM: exit 0, a complete
    bag (footer, summary, metadata.yaml) with every message, and the counts it printed."""
    steps = 500
    bag = tmp_path / "proc"
    proc = start_recorder(bag, [n for n, _ in PROCESS_TOPICS])
    try:
        pubs = ros.publishers(PROCESS_TOPICS, depth=steps)
        for name, _ in PROCESS_TOPICS:
            wait_for_endpoints(ros.node, ros.executor, name, publishers=1, subscriptions=1)
        publish_steps(ros, pubs, PROCESS_TOPICS, range(steps))
        wait_until_on_disk(ros, bag / "proc_0.mcap", 2 * steps)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["counts"] == {name: steps for name, _ in PROCESS_TOPICS}
    assert (bag / "metadata.yaml").is_file()
    run = read_bag(bag)
    for name, _ in PROCESS_TOPICS:
        assert np.array_equal(run[name].stamp_ns, np.arange(steps) * STEP_NS)


def test_kill_9_leaves_a_recoverable_bag(ros: Ros, tmp_path: Path) -> None:
    """kill -9 while messages still flow: the reader says truncated (no crash), check exits 2
    saying so, recover salvages a contiguous prefix holding at least everything seen on disk
    before the kill, the run facts given as custom_data survive (they are in the MCAP from
    the start), and the repaired bag passes check with the expected topics they name."""
    bag = tmp_path / "killed"
    expected = ",".join(n for n, _ in PROCESS_TOPICS)
    proc = start_recorder(
        bag, [n for n, _ in PROCESS_TOPICS], "--meta", f"expected_topics={expected}"
    )
    try:
        pubs = ros.publishers(PROCESS_TOPICS, depth=1000)
        for name, _ in PROCESS_TOPICS:
            wait_for_endpoints(ros.node, ros.executor, name, publishers=1, subscriptions=1)
        publish_steps(ros, pubs, PROCESS_TOPICS, range(300))
        wait_until_on_disk(ros, bag / "killed_0.mcap", 600)
        publish_steps(ros, pubs, PROCESS_TOPICS, range(300, 600))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagTruncatedError, match="truncated"):
        read_bag(bag)
    check = subprocess.run(
        [sys.executable, "-m", "readhesion_bringup.cli", "check", str(bag)],
        capture_output=True,
        text=True,
    )
    assert check.returncode == 2
    assert "truncated" in check.stderr and len(check.stderr.strip().splitlines()) == 1

    assert cli_main(["recover", str(bag)]) == 0
    run = read_bag(bag)
    for name, _ in PROCESS_TOPICS:
        n = len(run[name])
        assert 300 <= n <= 600, (name, n)
        assert np.array_equal(run[name].stamp_ns, np.arange(n) * STEP_NS)
    assert run.custom_data["expected_topics"] == expected
    assert run.custom_data["recovered_from"].endswith("killed_0.mcap")
    assert cli_main(["check", str(bag)]) == 0


def test_discovery_records_a_topic_not_in_the_list(ros: Ros, tmp_path: Path) -> None:
    """discover=True subscribes to a topic that appears in the graph later."""
    bag = tmp_path / "discover"
    recorder = BagRecorder(bag, [], discover=True, context=ros.context)
    ros.executor.add_node(recorder)
    name, type_name = "/extra/motor_state", MOTOR_STATE.type
    pub = ros.publishers([(name, type_name)], depth=100)[name]
    ros.spin_until(lambda: name in recorder.topics())
    wait_for_endpoints(ros.node, ros.executor, name, publishers=1, subscriptions=1)
    for step in range(20):
        pub.publish(synthetic_message(type_name, step))  # type: ignore[attr-defined]
    ros.spin_until(lambda: recorder.count(name) >= 20)
    assert recorder.close() == {name: 20}
    ros.executor.remove_node(recorder)
    recorder.destroy_node()
    assert len(read_bag(bag)[name]) == 20
