"""ROS node `driver_node`: the driver's (traction control unit's) torque demand, from time and
the drive's rotor speed (MotorState), as a real traction control unit would take it."""

from __future__ import annotations

from typing import Any

from readhesion_bringup.driver import DriverStage
from readhesion_common.parameters import declare_stage
from readhesion_common.shell import StageNode, run_node
from readhesion_common.topics import DRIVER_DEMAND, MOTOR_STATE
from readhesion_common.validation import PLAUSIBLE_ROTOR_SPEED, in_range
from readhesion_msgs.msg import DriverDemand, MotorState


class DriverNode(StageNode):
    """MotorState in, DriverDemand out, one per step."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "driver"), **kwargs)
        values = declare_stage(self, DriverStage, "driver")
        self.stage = DriverStage.from_parameters(values)
        checks = (in_range("rotor_speed", -PLAUSIBLE_ROTOR_SPEED, PLAUSIBLE_ROTOR_SPEED),)
        self.add_input("motor", MOTOR_STATE, MotorState, checks)
        self.pub = self.add_output(DRIVER_DEMAND, DriverDemand)

    def on_step(self, stamp: int, inputs: dict[str, Any]) -> None:
        """Demand for step t_k."""
        demand = self.stage.step(stamp * 1e-9, inputs["motor"].rotor_speed)
        self.pub.publish_fields(stamp, (float(demand.torque), demand.phase))


def main(argv: list[str] | None = None) -> int:
    """Executable `driver_node`."""
    return run_node(DriverNode, argv)
