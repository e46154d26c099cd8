"""Wheel-rail creep-force laws mu(lambda) (thesis sections 1.3, 3.1.3, 4.1.2).

Every law is a frozen dataclass that packs itself into a float vector for the compiled
kernel (`pack(normal_load)`); the Python-side `mu()` and `peak()` evaluate the very same
compiled code, so what the analysis tools see is what the plant integrates.

mu is odd in the creepage (braking mirrors traction) and is evaluated at the combined
creepage (eq 3.17) in the kernel. Low-speed regularisation: every creepage denominator uses
v_den = max(|v|, VehicleParams.creep_speed_floor) (0.5 m/s by default), see plant docs.
"""

from __future__ import annotations

import csv
import functools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import core, laws

__all__ = [
    "DEFAULT_NORMAL_LOAD",
    "ContactLaw",
    "NoContact",
    "ParametricCurve",
    "PolachLaw",
    "TableCurve",
    "blend_laws",
    "law_by_name",
]

DEFAULT_NORMAL_LOAD = (2714.0 + 40000.0 / 4.0) * 9.81 / 2.0
"""N per wheel for the default vehicle: (wheelset 2714 kg + a quarter of a 40 t vehicle) g / 2
= 62.36 kN (assumption, design note)."""


def _check(name: str, value: float, lo: float, hi: float, unit: str = "") -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and lo < value < hi):
        hi_s = "inf" if math.isinf(hi) else f"{hi:g}"
        raise ValueError(
            f"{name} = {value}{' ' + unit if unit else ''}: must be in ({lo:g}, {hi_s})"
        )


class ContactLaw(ABC):
    """A creep-force coefficient curve mu(creepage, speed)."""

    name: str

    @abstractmethod
    def pack(self, normal_load: float = DEFAULT_NORMAL_LOAD) -> np.ndarray:
        """Float vector for the kernel (core.L_* layout)."""

    def mu(
        self,
        creepage: float | np.ndarray,
        speed: float = 10.0 / 3.6,
        normal_load: float = DEFAULT_NORMAL_LOAD,
    ) -> float | np.ndarray:
        """Creep-force coefficient at a creepage (signed, odd) and vehicle speed (m/s)."""
        law = _packed(self, float(normal_load))
        lam = np.asarray(creepage, dtype=float)
        flat = np.abs(lam).ravel()
        vals = np.array([core.mu_eval(law, float(x), float(speed)) for x in flat])
        res = np.sign(lam.ravel()) * vals
        if lam.ndim == 0:
            return float(res[0])
        return res.reshape(lam.shape)

    def peak(
        self, speed: float = 10.0 / 3.6, normal_load: float = DEFAULT_NORMAL_LOAD
    ) -> tuple[float, float]:
        """(adhesion coefficient mu_max, creepage at the peak) at a speed (m/s)."""
        mu, lam = core.peak_eval(_packed(self, float(normal_load)), float(speed))
        return float(mu), float(lam)

    @property
    def adhesion_max(self) -> float:
        """Peak mu at 10 km/h (speed-independent for the parametric and table laws)."""
        return self.peak()[0]

    @property
    def creepage_at_peak(self) -> float:
        """Creepage of the peak at 10 km/h."""
        return self.peak()[1]


@functools.lru_cache(maxsize=64)
def _packed(law: ContactLaw, normal_load: float) -> np.ndarray:
    arr = law.pack(normal_load)
    return arr


def _header(kind: int, slope: float, peak_mu: float, peak_lam: float) -> list[float]:
    return [float(kind), slope, peak_mu, peak_lam]


@dataclass(frozen=True)
class NoContact(ContactLaw):
    """mu = 0: wheels lifted off the rail (free torsional oscillation tests)."""

    name: str = "none"

    def pack(self, normal_load: float = DEFAULT_NORMAL_LOAD) -> np.ndarray:
        """All-zero law."""
        return np.array(_header(core.LAW_NONE, 0.0, 0.0, 0.0))


