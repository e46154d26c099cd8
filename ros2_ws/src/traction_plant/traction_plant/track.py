"""Seeded lateral track irregularity (alignment) y_t and its velocity, thesis section 6.3.1.

The thesis drives its comprehensive model with "the track misalignment y_t of a typical
mainline" (Figs 6.18-6.19) without giving the spectrum. This module uses the lateral
alignment spectrum of ORE B176 (ERRI B176, "Bogies with steered or steering wheelsets",
1989), as used for European mainline simulation:

    S_a(Omega) = A_a Omega_c^2 / ((Omega^2 + Omega_r^2) (Omega^2 + Omega_c^2))   [m^2/(rad/m)]

with Omega the spatial angular frequency in rad/m, Omega_c = 0.8246 rad/m, Omega_r = 0.0206
rad/m, and A_a = 2.119e-7 m rad for "low irregularity" (good mainline, the default here) or
6.125e-7 m rad for "high irregularity". S_a is taken as one-sided: the variance is the
integral of S_a over Omega > 0 (the usual reading; converted to cycles/m, S_f = 2 pi S_a, it
reproduces published ORE B176 tables, e.g. 6.16e-6 m^2/(1/m) at 10 m for high level).

The profile is generated in space, not time, as a sum of cosines on the frequency grid
Omega_k = 2 pi k / length with amplitudes sqrt(2 S_a(Omega_k) dOmega) and phases drawn from
numpy.random.default_rng(seed) (harmonic superposition). It is computed by one inverse FFT
onto a uniform grid, so it is exactly periodic with period length, and its slope dy_t/ds is
the exact derivative of the same sum. At run time the plant looks the profile up at the
travelled distance s(t) = integral of v dt and forms y_t'(t) = (dy_t/ds)(s) v(t), which is
right for any speed profile, including acceleration and stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from readhesion_common.flat import check_fields, spec

from .wheelset import SampledTrack

__all__ = [
    "ERRI_HIGH_ROUGHNESS",
    "ERRI_LOW_ROUGHNESS",
    "ERRI_OMEGA_C",
    "ERRI_OMEGA_R",
    "TrackIrregularity",
    "TrackProfile",
    "alignment_psd",
    "band_variance",
    "generate_track",
    "sampled_track",
    "track_lookup",
    "track_time_series",
]

ERRI_LOW_ROUGHNESS = 2.119e-7
"""A_a of ORE/ERRI B176 lateral alignment, low irregularity, m rad."""
ERRI_HIGH_ROUGHNESS = 6.125e-7
"""A_a of ORE/ERRI B176 lateral alignment, high irregularity, m rad."""
ERRI_OMEGA_C = 0.8246
"""Omega_c of ORE/ERRI B176, rad/m."""
ERRI_OMEGA_R = 0.0206
"""Omega_r of ORE/ERRI B176, rad/m."""


def alignment_psd(
    omega: np.ndarray | float,
    roughness: float = ERRI_LOW_ROUGHNESS,
    omega_c: float = ERRI_OMEGA_C,
    omega_r: float = ERRI_OMEGA_R,
) -> np.ndarray:
    """One-sided ORE B176 lateral alignment PSD S_a(Omega), m^2/(rad/m), Omega in rad/m."""
    w2 = np.asarray(omega, dtype=float) ** 2
    return np.asarray(roughness * omega_c**2 / ((w2 + omega_r**2) * (w2 + omega_c**2)))


def band_variance(
    omega_min: float,
    omega_max: float,
    roughness: float = ERRI_LOW_ROUGHNESS,
    omega_c: float = ERRI_OMEGA_C,
    omega_r: float = ERRI_OMEGA_R,
) -> float:
    """Integral of S_a over [omega_min, omega_max], m^2, in closed form (partial fractions)."""
    k = roughness * omega_c**2 / (omega_c**2 - omega_r**2)

    def primitive(w: float) -> float:
        return k * (math.atan(w / omega_r) / omega_r - math.atan(w / omega_c) / omega_c)

    return primitive(omega_max) - primitive(omega_min)


@dataclass(frozen=True)
class TrackIrregularity:
    """Settings of the seeded lateral alignment input; a scenario option of the plant."""

    seed: int
    """Seed for numpy.random.default_rng: same seed, same track."""
    roughness: float = spec(ERRI_LOW_ROUGHNESS, "m rad", 0.0, low_open=True)
    """A_a, m rad: ORE B176 low irregularity by default (a typical mainline)."""
    omega_c: float = spec(ERRI_OMEGA_C, "rad/m", 0.0, low_open=True)
    """Omega_c, rad/m (ORE B176)."""
    omega_r: float = spec(ERRI_OMEGA_R, "rad/m", 0.0, low_open=True)
    """Omega_r, rad/m (ORE B176)."""
    min_wavelength: float = spec(1.0, "m", 0.0, low_open=True)
    """Shortest wavelength kept, m: shorter ones are filtered by the contact patch and carry
    almost no alignment power (S_a falls as Omega^-4)."""
    max_wavelength: float = spec(120.0, "m")
    """Longest wavelength kept, m: EN 13848 alignment bands stop at 70 m (D2) or 150-200 m
    (D3); a wheelset with no lateral suspension follows longer waves kinematically, so they
    add a slow common offset of y_w and y_t without changing y_w - y_t."""
    length: float = spec(2000.0, "m", 0.0, low_open=True)
    """Generated track length, m; the profile repeats after it (it is exactly periodic)."""
    spatial_step: float = spec(0.05, "m", 0.0, low_open=True)
    """Grid step of the stored profile, m (20 points per shortest wavelength: linear
    interpolation is then within 0.3 % of each component's amplitude)."""
    scale: float = spec(1.0, "", 0.0)
    """Multiplier on the amplitude (0 switches the input off while keeping the seed)."""

    def __post_init__(self) -> None:
        check_fields(self, "track.")
        if not (self.min_wavelength < self.max_wavelength <= self.length):
            raise ValueError(
                f"track.max_wavelength = {self.max_wavelength} m: must be in "
                f"(min_wavelength = {self.min_wavelength} m, length = {self.length} m]"
            )
        if self.spatial_step > self.min_wavelength / 8.0:
            raise ValueError(
                f"track.spatial_step = {self.spatial_step} m: must be <= min_wavelength / 8 "
                f"= {self.min_wavelength / 8.0} m"
            )
        if self.length / self.spatial_step > 2e7:
            raise ValueError(
                f"track.length = {self.length} m: more than 2e7 grid points at "
                f"spatial_step = {self.spatial_step} m"
            )

    @property
    def omega_band(self) -> tuple[float, float]:
        """(Omega_min, Omega_max) in rad/m."""
        return 2.0 * math.pi / self.max_wavelength, 2.0 * math.pi / self.min_wavelength


@dataclass(frozen=True)
class TrackProfile:
    """Lateral alignment y_t(s) and slope dy_t/ds on a uniform periodic grid s = k ds."""

    spatial_step: float
    position: np.ndarray
    """s grid, m (starts at 0, period = len(position) * spatial_step)."""
    lateral: np.ndarray
    """y_t, m (positive to the left, thesis Fig 3.2)."""
    slope: np.ndarray
    """dy_t/ds, m/m."""

    @property
    def length(self) -> float:
        """Period of the profile, m."""
        return len(self.lateral) * self.spatial_step

    def at(self, s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(y_t, dy_t/ds) at travelled distances s (m), linearly interpolated, periodic."""
        ss = np.asarray(s, dtype=float)
        xi = np.mod(ss, self.length) / self.spatial_step
        i0 = np.floor(xi).astype(np.int64) % len(self.lateral)
        i1 = (i0 + 1) % len(self.lateral)
        w = xi - np.floor(xi)
        y = (1.0 - w) * self.lateral[i0] + w * self.lateral[i1]
        dy = (1.0 - w) * self.slope[i0] + w * self.slope[i1]
        return y, dy


def generate_track(irregularity: TrackIrregularity) -> TrackProfile:
    """Build the profile of a TrackIrregularity (harmonic superposition via inverse FFT)."""
    n = round(irregularity.length / irregularity.spatial_step)
    n += n % 2
    ds = irregularity.length / n
    d_omega = 2.0 * math.pi / irregularity.length
    k = np.arange(n // 2 + 1)
    omega = k * d_omega
    w_min, w_max = irregularity.omega_band
    keep = (omega >= w_min) & (omega <= w_max) & (k > 0) & (k < n // 2)
    amplitude = np.zeros(len(k))
    amplitude[keep] = np.sqrt(
        2.0
        * alignment_psd(
            omega[keep], irregularity.roughness, irregularity.omega_c, irregularity.omega_r
        )
        * d_omega
    )
    rng = np.random.default_rng(irregularity.seed)
    phase = rng.uniform(0.0, 2.0 * math.pi, len(k))
    spectrum = irregularity.scale * amplitude * np.exp(1j * phase) * (n / 2.0)
    lateral = np.fft.irfft(spectrum, n)
    slope = np.fft.irfft(1j * omega * spectrum, n)
    return TrackProfile(ds, np.arange(n) * ds, lateral, slope)


@njit(cache=True)
def track_lookup(
    s: float, spatial_step: float, lateral: np.ndarray, slope: np.ndarray
) -> tuple[float, float]:
    """(y_t, dy_t/ds) at distance s from the arrays of a TrackProfile (for compiled kernels).

    Multiply the slope by the vehicle speed to get y_t' (thesis Fig 6.19).
    """
    n = lateral.shape[0]
    period = n * spatial_step
    xi = (s % period) / spatial_step
    i0 = math.floor(xi)
    w = xi - i0
    i0 = i0 % n
    i1 = (i0 + 1) % n
    return (
        (1.0 - w) * lateral[i0] + w * lateral[i1],
        (1.0 - w) * slope[i0] + w * slope[i1],
    )


def track_time_series(
    profile: TrackProfile, time: np.ndarray, speed: np.ndarray, start_position: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, y_t, y_t') along a speed history v(t): s by the trapezoidal rule, y_t' = dy_t/ds v.

    time (s) must be increasing; speed (m/s) has the same length (it may vary and stop).
    """
    t = np.asarray(time, dtype=float)
    v = np.asarray(speed, dtype=float)
    if t.ndim != 1 or t.shape != v.shape or len(t) < 1:
        raise ValueError(f"track_time_series: time {t.shape} and speed {v.shape} must match")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("track_time_series: time must be strictly increasing")
    if not np.all(np.isfinite(v)):
        raise ValueError("track_time_series: speed must be finite")
    s = start_position + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    y, dyds = profile.at(s)
    return s, y, dyds * v


def sampled_track(irregularity: TrackIrregularity, distance: float | None = None) -> SampledTrack:
    """The plant's track input (PlantConfig(track=...)) for a TrackIrregularity.

    The kernel interpolates the table at the vehicle position and holds its last value past
    the end, so the periodic profile is repeated to cover `distance` m (one period, i.e.
    irregularity.length, by default), plus one closing sample so the period joins smoothly.
    """
    profile = generate_track(irregularity)
    span = irregularity.length if distance is None else distance
    if not (math.isfinite(span) and span > 0.0):
        raise ValueError(f"sampled_track distance = {distance} m: must be finite and > 0")
    n = len(profile.lateral)
    count = math.ceil(span / profile.spatial_step) + 1
    if count > 2e7:
        raise ValueError(f"sampled_track distance = {distance} m: more than 2e7 samples")
    return SampledTrack(profile.spatial_step, profile.lateral[np.arange(count) % n])
