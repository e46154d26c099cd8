"""Real-time mode in one process: the plant never runs ahead of the wall clock, every step's
timing is recorded, and the reported stale/latency figures agree with the recording."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_robustness import SHORT

from readhesion_analysis.reader import read_bag
from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.plan import build_plan

pytestmark = pytest.mark.ros


def test_realtime_pacing_and_timing_record(ros_domain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Pacing: step k + 1 is advanced no earlier than k + 1 periods (plus the periods given
    up after stalls) after the start, so the stepping takes at least (steps - 1 + slipped)
    ms of wall time. Records: one StepTiming per step; its stale flags sum to the reported
    stale count; a latency is recorded exactly for the fresh steps, and each is positive and
    below the longest reported one."""
    s = replace(SHORT, duration_s=1.5, inverter="averaged")
    plan = build_plan(s, mode="realtime")
    bag = tmp_path / "bag"
    with InProcessGraph(plan, bag_dir=bag, domain_id=ros_domain.domain_id) as graph:
        result = graph.run()
    assert result.error == "" and result.steps == 1500
    assert result.wall_s >= (result.steps - 1 + result.slipped_steps) * 1e-3 - 1e-4
    assert sum(result.command_age_steps.values()) == result.steps
    timing = read_bag(bag)["/plant/step_timing"]
    assert len(timing) == result.steps
    assert np.array_equal(timing.stamp_ns, np.arange(result.steps) * 1_000_000)
    stale = timing.fields["stale_command"].astype(bool)
    assert int(stale.sum()) == result.stale_steps
    latency = timing.fields["latency"]
    assert np.all(latency[stale] == -1.0)
    assert np.all(latency[~stale] > 0) and latency.max() <= max(result.latency_s)
    assert int(timing.fields["overruns"][-1]) <= result.overruns
