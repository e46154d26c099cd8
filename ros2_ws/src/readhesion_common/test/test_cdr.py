"""Canonical CDR: padding zeroed, values untouched (readhesion_common.cdr)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def filled(cls: Any, k: int) -> Any:
    """A message with every field set from ``k`` (sequences get k elements, strings k
    letters), the header stamped k s + 1 ns."""
    msg = cls()
    msg.header.stamp.sec, msg.header.stamp.nanosec = k, 1
    msg.header.frame_id = "f" * k
    for i, (name, kind) in enumerate(cls.get_fields_and_field_types().items()):
        if kind in ("double", "float"):
            setattr(msg, name, 0.25 * (i + 1) + k)
        elif kind == "boolean":
            setattr(msg, name, (i + k) % 2 == 0)
        elif kind == "string":
            setattr(msg, name, "ab"[: k % 3] * (i % 3 + 1))
        elif kind == "sequence<double>":
            setattr(msg, name, [0.5 * j - k for j in range(k)])
        elif kind == "sequence<int8>":
            setattr(msg, name, [(-1) ** j for j in range(k)])
        elif kind in ("int8", "uint8", "int32", "uint32", "int64", "uint64"):
            setattr(msg, name, (3 * i + k) % 100)
    return msg


def test_batch_decode_equals_the_plan_decoder_for_every_graph_type() -> None:
    """The columnar decoder (driven by rosbags' type store built from the .msg files, as when
    reading a bag) and the field plan's reference decoder (driven by the rosidl class, as in the
    nodes) read the same values from rclpy's serialisation of every graph message type: three
    messages each, with 0, 1 and 2 sequence elements (CDR aligns a sequence's elements only
    when it has some)."""
    import numpy as np
    from ament_index_python.packages import get_package_share_directory
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from readhesion_common.cdr import decode_columns, message_class
    from readhesion_common.codec import codec_for

    share = Path(get_package_share_directory("readhesion_msgs")) / "msg"
    store = get_typestore(Stores.LATEST)
    names = [f"readhesion_msgs/msg/{path.stem}" for path in sorted(share.glob("*.msg"))]
    for name in names:
        store.register(get_types_from_msg((share / f"{name.split('/')[-1]}.msg").read_text(), name))
    assert len(names) >= 9
    for name in names:
        cls = message_class(name)
        raws = [serialize_message(filled(cls, k)) for k in range(3)]
        columns = decode_columns(store.fielddefs, name, raws)
        codec = codec_for(cls)
        for k, raw in enumerate(raws):
            for field, value in codec.decode_values(raw).items():
                kind, values = columns[field]
                got = values[k].tolist() if kind == "sequence" else values[k]
                got = got.item() if isinstance(got, np.generic) else got
                assert got == value, (name, field, k)
