"""`readhesion run ... --foxglove PORT`: a real Foxglove WebSocket server (foxglove-sdk) on
127.0.0.1 serves the running graph; a real WebSocket client (the ``websockets`` package,
speaking the Foxglove WebSocket protocol through readhesion_recording.live.watch) subscribes to
/plant/wheelset_state and gets messages that decode as WheelsetState and equal, byte for byte,
the recorded message of the same stamp: every 4th step at the default 250 Hz, every step at
--foxglove-rate 1000. Lockstep and real time.
"""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message

from readhesion_analysis.reader import read_bag
from readhesion_common.topics import STEP_NS, WHEELSET_STATE
from readhesion_msgs.msg import WheelsetState
from readhesion_recording.live import LiveView, Watcher, free_port
from readhesion_recording.recorder import LIVE_RATE_HZ
from readhesion_recording.recovery import scan_mcap

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
CLI = ROOT / "scripts" / "readhesion"


def recorded_payloads(bag: Path, topic: str) -> dict[int, bytes]:
    """Log time -> CDR bytes of ``topic`` in the bag (the recorder's own copy)."""
    from mcap.reader import make_reader

    (mcap,) = bag.glob("*.mcap")
    out = {}
    with open(mcap, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            assert channel.topic == topic
            out[message.log_time] = bytes(message.data)
    return out


@pytest.mark.parametrize(
    ("mode", "seconds", "rate"), [("lockstep", 2.0, None), ("realtime", 1.5, 1000.0)]
)
def test_a_websocket_client_receives_the_running_graph(
    ros_domain, tmp_path: Path, mode: str, seconds: float, rate: float | None
) -> None:
    port = free_port()
    out = tmp_path / "run"
    cmd = [str(CLI), "run", "S2", "--duration", str(seconds), "--mode", mode, "--out", str(out)]
    cmd += ["--no-plots", "--no-check", "--foxglove", str(port)]
    cmd += [] if rate is None else ["--foxglove-rate", str(rate)]
    every = round(1000 / (LIVE_RATE_HZ if rate is None else rate))  # steps per message sent
    with Watcher(port, [WHEELSET_STATE.name]) as viewer:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=os.environ)
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"ws://localhost:{port}" in run.stdout
    got = viewer.result
    assert got.error == "", got.error
    assert got.schemas[WHEELSET_STATE.name] == (WHEELSET_STATE.type, "ros2msg", "cdr")
    messages = got.messages[WHEELSET_STATE.name]
    sent = round(seconds * 1000) // every
    assert sent // 2 <= len(messages) <= sent, len(messages)
    recorded = recorded_payloads(out / "bag", WHEELSET_STATE.name)
    stamps = []
    for log_time, data in messages:
        msg = deserialize_message(data, WheelsetState)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert stamp == log_time and stamp % (every * STEP_NS) == 0
        assert data == recorded[stamp]
        stamps.append(stamp)
    assert stamps == sorted(stamps)
    last = read_bag(out / "bag", [WHEELSET_STATE.name])[WHEELSET_STATE.name].stamp_ns[-1]
    assert max(stamps) == last - last % (every * STEP_NS)


def test_a_port_in_use_is_a_one_line_error(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(ValueError, match=f"foxglove port {port}: cannot serve"):
            LiveView(port)
        cmd = [str(CLI), "run", "S1", "--duration", "0.1", "--out", str(tmp_path / "r")]
        run = subprocess.run(
            [*cmd, "--foxglove", str(port), "--no-plots", "--no-check"],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert run.returncode != 0
    errors = [line for line in run.stderr.splitlines() if "foxglove port" in line]
    assert errors and errors[-1].startswith("readhesion"), run.stderr
    assert not any(scan_mcap(p).messages for p in (tmp_path / "r").rglob("*.mcap"))
