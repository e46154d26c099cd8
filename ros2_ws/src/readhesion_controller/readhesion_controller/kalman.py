"""Kalman estimator of the wheelset torsion from the measured wheel speed (thesis 5.2.2-5.2.3).

Small-signal model, eqs 4.25-4.26, states x = [d_omega_r, d_omega_l, d_theta_s]:

    A = [[-k1/I_r, 0, -k_s/I_r], [0, -k2/I_l, k_s/I_l], [1, -1, 0]],  B = [1/I_r, 0, 0]^T,
    C = [1, 0, 0]

where ``r`` is the motor-side (gearbox) wheel, ``l`` the free wheel and the torsional torque is
k_s * d_theta_s. The model is discretised with a zero-order hold at ``dt`` (1 ms in the thesis).

Noise convention (the thesis gives Q = 1e6, R = 1e-6 without saying how they enter): Q is the
variance [N^2 m^2] of a torque disturbance held over each step at the motor-side wheel, so the
discrete process covariance is ``Q_d = q * B_d B_d^T`` (MATLAB ``kalman(sys, Q, R)`` with G = B);
R is the variance [rad^2/s^2] of each speed sample. ``process_noise='identity'`` uses Q_d = q I.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from readhesion_common.axle import frequency_for_stiffness, stiffness_for_frequency
from readhesion_common.flat import check_fields, spec

from . import _validate as v
from .filters import LowPass

#: Thesis Tables 2.1 and 3.2: right wheel plus motor reflected through the n = 4 gearbox.
DEFAULT_INERTIA_RIGHT = 133.2
#: Thesis Table 3.2: the free (left) wheel.
DEFAULT_INERTIA_LEFT = 62.8


@dataclass(frozen=True)
class KalmanConfig:
    """Parameters of :class:`TorsionKalmanEstimator` (thesis 5.2.2-5.2.3).

    Give ``natural_frequency_hz`` or ``shaft_stiffness``; if both are given they must agree to
    0.1 %. ``trend_cutoff_hz = None`` applies the tuning rule f_hp = f_n / 10 (see
    :func:`readhesion_controller.tuning.trend_cutoff_hz`).
    """

    inertia_right: float = spec(DEFAULT_INERTIA_RIGHT, "kg m^2", 0.0, low_open=True)
    """Motor-side wheel plus reflected motor and gearbox [kg m^2] (thesis I_r = 133.2)."""
    inertia_left: float = spec(DEFAULT_INERTIA_LEFT, "kg m^2", 0.0, low_open=True)
    """Free wheel [kg m^2] (thesis I_l = 62.8)."""
    natural_frequency_hz: float | None = spec(60.0, "Hz", 1.0, 400.0)
    """First torsional frequency f_n [Hz]; 60 Hz is the thesis's main case."""
    shaft_stiffness: float | None = None
    """k_s [N m/rad]; derived from f_n when None."""
    k1: float = spec(2.0e3, "N m s/rad")
    """Slope dT/d(omega) at the motor-side wheel [N m s/rad], eq 4.29 (near the curve's peak)."""
    k2: float = spec(2.0e3, "N m s/rad")
    """Same for the free wheel [N m s/rad], eq 4.29."""
    q: float = spec(1.0e6, "N^2 m^2", 0.0, low_open=True)
    """Process noise variance [N^2 m^2] (thesis Q_kf)."""
    r: float = spec(1.0e-6, "rad^2/s^2", 0.0, low_open=True)
    """Measurement noise variance [rad^2/s^2] (thesis R_kf)."""
    dt: float = spec(1.0e-3, "s", 1e-5, 1e-2)
    """Sampling period [s] (thesis 1 ms)."""
    variant: Literal["stationary", "filterpy"] = "stationary"
    """'stationary': gain from the discrete Riccati equation; 'filterpy': time-varying filter."""
    process_noise: Literal["torque", "identity"] = "torque"
    """How q enters: through the torque input (Q_d = q B_d B_d^T) or as q I."""
    initial_covariance: float = spec(1.0, "", 0.0, low_open=True)
    """P_0 = initial_covariance * I for the filterpy variant (the states start at zero)."""
    trend_method: Literal["highpass2", "highpass1"] = "highpass2"
    """Operating-point removal: 'highpass2' subtracts a low-passed trend twice (s^2/(s+a)^2,
    which rejects a constant-acceleration ramp with no steady offset); 'highpass1' once
    (s/(s+a), leaves an offset of ramp_rate/a)."""
    trend_cutoff_hz: float | None = None
    """Corner of the operating-point high-pass [Hz]; None: f_n / 10."""
    update_on_fresh_only: bool = False
    """Measurement update only on samples flagged fresh (see TorsionKalmanEstimator.update).
    Off by default: in the closed loop (100 pulses/rev, 10 km/h) the thesis's every-sample
    update gave a lower no-slip magnitude (calibrated threshold 157 vs 247 N m)."""

    def __post_init__(self) -> None:
        check_fields(self, "kalman.")
        if self.natural_frequency_hz is None and self.shaft_stiffness is None:
            raise ValueError(
                "kalman.natural_frequency_hz = None: give it or kalman.shaft_stiffness"
            )
        if self.shaft_stiffness is not None:
            v.positive("kalman.shaft_stiffness", self.shaft_stiffness, "N m/rad")
            if self.natural_frequency_hz is not None:
                f = frequency_for_stiffness(
                    self.shaft_stiffness, self.inertia_left, self.inertia_right
                )
                if abs(f / self.natural_frequency_hz - 1.0) > 1e-3:
                    raise ValueError(
                        f"kalman.shaft_stiffness = {self.shaft_stiffness!r} N m/rad: gives "
                        f"f_n = {f:.3f} Hz, must match natural_frequency_hz = "
                        f"{self.natural_frequency_hz} Hz to 0.1 % (or set one of them to None)"
                    )
        v.finite("kalman.k1", self.k1, "N m s/rad")
        v.finite("kalman.k2", self.k2, "N m s/rad")
        v.one_of("kalman.variant", self.variant, ("stationary", "filterpy"))
        v.one_of("kalman.process_noise", self.process_noise, ("torque", "identity"))
        v.one_of("kalman.trend_method", self.trend_method, ("highpass2", "highpass1"))
        if self.trend_cutoff_hz is not None:
            v.in_range(
                "kalman.trend_cutoff_hz",
                self.trend_cutoff_hz,
                0.0,
                0.5 * self.f_n,
                "Hz",
                lo_open=True,
            )

    @property
    def stiffness(self) -> float:
        """Shaft stiffness k_s [N m/rad]."""
        if self.shaft_stiffness is not None:
            return float(self.shaft_stiffness)
        assert self.natural_frequency_hz is not None
        return stiffness_for_frequency(
            self.natural_frequency_hz, self.inertia_left, self.inertia_right
        )

    @property
    def f_n(self) -> float:
        """Undamped torsional frequency [Hz] (eq 3.98)."""
        if self.natural_frequency_hz is not None:
            return float(self.natural_frequency_hz)
        return frequency_for_stiffness(self.stiffness, self.inertia_left, self.inertia_right)

    @property
    def trend_cutoff(self) -> float:
        """Effective operating-point high-pass corner [Hz] (tuning rule f_n / 10 if unset)."""
        return self.trend_cutoff_hz if self.trend_cutoff_hz is not None else self.f_n / 10.0


