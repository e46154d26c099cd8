"""A fast CDR codec for the graph's flat messages: bytes in and out without building rosidl
Python objects.

rclpy turns every received message into Python message objects (each field through a checked
property setter) and every published one back through C conversion; at 1 kHz with a dozen
topics that is most of a lockstep step's cost. This codec reads and writes the same plain CDR
(XCDR1, little endian) the middleware uses, driven by the message type's own field table
(get_fields_and_field_types), with one struct call per run of fixed-size fields. Subscribers
with `raw=True` decode into light attribute objects (same field names, `header.stamp.sec`
works); publishers send the encoded bytes, which any ordinary subscriber deserialises into the
normal rosidl message. tests check it against rclpy's own serialisation.

Two implementations share the field plan of readhesion_common.cdr: ``decode_values`` /
``encode_values`` interpret it (cdr's reference decoder and encoder), while ``decode`` /
``encode_sequence`` are straight-line functions generated from it once per message type (no
loop over the plan, no intermediate dict), which is what the nodes call 1000 times a second.
tests check the two against each other and rclpy.
"""

from __future__ import annotations

import operator
import struct
from functools import cache
from types import SimpleNamespace
from typing import Any

from readhesion_common.cdr import (
    ENCAPSULATION,
    PRIMITIVES,
    decode_plan,
    encode_plan,
    field_plan,
    leaves,
)

_U32 = struct.Struct("<I")


