"""ROS node `estimator_node`: the Kalman torsion estimator on the measured wheel speed.

Input: the measured motor-side wheel speed stamped t_k (no ground truth). An invalid speed
sample makes the filter predict only for that step (section 5.2.3).
"""

from __future__ import annotations

from typing import Any

from readhesion_common.parameters import declare_stage
from readhesion_common.shell import StageNode, run_node
from readhesion_common.topics import TORSION_ESTIMATE, WHEEL_SPEED
from readhesion_common.validation import PLAUSIBLE_OMEGA, in_range
from readhesion_controller.stages import EstimatorStage
from readhesion_msgs.msg import TorsionEstimate, WheelSpeed


class EstimatorNode(StageNode):
    """WheelSpeed in, TorsionEstimate out, one per step."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "estimator"), **kwargs)
        values = declare_stage(self, EstimatorStage, "estimator")
        self.stage = EstimatorStage.from_parameters(values)
        checks = (in_range("omega", -PLAUSIBLE_OMEGA, PLAUSIBLE_OMEGA),)
        self.add_input("speed", WHEEL_SPEED, WheelSpeed, checks)
        self.pub = self.add_output(TORSION_ESTIMATE, TorsionEstimate)

    def on_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        """One filter step."""
        speed = inputs["speed"]
        estimate = self.stage.step(speed.omega, speed.valid, speed.fresh)
        self.pub.publish_fields(
            stamp,
            (
                float(estimate.d_omega_r),
                float(estimate.d_omega_l),
                float(estimate.d_theta_s),
                float(estimate.torsional_torque),
                float(estimate.small_signal_speed),
                float(estimate.innovation),
            ),
        )


def main(argv: list[str] | None = None) -> int:
    """Executable `estimator_node`."""
    return run_node(EstimatorNode, argv)
