"""The graph's topics: one place for their names, types, publishers and rates (no rclpy here).

Every 1 kHz topic carries exactly one message per simulated millisecond, stamped t_k; the
recorder and the offline checker rely on that (KPIS.md invariants).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TopicSpec:
    """A topic of the graph."""

    name: str
    type: str  # ROS 2 type name, pkg/msg/Type
    publisher: str  # node that publishes it
    per_step: bool  # one message per 1 ms step (checked by the invariants)
    truth: bool = False  # plant ground truth: no controller may subscribe (KPIS.md)


CLOCK = TopicSpec("/clock", "rosgraph_msgs/msg/Clock", "plant", True)
WHEELSET_STATE = TopicSpec(
    "/plant/wheelset_state", "readhesion_msgs/msg/WheelsetState", "plant", True, truth=True
)
MOTOR_STATE = TopicSpec("/plant/motor_state", "readhesion_msgs/msg/MotorState", "plant", True)
ENCODER_PULSES = TopicSpec("/encoder/pulses", "readhesion_msgs/msg/EncoderPulses", "encoder", True)
WHEEL_SPEED = TopicSpec("/encoder/wheel_speed", "readhesion_msgs/msg/WheelSpeed", "encoder", True)
REFERENCE_SPEED = TopicSpec(
    "/trailer_encoder/wheel_speed", "readhesion_msgs/msg/WheelSpeed", "trailer_encoder", True
)
REFERENCE_PULSES = TopicSpec(
    "/trailer_encoder/pulses", "readhesion_msgs/msg/EncoderPulses", "trailer_encoder", True
)
TORSION_ESTIMATE = TopicSpec(
    "/estimator/torsion", "readhesion_msgs/msg/TorsionEstimate", "estimator", True
)
VIBRATION_STATUS = TopicSpec(
    "/detector/vibration", "readhesion_msgs/msg/VibrationStatus", "detector", True
)
DRIVER_DEMAND = TopicSpec("/driver/demand", "readhesion_msgs/msg/DriverDemand", "driver", True)
TORQUE_COMMAND = TopicSpec(
    "/controller/torque_command", "readhesion_msgs/msg/TorqueCommand", "controller", True
)
DIAGNOSTICS = TopicSpec("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "*", False)
"""Every node's input health, 1 Hz of sim time and on rejections (readhesion_common.diagnostics)."""
STEP_TIMING = TopicSpec("/plant/step_timing", "readhesion_msgs/msg/StepTiming", "plant", False)

ALL_TOPICS: tuple[TopicSpec, ...] = (
    CLOCK,
    WHEELSET_STATE,
    MOTOR_STATE,
    ENCODER_PULSES,
    WHEEL_SPEED,
    REFERENCE_SPEED,
    REFERENCE_PULSES,
    TORSION_ESTIMATE,
    VIBRATION_STATUS,
    DRIVER_DEMAND,
    TORQUE_COMMAND,
    DIAGNOSTICS,
    STEP_TIMING,
)
BY_NAME = {t.name: t for t in ALL_TOPICS}

STEP_S = 1e-3
STEP_NS = 1_000_000
REALTIME_INPUT_DEPTH = 20
"""Real time: each input subscription queues 20 steps (the shell's may-miss wait): a node that
falls behind drops inputs older than that (gaps in the recording) instead of working through a
backlog of up to a second of stale steps. Lockstep keeps the deep queue (nothing is dropped)."""