# Group curves (Figs 4.4-4.6 are not legible in the text copy; these reproduce their described
# features: good and poor curve per group, group 1 peaking at 0.4 (good) and 0.04 (poor), a
# falling unstable branch, and the value held beyond lambda = 0.4 as in the thesis).
_GROUPS: dict[tuple[int, str], tuple[float, float, float, float]] = {
    (1, "good"): (0.40, 0.020, 0.25, 0.10),
    (1, "poor"): (0.04, 0.010, 0.02, 0.10),
    (2, "good"): (0.30, 0.030, 0.20, 0.10),
    (2, "poor"): (0.08, 0.020, 0.05, 0.10),
    (3, "good"): (0.20, 0.040, 0.15, 0.10),
    (3, "poor"): (0.06, 0.030, 0.04, 0.10),
}


@dataclass(frozen=True)
class ParametricCurve(ContactLaw):
    """Smooth adhesion curve with a given peak (replaces the garbled eq 1.3).

    Rising part (lambda <= lambda_p): mu = mu_p 2x / (1 + x^2), x = lambda / lambda_p, initial
    slope 2 mu_p / lambda_p, zero slope at the peak. Falling part: mu = mu_end + (mu_p - mu_end)
    exp(-((lambda - lambda_p) / w)^2), C1-continuous at the peak; held constant beyond
    creepage_hold (0.4, as the thesis holds its tables' last value).
    """

    mu_peak: float = 0.40
    creepage_peak: float = 0.02
    mu_end: float = 0.25
    """Value approached on the falling branch (and held beyond creepage_hold)."""
    decay_width: float = 0.10
    creepage_hold: float = 0.4
    name: str = "parametric"

    def __post_init__(self) -> None:
        _check("contact.mu_peak", self.mu_peak, 0.0, 2.0)
        _check("contact.creepage_peak", self.creepage_peak, 0.0, 1.0)
        _check("contact.decay_width", self.decay_width, 0.0, 10.0)
        if not (math.isfinite(self.mu_end) and 0.0 <= self.mu_end <= self.mu_peak):
            raise ValueError(f"contact.mu_end = {self.mu_end}: must be in [0, mu_peak]")
        if not (math.isfinite(self.creepage_hold) and self.creepage_hold > self.creepage_peak):
            raise ValueError(
                f"contact.creepage_hold = {self.creepage_hold}: must be > creepage_peak"
            )

    @classmethod
    def group(cls, group: int, condition: str) -> ParametricCurve:
        """Thesis curve groups (section 4.1.2): group 1-3, condition 'good' or 'poor'
        (c11/c12, c21/c22, c31/c32)."""
        key = (group, condition)
        if key not in _GROUPS:
            raise ValueError(
                f"contact curve group = ({group!r}, {condition!r}): must be group 1, 2 or 3 "
                "with condition 'good' or 'poor'"
            )
        mu_p, lam_p, mu_e, w = _GROUPS[key]
        return cls(mu_p, lam_p, mu_e, w, 0.4, f"group{group}_{condition}")

    def pack(self, normal_load: float = DEFAULT_NORMAL_LOAD) -> np.ndarray:
        """[type, max slope, peak mu, peak creepage, mu_p, lambda_p, mu_end, w, hold]."""
        slope = 2.0 * self.mu_peak / self.creepage_peak
        return np.array(
            [
                *_header(core.LAW_PARAMETRIC, slope, self.mu_peak, self.creepage_peak),
                *(self.mu_peak, self.creepage_peak, self.mu_end, self.decay_width),
                self.creepage_hold,
            ]
        )


_POLACH_SPEEDS = np.linspace(0.0, 120.0, 121)