class Codec:
    """Encoder/decoder for one message type."""

    def __init__(self, msg_class: Any) -> None:
        self.msg_class = msg_class
        self.plan = field_plan(msg_class)
        self.names = [n for n, _ in leaves(msg_class)]
        if not {"header.stamp.sec", "header.stamp.nanosec", "header.frame_id"} <= set(self.names):
            raise ValueError(f"{msg_class.__name__}: codec needs a std_msgs/Header named header")
        self._nested = any("." in n and not n.startswith("header.") for n in self.names)
        leaf_kinds = dict(leaves(msg_class))
        self._defaults: list[Any] = [
            ""
            if leaf_kinds[n].startswith("string")
            else []
            if leaf_kinds[n].startswith("sequence<")
            else False
            if leaf_kinds[n] == "boolean"
            else 0.0
            if leaf_kinds[n] in ("double", "float")
            else 0
            for n in self.names
        ]
        self._get_all = operator.attrgetter(*self.names)
        self._top_defaults = {
            n: d for n, d in zip(self.names, self._defaults, strict=True) if "." not in n
        }
        self._list_names = [n for n, d in self._top_defaults.items() if isinstance(d, list)]
        self.field_names = tuple(self._top_defaults)
        """The top-level fields after the header, in declaration order (what encode_fields
        takes)."""
        self.decode, self.encode_sequence = _compile(self)  # type: ignore[method-assign]

    def decode_values(self, data: bytes) -> dict[str, Any]:
        """Dotted field name -> value (readhesion_common.cdr's reference decoder)."""
        return decode_plan(self.plan, data)

    def decode(self, data: bytes) -> SimpleNamespace:
        """An attribute object shaped like the message (nested fields as nested objects);
        replaced per instance by the generated function, this is its reference."""
        flat = self.decode_values(data)
        header = SimpleNamespace(
            stamp=SimpleNamespace(
                sec=flat.pop("header.stamp.sec"), nanosec=flat.pop("header.stamp.nanosec")
            ),
            frame_id=flat.pop("header.frame_id"),
        )
        if self._nested:
            top: dict[str, Any] = {}
            for key, value in flat.items():
                parts = key.split(".")
                node = top
                for part in parts[:-1]:
                    node = node.setdefault(part, {})
                node[parts[-1]] = value
            return _namespace({**top, "header": header})
        return SimpleNamespace(header=header, **flat)

    def encode_values(self, values: dict[str, Any]) -> bytes:
        """CDR bytes of a message given every leaf by dotted name (missing ones: zero/empty)."""
        return self.encode_sequence(
            [values.get(n, d) for n, d in zip(self.names, self._defaults, strict=True)]
        )

    def encode_object(self, obj: Any) -> bytes:
        """CDR bytes of an object shaped like the message (e.g. from :meth:`new`)."""
        return self.encode_sequence(self._get_all(obj))

    def new(self) -> SimpleNamespace:
        """A default-valued attribute object shaped like the message, to fill and encode."""
        if self._nested:
            tree: dict[str, Any] = {}
            for key, value in zip(self.names, self._defaults, strict=True):
                parts = key.split(".")
                node = tree
                for part in parts[:-1]:
                    node = node.setdefault(part, {})
                node[parts[-1]] = list(value) if isinstance(value, list) else value
            return _namespace(tree)
        header = SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0), frame_id="")
        obj = SimpleNamespace(header=header, **self._top_defaults)
        for name in self._list_names:
            setattr(obj, name, [])  # a fresh list each time: never a shared default
        return obj

    def encode_sequence(self, values: Any) -> bytes:
        """CDR bytes from every leaf value in field order; replaced per instance by the
        generated function, this is its reference (readhesion_common.cdr's encoder)."""
        return encode_plan(self.plan, values)

    def encode_fields(self, stamp_ns: int, values: Any) -> bytes:
        """CDR bytes of a message stamped ``stamp_ns`` with an empty frame_id, given the values
        of every other top-level field in declaration order (the fastest way in)."""
        if self._nested:
            raise ValueError(f"{self.msg_class.__name__}: encode_fields needs a flat message")
        if len(values) != len(self.field_names):
            raise ValueError(
                f"{self.msg_class.__name__}: {len(values)} values for {len(self.field_names)} "
                "fields"
            )
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        return self.encode_sequence((sec, nanosec, "", *values))

    def encode(self, stamp_ns: int, **fields: Any) -> bytes:
        """CDR bytes of a message stamped ``stamp_ns`` (header.stamp) with top-level fields."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        return self.encode_values(
            {"header.stamp.sec": sec, "header.stamp.nanosec": nanosec, **fields}
        )


_CLOCK = struct.Struct("<4siI")


def clock_cdr(stamp_ns: int) -> bytes:
    """CDR bytes of a rosgraph_msgs/Clock holding ``stamp_ns``."""
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return _CLOCK.pack(ENCAPSULATION, sec, nanosec)


def _compile(codec: Codec) -> tuple[Any, Any]:
    """Generate the straight-line decode and encode functions of ``codec``'s plan.

    Offsets: ``p`` is the byte offset in the buffer (4 bytes of encapsulation first), so the
    CDR position is p - 4; fixed runs use the segment's struct for that position mod 8."""
    env: dict[str, Any] = {
        "SimpleNamespace": SimpleNamespace,
        "U32": _U32,
        "struct": struct,
        "ENCAPSULATION": ENCAPSULATION,
        "ZEROS": tuple(b"\0" * n for n in range(8)),
    }
    dec = [
        "def decode(data):",
        "    if data[1] != 1:",
        "        raise ValueError(" + "'codec: only little-endian plain CDR is supported')",
        "    p = 4",
    ]
    enc = ["def encode_sequence(v):", "    out = [ENCAPSULATION]", "    p = 0"]
    leaf_expr: dict[str, str] = {}
    i = 0
    for k, (op, arg) in enumerate(codec.plan):
        if op == "fixed":
            env[f"L{k}"] = tuple(arg.layout(a) for a in range(8))
            n = len(arg.names)
            dec += [
                f"    st, sz = L{k}[(p - 4) & 7]",
                f"    f{k} = st.unpack_from(data, p)",
                "    p += sz",
            ]
            leaf_expr.update({name: f"f{k}[{j}]" for j, name in enumerate(arg.names)})
            args = ", ".join(f"v[{i + j}]" for j in range(n))
            enc += [f"    st, sz = L{k}[p & 7]", f"    out.append(st.pack({args}))", "    p += sz"]
            i += n
        elif op == "string":
            dec += [
                "    p += (-p) & 3",
                "    (n,) = U32.unpack_from(data, p)",
                f"    s{k} = str(data[p + 4 : p + 3 + n], 'utf-8') if n > 1 else ''",
                "    p += 4 + n",
            ]
            leaf_expr[arg] = f"s{k}"
            enc += [
                "    pad = (-p) & 3",
                f"    t = str(v[{i}]).encode() + b'\\0'",
                "    out += (ZEROS[pad], U32.pack(len(t)), t)",
                "    p += pad + 4 + len(t)",
            ]
            i += 1
        else:
            name, inner = arg
            code, size = PRIMITIVES[inner].code, PRIMITIVES[inner].size
            align = min(size, 8)
            dec += [
                "    p += (-p) & 3",
                "    (n,) = U32.unpack_from(data, p)",
                "    p += 4",
                f"    q{k} = []",
                "    if n:",
                f"        p += (4 - p) % {align}",
                f"        q{k} = list(struct.unpack_from(f'<{{n}}{code}', data, p))",
                f"        p += n * {size}",
            ]
            leaf_expr[name] = f"q{k}"
            enc += [
                "    pad = (-p) & 3",
                f"    items = v[{i}]",
                "    n = len(items)",
                "    out += (ZEROS[pad], U32.pack(n))",
                "    p += pad + 4",
                "    if n:",
                f"        pad = (-p) % {align}",
                f"        out += (ZEROS[pad], struct.pack(f'<{{n}}{code}', *items))",
                f"        p += pad + n * {size}",
            ]
            i += 1
    tree: dict[str, Any] = {}
    for dotted, expr in leaf_expr.items():
        node = tree
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = expr

    def construct(subtree: dict[str, Any]) -> str:
        inner = ", ".join(
            f"{key}={construct(val) if isinstance(val, dict) else val}"
            for key, val in subtree.items()
        )
        return f"SimpleNamespace({inner})"

    dec.append(f"    return {construct(tree)}")
    enc.append("    return b''.join(out)")
    exec("\n".join(dec) + "\n\n" + "\n".join(enc), env)  # the code comes from our own plan
    return env["decode"], env["encode_sequence"]


def _namespace(tree: dict[str, Any]) -> SimpleNamespace:
    return SimpleNamespace(
        **{k: _namespace(v) if isinstance(v, dict) else v for k, v in tree.items()}
    )


@cache
def codec_for(msg_class: Any) -> Codec:
    """The (cached) codec of a rosidl message class."""
    return Codec(msg_class)
