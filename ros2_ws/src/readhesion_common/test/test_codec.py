"""The fast CDR codec agrees with rclpy's own serialisation for every message of the graph."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

import readhesion_msgs.msg as rm
from readhesion_common.codec import codec_for

TYPES = [
    rm.WheelsetState,
    rm.MotorState,
    rm.EncoderPulses,
    rm.WheelSpeed,
    rm.TorsionEstimate,
    rm.VibrationStatus,
    rm.DriverDemand,
    rm.TorqueCommand,
    rm.StepTiming,
]
FLOATS = st.floats(allow_nan=False, allow_infinity=False, width=64)
TEXT = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_ ", max_size=12)


def value_strategy(kind: str):
    if kind in ("double", "float"):
        return FLOATS if kind == "double" else st.floats(width=32, allow_nan=False)
    if kind == "boolean":
        return st.booleans()
    if kind == "string":
        return TEXT
    if kind == "sequence<double>":
        return st.lists(FLOATS, max_size=6)
    if kind == "sequence<int8>":
        return st.lists(st.integers(-128, 127), max_size=6)
    bits = {"int8": 8, "uint8": 8, "int32": 32, "uint32": 32, "int64": 64, "uint64": 64}[kind]
    if kind.startswith("u"):
        return st.integers(0, 2**bits - 1)
    return st.integers(-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)


@st.composite
def messages(draw, msg_type):
    msg = msg_type()
    msg.header.stamp.sec = draw(st.integers(0, 2**31 - 1))
    msg.header.stamp.nanosec = draw(st.integers(0, 999_999_999))
    msg.header.frame_id = draw(TEXT)
    for name, kind in msg_type.get_fields_and_field_types().items():
        if name != "header":
            setattr(msg, name, draw(value_strategy(kind)))
    return msg


def same(a, b) -> bool:
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return list(a) == list(b) if isinstance(a, (list, tuple)) or hasattr(a, "tolist") else a == b


@pytest.mark.parametrize("msg_type", TYPES, ids=lambda t: t.__name__)
@settings(max_examples=40, deadline=None, derandomize=True)
@given(data=st.data())
def test_decode_and_encode_match_rclpy(msg_type, data) -> None:
    msg = data.draw(messages(msg_type))
    codec = codec_for(msg_type)
    raw = serialize_message(msg)
    decoded = codec.decode(raw)
    assert decoded.header.stamp.sec == msg.header.stamp.sec
    assert decoded.header.frame_id == msg.header.frame_id
    for name in msg_type.get_fields_and_field_types():
        if name != "header":
            assert same(getattr(msg, name), getattr(decoded, name)), name
    encoded = codec.encode_values(codec.decode_values(raw))
    assert deserialize_message(encoded, msg_type) == msg
    # The generated functions agree with the interpreted reference, byte for byte.
    assert codec.encode_object(decoded) == encoded
    assert type(codec).decode(codec, raw) == decoded


def test_encode_with_stamp_and_defaults() -> None:
    codec = codec_for(rm.TorqueCommand)
    data = codec.encode(4_002_000_000, command=12.5, mode="reducing")
    msg = deserialize_message(data, rm.TorqueCommand)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (4, 2_000_000)
    assert msg.command == 12.5 and msg.mode == "reducing" and msg.driver_demand == 0.0


def test_encode_fields_and_clock_match_rclpy() -> None:
    """The plant's fast paths: top-level values in declaration order, and /clock."""
    from rosgraph_msgs.msg import Clock

    from readhesion_common.codec import clock_cdr

    codec = codec_for(rm.TorsionEstimate)
    values = (1.5, -2.0, 3e-4, 1234.5, 0.25, -0.125)
    msg = deserialize_message(codec.encode_fields(7_000_000_001, values), rm.TorsionEstimate)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (7, 1)
    assert msg.header.frame_id == ""
    names = [n for n in rm.TorsionEstimate.get_fields_and_field_types() if n != "header"]
    assert tuple(getattr(msg, n) for n in names) == values
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 12, 345_000_000
    assert deserialize_message(clock_cdr(12_345_000_000), Clock) == clock
    assert clock_cdr(12_345_000_000) == serialize_message(clock)


def test_encode_fields_refuses_a_wrong_number_of_values() -> None:
    codec = codec_for(rm.TorsionEstimate)
    assert len(codec.field_names) == 6
    with pytest.raises(ValueError, match="TorsionEstimate: 5 values for 6 fields"):
        codec.encode_fields(0, (1.0, 2.0, 3.0, 4.0, 5.0))