@dataclass(frozen=True)
class PolachLaw(ContactLaw):
    """Polach's creep-force model (Wear 258 (2005) 992-1000), longitudinal, no spin.

    F = (2 Q mu / pi) (k_A eps / (1 + (k_A eps)^2) + atan(k_S eps)),
    mu = mu_0 ((1 - A) exp(-B w) + A), w = s v the slip velocity,
    eps = (2/3) C pi a^2 b s / (4 Q mu), with the contact shear stiffness C chosen so that
    k_A = k_S = 1 reproduces Kalker's linear law F = G a b c11 s (C = 3 G c11 / (2 a)).
    """

    mu0: float = 0.55
    A: float = 0.40
    B: float = 0.60
    """s/m."""
    k_A: float = 1.00  # noqa: N815 (Polach's symbol)
    k_S: float = 0.40  # noqa: N815
    semi_axis_a: float = 6.0e-3
    """Contact ellipse semi-axes, m: Hertz estimate for ~62 kN on a 0.5 m wheel (assumption)."""
    semi_axis_b: float = 6.0e-3
    shear_modulus: float = 8.0e10
    """G of wheel and rail steel, Pa."""
    c11: float = 4.12
    """Kalker's coefficient for a/b = 1, Poisson ratio 0.25."""
    name: str = "polach"

    def __post_init__(self) -> None:
        _check("contact.mu0", self.mu0, 0.0, 2.0)
        if not (math.isfinite(self.A) and 0.0 < self.A <= 1.0):
            raise ValueError(f"contact.A = {self.A}: must be in (0, 1]")
        if not (math.isfinite(self.B) and self.B >= 0.0):
            raise ValueError(f"contact.B = {self.B} s/m: must be >= 0")
        _check("contact.k_A", self.k_A, 0.0, 10.0)
        _check("contact.k_S", self.k_S, 0.0, 10.0)
        _check("contact.semi_axis_a", self.semi_axis_a, 0.0, 0.1, "m")
        _check("contact.semi_axis_b", self.semi_axis_b, 0.0, 0.1, "m")
        _check("contact.shear_modulus", self.shear_modulus, 0.0, math.inf, "Pa")
        _check("contact.c11", self.c11, 0.0, 100.0)

    @classmethod
    def dry(cls) -> PolachLaw:
        """Dry rail: mu0 0.55, A 0.40, B 0.60 s/m, kA 1.00, kS 0.40 (Polach 2005)."""
        return cls(0.55, 0.40, 0.60, 1.00, 0.40, name="polach_dry")

    @classmethod
    def wet(cls) -> PolachLaw:
        """Wet rail: mu0 0.30, A 0.40, B 0.20 s/m, kA 0.30, kS 0.10 (Polach 2005)."""
        return cls(0.30, 0.40, 0.20, 0.30, 0.10, name="polach_wet")

    def pack(self, normal_load: float = DEFAULT_NORMAL_LOAD) -> np.ndarray:
        """Parameters plus the peak (mu, lambda) tabulated every 1 m/s from 0 to 120 m/s."""
        _check("contact.normal_load", normal_load, 0.0, math.inf, "N")
        kc = (self.shear_modulus * self.c11 * math.pi * self.semi_axis_a * self.semi_axis_b) / (
            4.0 * normal_load
        )
        slope = 2.0 / math.pi * (self.k_A + self.k_S) * kc
        ng = _POLACH_SPEEDS.size
        base = np.array(
            _header(core.LAW_POLACH, slope, 0.0, 0.0)
            + [self.mu0, self.A, self.B, self.k_A, self.k_S, kc, float(ng), 0.0, 1.0]
            + [0.0] * (2 * ng)
        )
        o = core.L_P0 + 9
        for i, v in enumerate(_POLACH_SPEEDS):
            base[o + i], base[o + ng + i] = core.peak_search(base, float(v))
        return base