@dataclass(frozen=True)
class SmallSignalModel:
    """Continuous (A, B, C) of eqs 4.25-4.26 and their zero-order-hold discretisation."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    Qd: np.ndarray
    R: float
    stiffness: float


def small_signal_model(cfg: KalmanConfig) -> SmallSignalModel:
    """Build eqs 4.25-4.26 and discretise them with a zero-order hold at cfg.dt."""
    Ir, Il, ks = cfg.inertia_right, cfg.inertia_left, cfg.stiffness
    A = np.array([[-cfg.k1 / Ir, 0.0, -ks / Ir], [0.0, -cfg.k2 / Il, ks / Il], [1.0, -1.0, 0.0]])
    B = np.array([[1.0 / Ir], [0.0], [0.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    M = np.zeros((4, 4))
    M[:3, :3] = A
    M[:3, 3:] = B
    E = scipy.linalg.expm(M * cfg.dt)
    Ad, Bd = E[:3, :3], E[:3, 3:]
    Qd = cfg.q * (Bd @ Bd.T) if cfg.process_noise == "torque" else cfg.q * np.eye(3)
    return SmallSignalModel(A, B, C, Ad, Bd, Qd, cfg.r, ks)


def stationary_gain(model: SmallSignalModel) -> tuple[np.ndarray, np.ndarray]:
    """Stationary gain K (3x1) and prior covariance P from the discrete Riccati equation.

    P = A P A^T - A P C^T (C P C^T + R)^-1 C P A^T + Q_d, K = P C^T (C P C^T + R)^-1, the limit of
    the time-varying filter's gain (thesis 5.2.3, "stationary Kalman filter").
    """
    P = scipy.linalg.solve_discrete_are(model.Ad.T, model.C.T, model.Qd, np.array([[model.R]]))
    P = 0.5 * (P + P.T)
    S = float((model.C @ P @ model.C.T)[0, 0]) + model.R
    K = P @ model.C.T / S
    return K, P


@functools.lru_cache(maxsize=32)
def _design(cfg: KalmanConfig) -> tuple[SmallSignalModel, np.ndarray, np.ndarray]:
    """small_signal_model and stationary_gain of a config, computed once per config (about
    15 ms, which a sweep would otherwise pay on every row); the arrays are read-only."""
    model = small_signal_model(cfg)
    gain, covariance = stationary_gain(model)
    for m in (model.A, model.B, model.C, model.Ad, model.Bd, model.Qd, gain, covariance):
        m.setflags(write=False)
    return model, gain, covariance


@dataclass(slots=True)
class TorsionEstimate:
    """One estimator output (fields mirror readhesion_msgs/TorsionEstimate). A slots
    dataclass, cheaper to build every step than a frozen one; treat as read-only."""

    d_omega_r: float
    """Small-signal motor-side wheel speed [rad/s]."""
    d_omega_l: float
    """Small-signal free wheel speed [rad/s]."""
    d_theta_s: float
    """Small-signal shaft twist [rad]."""
    torsional_torque: float
    """k_s * d_theta_s [N m]."""
    innovation: float
    """Measurement minus prediction [rad/s] (0 when the sample was rejected)."""
    small_signal_speed: float
    """Measured speed minus its operating point, the filter's input [rad/s]."""
    measurement_used: bool = True
    """False when the speed sample was not finite and only the prediction ran."""


