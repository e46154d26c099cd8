"""Field specs (no rclpy): one declaration gives a config field its unit, range and meaning,
the range check of ``__post_init__`` and what the parameter descriptor shows."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from readhesion_common.flat import FieldSpec, check_fields, field_specs, flatten, spec


@dataclass(frozen=True)
class _Inner:
    gain: float = spec(2.0, "N m/rad", 0.0, 10.0, low_open=True)
    """Spring constant of the part."""


@dataclass(frozen=True)
class _Config:
    period: float = spec(1e-3, "s", 1e-5, 1e-2)
    """Sampling period: the graph's step."""
    count: int = spec(3, "", 1, 20)
    name: str = "x"
    """A name, no range."""
    inner: _Inner = _Inner()

    def __post_init__(self) -> None:
        check_fields(self, "cfg.")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"period": 0.5}, "cfg.period = 0.5 s: must be in [1e-05, 0.01]"),
        ({"period": math.nan}, "cfg.period = nan s: must be in [1e-05, 0.01]"),
        ({"count": 0}, "cfg.count = 0: must be an integer in [1, 20]"),
        ({"count": 2.0}, "cfg.count = 2.0: must be an integer in [1, 20]"),
        ({"count": True}, "cfg.count = True: must be an integer in [1, 20]"),
    ],
)
def test_check_fields_gives_one_line_naming_field_unit_and_range(kwargs, message) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError) as err:
        _Config(**kwargs)
    assert str(err.value) == message


def test_open_and_closed_bounds() -> None:
    s = FieldSpec("Hz", 0.0, 20.0, low_open=True)
    assert [s.admits(v) for v in (0.0, 1e-300, 20.0, 20.0000001)] == [False, True, True, False]
    assert s.range_text() == "in (0, 20]"
    assert FieldSpec(low=0.0, low_open=True).range_text() == "> 0"
    assert FieldSpec(low=0.0).range_text() == ">= 0"
    assert FieldSpec(high=1.0, high_open=True).range_text() == "< 1"
    assert not FieldSpec().bounded and FieldSpec().range_text() == "any value"
    FieldSpec("s", 0.0).check("x", None)  # an unset optional field is not range-checked


def test_field_specs_follow_flatten_with_docstrings_as_descriptions() -> None:
    specs = field_specs(_Config(), "cfg.")
    assert set(specs) == set(flatten(_Config(), "cfg."))
    assert specs["cfg.period"].description == "Sampling period: the graph's step."
    assert (specs["cfg.period"].unit, specs["cfg.period"].low) == ("s", 1e-5)
    assert specs["cfg.inner.gain"].description == "Spring constant of the part."
    assert specs["cfg.inner.gain"].low_open and specs["cfg.inner.gain"].unit == "N m/rad"
    assert specs["cfg.count"].integer and specs["cfg.count"].description == ""
    assert specs["cfg.name"] == FieldSpec(description="A name, no range.")
