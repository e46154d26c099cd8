"""ROS node `encoder_node`: the toothed-wheel emulator on the plant's wheel state.

Each 1 ms step it takes the true wheel angle and speed stamped t_k (WheelsetState) and publishes
the pulse output and the measured speed stamped t_k on ~/pulses and ~/wheel_speed. With
``source: trailer`` the same emulator sits on a simulated unpowered trailer axle, giving the
conventional creep-speed controller its vehicle-speed reference (KPIS.md).
"""

from __future__ import annotations

from typing import Any

from encoder_emulator.stage import EncoderStage
from readhesion_common.parameters import declare_stage
from readhesion_common.shell import StageNode, run_node
from readhesion_common.topics import ENCODER_PULSES, WHEEL_SPEED, WHEELSET_STATE
from readhesion_common.validation import PLAUSIBLE_OMEGA, PLAUSIBLE_VEHICLE_SPEED, in_range
from readhesion_msgs.msg import EncoderPulses, WheelsetState, WheelSpeed


class EncoderNode(StageNode):
    """Subscribes the wheel state, publishes EncoderPulses and WheelSpeed each step."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "encoder"), **kwargs)
        values = declare_stage(self, EncoderStage, "encoder")
        self.stage = EncoderStage.from_parameters(values)
        checks = (
            in_range("omega_right", -PLAUSIBLE_OMEGA, PLAUSIBLE_OMEGA),
            in_range("vehicle_speed", -PLAUSIBLE_VEHICLE_SPEED, PLAUSIBLE_VEHICLE_SPEED),
        )
        self.add_input("state", WHEELSET_STATE, WheelsetState, checks)
        self.pulses_pub = self.add_output(ENCODER_PULSES, EncoderPulses, "~/pulses")
        self.speed_pub = self.add_output(WHEEL_SPEED, WheelSpeed, "~/wheel_speed")

    def on_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        """One encoder step from the previous wheel sample to this one."""
        s = inputs["state"]
        out = self.stage.step(
            stamp * 1e-9, s.theta_right, s.omega_right, s.vehicle_position, s.vehicle_speed
        )
        config = self.stage.encoder_config
        self.pulses_pub.publish_fields(
            stamp,
            (
                int(out.step.count),
                int(out.step.new_edges),
                out.step.edge_times.tolist(),
                out.step.edge_directions.astype(int).tolist(),
                config.pulses_per_rev,
                config.mounting,
            ),
        )
        self.speed_pub.publish_fields(
            stamp,
            (
                float(out.speed.omega),
                int(out.speed.method),
                bool(out.speed.valid),
                bool(out.fresh),
                float(out.speed.time_since_last_edge_s),
            ),
        )


def main(argv: list[str] | None = None) -> int:
    """Executable `encoder_node`."""
    return run_node(EncoderNode, argv)
