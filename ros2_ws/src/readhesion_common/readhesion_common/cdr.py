"""Plain CDR (XCDR1) of the graph's messages in one place: the primitive types, alignment, the
field plan of a message type with its reference encoder and decoder, the canonical form, and the
columnar decode of many messages at once.

Rules: after the 4-byte encapsulation header, a primitive of size s is aligned to min(s, 8)
bytes from the start of the data; a string is a uint32 length (counting its NUL) then the
bytes; a sequence is a uint32 count then the elements, aligned only when there are some (as
Fast CDR and rosbags do); a fixed array is its elements. Users: readhesion_common.codec (the
straight-line encoder/decoder generated from the plan, for the 1 kHz nodes), the canonical form
(recordings compared byte for byte), readhesion_analysis.reader (the batch decode).
"""

from __future__ import annotations

import importlib
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any, NamedTuple

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little endian
HEADER = len(ENCAPSULATION)
_U32 = struct.Struct("<I")


@dataclass(frozen=True)
class Primitive:
    """A CDR primitive: struct format character, size in bytes, numpy type."""

    code: str
    size: int
    dtype: Any


PRIMITIVES: dict[str, Primitive] = {
    "boolean": Primitive("?", 1, np.bool_),
    "octet": Primitive("B", 1, np.uint8),
    "char": Primitive("b", 1, np.int8),
    "uint8": Primitive("B", 1, np.uint8),
    "int8": Primitive("b", 1, np.int8),
    "uint16": Primitive("H", 2, np.uint16),
    "int16": Primitive("h", 2, np.int16),
    "uint32": Primitive("I", 4, np.uint32),
    "int32": Primitive("i", 4, np.int32),
    "float": Primitive("f", 4, np.float32),
    "uint64": Primitive("Q", 8, np.uint64),
    "int64": Primitive("q", 8, np.int64),
    "double": Primitive("d", 8, np.float64),
}
"""By the rosidl names a message class's get_fields_and_field_types() uses."""

_INTEGERS = tuple(f"{sign}int{bits}" for bits in (8, 16, 32, 64) for sign in ("", "u"))
MSG_PRIMITIVES: dict[str, Primitive] = {
    "bool": PRIMITIVES["boolean"],
    "byte": PRIMITIVES["octet"],
    "char": PRIMITIVES["uint8"],  # a .msg char is uint8 (rosidl maps it so)
    **{name: PRIMITIVES[name] for name in _INTEGERS},
    "float32": PRIMITIVES["float"],
    "float64": PRIMITIVES["double"],
}
"""The same types by their .msg names (schema text, rosbags' type store)."""

STRINGS = ("string", "wstring")


def padding(pos: int, size: int) -> int:
    """Bytes of padding before a primitive of ``size`` bytes at data offset ``pos``."""
    return (-pos) % min(size, 8)


