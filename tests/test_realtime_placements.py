"""Real time in every placement: a short paced run whose bag is complete (one message per step
on the plant's and the timing topics), whose /plant/step_timing holds a command age for every
step, and whose summary agrees with it. An external device under test: the rig started alone
by the CLI, the project's dut_node started by hand as another process (real DDS between).
No wall-clock thresholds here: those are the benchmark's (`readhesion bench --realtime`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_robustness import SHORT

from readhesion_analysis.reader import read_bag
from readhesion_bringup.processes import ros2_run_path
from readhesion_bringup.runner import run_scenario
from readhesion_common.host_noise import steal_s
from readhesion_common.pacer import age_histogram

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = replace(SHORT, duration_s=0.8, inverter="averaged")
RIG_TOPICS = ("/clock", "/plant/wheelset_state", "/plant/motor_state", "/plant/step_timing")


def assert_timing_recorded(bag: Path, summary: dict) -> np.ndarray:
    """The rig's topics are complete, every step has its timing, and the timing's ages are
    the summary's histogram; returns the ages."""
    steps = summary["steps"]
    run = read_bag(bag, topics=RIG_TOPICS, expected_topics=RIG_TOPICS)
    for topic in RIG_TOPICS:
        assert np.array_equal(run[topic].stamp_ns, np.arange(steps) * 1_000_000), topic
    timing = run["/plant/step_timing"].fields
    ages = timing["command_age"].astype(int)
    assert age_histogram(list(ages)) == summary["command_age_steps"]
    assert int(timing["slipped_steps"][-1]) == summary["slipped_steps"]
    assert np.all(timing["release_lateness"] >= 0)
    return ages


@pytest.mark.parametrize("placement", ["rig-dut", "processes"])
def test_realtime_run_per_placement(placement: str, ros_domain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The device under test answers (some step has a command, ages are >= 0 once it does)
    and the torque commands are recorded; the summary names the placement."""
    out = tmp_path / placement
    summary = run_scenario(SCENARIO, out, placement=placement, mode="realtime")
    assert summary["error"] == "" and summary["steps"] == 800
    assert summary["placement"] == placement
    ages = assert_timing_recorded(out / "bag", summary)
    answered = np.flatnonzero(ages >= 0)
    assert answered.size > 0 and np.all(ages[answered[0] :] >= 0)
    commands = read_bag(out / "bag", topics=["/controller/torque_command"])
    assert len(commands["/controller/torque_command"]) > 0
    assert summary["release_lateness_p99_s"] is not None
    assert_steal_reported(summary)


def assert_steal_reported(summary: dict) -> None:
    """The stepping's steal time is what /proc/stat says (None only where it says nothing),
    never negative and never more than every CPU over the whole run."""
    steal = summary["host_steal_s"]
    if steal_s() is None:
        assert steal is None
    else:
        cpus = os.cpu_count() or 1
        assert 0.0 <= steal <= cpus * (summary["wall_s"] + 1 / os.sysconf("SC_CLK_TCK"))


def test_external_dut_started_by_hand(ros_domain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`readhesion run --placement rig` waits for a device under test; `dut_node` started
    separately (as `ros2 run readhesion_bringup dut_node S2` would) answers it. The rig's
    summary reports the placement and the device's commands are in the bag."""
    scenario_file = tmp_path / "short.yaml"
    scenario_file.write_text(
        (ROOT / "ros2_ws/src/readhesion_bringup/scenarios/S2.yaml")
        .read_text(encoding="utf-8")
        .replace("duration_s: 8.0", "duration_s: 0.8")
        .replace(", {t: 4.0, law: group1_poor}", ""),
        encoding="utf-8",
    )
    env = {**os.environ, **ros_domain.environment()}
    out = tmp_path / "rig"
    rig = subprocess.Popen(
        [
            str(ROOT / "scripts" / "readhesion"),
            "run",
            str(scenario_file),
            "--mode",
            "realtime",
            "--placement",
            "rig",
            "--wait",
            "60",
            "--out",
            str(out),
            "--no-plots",
            "--no-check",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    dut = subprocess.Popen(
        [str(ros2_run_path("readhesion_bringup", "dut_node")), str(scenario_file)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        rig_out, _ = rig.communicate(timeout=120)
    finally:
        dut.send_signal(signal.SIGINT)
        dut_out, _ = dut.communicate(timeout=30)
    assert rig.returncode == 0, rig_out
    assert "waiting" in rig_out and f"domain {ros_domain.domain_id}" in rig_out
    assert dut.returncode == 0, dut_out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["placement"] == "rig" and summary["steps"] == 800
    ages = assert_timing_recorded(out / "bag", summary)
    assert np.any(ages >= 0)
    commands = read_bag(out / "bag", topics=["/controller/torque_command"])
    assert len(commands["/controller/torque_command"]) > 0
    reports = [json.loads(line) for line in dut_out.splitlines() if line.startswith("{")]
    assert {r["node"] for r in reports} == {"estimator", "detector", "controller"}
    assert all(r["steps"] > 0 for r in reports), reports


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
