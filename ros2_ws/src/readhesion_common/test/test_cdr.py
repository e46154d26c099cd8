"""Canonical CDR: padding zeroed, values untouched (readhesion_common.cdr)."""

from __future__ import annotations

from rclpy.serialization import deserialize_message, serialize_message

from readhesion_common.cdr import canonical
from readhesion_msgs.msg import EncoderPulses, TorqueCommand

PULSES = "readhesion_msgs/msg/EncoderPulses"


def pulses() -> EncoderPulses:
    m = EncoderPulses()
    m.header.stamp.sec, m.header.frame_id = 3, "ab"
    m.count, m.new_edges = -7, 2
    m.edge_times, m.edge_directions = [0.5, 0.25], [1, -1]
    m.pulses_per_rev, m.mounting = 100, "axle"
    return m


def test_canonical_form_deserialises_to_the_same_message() -> None:
    raw = serialize_message(pulses())
    out = canonical(PULSES, raw)
    assert deserialize_message(out, EncoderPulses) == pulses()
    assert len(out) % 4 == 0 and len(out) - len(raw) < 4


def test_garbage_in_padding_does_not_change_the_canonical_form() -> None:
    """Layout after the 4-byte header: stamp 0-7, frame_id len 8-11 + 'ab\\0' 12-14, pad 15,
    count 16-23, new_edges 24-27, edge_times len 28-31, doubles 32-47, directions len 48-51,
    int8 x2 52-53, pad 54-55, pulses_per_rev 56-59: byte 15 and bytes 54-55 are padding."""
    raw = bytearray(serialize_message(pulses()))
    clean = canonical(PULSES, bytes(raw))
    for offset in (15, 54, 55):
        raw[4 + offset] = 0xAB
    assert canonical(PULSES, bytes(raw)) == clean
    raw[4 + 16] ^= 0x01  # a value byte (count) is kept as recorded
    assert canonical(PULSES, bytes(raw)) != clean


def test_trailing_padding_is_normalised() -> None:
    m = TorqueCommand()
    m.controller, m.mode = "thesis", "normal"
    raw = serialize_message(m)
    name = "readhesion_msgs/msg/TorqueCommand"
    assert canonical(name, raw) == canonical(name, raw + b"\0" * ((-len(raw)) % 4))