class OperatingPointRemover:
    """Measured speed minus its slowly varying operating point.

    The trend is a first-order low-pass (bilinear, corner ``cutoff_hz``); 'highpass1' outputs
    x - LP(x), 'highpass2' repeats the operation on that result, giving s^2/(s + a)^2 whose
    steady response to a constant acceleration is zero. The first sample initialises the
    trend, so a run starting at speed does not produce a step.
    """

    def __init__(self, cutoff_hz: float, dt: float, order: int = 2) -> None:
        v.positive("cutoff_hz", cutoff_hz, "Hz")
        if order not in (1, 2):
            raise ValueError(f"order = {order!r}: must be 1 or 2")
        self._stages = [
            LowPass(cutoff_hz, dt, pole="complement"),
            LowPass(cutoff_hz, dt, initial=0.0, pole="complement"),
        ][:order]
        self._order = order
        self._started = False

    def update(self, x: float) -> float:
        """Return the small-signal part of ``x``."""
        if not self._started:
            self._stages[0].update(x)
            self._started = True
            return 0.0
        y = x
        for stage in self._stages:
            y = y - stage.update(y)
        return y

    def frequency_response(self, f_hz: np.ndarray, dt: float) -> np.ndarray:
        """Complex gain of the discrete high-pass at ``f_hz`` (for tests and docs)."""
        return (1 - self._stages[0].frequency_response(f_hz, dt)) ** self._order


