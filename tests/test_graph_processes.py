"""Every node in its own process (started through its installed executable as `ros2 run`
finds it) and the rig / device-under-test split give the same recording as all nodes in one
process (lockstep)."""

from __future__ import annotations

import pytest
from test_graph_lockstep import STEPS, payloads, short_plan

from readhesion_bringup.dut import RigDutGraph
from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.plan import build_plan
from readhesion_bringup.processes import ProcessGraph
from readhesion_bringup.scenario import load_scenario

pytestmark = pytest.mark.ros


def test_every_placement_records_the_same_payloads(ros_domain, tmp_path) -> None:
    """Lockstep: one process, rig + device under test, one process per node: the same
    bytes on every per-step topic."""
    bags = {p: tmp_path / p / "bag" for p in ("in-process", "rig-dut", "processes")}
    with InProcessGraph(
        short_plan(), bag_dir=bags["in-process"], domain_id=ros_domain.domain_id
    ) as g:
        results = {"in-process": g.run()}
    with RigDutGraph(
        short_plan(),
        bag_dir=bags["rig-dut"],
        domain_id=ros_domain.domain_id,
        log_dir=tmp_path / "rig_logs",
    ) as rg:
        results["rig-dut"] = rg.run()
    with ProcessGraph(
        short_plan(),
        bag_dir=bags["processes"],
        domain_id=ros_domain.domain_id,
        log_dir=tmp_path / "logs",
    ) as pg:
        results["processes"] = pg.run()
    for placement, result in results.items():
        assert result.error == "", (placement, result.error)
        assert result.steps == STEPS and result.placement == placement
    reference = payloads(bags["in-process"])
    for placement in ("rig-dut", "processes"):
        other = payloads(bags[placement])
        for topic in short_plan().per_step_topics():
            assert len(other[topic]) == STEPS, (placement, topic)
            assert reference[topic] == other[topic], (placement, topic)


def test_missing_controller_is_reported_not_hung(ros_domain, tmp_path) -> None:
    """Without its controller the lockstep plant waits for a command that never comes; it must
    say so within its command timeout instead of hanging."""
    plan = build_plan(load_scenario("S1"), record=False)
    plan.nodes = [n for n in plan.nodes if n.kind != "controller"]
    plant = plan.node("plant").parameters
    plant["command_timeout_s"] = 2.0
    # Nobody subscribes to the command topic now; start once the rest is discovered.
    with ProcessGraph(plan, domain_id=ros_domain.domain_id, log_dir=tmp_path / "logs") as pg:
        result = pg.run()
    assert result.exit_code == 3
    assert "no TorqueCommand stamped t = 0.000 s" in result.error