@dataclass(frozen=True)
class TableCurve(ContactLaw):
    """User look-up table mu(creepage), linear interpolation, last value held (thesis 4.1.3)."""

    creepages: tuple[float, ...] = field(default=(0.0, 0.01, 0.4))
    mu_values: tuple[float, ...] = field(default=(0.0, 0.3, 0.2))
    name: str = "table"

    def __post_init__(self) -> None:
        lam = np.asarray(self.creepages, dtype=float)
        mu = np.asarray(self.mu_values, dtype=float)
        if lam.ndim != 1 or lam.size < 2 or lam.shape != mu.shape:
            raise ValueError(
                f"contact.table has {lam.size} creepages and {mu.size} mu values: "
                "must be equal and >= 2"
            )
        if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(mu))):
            raise ValueError("contact.table has non-finite entries: must be finite")
        if lam[0] < 0.0 or np.any(np.diff(lam) <= 0.0):
            raise ValueError(
                f"contact.table creepage starts at {lam[0]}: must be >= 0 and strictly increasing"
            )
        if np.any(mu < 0.0) or np.any(mu > 2.0):
            raise ValueError(f"contact.table mu in [{mu.min()}, {mu.max()}]: must be in [0, 2]")
        if lam[0] == 0.0 and mu[0] != 0.0:
            raise ValueError(f"contact.table mu(0) = {mu[0]}: must be 0")
        object.__setattr__(self, "creepages", tuple(float(x) for x in lam))
        object.__setattr__(self, "mu_values", tuple(float(x) for x in mu))

    @classmethod
    def from_csv(cls, path: str | Path, name: str | None = None) -> TableCurve:
        """Read two columns (creepage, mu); a non-numeric first row is taken as a header."""
        rows: list[tuple[float, float]] = []
        with open(path, newline="") as fh:
            for i, row in enumerate(csv.reader(fh)):
                cells = [c.strip() for c in row if c.strip()]
                if not cells or cells[0].startswith("#"):
                    continue
                try:
                    rows.append((float(cells[0]), float(cells[1])))
                except (ValueError, IndexError):
                    if i == 0 and not rows:
                        continue
                    raise ValueError(
                        f"contact.table {path} row {i + 1} = {row}: must be 'creepage, mu'"
                    ) from None
        if not rows:
            raise ValueError(f"contact.table {path}: has no data rows, must have >= 2")
        lam, mu = zip(*rows, strict=True)
        return cls(tuple(lam), tuple(mu), name or Path(path).stem)

    def pack(self, normal_load: float = DEFAULT_NORMAL_LOAD) -> np.ndarray:
        """[type, max slope, peak mu, peak creepage, n, creepages..., mu...]."""
        lam = np.asarray(self.creepages)
        mu = np.asarray(self.mu_values)
        lam0 = np.concatenate(([0.0], lam)) if lam[0] > 0.0 else lam
        mu0 = np.concatenate(([0.0], mu)) if lam[0] > 0.0 else mu
        slope = float(np.max(np.abs(np.diff(mu0) / np.diff(lam0))))
        i = int(np.argmax(mu))
        return np.concatenate(
            (
                _header(core.LAW_TABLE, slope, float(mu[i]), float(lam[i])),
                [float(lam.size)],
                lam,
                mu,
            )
        )


def blend_laws(a: ContactLaw, b: ContactLaw, weight: float) -> ParametricCurve:
    """The law a weight ``weight`` in [0, 1] of the way from ``a`` to ``b``: both must be
    ParametricCurve, and every parameter (peak, its creepage, falling-branch value and width,
    hold creepage) is interpolated linearly, so each intermediate law is a member of the same
    well-behaved family (its peak falls or rises linearly with the weight). A slowly changing
    contact (a scenario's ramp_s) is this blend, advanced every control step."""
    if not (isinstance(a, ParametricCurve) and isinstance(b, ParametricCurve)):
        raise ValueError(
            f"contact ramp from {a.name} to {b.name}: both laws must be parametric "
            "(group curves c11..c32)"
        )
    if not (math.isfinite(weight) and 0.0 <= weight <= 1.0):
        raise ValueError(f"contact ramp weight = {weight}: must be in [0, 1]")
    w = float(weight)

    def mix(x: float, y: float) -> float:
        return (1.0 - w) * x + w * y

    return ParametricCurve(
        mix(a.mu_peak, b.mu_peak),
        mix(a.creepage_peak, b.creepage_peak),
        min(mix(a.mu_end, b.mu_end), mix(a.mu_peak, b.mu_peak)),
        mix(a.decay_width, b.decay_width),
        mix(a.creepage_hold, b.creepage_hold),
        f"{a.name}>{b.name}",
    )


def law_by_name(name: str) -> ContactLaw:
    """The law registered as ``name`` (traction_plant.laws): group1_good .. group3_poor,
    polach_dry, polach_wet, none, or table:PATH.csv."""
    law: ContactLaw = laws.law_by_name(name)
    return law


for _g in (1, 2, 3):
    for _c in ("good", "poor"):
        laws.register_law(
            f"group{_g}_{_c}",
            functools.partial(ParametricCurve.group, _g, _c),
            f"thesis curve group {_g}, {_c} adhesion (section 4.1.2)",
        )
laws.register_law("polach_dry", PolachLaw.dry, "Polach 2005, dry rail")
laws.register_law("polach_wet", PolachLaw.wet, "Polach 2005, wet rail")
laws.register_law("none", NoContact, "mu = 0, wheels lifted")
laws.register_law_family("table", TableCurve.from_csv, "PATH.csv")
