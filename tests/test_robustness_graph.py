"""Issue 10 through the ROS graph: a speed fault in lockstep gives the core loop's fail-safe
episode step for step; in real time a killed and restarted estimator trips the watchdog
('estimator output missing') and the run completes; lost messages are counted and reported;
no recorded float is NaN or inf; `readhesion check` reports all of it.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np
import pytest
from test_robustness import SHORT, _commands

from readhesion_analysis.invariants import check_invariants
from readhesion_analysis.reader import read_bag
from readhesion_analysis.robustness import robustness_summary
from readhesion_bringup.fault_graph import FaultInjectingProcessGraph, node_reports
from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import FaultSpec
from readhesion_bringup.verbs import check

pytestmark = pytest.mark.ros


def _no_non_finite(bag) -> None:
    report = check_invariants(read_bag(bag))
    assert report.non_finite == {}, report.non_finite


def test_lockstep_speed_dropout_matches_core_loop(ros_domain, tmp_path) -> None:
    """Dropout 0.4..0.6 s: the recorded TorqueCommand modes and commands equal the core
    loop's exactly (lockstep determinism holds under faults), the checker lists one
    fail-safe episode 0.449..0.699 s and every invariant passes."""
    s = replace(SHORT, faults=FaultSpec(speed_dropout_at_s=0.4, speed_dropout_for_s=0.2))
    bag = tmp_path / "bag"
    with InProcessGraph(build_plan(s), bag_dir=bag, domain_id=ros_domain.domain_id) as g:
        result = g.run()
    assert result.error == "" and result.steps == 1000
    run = read_bag(bag)
    cmd = run.topics["/controller/torque_command"]
    expected = _commands(s)
    assert cmd.strings["mode"] == [o.mode for _, o in expected]
    assert np.array_equal(cmd.fields["command"], [o.command for _, o in expected])
    status = check.run(argparse.Namespace(bag=bag, json=tmp_path / "k.json", expected_topics=None))
    assert status == 0
    summary = json.loads((tmp_path / "k.json").read_text())["robustness"]
    (episode,) = summary["failsafe_episodes"]
    assert episode["start_s"] == pytest.approx(0.449) and episode["end_s"] == pytest.approx(0.699)
    assert episode["reason"] == "speed signal invalid for 0.050 s"
    assert summary["faults_injected"]["speed_dropout_at_s"] == 0.4


def test_realtime_estimator_killed_and_restarted(ros_domain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Real time, one process per node: SIGKILL the estimator at sim time 2.5 s, restart it
    0.8 s (wall) later. (2.5 s and an 8 s run leave time for the first estimator to be matched
    to its encoder and for the new process to be discovered again; on an idle machine the
    real-time run is fast enough that 1.0 s / 3 s left neither.) The estimator topic then has
    a gap of at least 0.5 s of sim time;
    the controller runs on without it (its vibration input stops gating the steps after 20
    late steps), the watchdog enters fail-safe 'estimator output missing' within the gap
    (50 ms timeout + 20 steps wait + transport); the plant does all 8000 steps, the new
    estimator publishes again, and no recorded value is NaN or inf.

    Not asserted: 'no fail-safe without the kill'. On this shared 2-core machine the
    real-time graph runs behind the wall clock and its inputs arrive late too, which the
    watchdog also (rightly) reports; lockstep and the core loop test the recovery exactly.

    One retry: eight Python processes at 1 kHz plus a restart overload these 2 cores, and about
    one run in eight misses a check (measured); two misses in a row fail the test, with both
    reasons."""
    try:
        _kill_and_restart_estimator(ros_domain, tmp_path / "run1")
    except AssertionError as first:
        try:
            _kill_and_restart_estimator(ros_domain, tmp_path / "run2")
        except AssertionError as second:
            raise AssertionError(f"first run: {first}; second run: {second}") from second


