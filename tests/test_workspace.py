"""Issue 2: the colcon workspace is real ROS 2: packages in the ament index, executables where
`ros2 run` looks for them, and readhesion_msgs messages crossing a process boundary intact."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from ament_index_python.packages import get_package_share_directory

from readhesion_bringup.processes import ros2_run_path
from readhesion_bringup.ring import RING_QOS, expected_message
from readhesion_bringup.verbs.info import PACKAGES as INSTALLED_PACKAGES
from readhesion_common.executors import make_executor
from readhesion_common.graph import wait_for_endpoints
from readhesion_msgs.msg import WheelSpeed

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = list(INSTALLED_PACKAGES)
pytestmark = pytest.mark.ros


def console_scripts(package: str) -> list[str]:
    """The console_scripts names a package's setup.py declares ("name = module:function")."""
    text = (ROOT / "ros2_ws" / "src" / package / "setup.py").read_text()
    return re.findall(r"[\"']([\w-]+)\s*=\s*[\w.]+:\w+[\"']", text)


@pytest.mark.parametrize("package", PACKAGES)
def test_package_is_in_the_ament_index_with_a_format_3_manifest(package: str) -> None:
    from catkin_pkg.package import parse_package

    manifest = parse_package(get_package_share_directory(package))
    assert manifest.name == package
    assert manifest.package_format == 3


@pytest.mark.parametrize("package", PACKAGES[1:])
def test_every_console_script_is_installed_where_ros2_run_looks(package: str) -> None:
    names = console_scripts(package)
    libraries = ("readhesion_common", "readhesion_analysis")
    assert names or package in libraries, f"{package} declares no executable"
    for name in names:
        path = ros2_run_path(package, name)
        assert path.is_file() and os.access(path, os.X_OK), path


def test_two_processes_exchange_readhesion_messages(ros_domain) -> None:
    """Two ring nodes, each its own process started through the ament index, pass 200
    WheelSpeed messages around; this process listens on the link between them and checks
    every field against the deterministic payload (floats cross CDR bit-exactly)."""
    steps = 200
    exe = ros2_run_path("readhesion_bringup", "ring_node")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    executor = make_executor(context)
    node = rclpy.create_node("ring_listener", context=context)
    executor.add_node(node)
    seen: dict[int, tuple[float, bool, float]] = {}

    def on_message(msg: WheelSpeed) -> None:
        if msg.method == 3:
            step = (msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec) // 1_000_000
            seen[step] = (msg.omega, msg.valid, msg.time_since_last_edge)

    node.create_subscription(WheelSpeed, "ring/hop_1", on_message, RING_QOS)
    procs = []
    try:
        for index in (1, 0):
            args = [str(exe), "--ros-args", "-r", f"__node:=ring_{index}"]
            args += ["-p", f"index:={index}", "-p", "hops:=2", "-p", f"steps:={steps}"]
            args += ["-p", "wait_subscribers:=2"]  # ring_1 and this listener
            procs.append(subprocess.Popen(args, stdout=subprocess.PIPE, text=True))
        wait_for_endpoints(node, executor, "ring/hop_1", publishers=1, subscriptions=2)
        deadline = time.monotonic() + 60
        while procs[1].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        out, _ = procs[1].communicate(timeout=10)
        assert procs[0].wait(timeout=10) == 0
        report = json.loads(out.strip().splitlines()[-1])
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert report["received"] == steps and report["mismatches"] == 0
    assert sorted(seen) == list(range(steps))
    assert all(seen[k] == expected_message(k) for k in range(steps))


def test_readhesion_command_line_lists_its_verbs() -> None:
    out = subprocess.run(
        [str(ROOT / "scripts" / "readhesion"), "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "ring" in out and "info" in out


def test_bad_verb_exits_non_zero_with_one_line() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "readhesion_bringup.cli", "no-such-verb"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode != 0
    assert "no-such-verb" in proc.stderr