class TorsionKalmanEstimator:
    """Estimates d_omega_r, d_omega_l, d_theta_s from the measured motor-side wheel speed.

    Thesis 5.2.3 (Fig 5.14): x_k|k-1 = A_d x + B_d dT_m; x_k = x_k|k-1 + K (y - C x_k|k-1). The
    stationary variant uses the Riccati gain; 'filterpy' runs filterpy.kalman.KalmanFilter with
    the same matrices. Non-finite speed samples are skipped (prediction only).
    """

    def __init__(self, cfg: KalmanConfig) -> None:
        self.cfg = cfg
        self.model, self.gain, self.prior_covariance = _design(cfg)
        self._trend = OperatingPointRemover(
            cfg.trend_cutoff, cfg.dt, 2 if cfg.trend_method == "highpass2" else 1
        )
        self._kf = None
        if cfg.variant == "filterpy":
            from filterpy.kalman import KalmanFilter

            kf = KalmanFilter(dim_x=3, dim_z=1, dim_u=1)
            kf.F = self.model.Ad.copy()
            kf.B = self.model.Bd.copy()
            kf.H = self.model.C.copy()
            kf.Q = self.model.Qd.copy()
            kf.R = np.array([[cfg.r]])
            kf.P = cfg.initial_covariance * np.eye(3)
            kf.x = np.zeros((3, 1))
            self._kf = kf
        # The stationary filter's 3-state step in plain floats: numpy's per-call overhead on
        # 3x3 arrays is several times the arithmetic (18 -> 6 us a step measured).
        self._ad = tuple(float(v) for v in self.model.Ad.ravel())
        self._bd = tuple(float(v) for v in self.model.Bd[:, 0])
        self._k = tuple(float(v) for v in self.gain[:, 0])
        self._xs = (0.0, 0.0, 0.0)
        self._stiffness = self.model.stiffness
        self._fresh_only = cfg.update_on_fresh_only

    @property
    def current_gain(self) -> np.ndarray:
        """The gain used at the last update (3x1); the stationary gain for that variant."""
        if self._kf is not None:
            return np.asarray(self._kf.K, dtype=float).reshape(3, 1)
        return self.gain

    def update(
        self, measured_wheel_speed: float, torque_variation: float = 0.0, fresh: bool = True
    ) -> TorsionEstimate:
        """One step: measured motor-side wheel speed [rad/s], optional dT_m [N m].

        ``fresh = False`` marks a sample that repeats an older measurement (a pulse-timed
        encoder speed is only renewed at each edge, ~88 times a second at 10 km/h with 100
        pulses/rev): the filter then only predicts, instead of reading the held value's
        staircase error as torsion. With ``cfg.update_on_fresh_only = False`` every finite
        sample is used (the thesis's fixed 1 ms update).
        """
        u = float(torque_variation) if math.isfinite(torque_variation) else 0.0
        ok = math.isfinite(measured_wheel_speed)
        if ok and not fresh and self._fresh_only:
            self._trend.update(float(measured_wheel_speed))
            return self._predict_only(u)
        y = self._trend.update(float(measured_wheel_speed)) if ok else float("nan")
        innovation = 0.0
        if self._kf is not None:
            self._kf.predict(u=np.array([[u]]))
            if ok:
                self._kf.update(np.array([[y]]))
                innovation = float(np.asarray(self._kf.y).ravel()[0])
            self._x = np.asarray(self._kf.x, dtype=float).ravel().copy()
            return self._output(innovation, float(y) if ok else 0.0, ok)
        p0, p1, p2 = self._prior(u)
        if ok:
            innovation = y - p0
            k0, k1, k2 = self._k
            self._xs = (p0 + k0 * innovation, p1 + k1 * innovation, p2 + k2 * innovation)
        else:
            self._xs = (p0, p1, p2)
        return self._output(innovation, float(y) if ok else 0.0, ok)

    def _prior(self, u: float) -> tuple[float, float, float]:
        """x_k|k-1 = A_d x + B_d dT_m of the stationary filter (thesis 5.2.3, Fig 5.14)."""
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._ad
        b0, b1, b2 = self._bd
        x0, x1, x2 = self._xs
        return (
            a00 * x0 + a01 * x1 + a02 * x2 + b0 * u,
            a10 * x0 + a11 * x1 + a12 * x2 + b1 * u,
            a20 * x0 + a21 * x1 + a22 * x2 + b2 * u,
        )

    @property
    def _x(self) -> np.ndarray:
        return np.array(self._xs)

    @_x.setter
    def _x(self, value: np.ndarray) -> None:
        self._xs = tuple(float(v) for v in np.asarray(value).ravel())  # type: ignore[assignment]

    def _predict_only(self, u: float) -> TorsionEstimate:
        if self._kf is not None:
            self._kf.predict(u=np.array([[u]]))
            self._x = np.asarray(self._kf.x, dtype=float).ravel().copy()
        else:
            self._xs = self._prior(u)
        return self._output(0.0, 0.0, False)

    def _output(self, innovation: float, y: float, used: bool) -> TorsionEstimate:
        x0, x1, x2 = self._xs
        if not math.isfinite(x0 + x1 + x2):
            self._xs = x0, x1, x2 = (0.0, 0.0, 0.0)
        return TorsionEstimate(x0, x1, x2, self._stiffness * x2, float(innovation), y, used)
