"""Issue 10 fuzzing (hypothesis): the scenario loader and every stage node's message handler.

- scenario_from_dict on random and broken mappings returns a Scenario or raises ScenarioError
  with one line that names a field; nothing else ever escapes;
- each node's subscription callback, fed random messages (NaN, inf, huge values, stamps
  going backwards or far ahead), never raises, counts every message with a non-finite field
  as rejected, never publishes a NaN/inf, and still computes steps from good messages after.

Example counts are bounded so the file runs in well under a minute.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
import rclpy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message

from readhesion_bringup.scenario import Scenario, ScenarioError, scenario_from_dict
from readhesion_common.validation import first_non_finite, float_fields, stamp_ns

# ---- scenario loader ----------------------------------------------------------------------

LEAF = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
VALUE = st.recursive(
    LEAF,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=8,
)
SECTIONS = {
    "wheelset": ["model", "natural_frequency_hz", "damping", "modes"],
    "contact": ["both", "left", "right"],
    "track": ["irregularity", "seed"],
    "drive": ["inverter", "rotor_angle"],
    "driver": ["profile", "torque_nm"],
    "speed_sensor": ["type", "pulses_per_rev", "mounting", "method", "missing_pulse_probability"],
    "detector": ["input", "method", "threshold"],
    "controller": ["name", "params"],
    "faults": ["speed_freeze_at_s", "speed_dropout_for_s", "drop_output", "kill_node"],
}
TOP = ["name", "description", "duration_s", "initial_speed_kmh", "initial_speed_mps", "seed"]
BASE: dict[str, Any] = {
    "name": "fuzz",
    "duration_s": 1.0,
    "initial_speed_kmh": 10,
    "contact": {"both": [{"t": 0.0, "law": "group1_good"}, {"t": 0.5, "law": "group1_poor"}]},
    "speed_sensor": {"type": "encoder", "pulses_per_rev": 100, "method": 3},
    "faults": {"speed_dropout_at_s": 0.3, "speed_dropout_for_s": 0.1},
}


@st.composite
def scenario_dicts(draw: st.DrawFn) -> Any:
    """A valid base with random fields replaced, added or removed (or pure garbage)."""
    if draw(st.integers(0, 9)) == 0:
        return draw(VALUE)
    data: dict[str, Any] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for _ in range(draw(st.integers(1, 4))):
        where = draw(st.sampled_from([*TOP, *SECTIONS, "unknown_key"]))
        if where in SECTIONS:
            section = data.setdefault(where, {})
            if not isinstance(section, dict):
                section = data[where] = {}
            key = draw(st.sampled_from([*SECTIONS[where], "bogus"]))
            section[key] = draw(VALUE)
        elif draw(st.booleans()):
            data[where] = draw(VALUE)
        else:
            data.pop(where, None)
    return data


@settings(
    max_examples=400, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(scenario_dicts())
def test_scenario_loader_accepts_or_names_the_field(data: Any) -> None:
    try:
        result = scenario_from_dict(data)
    except ScenarioError as exc:
        text = str(exc)
        assert text and "\n" not in text
        assert ":" in text or "=" in text  # '<field> = <value>: <rule>' or '<field>: <rule>'
        return
    assert isinstance(result, Scenario)
    for value in (result.duration_s, result.initial_speed_mps, result.driver_torque_nm):
        assert math.isfinite(value)


# ---- node message handlers ----------------------------------------------------------------

FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-2e3, max_value=2e3),
    st.sampled_from([0.0, -0.0, 1e308, -1e308, math.nan, math.inf, -math.inf, 5e-324]),
)
INTS = {
    "int8": (-128, 127),
    "uint8": (0, 255),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
}


def message_strategy(msg_type: Any, stamp: st.SearchStrategy[int]) -> st.SearchStrategy[Any]:
    """Messages of ``msg_type`` with random values of each field's ROS type."""
    fields = msg_type.get_fields_and_field_types()

    @st.composite
    def build(draw: st.DrawFn) -> Any:
        msg = msg_type()
        for name, kind in fields.items():
            if name == "header":
                ns = draw(stamp)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            elif kind in ("double", "float"):
                setattr(msg, name, draw(FLOATS))
            elif kind == "boolean":
                setattr(msg, name, draw(st.booleans()))
            elif kind == "string":
                setattr(msg, name, draw(st.text(max_size=8)))
            elif kind in INTS:
                setattr(msg, name, draw(st.integers(*INTS[kind])))
            elif kind.startswith("sequence<double"):
                setattr(msg, name, draw(st.lists(FLOATS, max_size=4)))
            elif kind.startswith("sequence<int8"):
                setattr(msg, name, draw(st.lists(st.integers(-128, 127), max_size=4)))
        return msg

    return build()