def _kill_and_restart_estimator(ros_domain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """One run of the test above, asserting every claim of its docstring."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    kill_at = 2.5
    s = replace(SHORT, duration_s=8.0, inverter="averaged")
    plan = build_plan(s, mode="realtime")
    bag = tmp_path / "bag"
    with FaultInjectingProcessGraph(
        plan,
        bag_dir=bag,
        domain_id=ros_domain.domain_id,
        log_dir=tmp_path / "logs",
        kill_node="estimator",
        kill_at_s=kill_at,
        restart_after_s=0.8,
    ) as pg:
        result = pg.run()
        controller_reports = node_reports(pg.output("controller"))
        estimator_reports = node_reports(pg.output("estimator"))
    assert result.error == "", result.error
    assert result.steps == 8000
    assert [e["event"] for e in pg.events] == ["killed", "restarted"]
    run = read_bag(bag)
    # The gap ends at the restarted estimator's first recorded output, or at the end of the
    # run if a loaded machine took so long to start and rediscover it that none was recorded
    # (its report below still shows it ran).
    stamps = np.append(run.topics["/estimator/torsion"].stamp_ns, result.steps * 1_000_000)
    gaps = np.diff(stamps)
    i = int(np.argmax(gaps))
    gap_start, gap_end = stamps[i] * 1e-9, stamps[i + 1] * 1e-9
    recorded = run.topics["/estimator/torsion"].stamp_ns
    assert gap_end - gap_start >= 0.5, (
        f"largest estimator gap {gap_start:.3f}..{gap_end:.3f} s; {len(recorded)} messages, "
        f"{len(recorded) - len(np.unique(recorded))} repeated stamps; events {pg.events}"
    )
    assert kill_at - 0.5 < gap_start < kill_at + 0.1
    episodes = robustness_summary(run)["failsafe_episodes"]
    # An episode for the missing estimator starts inside the gap. (On a loaded machine other
    # late inputs can gate the controller's steps in the gap too, and split the episode.)
    caught = [
        e
        for e in episodes
        if e["reason"].startswith("estimator output missing")
        and gap_start <= e["start_s"] <= gap_end
    ]
    assert caught, episodes
    assert controller_reports and controller_reports[-1]["failsafe_episodes"] >= 1
    assert controller_reports[-1]["steps_without"].get("vibration", 0) >= 300
    assert len(estimator_reports) == 1  # the killed process printed nothing; the new one did
    assert estimator_reports[0]["steps"] > 0
    _no_non_finite(bag)


def test_realtime_message_loss_is_counted_and_reported(ros_domain, tmp_path) -> None:
    """5 % of the estimator's messages lost (seeded): the controller runs every step anyway,
    the estimator topic misses about 5 % of the steps and the checker reports those gaps;
    nothing NaN/inf. (Isolated losses are far below the watchdog's 50 consecutive ms; any
    fail-safe here comes from the overloaded real-time graph lagging, see above.)"""
    s = replace(SHORT, faults=FaultSpec(drop_output=(("estimator", 0.05),)))
    plan = build_plan(s, mode="realtime")
    bag = tmp_path / "bag"
    with InProcessGraph(plan, bag_dir=bag, domain_id=ros_domain.domain_id) as g:
        result = g.run()
        estimator = g.nodes["estimator"]
        dropped, steps = estimator.dropped_outputs, estimator.steps_done
    assert result.error == "" and result.steps == 1000
    assert 0.02 * steps < dropped < 0.08 * steps
    run = read_bag(bag)
    report = check_invariants(run)
    missing = report.per_step["/estimator/torsion"].gaps
    assert missing >= dropped - 5  # a lost message is a gap (a few at the span's ends aside)
    assert not report.passed  # the checker says so rather than hiding it
    summary = robustness_summary(run, {k: v.gaps for k, v in report.per_step.items()})
    assert summary["missing_steps"]["/estimator/torsion"] == missing
    assert report.non_finite == {}
