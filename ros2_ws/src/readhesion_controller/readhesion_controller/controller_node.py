"""ROS node `controller_node`: the torque-reduction controller (thesis method or a baseline).

Each step it joins the driver's demand, the detector's status and the measured wheel speed
stamped t_k (plus the trailer-axle reference speed for the creep-speed baseline) and publishes
the TorqueCommand stamped t_k, which releases the plant's next step in lockstep.
"""

from __future__ import annotations

import math
from typing import Any

from readhesion_common.parameters import declare_stage
from readhesion_common.shell import StageNode, run_node
from readhesion_common.topics import (
    DRIVER_DEMAND,
    REFERENCE_SPEED,
    TORQUE_COMMAND,
    VIBRATION_STATUS,
    WHEEL_SPEED,
)
from readhesion_common.validation import PLAUSIBLE_OMEGA, PLAUSIBLE_TORQUE, in_range
from readhesion_controller.stages import ControllerStage
from readhesion_msgs.msg import DriverDemand, TorqueCommand, VibrationStatus, WheelSpeed


class ControllerNode(StageNode):
    """Demand + vibration status + measured speed in, TorqueCommand out, one per step."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "controller"), **kwargs)
        values = declare_stage(self, ControllerStage, "controller")
        self.stage = ControllerStage.from_parameters(values)
        demand_check = (in_range("torque", -PLAUSIBLE_TORQUE, PLAUSIBLE_TORQUE),)
        speed_check = (in_range("omega", -PLAUSIBLE_OMEGA, PLAUSIBLE_OMEGA),)
        self.add_input("demand", DRIVER_DEMAND, DriverDemand, demand_check)
        # Speed and vibration may go missing (real time): the step then runs without them and
        # the stage's watchdog counts the loss; the demand always gates the step.
        self.add_input("vibration", VIBRATION_STATUS, VibrationStatus, may_miss=True)
        self.add_input("speed", WHEEL_SPEED, WheelSpeed, speed_check, may_miss=True)
        if self.stage.needs_reference:
            self.add_input("reference", REFERENCE_SPEED, WheelSpeed, speed_check, may_miss=True)
        self.pub = self.add_output(TORQUE_COMMAND, TorqueCommand)
        self.failsafe_episodes = 0

    def on_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        """One controller step (a missing speed or vibration is the watchdog's business)."""
        speed, vibration = inputs.get("speed"), inputs.get("vibration")
        reference = inputs.get("reference")
        out = self.stage.step(
            t=stamp * 1e-9,
            driver_demand=float(inputs["demand"].torque),
            omega=float(speed.omega) if speed is not None else math.nan,
            speed_valid=bool(speed.valid) if speed is not None else False,
            magnitude=float(vibration.magnitude) if vibration is not None else 0.0,
            slip=bool(vibration.slip) if vibration is not None else False,
            reference_omega=float(reference.omega) if reference is not None else math.nan,
            reference_valid=bool(reference.valid) if reference is not None else False,
            time_since_last_edge=float(speed.time_since_last_edge) if speed is not None else 0.0,
            speed_present=speed is not None,
            vibration_present=vibration is not None,
        )
        self.pub.publish_fields(
            stamp,
            (
                float(out.driver_demand),
                float(out.reduction),
                float(out.command),
                self.stage.name,
                out.mode,
                out.failsafe_reason,
            ),
        )

    def report(self) -> dict[str, Any]:
        """The shell's counters plus the watchdog's fail-safe episodes."""
        return {**super().report(), "failsafe_episodes": self.stage.watchdog.episodes}


def main(argv: list[str] | None = None) -> int:
    """Executable `controller_node`."""
    return run_node(ControllerNode, argv)
