"""Issue 8: replay in simulated time, and re-running fresh controller nodes against a recorded
plant reproduces the recorded controller outputs exactly (canonical CDR)."""

from __future__ import annotations

import pytest
import rclpy
from test_graph_lockstep import STEPS, short_plan

from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.rerun import rerun_bag
from readhesion_common.executors import make_executor
from readhesion_common.graph import wait_for_endpoints
from readhesion_common.shell import STEP_QOS
from readhesion_msgs.msg import WheelSpeed
from readhesion_recording.replay import ReplayNode, load_steps, parse_remaps

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def recorded(ros_domain, tmp_path_factory):
    bag = tmp_path_factory.mktemp("replay") / "bag"
    with InProcessGraph(short_plan(), bag_dir=bag, domain_id=ros_domain.domain_id) as g:
        assert g.run().error == ""
    return bag


def test_rerun_reproduces_the_controller_outputs_exactly(recorded, ros_domain, tmp_path) -> None:
    report = rerun_bag(recorded, tmp_path / "rerun", domain_id=ros_domain.domain_id)
    assert report.steps == STEPS
    assert set(report.compared) == {
        "/estimator/torsion",
        "/detector/vibration",
        "/controller/torque_command",
    }
    assert report.identical, report.mismatches


def test_replay_publishes_every_step_with_remapping(recorded, ros_domain) -> None:
    """Rate 'max' with a remap: a listener on the new name gets all 1200 speeds in order."""
    steps = load_steps(recorded, ["/encoder/wheel_speed"])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    try:
        executor = make_executor(context)
        replay = ReplayNode(
            steps,
            "max",
            parse_remaps(["/encoder/wheel_speed:=/replayed/speed"]),
            context=context,
        )
        listener = rclpy.create_node("listener", context=context)
        got: list[int] = []
        listener.create_subscription(
            WheelSpeed,
            "/replayed/speed",
            lambda m: got.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
            STEP_QOS,
        )
        for node in (replay, listener):
            executor.add_node(node)
        wait_for_endpoints(replay, executor, "/replayed/speed", publishers=1, subscriptions=1)
        replay.start()
        executor.spin_until_future_complete(replay.done, timeout_sec=60)
        for _ in range(200):
            if len(got) == STEPS:
                break
            executor.spin_once(timeout_sec=0.01)
        assert got == [k * 1_000_000 for k in range(STEPS)]
    finally:
        rclpy.shutdown(context=context)


def test_bad_remap_is_refused() -> None:
    with pytest.raises(ValueError, match="--remap"):
        parse_remaps(["encoder:=x"])
