"""Issue 7: the node graph in lockstep, composed in one process by the launch-free harness.

Physics-free expectations: one message per simulated millisecond on every 1 kHz topic, no
gap; identical recordings run after run (lockstep determinism); the recorded ROS run equals
the pure-Python loop of the same stages bit for bit (the graph adds transport, not numbers);
and the harness leaves no context, thread or node behind.
"""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from readhesion_analysis.reader import read_bag
from readhesion_bringup.core_loop import run_core_loop
from readhesion_bringup.harness import InProcessGraph
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import ContactChange, load_scenario
from readhesion_common.cdr import canonical

pytestmark = pytest.mark.ros

# A short S2: constant 1500 N m from 0.2 s, adhesion drop at 0.6 s, 1.2 s in all, so the
# wheel slips, the detector sees it and the controller acts inside a quick test.
SHORT = replace(
    load_scenario("S2"),
    name="S2_short",
    duration_s=1.2,
    driver_profile="constant",
    contact_left=(ContactChange(0.0, "group1_good"), ContactChange(0.6, "group1_poor")),
    contact_right=(ContactChange(0.0, "group1_good"), ContactChange(0.6, "group1_poor")),
)
STEPS = 1200


def short_plan():
    plan = build_plan(SHORT)
    plan.node("driver").parameters["demand.t0"] = 0.2
    return plan


def payloads(bag: Path) -> dict[str, list[bytes]]:
    """Recorded CDR payloads per topic in log-time order, in canonical form (every value byte
    as recorded, the alignment padding the middleware leaves uninitialised zeroed)."""
    out: dict[str, list[bytes]] = {}
    for path in sorted(bag.glob("*.mcap")):
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                data = canonical(schema.name, bytes(message.data))
                out.setdefault(channel.topic, []).append(data)
    return out


@pytest.fixture(scope="module")
def two_runs(ros_domain, tmp_path_factory) -> tuple[Path, Path, object]:
    bags = []
    result = None
    for i in range(2):
        bag = tmp_path_factory.mktemp(f"run{i}") / "bag"
        with InProcessGraph(short_plan(), bag_dir=bag, domain_id=ros_domain.domain_id) as g:
            result = g.run()
        bags.append(bag)
    return bags[0], bags[1], result


def test_every_step_topic_has_one_message_per_millisecond(two_runs) -> None:
    bag, _, result = two_runs
    assert result.error == "" and result.steps == STEPS
    run = read_bag(bag)
    per_step = build_plan(SHORT).per_step_topics()
    for topic in per_step:
        stamps = run.topics[topic].stamp_ns
        assert len(stamps) == STEPS, topic
        assert np.array_equal(np.diff(stamps), np.full(STEPS - 1, 1_000_000)), topic
        assert stamps[0] == 0


def test_two_runs_record_byte_identical_payloads(two_runs) -> None:
    first, second, _ = two_runs
    a, b = payloads(first), payloads(second)
    per_step = build_plan(SHORT).per_step_topics()
    for topic in per_step:
        assert a[topic] == b[topic], topic


def test_ros_graph_equals_the_pure_loop(two_runs) -> None:
    """The same stages in a plain loop give exactly the recorded numbers (no tolerance)."""
    bag, _, _ = two_runs
    run = read_bag(bag)
    loop = run_core_loop(short_plan())
    state = run.topics["/plant/wheelset_state"].fields
    command = run.topics["/controller/torque_command"].fields
    vibration = run.topics["/detector/vibration"].fields
    for name in ("creepage_right", "shaft_torque", "vehicle_speed", "omega_left"):
        assert np.array_equal(np.asarray(state[name]), loop[name]), name
    assert np.array_equal(np.asarray(command["command"]), loop["command"])
    assert np.array_equal(np.asarray(vibration["magnitude"]), loop["magnitude"])
    # The slip-onset criterion cuts the torque before the vibration flag would rise, so the
    # detector is exercised by its magnitude (compared above, step by step): the slip's
    # torsional vibration must lift it well above the pre-drop encoder noise.
    drop = round(0.6 / 1e-3)
    assert loop["magnitude"][drop:].max() > 3 * loop["magnitude"][:drop].max()
    assert (loop["reduction"] > 0).any(), "the short case must exercise the torque reduction"


def test_harness_leaves_nothing_behind(ros_domain) -> None:
    before = threading.active_count()
    plan = build_plan(replace(SHORT, duration_s=0.05), record=False)
    with InProcessGraph(plan, domain_id=ros_domain.domain_id) as g:
        result = g.run()
        context = g.context
    assert result.steps == 50 and result.error == ""
    assert g.context is None and not g.nodes
    assert context is not None and not context.ok()
    assert threading.active_count() <= before
