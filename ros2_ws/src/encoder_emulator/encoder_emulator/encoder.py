"""Toothed-wheel position encoder emulator (thesis section 5.3, Fig 5.42).

The plant gives the wheel (axle) angle and speed at both ends of each 1 ms step. The encoder
angle over the step is reconstructed by cubic Hermite interpolation (exact for motion with
constant jerk), every edge of the toothed wheel crossed inside the step is located by a
safeguarded Newton solve and its time is quantised to the counter clock, as a timer-capture
unit would latch it.

Edge lattice. The wheel has ``n`` teeth, pitch ``p = 2 pi / n`` (encoder-shaft angle). Tooth k
covers [k p, k p + p/2) (50 % duty, channel A); channel B of a quadrature sensor is offset by
p/4. The counting modes are:

=============  ===============  =========================================================
quadrature     count_both_edges  counts
=============  ===============  =========================================================
False          False             A rising edges, +1 each (x1); count = floor(phi / p)
False          True              A rising and falling edges, +1 each (x2, spacing p/2)
True           False             A rising forward / A falling backward at the same place,
                                 signed (x1 decoder), count = floor(phi / p)
True           True              every edge of A and B, signed (x4 decoder, spacing p/4)
=============  ===============  =========================================================

A single-channel sensor cannot see direction: it counts every low-to-high transition
(or every transition with both edges) as +1 whichever way the wheel turns, so its count is
the distance travelled in counts, and on a reversal it keeps counting up (a rising edge
seen while turning backwards happens at the tooth's trailing flank, half a pitch away from
the forward one). Its ``edge_directions`` are all +1. A quadrature decoder counts signed and
its count is always the lattice index of the current angle (exactly floor(phi / spacing)
without pitch errors), whatever the motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from readhesion_common.flat import check_fields, spec

_EMPTY_F = np.zeros(0, dtype=np.float64)
_EMPTY_F.setflags(write=False)
_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_I.setflags(write=False)

Mounting = Literal["axle", "motor"]
_VECTOR_MIN_EDGES = 12
_NEAR_LINEAR = 0.02
"""A step whose encoder speed varies by at most 2 % is inverted by the inverse cubic Hermite
(error < 2e-5 of the step) plus one Newton step (error < 1e-11); others by safeguarded
Newton-bisection."""


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value}: must be finite")


@dataclass(frozen=True)
class EncoderConfig:
    """Toothed-wheel encoder parameters (thesis section 5.3; defaults from section 5.3.1).

    Angles of pitch errors are encoder-shaft angles (on the motor shaft when mounted there).
    """

    pulses_per_rev: int = spec(100, "", 1, 100_000)
    """Teeth per revolution n_ps; thesis uses 100 (60 and 200 compared in Fig 5.45)."""
    mounting: Mounting = "axle"
    """'axle': the toothed wheel turns with the wheel (thesis); 'motor': on the motor shaft."""
    gear_ratio: float = spec(4.0, "", 0.0, 1000.0, low_open=True)
    """Motor/axle speed ratio, used only with mounting='motor'. 4 from Tables 2.1 and 3.2
    (133.2 = 62.8 + n^2 4.4, see PHYSICS_AND_PARAMETERS.md)."""
    quadrature: bool = False
    """Two channels 90 deg apart: signed count and direction."""
    count_both_edges: bool = False
    """Count falling edges too (Fig 5.42, low-speed doubling); with quadrature this is x4."""
    counter_clock_s: float = spec(1e-5, "s", 1e-9, 1e-3)
    """Edge-capture clock period T_c; thesis 0.01 ms (eq 4.33, Fig 5.41)."""
    missing_pulse_probability: float = spec(0.0, "", 0.0, 1.0, high_open=True)
    """Probability that a counted edge is lost (independent per edge; the count then lags)."""
    pitch_error_rms_rad: float = spec(0.0, "rad", 0.0)
    """RMS of a random per-tooth angular displacement (rigid tooth: both flanks move
    together), drawn once from ``seed``, mean removed. Must be <= spacing/10 so the edges keep
    their order. Ignored when ``pitch_error_profile_rad`` is given."""
    pitch_error_profile_rad: tuple[float, ...] = ()
    """Explicit per-tooth displacement [rad], length pulses_per_rev (empty = none)."""
    jitter_rms_s: float = spec(0.0, "s", 0.0, 1e-4)
    """RMS of Gaussian timing jitter added to each edge before quantisation (<= 100 us; a
    jittered edge is clamped into its own step and kept in time order)."""
    seed: int = spec(0, "", 0)
    """Seed for the fault random streams (each fault has its own spawned stream)."""

    def __post_init__(self) -> None:
        check_fields(self, "encoder.")
        n = self.pulses_per_rev
        if self.mounting not in ("axle", "motor"):
            raise ValueError(f"encoder.mounting = {self.mounting!r}: must be 'axle' or 'motor'")
        for name in ("quadrature", "count_both_edges"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"encoder.{name} = {getattr(self, name)!r}: must be a bool")
        sl = self.lattice_spacing_rad
        er = self.pitch_error_rms_rad
        if not (math.isfinite(er) and 0.0 <= er <= sl / 10.0):
            raise ValueError(
                f"encoder.pitch_error_rms_rad = {er!r} rad: must be in [0, {sl / 10.0:.6g}]"
                " (spacing/10)"
            )
        prof = self.pitch_error_profile_rad
        if len(prof) not in (0, n):
            raise ValueError(
                f"encoder.pitch_error_profile_rad has {len(prof)} values: must be 0 or {n}"
            )
        if any(not math.isfinite(e) for e in prof):
            raise ValueError("encoder.pitch_error_profile_rad contains a non-finite value")

    @property
    def shaft_ratio(self) -> float:
        """Encoder-shaft angle per wheel angle (gear_ratio on the motor, 1 on the axle)."""
        return self.gear_ratio if self.mounting == "motor" else 1.0

    @property
    def lattice_per_pitch(self) -> int:
        """Physical edge positions tracked per tooth pitch (1, 2 or 4)."""
        if self.quadrature:
            return 4 if self.count_both_edges else 1
        return 2

    @property
    def lattice_spacing_rad(self) -> float:
        """Encoder-shaft angle between tracked edge positions."""
        return 2.0 * math.pi / (self.pulses_per_rev * self.lattice_per_pitch)

    @property
    def counts_per_rev(self) -> int:
        """Counts per encoder-shaft revolution (n, 2n or 4n)."""
        m = 4 if self.quadrature else 2
        return self.pulses_per_rev * (m if self.count_both_edges else 1)

    @property
    def count_angle_rad(self) -> float:
        """Encoder-shaft angle per count, 2 pi / counts_per_rev."""
        return 2.0 * math.pi / self.counts_per_rev

    @property
    def wheel_angle_per_count_rad(self) -> float:
        """Wheel (axle) angle per count: the speed calculator's 2 pi / n_ps of eq 4.32."""
        return self.count_angle_rad / self.shaft_ratio

    def tooth_profile(self) -> np.ndarray:
        """Per-tooth angular displacement [rad] used by the emulator (zeros if no error)."""
        n = self.pulses_per_rev
        if self.pitch_error_profile_rad:
            prof = np.asarray(self.pitch_error_profile_rad, dtype=np.float64)
        elif self.pitch_error_rms_rad > 0.0:
            rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(3)[0])
            prof = rng.normal(0.0, self.pitch_error_rms_rad, n)
            prof -= prof.mean()
        else:
            return np.zeros(n)
        sl = self.lattice_spacing_rad
        gaps = sl + np.roll(prof, -1) - prof
        if n > 1 and gaps.min() <= 0.05 * sl:
            raise ValueError(
                f"encoder pitch error profile: adjacent teeth differ by up to "
                f"{float(sl - gaps.min()):.4g} rad: must be < {0.95 * sl:.4g} rad"
            )
        return prof


