"""Real-time mode in one process: the plant never runs ahead of the wall clock, every step's
timing is recorded, and the reported stale/latency figures agree with the recording."""

from __future__ import annotations

import resource
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from test_robustness import SHORT

from readhesion_analysis.reader import read_bag
from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.plan import build_plan
from readhesion_common.pacer import age_histogram

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parent.parent


def test_realtime_pacing_and_timing_record(ros_domain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Pacing: step k is released no earlier than its deadline t0 + (k + slipped) ms, so the
    stepping takes at least (steps - 1 + slipped) ms of wall time. Records: one StepTiming per
    step; its ages are those reported (same histogram), stale = age != 0 and late = age > 1
    sum to the reported counts, the last cumulative slip count is the reported one, a
    latency is recorded exactly for the fresh steps (step 0's is the start-up, kept out of
    the loop latencies), and every release lateness is >= 0."""
    s = replace(SHORT, duration_s=1.5, inverter="averaged")
    plan = build_plan(s, mode="realtime")
    bag = tmp_path / "bag"
    with InProcessGraph(plan, bag_dir=bag, domain_id=ros_domain.domain_id) as graph:
        result = graph.run()
    assert result.error == "" and result.steps == 1500
    assert result.wall_s >= (result.steps - 1 + result.slipped_steps) * 1e-3 - 1e-4
    assert sum(result.command_age_steps.values()) == result.steps
    assert len(result.release_lateness_s) == result.steps
    timing = read_bag(bag)["/plant/step_timing"]
    assert len(timing) == result.steps
    assert np.array_equal(timing.stamp_ns, np.arange(result.steps) * 1_000_000)
    ages = timing.fields["command_age"].astype(int)
    assert age_histogram(list(ages)) == result.command_age_steps
    stale = timing.fields["stale_command"].astype(bool)
    assert np.array_equal(stale, ages != 0)
    assert int(stale.sum()) == result.stale_steps
    late = timing.fields["late"].astype(bool)
    assert np.array_equal(late, (ages > 1) | (ages < 0)) and int(late.sum()) == result.late_steps
    assert int(timing.fields["slipped_steps"][-1]) == result.slipped_steps
    assert int(timing.fields["slipped"].sum()) == result.slipped_steps
    latency = timing.fields["latency"]
    assert np.all(latency[stale] == -1.0)
    assert np.all(latency[~stale] > 0) and latency[1:].max() <= max(result.latency_s)
    assert not stale[0]  # the clock starts once t_0 is answered
    lateness = timing.fields["release_lateness"]
    assert np.all(lateness >= 0)
    assert np.allclose(lateness, result.release_lateness_s)


@pytest.mark.skipif(shutil.which("capsh") is None, reason="needs capsh to drop CAP_SYS_NICE")
def test_rt_priority_refused_in_one_line_where_not_permitted(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Without CAP_SYS_NICE (and with no rtprio limit) SCHED_FIFO is not permitted: the run
    verb stops before running anything, exit 2, one line naming the option and the reason."""
    if resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 10:
        pytest.skip("an rtprio limit permits SCHED_FIFO without the capability")
    command = f"{ROOT / 'scripts' / 'readhesion'} run S1 --rt-priority 10 --out {tmp_path / 'x'}"
    done = subprocess.run(
        ["capsh", "--drop=cap_sys_nice", "--", "-c", command],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    # (scripts/readhesion may print its own set-up lines before the verb runs)
    verb_lines = [line for line in done.stderr.splitlines() if line.startswith("readhesion ")]
    assert verb_lines == [done.stderr.strip().splitlines()[-1]], done.stderr
    assert "--rt-priority 10: SCHED_FIFO not permitted" in verb_lines[0]
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "x" / "bag").exists()
