"""Parameter descriptors over the real parameter service: what `ros2 param describe` shows for
a node's parameters (unit, range, meaning) comes from its core's dataclass fields, and a value
outside the range fails at start-up with the dataclass's own one-line message."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters
from rclpy.parameter import Parameter

from readhesion_common.executors import make_executor
from readhesion_controller.controllers import CreepSpeedConfig, DisturbanceObserverConfig
from readhesion_controller.peak_seeking import PeakSeekingConfig
from traction_plant.params import MotorParams, VehicleParams

pytestmark = pytest.mark.ros


def describe(context: Any, node: Any, names: list[str]) -> dict[str, Any]:
    """Descriptors of ``names`` read through ``node``'s describe_parameters service."""
    client_node = rclpy.create_node("describe_client", context=context)
    executor = make_executor(context)
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        service = f"{node.get_fully_qualified_name()}/describe_parameters"
        client = client_node.create_client(DescribeParameters, service)
        end = time.monotonic() + 20.0
        while not client.service_is_ready():
            executor.spin_once(timeout_sec=0.05)
            assert time.monotonic() < end, f"{service} never came up"
        future = client.call_async(DescribeParameters.Request(names=names))
        executor.spin_until_future_complete(future, timeout_sec=20.0)
        response = future.result()
        assert response is not None, "no answer from the parameter service"
        return {d.name: d for d in response.descriptors}
    finally:
        executor.shutdown()
        client_node.destroy_node()


@pytest.fixture()
def context(ros_domain):  # type: ignore[no-untyped-def]
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain.domain_id)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_plant_node_descriptors_carry_unit_range_and_meaning(context) -> None:  # type: ignore[no-untyped-def]
    from traction_plant.plant_node import PlantNode

    node = PlantNode(context=context, parameter_overrides=[Parameter("autostart", value=False)])
    try:
        names = [
            "motor.r1",
            "motor.pole_pairs",
            "inverter.carrier_frequency",
            "vehicle.grade",
            "drive.rotor_angle_source",
        ]
        got = describe(context, node, names)
    finally:
        node.destroy_node()
    r1 = got["motor.r1"]
    assert r1.type == ParameterType.PARAMETER_DOUBLE and r1.read_only
    assert r1.description.startswith("Stator phase resistance") and "Unit: ohm." in r1.description
    assert r1.additional_constraints == "must be > 0"
    (fp,) = r1.floating_point_range
    assert (fp.from_value, fp.to_value, fp.step) == (0.0, math.inf, 0.0)
    (ir,) = got["motor.pole_pairs"].integer_range
    assert (ir.from_value, ir.to_value, ir.step) == (1, 20, 1)
    carrier = got["inverter.carrier_frequency"]
    assert "Unit: Hz." in carrier.description
    assert carrier.additional_constraints == "must be in (0, 20000]"
    assert [(r.from_value, r.to_value) for r in carrier.floating_point_range] == [(0.0, 20000.0)]
    grade = got["vehicle.grade"]
    assert "Track gradient" in grade.description and "Unit: rad." in grade.description
    assert [(r.from_value, r.to_value) for r in grade.floating_point_range] == [(-0.2, 0.2)]
    assert grade.additional_constraints == "must be in (-0.2, 0.2)"
    source = got["drive.rotor_angle_source"]  # a string: a meaning, no range
    assert source.description.startswith("Rotor angle for the FOC")
    assert not source.floating_point_range and not source.integer_range


def test_stage_shell_settings_are_described_too(context) -> None:  # type: ignore[no-untyped-def]
    from encoder_emulator.encoder_node import EncoderNode

    node = EncoderNode(context=context)
    try:
        got = describe(context, node, ["input_queue_depth", "drop_output_probability"])
    finally:
        node.destroy_node()
    depth = got["input_queue_depth"]
    assert "Unit: steps." in depth.description
    assert [(r.from_value, r.to_value, r.step) for r in depth.integer_range] == [(1, 100_000, 1)]
    drop = got["drop_output_probability"]
    assert drop.additional_constraints == "must be in [0, 1)"
    assert [(r.from_value, r.to_value) for r in drop.floating_point_range] == [(0.0, 1.0)]


