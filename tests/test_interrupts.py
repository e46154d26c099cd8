"""SIGINT and SIGTERM to a real `readhesion run` in every placement: one line, exit 128 + the
signal, a complete bag (footer, metadata.yaml) holding every step that ran, summary.json with
``interrupted`` and the steps run, and no node process left behind."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CLI = str(ROOT / "scripts" / "readhesion")
S2_YAML = ROOT / "ros2_ws/src/readhesion_bringup/scenarios/S2.yaml"
PER_STEP = (
    "/clock",
    "/plant/wheelset_state",
    "/plant/motor_state",
    "/encoder/wheel_speed",
    "/driver/demand",
    "/estimator/torsion",
    "/detector/vibration",
    "/controller/torque_command",
)
RIG_PER_STEP = tuple(t for t in PER_STEP if not t.startswith(("/estimator/", "/detector/")))
"""What a rig records each step from someone else's device under test: the command only."""
pytestmark = pytest.mark.ros


def processes_tagged(tag: str) -> list[int]:
    """Pids of live processes whose environment carries ``tag`` (the run and its nodes)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if tag.encode() in (entry / "environ").read_bytes():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic, read by rosbags through the bag's metadata.yaml."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def long_s2(folder: Path) -> Path:
    """S2 lasting 60 s as a file, for a rig and a device under test started apart."""
    path = folder / "S2_60s.yaml"
    path.write_text(
        S2_YAML.read_text(encoding="utf-8").replace("duration_s: 8.0", "duration_s: 60.0")
    )
    return path


@contextlib.contextmanager
def external_dut(scenario: Path, env: dict[str, str]) -> Iterator[subprocess.Popen[str]]:
    """The project's dut_node answering a lockstep rig in ``env``'s ROS domain, as someone
    else's device under test (started by hand), stopped with SIGINT afterwards."""
    from readhesion_bringup.processes import ros2_run_path

    dut = subprocess.Popen(
        [str(ros2_run_path("readhesion_bringup", "dut_node")), str(scenario), "--mode", "lockstep"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        yield dut
    finally:
        dut.send_signal(signal.SIGINT)
        dut.communicate(timeout=30)


def wait_until_stepping(proc: subprocess.Popen[str], out: Path) -> None:
    """Until the recorder has written a first chunk: stepping has begun."""
    mcap = out / "bag" / "bag_0.mcap"
    deadline = time.monotonic() + 120
    while not (mcap.exists() and mcap.stat().st_size > 200_000):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the run never started stepping"
        time.sleep(0.2)


def interrupt_run(
    tmp_path: Path,
    sig: signal.Signals,
    *extra: str,
    scenario: str = "S2",
    domain: dict[str, str] | None = None,
) -> tuple:
    """Start `readhesion run`, signal it once it steps; (exit code, stdout, stderr, out
    folder, pids of its processes still alive). ``domain``: the run's ROS domain (rig),
    else it leases its own."""
    out = tmp_path / "run"
    tag = f"READHESION_TEST_TAG={uuid.uuid4().hex}"
    env = {**os.environ, tag.split("=")[0]: tag.split("=")[1]}
    env.pop("ROS_DOMAIN_ID", None)
    env.update(domain or {})
    proc = subprocess.Popen(
        [CLI, "run", scenario, "--out", str(out), "--duration", "60", "--no-plots", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    wait_until_stepping(proc, out)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=90)
    time.sleep(0.5)
    return proc.returncode, stdout, stderr, out, processes_tagged(tag.split("=")[1])


def assert_interrupted(
    sig: signal.Signals, code: int, stdout: str, stderr: str, left: list[int]
) -> None:
    """One line on stderr, exit 128 + the signal, no traceback, no process left."""
    assert code == 128 + sig.value, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("[setup]")]
    assert len(lines) == 1 and f"interrupted by {sig.name} after" in lines[0], stderr
    assert "Traceback" not in stdout + stderr and "FATAL" not in stdout + stderr
    assert left == [], f"processes left behind: {left}"


@pytest.mark.parametrize("placement", ["in-process", "processes", "rig-dut"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_the_run_with_a_complete_bag_and_summary(tmp_path, sig, placement) -> None:
    extra = ("--placement", placement)
    code, stdout, stderr, out, left = interrupt_run(tmp_path, sig, *extra)
    assert_interrupted(sig, code, stdout, stderr, left)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == sig.name
    assert summary["planned_steps"] == 60_000
    steps = summary["steps"]
    assert 0 < steps < 60_000
    assert (out / "bag" / "metadata.yaml").is_file()
    counts = bag_counts(out / "bag")
    for topic in PER_STEP:
        assert counts[topic] == steps, (topic, counts[topic], steps)
    check = subprocess.run([CLI, "check", str(out / "bag")], capture_output=True, text=True)
    assert check.returncode == 7, check.stdout + check.stderr  # incomplete, KPIs partial
    assert f"INCOMPLETE, {steps} of 60000 planned steps" in check.stdout
    assert json.loads((out / "bag" / "kpis.json").read_text())["kpis"]["partial"] is True


@pytest.mark.parametrize("placement", ["in-process", "rig-dut"])
def test_signal_ends_a_real_time_run_on_the_pacer(tmp_path, placement) -> None:
    """Real time: the deadline pacer's loop ends after the step under way; the bag holds a
    state for every step advanced (the step released last may have no command yet)."""
    code, stdout, stderr, out, left = interrupt_run(
        tmp_path, signal.SIGINT, "--mode", "realtime", "--placement", placement
    )
    assert_interrupted(signal.SIGINT, code, stdout, stderr, left)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == "SIGINT" and summary["planned_steps"] == 60_000
    steps = summary["steps"]
    assert 0 < steps < 60_000
    counts = bag_counts(out / "bag")
    assert steps <= counts["/plant/wheelset_state"] <= steps + 1, (counts, steps)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_a_rig_run_with_a_complete_bag_and_summary(tmp_path, sig, ros_domain) -> None:
    """`--placement rig` (lockstep) with someone else's device under test, here dut_node
    started by hand: the rig ends as the other placements do; the device keeps running."""
    domain = ros_domain.environment()
    scenario = long_s2(tmp_path)
    with external_dut(scenario, {**os.environ, **domain}) as dut:
        code, stdout, stderr, out, left = interrupt_run(
            tmp_path,
            sig,
            "--placement",
            "rig",
            "--wait",
            "60",
            scenario=str(scenario),
            domain=domain,
        )
        assert dut.poll() is None, dut.communicate()
    assert_interrupted(sig, code, stdout, stderr, left)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] == sig.name and summary["placement"] == "rig"
    assert summary["planned_steps"] == 60_000
    steps = summary["steps"]
    assert 0 < steps < 60_000
    assert (out / "bag" / "metadata.yaml").is_file()
    counts = bag_counts(out / "bag")
    for topic in RIG_PER_STEP:
        assert counts[topic] == steps, (topic, counts[topic], steps)
    check = subprocess.run([CLI, "check", str(out / "bag")], capture_output=True, text=True)
    assert check.returncode == 7, check.stdout + check.stderr
    assert f"INCOMPLETE, {steps} of 60000 planned steps" in check.stdout
