"""ROS node `detector_node`: vibration magnitude at the axle's natural frequency, slip flag.

Its input is chosen by ``detector.input``: the Kalman torque estimate (the thesis method), a
shaft torque sensor (section 5.1: the plant's shaft torque plus seeded sensor noise, the one
place a sensor model reads the plant's state), or the wheel speed difference of appendix A
(ideal speed sensors on both wheels).
"""

from __future__ import annotations

from typing import Any

from readhesion_common.parameters import declare_stage
from readhesion_common.shell import StageNode, run_node
from readhesion_common.topics import TORSION_ESTIMATE, VIBRATION_STATUS, WHEELSET_STATE
from readhesion_controller.stages import DetectorStage
from readhesion_msgs.msg import TorsionEstimate, VibrationStatus, WheelsetState


class DetectorNode(StageNode):
    """TorsionEstimate (or a sensor signal) in, VibrationStatus out, one per step."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "detector"), **kwargs)
        values = declare_stage(self, DetectorStage, "detector")
        self.stage = DetectorStage.from_parameters(values)
        if self.stage.uses_plant_state:
            self.add_input("state", WHEELSET_STATE, WheelsetState)
        else:
            self.add_input("estimate", TORSION_ESTIMATE, TorsionEstimate)
        self.pub = self.add_output(VIBRATION_STATUS, VibrationStatus)

    def on_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        """One detector step."""
        if self.stage.uses_plant_state:
            s = inputs["state"]
            result = self.stage.step(
                shaft_torque=s.shaft_torque, omega_right=s.omega_right, omega_left=s.omega_left
            )
        else:
            result = self.stage.step(estimated_torque=inputs["estimate"].torsional_torque)
        self.pub.publish_fields(
            stamp,
            (
                float(result.magnitude),
                float(result.threshold),
                bool(result.slip),
                result.method,
                result.input_source,
            ),
        )


def main(argv: list[str] | None = None) -> int:
    """Executable `detector_node`."""
    return run_node(DetectorNode, argv)