@pytest.mark.parametrize(
    ("name", "value", "core"),
    [
        ("motor.r1", -1.0, lambda: MotorParams(r1=-1.0)),
        ("vehicle.grade", 0.3, lambda: VehicleParams(grade=0.3)),
    ],
)
def test_out_of_range_value_fails_with_the_dataclass_message(context, name, value, core) -> None:  # type: ignore[no-untyped-def]
    """One range for both: the node refuses the value with the text the core itself raises."""
    from traction_plant.plant_node import PlantNode

    with pytest.raises(ValueError) as from_core:
        core()
    with pytest.raises(ValueError) as from_node:
        PlantNode(
            context=context,
            parameter_overrides=[
                Parameter("autostart", value=False),
                Parameter(name, value=value),
            ],
        )
    assert str(from_node.value) == str(from_core.value)
    assert name in str(from_node.value) and "\n" not in str(from_node.value)


def test_controller_node_descriptors_come_from_the_controller_configs(context) -> None:  # type: ignore[no-untyped-def]
    from readhesion_controller.controller_node import ControllerNode

    node = ControllerNode(context=context)
    try:
        names = [
            "thesis.ki",
            "thesis.guard_filter_order",
            "peak_seeking.hold_margin",
            "peak_seeking.probe_rate_max",
            "creep_speed.release_ratio",
            "disturbance_observer.observer_bandwidth_hz",
        ]
        got = describe(context, node, names)
    finally:
        node.destroy_node()
    ki = got["thesis.ki"]
    assert ki.type == ParameterType.PARAMETER_DOUBLE and ki.read_only
    assert ki.description.startswith("Integral gain") and "Unit: 1/s." in ki.description
    assert ki.additional_constraints == "must be >= 0"
    assert [(r.from_value, r.to_value) for r in ki.floating_point_range] == [(0.0, math.inf)]
    order = got["thesis.guard_filter_order"]
    assert [(r.from_value, r.to_value, r.step) for r in order.integer_range] == [(1, 2, 1)]
    margin = got["peak_seeking.hold_margin"]
    assert margin.description.startswith("Held command") and "Unit: 1." in margin.description
    assert margin.additional_constraints == "must be in [0, 0.5]"
    assert [(r.from_value, r.to_value) for r in margin.floating_point_range] == [(0.0, 0.5)]
    probe = got["peak_seeking.probe_rate_max"]
    assert "Unit: N m/s." in probe.description and probe.additional_constraints == "must be > 0"
    release = got["creep_speed.release_ratio"]
    assert release.additional_constraints == "must be in (0, 1]"
    bandwidth = got["disturbance_observer.observer_bandwidth_hz"]
    assert bandwidth.description.startswith("Observer low-pass")
    assert "Unit: Hz." in bandwidth.description
    assert bandwidth.additional_constraints == "must be > 0"


@pytest.mark.parametrize(
    ("name", "value", "core"),
    [
        ("peak_seeking.hold_margin", 0.7, lambda: PeakSeekingConfig(hold_margin=0.7)),
        ("creep_speed.accel_limit", 0.0, lambda: CreepSpeedConfig(accel_limit=0.0)),
        (
            "disturbance_observer.observer_order",
            3,
            lambda: DisturbanceObserverConfig(observer_order=3),
        ),
    ],
)
def test_out_of_range_controller_parameter_fails_with_the_config_message(  # type: ignore[no-untyped-def]
    context, name, value, core
) -> None:
    """The controller node refuses the value with the text its config dataclass raises."""
    from readhesion_controller.controller_node import ControllerNode

    with pytest.raises(ValueError) as from_core:
        core()
    with pytest.raises(ValueError) as from_node:
        ControllerNode(context=context, parameter_overrides=[Parameter(name, value=value)])
    assert str(from_node.value) == str(from_core.value)
    assert name in str(from_node.value) and "\n" not in str(from_node.value)
