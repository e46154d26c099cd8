"""Canonical CDR: a serialized message with its alignment padding zeroed.

The middleware leaves the padding bytes that align a field to its size uninitialised, so two
serializations of equal messages can differ there (and a payload delivered between processes is
zero-padded to a multiple of 4 bytes, one delivered inside a process is not). Comparing
recordings byte for byte therefore compares canonical forms: every value byte as recorded,
every padding byte zero. Plain CDR (XCDR1) rules: a primitive of size s is aligned to s
(at most 8) from the start of the data after the 4-byte encapsulation header.
"""

from __future__ import annotations

import importlib
import struct
from functools import cache
from typing import Any

PRIMITIVE_SIZES = {
    "boolean": 1,
    "octet": 1,
    "char": 1,
    "uint8": 1,
    "int8": 1,
    "uint16": 2,
    "int16": 2,
    "uint32": 4,
    "int32": 4,
    "float": 4,
    "uint64": 8,
    "int64": 8,
    "double": 8,
}
HEADER = 4


@cache
def message_class(type_name: str) -> Any:
    """The Python class of 'pkg/msg/Type' or 'pkg/Type'."""
    parts = type_name.split("/")
    pkg, name = parts[0], parts[-1]
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class _Walker:
    def __init__(self, data: bytes) -> None:
        self.data = bytearray(data)
        self.little = bool(data[1] & 1)
        self.pos = 0

    def align(self, size: int) -> None:
        pad = (-self.pos) % min(size, 8)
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
        if kind in PRIMITIVE_SIZES:
            self.align(PRIMITIVE_SIZES[kind])
            self.pos += PRIMITIVE_SIZES[kind]
        elif kind.startswith(("string", "wstring")):
            n = self.uint32()
            self.pos += n * (4 if kind.startswith("w") else 1)
        elif kind.startswith("sequence<"):
            inner = kind[len("sequence<") : -1].split(",")[0]
            count = self.uint32()
            self.repeat(inner, count)
        elif kind.endswith("]"):
            inner, _, size = kind[:-1].rpartition("[")
            self.repeat(inner, int(size))
        else:
            self.message(message_class(kind))

    def repeat(self, inner: str, count: int) -> None:
        if inner in PRIMITIVE_SIZES and count:
            self.align(PRIMITIVE_SIZES[inner])
            self.pos += PRIMITIVE_SIZES[inner] * count
        else:
            for _ in range(count):
                self.field(inner)

    def message(self, cls: Any) -> None:
        for kind in cls.get_fields_and_field_types().values():
            self.field(kind)


def canonical(type_name: str, data: bytes) -> bytes:
    """``data`` (a CDR payload of ``type_name``) with alignment and trailing padding zeroed,
    trailing padding normalised to a multiple of 4 bytes."""
    walker = _Walker(data)
    walker.message(message_class(type_name))
    end = HEADER + walker.pos
    body = bytes(walker.data[:end])
    return body + bytes((-len(body)) % 4)