@dataclass(slots=True)
class EncoderStep:
    """Encoder output for one plant step ending at ``t``.

    ``count`` is the cumulative signed count after the step; ``edge_times`` are the absolute
    times [s] of the edges counted in this step, quantised to the counter clock
    (``edge_ticks`` * counter_clock_s); ``edge_directions`` are +1/-1 per edge (all +1 for a
    single-channel sensor). ``true_omega_wheel`` is the plant's axle speed at ``t`` (truth,
    for the ideal speed sensor only). Not frozen only because that is cheaper to build every
    step: treat as read-only.
    """

    t: float
    count: int
    new_edges: int
    edge_times: np.ndarray
    edge_directions: np.ndarray
    edge_ticks: np.ndarray
    true_omega_wheel: float = 0.0


@dataclass
class _FaultStreams:
    miss: np.random.Generator
    jitter: np.random.Generator


class ToothedWheelEncoder:
    """Emulates the pulse train of a toothed wheel between 1 ms plant samples (section 5.3).

    The count starts at the lattice index of the first angle it sees (the counter is zeroed
    at encoder angle 0), so with no faults and forward motion ``count == floor(phi /
    count_angle)``. Works for any axle: for an unpowered trailer axle feed
    theta = x_vehicle / r_wheel and omega = v_vehicle / r_wheel.
    """

    def __init__(self, config: EncoderConfig | None = None) -> None:
        self.config = config if config is not None else EncoderConfig()
        c = self.config
        self._g = c.shaft_ratio
        self._sl = c.lattice_spacing_rad
        self._m = c.lattice_per_pitch
        self._n = c.pulses_per_rev
        self._tc = c.counter_clock_s
        self._signed = c.quadrature
        self._parity = (not c.quadrature) and (not c.count_both_edges)
        prof = c.tooth_profile()
        self._has_err = bool(np.any(prof != 0.0))
        self._prof = [float(e) for e in prof]
        self._prof_arr = prof
        self._emax = float(np.max(np.abs(prof))) if self._has_err else 0.0
        ss = np.random.SeedSequence(c.seed).spawn(3)
        self._rng = _FaultStreams(np.random.default_rng(ss[1]), np.random.default_rng(ss[2]))
        self._pmiss = c.missing_pulse_probability
        self._jit = c.jitter_rms_s
        self._started = False
        self._region = 0
        self._count = 0
        self._last_phi = 0.0
        self._last_tick = -(2**62)
        self._times: list[float] = []
        self._dirs: list[int] = []

    @property
    def count(self) -> int:
        """Current cumulative count."""
        return self._count

    def _x(self, j: int) -> float:
        """Encoder angle of lattice position j, with the tooth's displacement."""
        if not self._has_err:
            return j * self._sl
        return j * self._sl + self._prof[(j // self._m) % self._n]

    def _locate(self, phi: float) -> int:
        """Lattice index j with x_j <= phi < x_{j+1}."""
        j = math.floor(phi / self._sl)
        if self._has_err:
            while self._x(j + 1) <= phi:
                j += 1
            while self._x(j) > phi:
                j -= 1
        return j

    def _segment(
        self,
        coef: tuple[float, float, float, float],
        sa: float,
        sb: float,
        pa: float,
        pb: float,
        t0: float,
        h: float,
    ) -> None:
        """Edges counted on a monotone piece s in [sa, sb] of the Hermite cubic; applies the
        counting rule of the mode, then the missing-pulse fault, then solves their times."""
        r0 = self._region
        r1 = self._locate(pb)
        if r1 == r0:
            return
        self._region = r1
        forward = r1 > r0
        js: range | list[int]
        if self._parity:
            if forward:
                js = range(r0 + 1 + ((r0 + 1) & 1), r1 + 1, 2)
            else:
                js = range(r0 if r0 & 1 else r0 - 1, r1, -2)
        else:
            js = range(r0 + 1, r1 + 1) if forward else range(r0, r1, -1)
        if self._pmiss > 0.0 and len(js):
            u = self._rng.miss.random(len(js)).tolist()
            js = [jj for jj, uu in zip(js, u, strict=True) if uu >= self._pmiss]
        k = len(js)
        if k == 0:
            return
        d = -1 if (self._signed and not forward) else 1
        self._count += d * k
        self._dirs.extend([d] * k)
        dp = pb - pa
        times = self._times
        if h == 0.0 or dp == 0.0:
            times.extend([t0 + sa * h] * k)
            return
        a3, a2, a1, a0 = coef
        span = sb - sa
        sl = self._sl
        lin = a3 == 0.0 and a2 == 0.0
        near = not lin and 2.0 * abs(a2) + 3.0 * abs(a3) <= _NEAR_LINEAR * abs(a1)
        if near:
            m0 = dp / a1
            m1 = dp / ((3.0 * a3 + 2.0 * a2) + a1)
            c3, c2 = m0 + m1 - 2.0, 3.0 - 2.0 * m0 - m1
        if k >= _VECTOR_MIN_EDGES and (lin or near):
            if isinstance(js, range):
                ja = np.arange(js.start, js.stop, js.step, dtype=np.int64)
            else:
                ja = np.asarray(js, dtype=np.int64)
            xa = ja * sl
            if self._has_err:
                xa += self._prof_arr[(ja // self._m) % self._n]
            ua = (xa - pa) / dp
            if near:
                sv = ((c3 * ua + c2) * ua + m0) * ua
                fa = ((a3 * sv + a2) * sv + a1) * sv + a0 - xa
                sv -= fa / ((3.0 * a3 * sv + 2.0 * a2) * sv + a1)
            else:
                sv = sa + span * ua
            times.extend((t0 + sv * h).tolist())
            return
        has_err = self._has_err
        prof = self._prof
        m, n = self._m, self._n
        for j in js:
            x = j * sl + prof[(j // m) % n] if has_err else j * sl
            u = (x - pa) / dp
            if lin:
                s = sa + span * u
            elif near:
                s = ((c3 * u + c2) * u + m0) * u
                f = ((a3 * s + a2) * s + a1) * s + a0 - x
                s -= f / ((3.0 * a3 * s + 2.0 * a2) * s + a1)
            else:
                s = self._solve_one(a3, a2, a1, a0, sa, sb, x, sa + span * u, forward)
            times.append(t0 + s * h)

    @staticmethod
    def _solve_one(
        a3: float,
        a2: float,
        a1: float,
        a0: float,
        sa: float,
        sb: float,
        x: float,
        s: float,
        forward: bool,
    ) -> float:
        """Root of the monotone cubic = x in [sa, sb]: Newton kept inside a shrinking bracket
        (bisection when Newton leaves it); stops at |ds| < 1e-8 (1e-11 s on a 1 ms step)."""
        lo, hi = sa, sb
        s = min(max(s, lo), hi)
        for _ in range(60):
            f = ((a3 * s + a2) * s + a1) * s + a0 - x
            if f == 0.0:
                return s
            if (f < 0.0) == forward:
                lo = s
            else:
                hi = s
            df = (3.0 * a3 * s + 2.0 * a2) * s + a1
            sn = s - f / df if df != 0.0 else 0.5 * (lo + hi)
            if not lo <= sn <= hi:
                sn = 0.5 * (lo + hi)
            if abs(sn - s) < 1e-8:
                return sn
            s = sn
        return s

    def step(
        self, t0: float, theta0: float, omega0: float, t1: float, theta1: float, omega1: float
    ) -> EncoderStep:
        """Advance over one plant step [t0, t1] given the axle angle [rad] and speed [rad/s]
        at both ends; returns the cumulative count and the edges of this step (section 5.3,
        cubic Hermite interpolation between samples, capture on the counter clock)."""
        if not math.isfinite(t0 + theta0 + omega0 + t1 + theta1 + omega1):
            names = ("t0", "theta0", "omega0", "t1", "theta1", "omega1")
            for name, v in zip(names, (t0, theta0, omega0, t1, theta1, omega1), strict=True):
                _check_finite(f"step: {name}", v)
        h = t1 - t0
        if h <= 0.0:
            raise ValueError(f"step: t1 - t0 = {h!r} s: must be > 0")
        g = self._g
        if g == 1.0:
            phi0, phi1 = theta0, theta1
        else:
            phi0, phi1 = theta0 * g, theta1 * g
        self._times = []
        self._dirs = []
        if not self._started:
            self._started = True
            self._region = self._locate(phi0)
            self._count = self._region // 2 if self._parity else self._region
        elif phi0 != self._last_phi:
            self._segment((0.0, 0.0, 0.0, phi0), 0.0, 0.0, self._last_phi, phi0, t0, 0.0)
        d0 = omega0 * g * h
        d1 = omega1 * g * h
        dp = phi1 - phi0
        a3 = d0 + d1 - 2.0 * dp
        a2 = 3.0 * dp - 2.0 * d0 - d1
        coef = (a3, a2, d0, phi0)
        crit: list[float] = []
        if a3 != 0.0:
            disc = a2 * a2 - 3.0 * a3 * d0
            if disc > 0.0:
                sq = math.sqrt(disc)
                r1, r2 = (-a2 - sq) / (3.0 * a3), (-a2 + sq) / (3.0 * a3)
                in1, in2 = 0.0 < r1 < 1.0, 0.0 < r2 < 1.0
                if in1 and in2:
                    crit = [r1, r2] if r1 <= r2 else [r2, r1]
                elif in1:
                    crit = [r1]
                elif in2:
                    crit = [r2]
        elif a2 != 0.0:
            r = -d0 / (2.0 * a2)
            if 0.0 < r < 1.0:
                crit = [r]
        if not crit:
            # most steps cross no edge: without pitch errors the region is floor(phi / spacing)
            if self._has_err or math.floor(phi1 / self._sl) != self._region:
                self._segment(coef, 0.0, 1.0, phi0, phi1, t0, h)
        else:
            sa, pa = 0.0, phi0
            for sc in crit:
                pc = ((a3 * sc + a2) * sc + d0) * sc + phi0
                self._segment(coef, sa, sc, pa, pc, t0, h)
                sa, pa = sc, pc
            self._segment(coef, sa, 1.0, pa, phi1, t0, h)
        self._last_phi = phi1
        k = len(self._times)
        if k == 0:
            return EncoderStep(t1, self._count, 0, _EMPTY_F, _EMPTY_I, _EMPTY_I, omega1)
        tc = self._tc
        times = self._times
        if self._jit > 0.0:
            nz = self._rng.jitter.normal(0.0, self._jit, k).tolist()
            times = [min(max(te + e, t0), t1) for te, e in zip(times, nz, strict=True)]
        last = self._last_tick
        if k < _VECTOR_MIN_EDGES:
            ticks = []
            for te in times:
                tk = math.floor(te / tc)
                if tk < last:
                    tk = last
                ticks.append(tk)
                last = tk
            tick_arr = np.array(ticks, dtype=np.int64)
        else:
            tick_arr = np.floor(np.array(times) / tc).astype(np.int64)
            tick_arr[0] = max(int(tick_arr[0]), last)
            tick_arr = np.maximum.accumulate(tick_arr)
            last = int(tick_arr[-1])
        self._last_tick = last
        return EncoderStep(
            t1,
            self._count,
            k,
            tick_arr * tc,
            np.array(self._dirs, dtype=np.int64),
            tick_arr,
            omega1,
        )


__all__ = ["EncoderConfig", "EncoderStep", "Mounting", "ToothedWheelEncoder"]
