"""GuardedPublisher over real rclpy/DDS: what leaves is decodable by an ordinary rosidl
subscriber, and a NaN/inf field (a sequence element included) is never published but counted."""

from __future__ import annotations

import math
import time

import rclpy
from rclpy.node import Node

from readhesion_common.shell import STEP_QOS, StageNode
from readhesion_common.topics import ENCODER_PULSES, WHEEL_SPEED
from readhesion_msgs.msg import EncoderPulses, WheelSpeed


def test_publish_fields_guards_and_delivers(ros_domain) -> None:  # type: ignore[no-untyped-def]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    try:
        stage = StageNode("guard_under_test", context=context)
        speed = stage.add_output(WHEEL_SPEED, WheelSpeed, "/guard/speed")
        pulses = stage.add_output(ENCODER_PULSES, EncoderPulses, "/guard/pulses")
        listener = Node("guard_listener", context=context)
        got: dict[str, list] = {"speed": [], "pulses": []}
        listener.create_subscription(WheelSpeed, "/guard/speed", got["speed"].append, STEP_QOS)
        listener.create_subscription(EncoderPulses, "/guard/pulses", got["pulses"].append, STEP_QOS)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(stage)
        executor.add_node(listener)
        end = time.monotonic() + 10.0
        while speed.get_subscription_count() < 1 or pulses.get_subscription_count() < 1:
            executor.spin_once(timeout_sec=0.05)
            assert time.monotonic() < end, "listener never matched"
        speed.publish_fields(2_000_000, (12.5, 3, True, False, 0.004))
        speed.publish_fields(3_000_000, (math.nan, 3, True, False, 0.004))
        pulses.publish_fields(3_000_000, (7, 1, [0.1, math.inf], [1, 1], 100, "axle"))
        pulses.publish_fields(4_000_000, (8, 1, [0.2], [-1], 100, "axle"))
        end = time.monotonic() + 5.0
        while (len(got["speed"]) < 1 or len(got["pulses"]) < 1) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(10):  # anything wrongly published would arrive now
            executor.spin_once(timeout_sec=0.02)
        assert [(m.header.stamp.nanosec, m.omega, m.valid, m.fresh) for m in got["speed"]] == [
            (2_000_000, 12.5, True, False)
        ]
        assert [(m.count, list(m.edge_times), list(m.edge_directions)) for m in got["pulses"]] == [
            (8, [0.2], [-1])
        ]
        assert (speed.suppressed, pulses.suppressed, stage.suppressed_outputs) == (1, 1, 2)
        assert "edge_times is not finite" in stage.output_problem
        executor.shutdown()
        stage.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.shutdown(context=context)
