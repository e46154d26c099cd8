"""Creep-force laws (sections 1.3, 3.1.3, 4.1.2) and Polach's model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from traction_plant import (
    NoContact,
    ParametricCurve,
    PolachLaw,
    TableCurve,
    law_by_name,
)


@pytest.mark.parametrize(
    ("group", "good", "poor"), [(1, 0.40, 0.04), (2, 0.30, 0.08), (3, 0.20, 0.06)]
)
def test_group_peaks(group: int, good: float, poor: float) -> None:
    """Each thesis group has a good and a poor curve; group 1 peaks at 0.4 and 0.04. The peak
    found numerically equals the design value (1e-6) and the curve falls beyond it."""
    for cond, peak in (("good", good), ("poor", poor)):
        law = ParametricCurve.group(group, cond)
        mu, lam = law.peak()
        assert mu == pytest.approx(peak, rel=1e-6)
        assert lam == pytest.approx(law.creepage_peak, rel=1e-3)
        assert law.mu(2 * lam) < mu
        assert law.mu(0.5 * lam) < mu


def test_curve_is_odd_and_held_beyond_hold() -> None:
    """mu(-lambda) = -mu(lambda) (braking mirrors traction) and mu is constant beyond
    lambda = 0.4 as the thesis holds its tables' last value."""
    law = ParametricCurve.group(1, "poor")
    lam = np.array([0.001, 0.01, 0.05, 0.2])
    assert np.allclose(law.mu(-lam), -law.mu(lam), rtol=0, atol=0)
    assert law.mu(0.4) == law.mu(0.9) == law.mu(5.0)


def test_polach_speed_dependence() -> None:
    """Polach: the friction coefficient falls with slip velocity w = s v, so the adhesion peak
    falls with speed; dry > wet; initial slope (2/pi)(k_A + k_S) G c11 pi a b / (4 Q) to
    0.5 % (Kalker's linear law reduced by k_A, k_S)."""
    dry, wet = PolachLaw.dry(), PolachLaw.wet()
    p10 = dry.peak(10 / 3.6)[0]
    p100 = dry.peak(100 / 3.6)[0]
    assert p100 < p10
    assert wet.peak(10 / 3.6)[0] < p10
    assert wet.peak(100 / 3.6)[0] < wet.peak(10 / 3.6)[0]
    q = 62361.7
    kc = 8e10 * 4.12 * np.pi * 6e-3 * 6e-3 / (4 * q)
    expected = 2 / np.pi * 1.4 * kc
    slope = dry.mu(1e-7, 1.0, q) / 1e-7
    assert slope == pytest.approx(expected, rel=5e-3)


def test_table_curve_from_csv(tmp_path: Path) -> None:
    """A user table is interpolated linearly, its peak is the largest entry, and the last
    value is held beyond the table."""
    f = tmp_path / "c99.csv"
    f.write_text("creepage,mu\n0,0\n0.01,0.2\n0.05,0.1\n0.4,0.05\n")
    law = TableCurve.from_csv(f)
    assert law.name == "c99"
    assert law.mu(0.005) == pytest.approx(0.1)
    assert law.mu(0.03) == pytest.approx(0.15)
    assert law.mu(1.0) == pytest.approx(0.05)
    assert law.peak() == pytest.approx((0.2, 0.01))


@pytest.mark.parametrize(
    "text", ["creepage,mu\n0.1,0.2\n0.05,0.1\n", "creepage,mu\n0,0\n0.1,abc\n", "a,b\n"]
)
def test_bad_tables_refused(tmp_path: Path, text: str) -> None:
    """Non-increasing creepages, non-numeric cells and empty tables are refused."""
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(ValueError, match=r"contact\.table"):
        TableCurve.from_csv(f)


def test_names() -> None:
    """Laws by name for scenario files; an unknown name is refused naming it."""
    assert law_by_name("group1_poor").peak()[0] == pytest.approx(0.04)
    assert isinstance(law_by_name("none"), NoContact)
    assert law_by_name("polach_wet").name == "polach_wet"
    with pytest.raises(ValueError, match=r"contact law name = 'c12': must be one of group1_good"):
        law_by_name("c12")
    with pytest.raises(ValueError, match="contact curve group"):
        ParametricCurve.group(1, "wet")


def test_bad_parametric_refused() -> None:
    """mu_end above the peak or a peak beyond the hold creepage is not a slip curve."""
    with pytest.raises(ValueError, match=r"contact\.mu_end"):
        ParametricCurve(mu_peak=0.1, mu_end=0.2)
    with pytest.raises(ValueError, match=r"contact\.mu_peak"):
        ParametricCurve(mu_peak=-0.1)


def test_law_registry_names_and_families(tmp_path) -> None:
    """The registry's names resolve to the laws the thesis groups define, a family prefix
    takes its argument (table:PATH.csv), the kernel ids are the registry's, and a second
    entry of a name is refused."""
    from traction_plant import core, laws

    assert law_by_name("group2_good") == ParametricCurve.group(2, "good")
    assert law_by_name("polach_dry") == PolachLaw.dry()
    f = tmp_path / "t.csv"
    f.write_text("creepage,mu\n0,0\n0.01,0.3\n0.4,0.2\n")
    assert law_by_name(f"table:{f}").peak()[0] == pytest.approx(0.3)
    assert laws.is_law_name("table:x.csv") and not laws.is_law_name("table:")
    assert tuple(laws.kernel_id(k) for k in ("none", "parametric", "polach", "table")) == (
        core.LAW_NONE,
        core.LAW_PARAMETRIC,
        core.LAW_POLACH,
        core.LAW_TABLE,
    )
    with pytest.raises(ValueError, match="contact law 'group1_good': already registered"):
        laws.register_law("group1_good", NoContact)
