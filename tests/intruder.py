"""A second process in the run's ROS domain that tries to drive the plant: it answers each
/clock with a TorqueCommand stamped t_k and 1500 N m (and, first, one stamped 0.5 s ahead).
Run as ``python tests/intruder.py NODE_NAME [N]``; ROS_DOMAIN_ID from the environment. With N
it prints ``intruder sent N`` once it has answered N clocks."""

from __future__ import annotations

import sys

import rclpy
from rosgraph_msgs.msg import Clock

from readhesion_common.executors import make_executor
from readhesion_common.shell import STEP_QOS
from readhesion_msgs.msg import TorqueCommand


def main() -> None:
    rclpy.init()
    node = rclpy.create_node(sys.argv[1] if len(sys.argv) > 1 else "intruder")
    pub = node.create_publisher(TorqueCommand, "/controller/torque_command", STEP_QOS)
    sent_future = []
    report_after = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    answered = [0]

    def command(sec: int, nanosec: int) -> TorqueCommand:
        msg = TorqueCommand()
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        msg.driver_demand = msg.command = 1500.0
        msg.controller, msg.mode = "thesis", "normal"
        return msg

    def on_clock(msg: Clock) -> None:
        if not sent_future:
            sent_future.append(True)
            ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec + 500_000_000
            pub.publish(command(ns // 1_000_000_000, ns % 1_000_000_000))
        pub.publish(command(msg.clock.sec, msg.clock.nanosec))
        answered[0] += 1
        if answered[0] == report_after:
            print(f"intruder sent {report_after}", flush=True)

    node.create_subscription(Clock, "/clock", on_clock, STEP_QOS)
    executor = make_executor()
    executor.add_node(node)
    print("intruder ready", flush=True)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