@cache
def message_class(type_name: str) -> Any:
    """The Python class of 'pkg/msg/Type' or 'pkg/Type' (one-line ValueError if none)."""
    parts = type_name.split("/")
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[1] != "msg") or not all(parts):
        raise ValueError(f"message type {type_name!r}: expected pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[-1])
    except (ImportError, AttributeError):
        raise ValueError(f"message type {type_name!r}: no such message class") from None


class Kind(NamedTuple):
    """A field kind of get_fields_and_field_types(): 'primitive', 'string', 'message',
    'sequence' (length -1) or 'array' (length n); ``name`` is the primitive, string kind,
    message type or element kind."""

    tag: str
    name: str
    length: int = 0


def parse_kind(kind: str) -> Kind:
    """'double', 'string<=8', 'pkg/Type', 'sequence<int8, 4>', 'double[3]'."""
    if kind in PRIMITIVES:
        return Kind("primitive", kind)
    if kind.startswith(STRINGS):
        return Kind("string", "wstring" if kind.startswith("w") else "string")
    if kind.startswith("sequence<"):
        return Kind("sequence", kind[len("sequence<") : -1].split(",")[0].strip(), -1)
    if kind.endswith("]"):
        inner, _, size = kind[:-1].rpartition("[")
        return Kind("array", inner, int(size))
    return Kind("message", kind)


# --------------------------------------------------------------------------------------------
# The field plan and its reference encoder / decoder


def leaves(msg_class: Any, prefix: str = "") -> list[tuple[str, str]]:
    """(dotted name, kind) of every leaf field, nested messages expanded in order."""
    out: list[tuple[str, str]] = []
    for name, kind in msg_class.get_fields_and_field_types().items():
        parsed = parse_kind(kind)
        if parsed.tag in ("primitive", "sequence") or parsed[:2] == ("string", "string"):
            out.append((prefix + name, kind))
        elif parsed.tag == "message":
            out += leaves(message_class(kind), f"{prefix}{name}.")
        else:
            raise ValueError(f"{msg_class.__name__}.{name}: field kind {kind!r} not supported")
    return out


class Segment:
    """A run of fixed-size fields, packed with one struct per start alignment (pos mod 8)."""

    def __init__(self, names: list[str], kinds: list[str]) -> None:
        self.names = names
        self.kinds = kinds
        self._by_alignment: dict[int, tuple[struct.Struct, int]] = {}

    def layout(self, pos: int) -> tuple[struct.Struct, int]:
        """(struct, size) of the run starting at data offset ``pos``."""
        key = pos % 8
        if key not in self._by_alignment:
            fmt, p = "<", pos
            for kind in self.kinds:
                primitive = PRIMITIVES[kind]
                pad = padding(p, primitive.size)
                fmt += "x" * pad + primitive.code
                p += pad + primitive.size
            self._by_alignment[key] = (struct.Struct(fmt), p - pos)
        return self._by_alignment[key]


Plan = list[tuple[str, Any]]
"""('fixed', Segment), ('string', name) or ('sequence', (name, element kind)), in order."""


def field_plan(msg_class: Any) -> Plan:
    """The plan of a flat-or-nested message of primitives, strings and primitive sequences."""
    plan: Plan = []
    names: list[str] = []
    kinds: list[str] = []
    for name, kind in leaves(msg_class):
        parsed = parse_kind(kind)
        if parsed.tag == "primitive":
            names.append(name)
            kinds.append(kind)
            continue
        if names:
            plan.append(("fixed", Segment(names, kinds)))
            names, kinds = [], []
        if parsed.tag == "string":
            plan.append(("string", name))
        else:
            if parsed.name not in PRIMITIVES:
                raise ValueError(f"{msg_class.__name__}.{name}: sequence of {parsed.name}")
            plan.append(("sequence", (name, parsed.name)))
    if names:
        plan.append(("fixed", Segment(names, kinds)))
    return plan


def decode_plan(plan: Plan, data: bytes) -> dict[str, Any]:
    """Dotted field name -> value of a little-endian CDR message."""
    if data[1] != 1:
        raise ValueError("codec: only little-endian plain CDR is supported")
    values: dict[str, Any] = {}
    pos = 0
    for op, arg in plan:
        if op == "fixed":
            layout, size = arg.layout(pos)
            values.update(zip(arg.names, layout.unpack_from(data, HEADER + pos), strict=True))
            pos += size
        elif op == "string":
            pos += padding(pos, 4)
            (n,) = _U32.unpack_from(data, HEADER + pos)
            start = HEADER + pos + 4
            values[arg] = bytes(data[start : start + n - 1]).decode() if n else ""
            pos += 4 + n
        else:
            name, inner = arg
            pos += padding(pos, 4)
            (n,) = _U32.unpack_from(data, HEADER + pos)
            pos += 4
            primitive = PRIMITIVES[inner]
            if n:
                pos += padding(pos, primitive.size)
                values[name] = list(struct.unpack_from(f"<{n}{primitive.code}", data, HEADER + pos))
                pos += n * primitive.size
            else:
                values[name] = []
    return values


def encode_plan(plan: Plan, values: Sequence[Any]) -> bytes:
    """Little-endian CDR bytes from every leaf value in plan order."""
    out = bytearray(ENCAPSULATION)
    pos = 0
    i = 0
    for op, arg in plan:
        if op == "fixed":
            layout, size = arg.layout(pos)
            n = len(arg.names)
            out += layout.pack(*values[i : i + n])
            i += n
            pos += size
        elif op == "string":
            pad = padding(pos, 4)
            text = str(values[i]).encode() + b"\0"
            i += 1
            out += b"\0" * pad + _U32.pack(len(text)) + text
            pos += pad + 4 + len(text)
        else:
            primitive = PRIMITIVES[arg[1]]
            items = values[i]
            i += 1
            pad = padding(pos, 4)
            out += b"\0" * pad + _U32.pack(len(items))
            pos += pad + 4
            if len(items):
                pad = padding(pos, primitive.size)
                out += b"\0" * pad + struct.pack(f"<{len(items)}{primitive.code}", *items)
                pos += pad + len(items) * primitive.size
    return bytes(out)


# --------------------------------------------------------------------------------------------
# Canonical form


class _Walker:
    """Walks one message, zeroing every padding byte it steps over."""

    def __init__(self, data: bytes) -> None:
        self.data = bytearray(data)
        self.little = bool(data[1] & 1)
        self.pos = 0

    def align(self, size: int) -> None:
        pad = padding(self.pos, size)
        start = HEADER + self.pos
        self.data[start : start + pad] = bytes(pad)
        self.pos += pad

    def uint32(self) -> int:
        self.align(4)
        start = HEADER + self.pos
        (value,) = struct.unpack_from("<I" if self.little else ">I", self.data, start)
        self.pos += 4
        return int(value)

    def field(self, kind: str) -> None:
        parsed = parse_kind(kind)
        if parsed.tag == "primitive":
            size = PRIMITIVES[kind].size
            self.align(size)
            self.pos += size
        elif parsed.tag == "string":
            n = self.uint32()
            self.pos += n * (4 if parsed.name == "wstring" else 1)
        elif parsed.tag == "sequence":
            self.repeat(parsed.name, self.uint32())
        elif parsed.tag == "array":
            self.repeat(parsed.name, parsed.length)
        else:
            self.message(message_class(kind))

    def repeat(self, inner: str, count: int) -> None:
        if inner in PRIMITIVES and count:
            size = PRIMITIVES[inner].size
            self.align(size)
            self.pos += size * count
        else:
            for _ in range(count):
                self.field(inner)

    def message(self, cls: Any) -> None:
        for kind in cls.get_fields_and_field_types().values():
            self.field(kind)


def canonical(type_name: str, data: bytes) -> bytes:
    """``data`` (a CDR payload of ``type_name``) with alignment and trailing padding zeroed,
    trailing padding normalised to a multiple of 4 bytes.

    The middleware leaves alignment padding uninitialised, and a payload delivered between
    processes is zero-padded to 4 bytes where one delivered inside a process is not, so equal
    messages compare equal only in this form."""
    walker = _Walker(data)
    walker.message(message_class(type_name))
    end = HEADER + walker.pos
    body = bytes(walker.data[:end])
    return body + bytes((-len(body)) % 4)


# --------------------------------------------------------------------------------------------
# Columnar decode of many messages


class UnsupportedError(Exception):
    """The batch decoder does not handle this type or data (decode per message instead)."""


class Batch:
    """Little-endian CDR messages of one type, decoded field by field for all at once.

    ``pos`` holds each message's read position; alignment is relative to the byte after the
    4-byte encapsulation header, as in CDR.
    """

    def __init__(self, raws: Sequence[bytes]) -> None:
        lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
        self.blob = b"".join(raws)
        self.bytes = np.frombuffer(self.blob, dtype=np.uint8)
        self.end = np.cumsum(lengths)
        self.origin = self.end - lengths + HEADER
        if lengths.size and (lengths.min() < HEADER or np.any(self.bytes[self.origin - 3] != 1)):
            raise UnsupportedError("not little-endian CDR")
        self.pos = self.origin.copy()

    def _align(self, size: int, where: np.ndarray | None = None) -> None:
        if size > 1:
            rel = self.pos - self.origin
            aligned = self.pos + (-rel) % min(size, 8)
            self.pos = aligned if where is None else np.where(where, aligned, self.pos)

    def _gather(self, start: np.ndarray, size: int) -> np.ndarray:
        if start.size and int((start + size).max()) > self.bytes.size:
            raise UnsupportedError("message shorter than its type")
        return self.bytes[start[:, None] + np.arange(size)]

    def scalar(self, primitive: Primitive) -> np.ndarray:
        """One primitive field of every message."""
        self._align(primitive.size)
        raw = self._gather(self.pos, primitive.size)
        self.pos = self.pos + primitive.size
        if primitive.dtype is np.bool_:
            return raw[:, 0] != 0
        little = np.dtype(primitive.dtype).newbyteorder("<")
        return raw.view(little).ravel().astype(primitive.dtype)

    def string(self) -> list[str]:
        """One string field of every message."""
        self._align(4)
        lengths = self._gather(self.pos, 4).view("<u4").ravel().astype(np.int64)
        starts = self.pos + 4
        self.pos = starts + lengths
        blob = self.blob
        return [
            blob[a : a + n - 1].decode("utf-8") if n else ""
            for a, n in zip(starts.tolist(), lengths.tolist(), strict=True)
        ]

    def array(
        self, primitive: Primitive, counts: np.ndarray | None, fixed: int = 0
    ) -> list[np.ndarray]:
        """A sequence (``counts`` None: read from the data) or fixed array of primitives."""
        size = primitive.size
        if counts is None:
            self._align(4)
            counts = self._gather(self.pos, 4).view("<u4").ravel().astype(np.int64)
            self.pos = self.pos + 4
            self._align(size, counts > 0)
        elif fixed:
            self._align(size)
        nbytes = counts * size
        total = int(nbytes.sum())
        if total:
            first = np.repeat(self.pos, nbytes)
            within = np.arange(total) - np.repeat(np.cumsum(nbytes) - nbytes, nbytes)
            index = first + within
            if int(index.max()) >= self.bytes.size:
                raise UnsupportedError("message shorter than its type")
            flat = self.bytes[index]
        else:
            flat = np.zeros(0, dtype=np.uint8)
        self.pos = self.pos + nbytes
        if primitive.dtype is np.bool_:
            values = flat != 0
        else:
            values = flat.view(np.dtype(primitive.dtype).newbyteorder("<")).astype(primitive.dtype)
        return np.split(values, np.cumsum(counts)[:-1]) if counts.size else []

    def check_end(self) -> None:
        """UnsupportedError if a message was shorter than what was decoded from it."""
        if np.any(self.pos > self.end):
            raise UnsupportedError("message shorter than its type")


def decode_columns(
    fielddefs: Mapping[str, Any], type_name: str, raws: Sequence[bytes]
) -> dict[str, tuple[str, Any]]:
    """Every field of ``type_name`` for all of ``raws`` at once: dotted name -> (kind, values),
    kind 'numeric' (an array), 'string' (a list) or 'sequence' (a list of arrays).

    ``fielddefs`` is rosbags' type store table (type -> (consts, [(name, (node, detail))]), node
    1 a primitive or string, 2 a message, 3 an array, 4 a sequence) built from the bag's own
    schemas. UnsupportedError for what this does not decode (nested message arrays, big
    endian, a short message)."""
    batch = Batch(raws)
    out: dict[str, tuple[str, Any]] = {}
    _decode_fields(fielddefs, type_name, batch, "", out)
    batch.check_end()
    return out


def _decode_fields(
    fielddefs: Mapping[str, Any],
    type_name: str,
    batch: Batch,
    prefix: str,
    out: dict[str, tuple[str, Any]],
) -> None:
    _, fields = fielddefs[type_name]
    for name, (nodetype, detail) in fields:
        dotted = f"{prefix}{name}"
        node = int(nodetype)
        if node == 1:
            base = detail[0]
            if base == "string":
                out[dotted] = ("string", batch.string())
            elif base in MSG_PRIMITIVES:
                out[dotted] = ("numeric", batch.scalar(MSG_PRIMITIVES[base]))
            else:
                raise UnsupportedError(base)
        elif node == 2:
            _decode_fields(fielddefs, detail, batch, f"{dotted}.", out)
        elif node in (3, 4):
            (sub_node, sub_detail), count = detail
            if int(sub_node) != 1 or sub_detail[0] not in MSG_PRIMITIVES:
                raise UnsupportedError(f"{dotted}: array of {sub_detail}")
            counts = None if node == 4 else np.full(batch.pos.size, int(count), dtype=np.int64)
            primitive = MSG_PRIMITIVES[sub_detail[0]]
            out[dotted] = ("sequence", batch.array(primitive, counts, fixed=int(count)))
        else:
            raise UnsupportedError(dotted)