STAMPS = st.one_of(
    st.integers(0, 3_000).map(lambda k: k * 1_000_000),
    st.integers(0, 2**31 - 1).map(lambda s: s * 1_000_000_000),
    st.integers(0, 5_000_000_000),
)


def _node_classes() -> dict[str, Any]:
    from encoder_emulator.encoder_node import EncoderNode
    from readhesion_bringup.driver_node import DriverNode
    from readhesion_controller.controller_node import ControllerNode
    from readhesion_controller.detector_node import DetectorNode
    from readhesion_controller.estimator_node import EstimatorNode

    return {
        "encoder": EncoderNode,
        "estimator": EstimatorNode,
        "detector": DetectorNode,
        "controller": ControllerNode,
        "driver": DriverNode,
    }


@pytest.fixture(scope="module")
def nodes(ros_domain):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    built = {name: cls(context=context) for name, cls in _node_classes().items()}
    published: list[Any] = []
    for node in built.values():
        for out in node._outputs:
            out.publisher = _Capture(published, out.publisher, out.codec.msg_class)
    yield built, published
    for node in built.values():
        node.destroy_node()
    rclpy.shutdown(context=context)


class _Capture:
    """Stands in for an rclpy publisher: keeps what would have been sent."""

    def __init__(self, sink: list[Any], real: Any, msg_type: Any) -> None:
        self.sink, self.real, self.msg_type = sink, real, msg_type

    def publish(self, msg: Any) -> None:
        """Keep what a subscriber would get: stages publish codec-encoded CDR bytes."""
        if isinstance(msg, bytes):
            msg = deserialize_message(msg, self.msg_type)
        self.sink.append(msg)

    def get_subscription_count(self) -> int:
        return 0


def _inputs(node: Any) -> list[tuple[str, type]]:
    return [(key, validator.msg_type) for key, validator in node.inputs.items()]


@pytest.mark.ros
@pytest.mark.parametrize("name", ["encoder", "estimator", "detector", "controller", "driver"])
def test_node_handler_survives_random_messages(nodes, name: str) -> None:
    built, published = nodes
    node = built[name]
    inputs = _inputs(node)
    strategies = {key: message_strategy(t, STAMPS) for key, t in inputs}
    seen = {"sent": 0, "non_finite": 0}

    @settings(
        max_examples=100, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
    )
    @given(st.lists(st.tuples(st.sampled_from([k for k, _ in inputs]), st.data()), max_size=6))
    def feed(batch) -> None:
        for key, data in batch:
            msg = data.draw(strategies[key])
            fields = float_fields(type(msg))
            bad = first_non_finite(msg, fields) is not None or not math.isfinite(
                sum(getattr(msg, f) if not s else sum(getattr(msg, f)) for f, s in fields)
            )
            before = node.rejected
            node.on_message(key)(msg)  # the subscription callback itself
            seen["sent"] += 1
            if bad:
                seen["non_finite"] += 1
                assert node.rejected == before + 1, msg

    published.clear()
    feed()
    assert seen["non_finite"] > 0 and node.rejected >= seen["non_finite"]
    for msg in published:
        assert first_non_finite(msg, float_fields(type(msg))) is None, msg
    # Still alive: good messages after everything the fuzzer sent give new steps.
    last = max(max(v.last_stamp for v in node.inputs.values()), node.joiner.last_step, 0)
    steps = node.steps_done
    for k in range(1, 4):
        stamp = last + k * 1_000_000
        for key, msg_type in inputs:
            node.on_message(key)(_good_message(msg_type, stamp))
    assert node.steps_done == steps + 3, (name, node.steps_done, steps)
    assert all(stamp_ns(m) >= 0 for m in published)
    print(
        f"FUZZ {name}: {seen['sent']} messages, {seen['non_finite']} non-finite, "
        f"{node.rejected} rejected, {node.step_errors} step errors, {len(published)} published"
    )


def _good_message(msg_type: Any, stamp: int) -> Any:
    msg = msg_type()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    for name, kind in msg_type.get_fields_and_field_types().items():
        if kind == "double":
            setattr(msg, name, 1.0)
    if hasattr(msg, "valid"):
        msg.valid = True
    return msg
