"""Frozen dataclass configs as flat ``a.b`` parameter dicts and back (no rclpy here).

The plan of a run holds each node's parameters as such a dict; a node declares them as ROS
parameters and rebuilds its core's config with :func:`config_from_values`, and the pure-Python
loop calls the same function, so both build identical cores from identical values.

A field declared with :func:`spec` carries its unit and allowed range: the dataclass's
``__post_init__`` checks the range with :func:`check_fields`, and the node's parameter
descriptor shows the same unit and range (:func:`field_specs`).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import math
import textwrap
from collections.abc import Iterator
from typing import Any

SPEC = "readhesion_spec"
"""The dataclass field metadata key of a :class:`FieldSpec`."""


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """Unit, allowed range and meaning of one config field (bounds None: unbounded)."""

    unit: str = ""
    """SI unit; "1" marks a dimensionless ratio (shown in the descriptor, not after a value)."""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    """The range excludes ``low``."""
    high_open: bool = False
    """The range excludes ``high``."""
    integer: bool = False
    description: str = ""

    @property
    def bounded(self) -> bool:
        """True if the field has a range to check."""
        return self.low is not None or self.high is not None

    def range_text(self) -> str:
        """The allowed range as it reads in an error message: '> 0', 'in [1, 20]', ..."""
        low, high = self.low, self.high
        if low is not None and high is not None:
            opening = "(" if self.low_open else "["
            closing = ")" if self.high_open else "]"
            return f"in {opening}{low:g}, {high:g}{closing}"
        if low is not None:
            return f"{'>' if self.low_open else '>='} {low:g}"
        if high is not None:
            return f"{'<' if self.high_open else '<='} {high:g}"
        return "any value"

    def admits(self, value: Any) -> bool:
        """True if ``value`` is a finite number of the field's kind inside the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if not math.isfinite(value):
            return False
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return False
        return not (
            self.high is not None and (value > self.high or (self.high_open and value == self.high))
        )

    def check(self, name: str, value: Any) -> None:
        """Raise the one-line ValueError naming ``name`` unless ``value`` is admitted (None,
        an optional field left unset, is the dataclass's own business)."""
        if value is None or not self.bounded or self.admits(value):
            return
        unit = f" {self.unit}" if self.unit not in ("", "1") else ""
        kind = "an integer " if self.integer else ""
        raise ValueError(f"{name} = {value!r}{unit}: must be {kind}{self.range_text()}")


def spec(
    default: Any,
    unit: str = "",
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    description: str = "",
) -> Any:
    """A dataclass field defaulting to ``default`` with its unit and allowed range."""
    meta = FieldSpec(
        unit,
        low,
        high,
        low_open,
        high_open,
        isinstance(default, int) and not isinstance(default, bool),
        description,
    )
    return dataclasses.field(default=default, metadata={SPEC: meta})


def check_fields(config: Any, prefix: str = "") -> None:
    """Check every ranged field of ``config`` (call from ``__post_init__``)."""
    for f in dataclasses.fields(config):
        meta = f.metadata.get(SPEC)
        if meta is not None:
            meta.check(f"{prefix}{f.name}", getattr(config, f.name))


_DOCS: dict[type, dict[str, str]] = {}


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (its attribute docstrings), one line."""
    if cls in _DOCS:
        return _DOCS[cls]
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        top = tree.body[0] if tree.body else None
        body = top.body if isinstance(top, ast.ClassDef) else []
        for node, after in itertools.pairwise(body):
            if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
                continue
            if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                doc = after.value.value
                if isinstance(doc, str):
                    docs[node.target.id] = " ".join(doc.split())
    _DOCS[cls] = docs
    return docs


def field_specs(config: Any, prefix: str = "") -> dict[str, FieldSpec]:
    """A :class:`FieldSpec` for each leaf :func:`flatten` gives (its docstring as the
    description where the field has none of its own)."""
    out: dict[str, FieldSpec] = {}
    for key, owner, f, _ in _leaf_fields(config, prefix):
        meta = f.metadata.get(SPEC) or FieldSpec()
        if not meta.description:
            meta = dataclasses.replace(meta, description=field_docs(type(owner)).get(f.name, ""))
        out[key] = meta
    return out


def _leaf_fields(config: Any, prefix: str) -> Iterator[tuple[str, Any, dataclasses.Field, Any]]:
    """(dotted key, owning dataclass instance, field, value) of each parameter leaf of a
    (nested) dataclass instance, in field order."""
    for f in dataclasses.fields(config):
        if not f.init:
            continue
        value = getattr(config, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            yield from _leaf_fields(value, key + ".")
        elif is_leaf(value):
            yield key, config, f, value


def is_leaf(value: Any) -> bool:
    """A value a ROS parameter can hold: a scalar or a homogeneous list of scalars."""
    if isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, (list, tuple)):
        return len(value) > 0 and all(isinstance(v, (bool, int, float, str)) for v in value)
    return False


def flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """Leaf values of a (nested) dataclass instance keyed by dotted name (None and other
    non-parameter values are left out: they keep their defaults)."""
    return {
        key: list(value) if isinstance(value, tuple) else value
        for key, _, _, value in _leaf_fields(config, prefix)
    }


def _coerce(value: Any, like: Any, key: str) -> Any:
    if isinstance(like, bool) or isinstance(value, bool):
        if not isinstance(value, bool) or not isinstance(like, bool):
            raise ValueError(f"{key} = {value!r}: must be {type(like).__name__}")
        return value
    if isinstance(like, float) and isinstance(value, int):
        return float(value)
    if isinstance(like, tuple):
        return tuple(value)
    if like is not None and not isinstance(value, type(like)):
        raise ValueError(f"{key} = {value!r}: must be {type(like).__name__}")
    return value


def config_from_values(config: Any, values: dict[str, Any], prefix: str = "") -> Any:
    """``config`` with every leaf found in ``values`` replaced (and validated by the
    dataclass's own ``__post_init__``)."""
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        if not f.init:
            continue
        value = getattr(config, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            changes[f.name] = config_from_values(value, values, key + ".")
        elif key in values:
            changes[f.name] = _coerce(values[key], value, key)
    return dataclasses.replace(config, **changes)


def unknown_keys(values: dict[str, Any], known: dict[str, Any], prefix: str) -> list[str]:
    """Keys under ``prefix`` in ``values`` that ``known`` does not have (typos)."""
    return sorted(k for k in values if k.startswith(prefix) and k not in known)
