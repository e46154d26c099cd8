"""Only the planned publisher commands the plant or feeds a stage (validation.PublisherGate,
readhesion_common/publishers.py), and a command stamped in the future neither stalls nor
poisons the stream. The ROS tests use a real second rclpy process in the run's domain."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from readhesion_common.validation import (
    UNEXPECTED_PUBLISHER,
    UNNAMED_POLLS,
    InputValidator,
    PublisherGate,
)
from readhesion_common.validation import not_after as not_after_check

ROOT = Path(__file__).resolve().parents[1]
A, B, C = b"\x01" * 16, b"\x02" * 16, b"\x03" * 16


# ---- pure rules ----------------------------------------------------------------------------


def test_planned_publisher_is_let_in_and_any_other_reported_once() -> None:
    gate = PublisherGate("/controller/torque_command", ("/controller",))
    assert gate.admit(A, "/controller") == (True, None)
    ok, report = gate.admit(B, "/intruder")
    assert not ok and report.startswith(f"{UNEXPECTED_PUBLISHER} /intruder on /controller/")
    assert gate.admit(B, "/intruder") == (False, None)  # reported once, ignored always
    assert gate.ignored == 2
    # a restarted controller (new GID, same node) is taken back
    assert gate.update({C: "/controller", B: "/intruder"}) == []
    assert gate.admit(C, "/controller") == (True, None)


def test_without_a_plan_the_first_publisher_claims_the_topic() -> None:
    gate = PublisherGate("/controller/torque_command")
    assert gate.update({A: "/ext"}) == []
    reports = gate.update({A: "/ext", B: "/second"})
    assert reports == [
        f"{UNEXPECTED_PUBLISHER} /second on /controller/torque_command (expected the claimer /ext)"
    ]
    assert gate.admit(B, "/second") == (False, None)
    assert gate.admit(A, "/ext") == (True, None)
    gate.update({B: "/second"})  # the claimer left the graph: the claim is free again
    assert gate.claimed is None
    assert gate.admit(C, "/third") == (True, None)


def test_publisher_not_yet_in_the_graph_is_judged_later_not_banned() -> None:
    gate = PublisherGate("/t", ("/controller",))
    assert gate.admit(A, "") == (False, None)
    assert gate.update({A: ""}) == []  # the graph lists it, its node not yet
    assert gate.admit(A, "/controller") == (True, None)
    for _ in range(UNNAMED_POLLS - 1):
        assert gate.update({A: "/controller", B: ""}) == []
    assert gate.update({A: "/controller", B: ""})[0].startswith(f"{UNEXPECTED_PUBLISHER} (unnamed)")


def test_a_command_for_a_step_not_yet_published_is_rejected_without_poisoning() -> None:
    from readhesion_msgs.msg import TorqueCommand

    now = [5_000_000]
    validator = InputValidator(
        "/c", TorqueCommand, (not_after_check(lambda: now[0], "newest published state"),)
    )

    def msg(stamp_ns: int) -> TorqueCommand:
        m = TorqueCommand()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        return m

    assert validator.accept(msg(505_000_000)) == -1
    assert "after the newest published state" in validator.last_reason
    assert validator.accept(msg(5_000_000)) == 5_000_000  # the genuine one still goes in
    now[0] = 6_000_000
    assert validator.accept(msg(6_000_000)) == 6_000_000


# ---- a real intruder process ---------------------------------------------------------------


def _wait_until_discovered(domain_id: int, name: str, timeout_s: float = 20.0) -> None:
    """Until a fresh participant in the domain sees node ``name`` (the intruder's participant
    announces itself some time after rclpy.init on a loaded machine)."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        probe = rclpy.create_node("intruder_probe", context=context)
        deadline = time.monotonic() + timeout_s
        while name not in probe.get_node_names():
            assert time.monotonic() < deadline, f"node {name} not discovered in {timeout_s} s"
            time.sleep(0.1)
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def _start_intruder(env: dict[str, str], *args: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "intruder.py"), "intruder", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    assert _printed(proc, "intruder ready", 60.0), "the intruder did not start"
    return proc


