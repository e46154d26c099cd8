"""ROS parameters from the cores' frozen dataclasses: each leaf (nested ones as ``a.b``) is
declared read-only with its type, its field docstring, unit and allowed range
(``ros2 param describe`` shows them), and read back into a validated config.

A ranged field (flat.spec) is checked against the same range before its descriptor is applied,
so a bad value fails at start-up with the core's one-line message naming the field and range;
the cores' ``__post_init__`` checks the rest.
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node

from readhesion_common.flat import FieldSpec, config_from_values, field_specs, flatten

_SCALAR_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def descriptor(
    name: str,
    value: Any,
    description: str,
    read_only: bool = True,
    field: FieldSpec | None = None,
) -> ParameterDescriptor:
    """A typed descriptor for a parameter whose default is ``value``; a ``field`` spec adds
    its unit to the description, its range as ``additional_constraints`` and, for a scalar,
    as the descriptor's integer or floating-point range."""
    if isinstance(value, (list, tuple)):
        kind = _ARRAY_TYPES[type(value[0])]
    else:
        kind = _SCALAR_TYPES[type(value)]
    out = ParameterDescriptor(name=name, type=kind, description=description, read_only=read_only)
    if field is None:
        return out
    if field.description:
        out.description = field.description
    if field.unit:
        out.description += f" Unit: {field.unit}."
    if not field.bounded:
        return out
    out.additional_constraints = f"must be {field.range_text()}"
    low = field.low if field.low is not None else -math.inf
    high = field.high if field.high is not None else math.inf
    if kind == ParameterType.PARAMETER_DOUBLE:
        out.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    elif kind == ParameterType.PARAMETER_INTEGER:
        lo = INT64_MIN if math.isinf(low) else math.ceil(low) + int(field.low_open)
        hi = INT64_MAX if math.isinf(high) else math.floor(high) - int(field.high_open)
        out.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return out


def declare_values(
    node: Node,
    defaults: dict[str, Any],
    owner: str,
    read_only: bool = True,
    specs: dict[str, FieldSpec] | None = None,
) -> dict[str, Any]:
    """Declare each ``defaults`` entry (described by ``specs`` where it has one); return the
    values the node was started with."""
    values = {}
    specs = specs or {}
    for key, value in defaults.items():
        field = specs.get(key)
        text = f"{owner}: {key} (SI units)"
        full = descriptor(key, value, text, read_only, field)
        if field is None or not field.bounded:
            values[key] = node.declare_parameter(key, value, full).value
            continue
        # Declared without its range first: a bad value then fails with the field's own
        # one-line message instead of rclpy's descriptor error.
        first = descriptor(key, value, text, False, field)
        first.floating_point_range, first.integer_range = [], []
        started = node.declare_parameter(key, value, first).value
        field.check(key, started)
        node.set_descriptor(key, full)
        values[key] = started
    return values


def declare_stage(node: Node, stage: Any, owner: str) -> dict[str, Any]:
    """Declare a stage class's parameters (its ``default_parameters()``, described by its
    ``parameter_specs()``); return the values the node was started with."""
    return declare_values(node, stage.default_parameters(), owner, specs=stage.parameter_specs())


def declare_config(
    node: Node, config: Any, prefix: str = "", read_only: bool = True
) -> dict[str, Any]:
    """Declare every leaf of ``config`` as a parameter (default: its value, described by its
    field spec); return the values the node was started with."""
    return declare_values(
        node, flatten(config, prefix), type(config).__name__, read_only, field_specs(config, prefix)
    )


def config_from_parameters(node: Node, config: Any, prefix: str = "") -> Any:
    """``config`` with each declared leaf replaced by the node's parameter value (validated)."""
    values = {
        key: node.get_parameter(key).value
        for key in flatten(config, prefix)
        if node.has_parameter(key)
    }
    return config_from_values(config, values, prefix)