def _printed(proc: subprocess.Popen[str], line: str, timeout_s: float) -> bool:
    """Whether ``proc`` prints ``line`` within ``timeout_s`` (lines before it are skipped)."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        if not select.select([proc.stdout], [], [], left)[0]:
            break
        got = proc.stdout.readline()
        if not got:  # it exited
            break
        if got.strip() == line:
            return True
    return False


@pytest.fixture()
def intruder(ros_domain):
    proc = _start_intruder({**os.environ, **ros_domain.environment()})
    _wait_until_discovered(ros_domain.domain_id, "intruder")
    yield proc
    proc.terminate()
    proc.wait(timeout=10)


def _short_s2(duration: float = 0.3):
    from readhesion_bringup.scenario import load_scenario

    return replace(load_scenario("S2"), duration_s=duration)


def _raw(bag: Path, topic: str) -> list[bytes]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [bytes(raw) for _, _, raw in reader.messages(connections=conns)]


def _attacked_run(
    out: Path, domain_id: int, duration_s: float, attempts: int = 3
) -> tuple[Path, dict]:
    """An S2 run whose plant received (and ignored) some of the intruder's commands: its bag
    and summary. Each run is a fresh participant that has to match the intruder's before its
    steps are done (about 1 s of wall time); on a loaded machine that does not always
    happen, so up to ``attempts`` runs."""
    from readhesion_bringup.runner import run_scenario

    for attempt in range(attempts):
        summary = run_scenario(_short_s2(duration_s), out / str(attempt), domain_id=domain_id)
        assert summary["exit_code"] == 0, summary["error"]
        if summary["ignored_inputs"].get("plant", 0) > 0:
            return out / str(attempt) / "bag", summary
    raise AssertionError(f"the intruder's commands never reached the plant in {attempts} runs")


@pytest.mark.ros
def test_intruder_is_reported_and_the_run_stopped_without_message_info(
    tmp_path, ros_domain, intruder, monkeypatch
) -> None:
    """Where subscriptions get no sender per message (the MessageInfo of Humble's and
    Jazzy's rclpy has no publisher_gid; here forced) the plant cannot tell the intruder's
    commands from the controller's: the graph shows it, the plant reports it and stops
    (exit 3)."""
    import readhesion_common.publishers as publishers
    from readhesion_bringup.runner import run_scenario

    monkeypatch.setattr(publishers, "per_message_gids", lambda: False)
    # 8 s: long enough for the run's fresh participant to discover the intruder's (on a
    # loaded machine that has taken over 3 s)
    summary = run_scenario(_short_s2(8.0), tmp_path, domain_id=ros_domain.domain_id)
    assert summary["exit_code"] == 3, summary["error"]
    assert summary["steps"] < 8000
    # named once the graph has discovered the intruder's node, "(unnamed)" before
    assert (
        UNEXPECTED_PUBLISHER in summary["error"]
        and "on /controller/torque_command" in summary["error"]
    )
    assert any(
        "/intruder" in line or "(unnamed)" in line for line in summary["unexpected_publishers"]
    )
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["unexpected_publishers"] == summary["unexpected_publishers"]


@pytest.mark.ros
def test_intruder_commands_are_ignored_under_either_executor(
    tmp_path, ros_domain, intruder, monkeypatch
) -> None:
    """Each command carries its publisher's GID under the EventsExecutor (the default) and
    the SingleThreadedExecutor: the intruder's commands (and its far-future one) reach the
    plant and are ignored, and each attacked run is the clean run bit for bit."""
    from readhesion_bringup.runner import run_scenario
    from readhesion_common.publishers import message_info_has_gid

    if not message_info_has_gid():
        pytest.skip("this rclpy's MessageInfo has no publisher_gid (Humble, Jazzy)")
    # executor -> (its class, seconds simulated: the SingleThreadedExecutor is 6x slower)
    executors = {"events": ("EventsExecutor", 3.0), "single": ("SingleThreadedExecutor", 0.5)}
    bags = {}
    for choice, (kind, duration_s) in executors.items():
        monkeypatch.setenv("READHESION_EXECUTOR", choice)
        bags[choice], attacked = _attacked_run(tmp_path / choice, ros_domain.domain_id, duration_s)
        assert attacked["executor"] == kind and attacked["steps"] == round(duration_s * 1000)
        assert len(attacked["unexpected_publishers"]) >= 1
        assert all(
            "/intruder" in line or "(unnamed)" in line for line in attacked["unexpected_publishers"]
        ), attacked["unexpected_publishers"]
    intruder.terminate()
    intruder.wait(timeout=10)
    monkeypatch.delenv("READHESION_EXECUTOR")
    clean = run_scenario(_short_s2(3.0), tmp_path / "clean", domain_id=ros_domain.domain_id)
    assert clean["unexpected_publishers"] == [] and clean["ignored_inputs"] == {}
    for choice in executors:  # the shorter run equals the clean run's first steps
        for topic in ("/plant/wheelset_state", "/plant/motor_state"):
            attacked_raw = _raw(bags[choice], topic)
            clean_raw = _raw(tmp_path / "clean" / "bag", topic)
            assert attacked_raw == clean_raw[: len(attacked_raw)], (choice, topic)
    from readhesion_bringup.cli import main as cli_main

    assert cli_main(["check", str(tmp_path / "clean" / "bag")]) == 0
    assert cli_main(["check", str(bags["events"])]) == 1
    kpis = json.loads((bags["events"] / "kpis.json").read_text())
    assert any("/intruder" in line for line in kpis["run"]["unexpected_publishers"])


@pytest.mark.ros
def test_under_rig_the_first_publisher_claims_the_command_and_a_later_one_is_ignored(
    tmp_path, ros_domain
) -> None:
    """`--placement rig` plans no command publisher: the device under test (dut_node started
    by hand) claims the command topic with its first command; an intruder that appears
    while the rig steps is reported and its commands are ignored, so the plant's states equal
    a clean in-process run's byte for byte."""
    from test_interrupts import CLI, external_dut, long_s2, wait_until_stepping

    from readhesion_bringup.runner import run_scenario
    from readhesion_bringup.scenario import load_scenario
    from readhesion_common.publishers import message_info_has_gid

    if not message_info_has_gid():
        pytest.skip("this rclpy's MessageInfo has no publisher_gid (Humble, Jazzy)")
    env = {**os.environ, **ros_domain.environment()}
    scenario = long_s2(tmp_path)
    out = tmp_path / "rig"
    with external_dut(scenario, env):
        command = [CLI, "run", str(scenario), "--placement", "rig", "--wait", "60"]
        rig = subprocess.Popen(
            [*command, "--out", str(out), "--no-plots", "--no-check"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        wait_until_stepping(rig, out)  # the device under test has claimed the topic
        late = _start_intruder(env, "300")
        try:
            sent = _printed(late, "intruder sent 300", 120.0)  # it saw 300 of the rig's clocks
        finally:
            rig.send_signal(signal.SIGINT)
            rig_out, rig_err = rig.communicate(timeout=90)
            late.terminate()
            late.wait(timeout=10)
    assert sent, "the intruder never answered 300 clocks: " + rig_out + rig_err
    assert rig.returncode == 130, rig_err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["placement"] == "rig" and summary["interrupted"] == "SIGINT"
    reports = summary["unexpected_publishers"]
    assert reports and all(
        ("/intruder" in line or "(unnamed)" in line) and "expected the claimer /controller" in line
        for line in reports
    ), reports
    assert summary["ignored_inputs"].get("plant", 0) > 0, summary["ignored_inputs"]
    steps = summary["steps"]
    clean = run_scenario(
        replace(load_scenario(str(scenario)), duration_s=steps * 1e-3),
        tmp_path / "clean",
        domain_id=ros_domain.domain_id,
    )
    assert clean["steps"] == steps and clean["unexpected_publishers"] == []
    for topic in ("/plant/wheelset_state", "/plant/motor_state"):
        assert _raw(out / "bag", topic) == _raw(tmp_path / "clean" / "bag", topic), topic
