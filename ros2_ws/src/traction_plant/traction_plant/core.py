"""Compiled (numba) core of the traction plant: one 1 ms control step in one call.

Everything that runs inside the inner integration lives in this one module so numba's
on-disk cache (cache=True) is invalidated whenever this file changes. The only compiled
functions called from another module are the comprehensive-model kinematics of
comprehensive.py; `_drop_stale_cache()` below removes this module's cache when that file is
newer, because numba does not track such dependencies.

Integration method (docs/traction_plant.md has the numbers):

* The drive controller (FOC + PI current control) is sampled twice per carrier period, at
  the carrier peak and valley (regular, symmetric double-update PWM). The voltage demand is
  held for the half period that follows.
* With a held demand and a linear carrier ramp the three comparator crossing instants of the
  half period are known in closed form, so the switched inverter splits the half period at
  those instants into at most four intervals of constant leg states. The averaged inverter
  applies the held demand itself over the whole half period.
* Each constant-voltage interval is integrated with classical fixed-step RK4 on the full
  state (motor currents and rotor flux, torsional state, vehicle, lateral state), with steps
  no longer than max_step (50 us by default), also limited by the stiffness of the contact
  (the creep-force slope acts as a damper dF/dv ~ 1/v) and by the fastest torsional mode.

State vector x: [i_alpha, i_beta, psi_alpha2, psi_beta2, torsional x (n), v, s_vehicle,
y_w, y_w', psi_w, psi_w'].
"""

from __future__ import annotations

import contextlib
import glob
import math
import os

import numpy as np
from numba import njit

# --------------------------------------------------------------------------------------------
# numba cache hygiene: comprehensive.py supplies compiled functions called from here and laws.py
# the contact-law ids compiled in as constants.


def _drop_stale_cache() -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    deps = [os.path.join(here, "comprehensive.py"), os.path.join(here, "laws.py")]
    cache_files = glob.glob(os.path.join(here, "__pycache__", "core.*.nb[ic]"))
    if not cache_files:
        return
    newest_dep = max((os.path.getmtime(d) for d in deps if os.path.exists(d)), default=0.0)
    if newest_dep > min(os.path.getmtime(f) for f in cache_files):
        for f in cache_files:
            with contextlib.suppress(OSError):
                os.remove(f)


_drop_stale_cache()

from .comprehensive import comprehensive_contact, lateral_yaw_accelerations  # noqa: E402
from .laws import kernel_id  # noqa: E402

# --------------------------------------------------------------------------------------------
# Parameter vector layout (float64). Filled by plant.pack_parameters().

P_R1 = 0
P_R2 = 1
P_LM = 2
P_LS = 3
P_LR = 4
P_NP = 5
P_LSIG = 6
P_RT = 7
P_AC = 8
P_BC = 9
P_T2 = 10
P_FLUX_REF = 11
P_FLUX_T = 12
P_KP = 13
P_KI = 14
P_IMAX = 15
P_TLIM = 16
P_PSI_MIN = 17
P_ANGLE_SRC = 18
P_ENC_PPR = 19
P_GEAR = 20
P_DECOUPLE = 21
P_ADVANCE = 22
P_INV_MODEL = 23
P_VDC = 24
P_VMAX = 25
P_NHALF = 26
P_DT = 27
P_HMAX = 28
P_CFACT = 29
P_MASS = 30
P_RES_GRADE = 31
P_RES_A = 32
P_RES_B = 33
P_RES_C = 34
P_NL = 35
P_NR = 36
P_VFLOOR = 37
P_NMECH = 38
P_IL = 39
P_IR = 40
P_R0 = 41
P_KFLAG = 42
P_TRACE = 43
P_INV_LSIG = 44
P_INV_T2 = 45
P_INV_MASS = 46
P_RES_ON = 47
P_KIN0 = 48
N_KIN = 16
P_OSS = P_KIN0 + N_KIN
"""Offsets in the kernel's parameter buffer q = [p, ss row-major, law_l, law_r, track]."""
P_OLL = P_OSS + 1
P_OLR = P_OSS + 2
P_OTR = P_OSS + 3
P_SIZE = P_OSS + 4

INV_SWITCHED = 0
INV_AVERAGED = 1
ANGLE_TRUE = 0
ANGLE_ENCODER = 1
KIN_LONGITUDINAL = 0
KIN_COMPREHENSIVE = 1

# Controller state vector (float64, persistent between steps).
C_STEP = 0
C_XI_D = 1
C_XI_Q = 2
C_PSI_HAT = 3
C_TH_SLIP = 4
C_VD = 5
C_VQ = 6
C_ID_REF = 7
C_IQ_REF = 8
C_WS = 9
C_TH_USED = 10
C_PSI_REF = 11
C_T_REF = 12
C_VA = 13
C_VB = 14
C_NTRACE = 15
C_SIZE = 16

# Auxiliary quantities written by every right-hand-side evaluation.
A_TE = 0
A_TS = 1
A_THL = 2
A_THR = 3
A_WL = 4
A_WR = 5
A_LAMXL = 6
A_LAMXR = 7
A_LAMY = 8
A_FXL = 9
A_FXR = 10
A_FYL = 11
A_FYR = 12
A_RL = 13
A_RR = 14
A_YT = 15
A_VDEN = 16
AUX_SIZE = 17

# Contact-law vector layout.
L_TYPE = 0
L_SLOPE = 1
L_PEAK_MU = 2
L_PEAK_LAM = 3
L_P0 = 4
# Evaluation paths of the kernel, ids from the law registry (laws.KERNELS).
LAW_NONE = kernel_id("none")
LAW_PARAMETRIC = kernel_id("parametric")
LAW_POLACH = kernel_id("polach")
LAW_TABLE = kernel_id("table")

# Output vector: the numeric PlantSample fields in this order.
OUT_FIELDS: tuple[str, ...] = (
    "t",
    "omega_left",
    "omega_right",
    "theta_left",
    "theta_right",
    "shaft_twist",
    "shaft_torque",
    "vehicle_speed",
    "vehicle_position",
    "creepage_left",
    "creepage_right",
    "creep_force_left",
    "creep_force_right",
    "normal_load_left",
    "normal_load_right",
    "adhesion_max_left",
    "adhesion_max_right",
    "creepage_at_peak_left",
    "creepage_at_peak_right",
    "lateral_displacement",
    "lateral_velocity",
    "yaw_angle",
    "yaw_rate",
    "track_irregularity",
    "rolling_radius_left",
    "rolling_radius_right",
    "lateral_creepage",
    "lateral_force_left",
    "lateral_force_right",
    "torque_electromagnetic",
    "torque_reference",
    "torque_gear",
    "rotor_speed",
    "rotor_angle_used",
    "i_d",
    "i_q",
    "i_d_ref",
    "i_q_ref",
    "i_alpha",
    "i_beta",
    "rotor_flux",
    "rotor_flux_ref",
    "dc_link_voltage",
    "v_d",
    "v_q",
    "slip_frequency",
)
N_OUT = len(OUT_FIELDS)
TRACE_COLS = 6
"""Trace rows: [t, T_e, i_alpha, i_beta, v_alpha, v_beta] after every RK4 step."""

_TWO_PI = 2.0 * math.pi
_SQ23 = math.sqrt(2.0 / 3.0)
_SQ32 = math.sqrt(3.0) / 2.0
_INV_SQ2 = 1.0 / math.sqrt(2.0)
_TINY = 1e-12
_MAX_SUBSTEPS = 20000


# --------------------------------------------------------------------------------------------
# Contact laws. A law is a float vector (L_* layout); the kernel keeps both laws in its one
# parameter buffer q, so the compiled functions take (buffer, offset of the law).


@njit(cache=True, inline="always")
def _parametric_mu(
    mu_p: float, lam_p: float, mu_end: float, lam_w: float, hold: float, lam: float
) -> float:
    if lam <= lam_p:
        x = lam / lam_p
        return mu_p * 2.0 * x / (1.0 + x * x)
    lam_c = min(lam, hold)
    z = (lam_c - lam_p) / lam_w
    return mu_end + (mu_p - mu_end) * math.exp(-z * z)


@njit(cache=True, inline="always")
def _polach_mu(
    mu0: float, a: float, b: float, ka: float, ks: float, kc: float, lam: float, speed: float
) -> float:
    w = lam * speed
    mu_f = mu0 * ((1.0 - a) * math.exp(-b * w) + a)
    eps = kc * lam / mu_f
    e_a = ka * eps
    return 2.0 * mu_f / math.pi * (e_a / (1.0 + e_a * e_a) + math.atan(ks * eps))


@njit(cache=True)
def _table_mu(q: np.ndarray, o: int, lam: float) -> float:
    n = int(q[o + L_P0])
    o_l = o + L_P0 + 1
    o_m = o_l + n
    if lam >= q[o_l + n - 1]:
        return q[o_m + n - 1]
    if lam <= q[o_l]:
        if q[o_l] <= 0.0:
            return q[o_m]
        return q[o_m] * lam / q[o_l]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if q[o_l + mid] <= lam:
            lo = mid
        else:
            hi = mid
    x0 = q[o_l + lo]
    x1 = q[o_l + hi]
    y0 = q[o_m + lo]
    y1 = q[o_m + hi]
    return y0 + (y1 - y0) * (lam - x0) / (x1 - x0)


@njit(cache=True, inline="always")
def _mu_at(q: np.ndarray, o: int, lam: float, speed: float) -> float:
    """mu of the law packed at q[o:] (the one evaluation path of every law type)."""
    t = int(q[o + L_TYPE])
    if t == LAW_PARAMETRIC:
        return _parametric_mu(
            q[o + L_P0], q[o + L_P0 + 1], q[o + L_P0 + 2], q[o + L_P0 + 3], q[o + L_P0 + 4], lam
        )
    if t == LAW_POLACH:
        return _polach_mu(
            q[o + L_P0],
            q[o + L_P0 + 1],
            q[o + L_P0 + 2],
            q[o + L_P0 + 3],
            q[o + L_P0 + 4],
            q[o + L_P0 + 5],
            lam,
            speed,
        )
    if t == LAW_TABLE:
        return _table_mu(q, o, lam)
    return 0.0


@njit(cache=True, inline="always")
def _mu_scalar(
    t: float,
    c0: float,
    c1: float,
    c2: float,
    c3: float,
    c4: float,
    c5: float,
    lam: float,
    speed: float,
) -> float:
    """mu of a parametric or Polach law from its parameter slots (0 for other types)."""
    if t == LAW_PARAMETRIC:
        return _parametric_mu(c0, c1, c2, c3, c4, lam)
    if t == LAW_POLACH:
        return _polach_mu(c0, c1, c2, c3, c4, c5, lam, speed)
    return 0.0


@njit(cache=True)
def mu_eval(law: np.ndarray, lam: float, speed: float) -> float:
    """Creep-force coefficient mu(lambda) >= 0 for a combined creepage lambda >= 0.

    speed is the (regularised) vehicle speed in m/s, used by Polach's slip-velocity term.
    """
    return _mu_at(law, 0, lam, speed)


@njit(cache=True)
def peak_search(law: np.ndarray, speed: float) -> tuple[float, float]:
    """(mu_max, lambda_at_peak) by a log-spaced scan on [1e-6, 1] and golden refinement."""
    n = 600
    best_mu = -1.0
    best_i = 0
    l_lo = math.log(1e-6)
    l_hi = math.log(1.0)
    for i in range(n):
        lam = math.exp(l_lo + (l_hi - l_lo) * i / (n - 1))
        m = _mu_at(law, 0, lam, speed)
        if m > best_mu:
            best_mu = m
            best_i = i
    a = math.exp(l_lo + (l_hi - l_lo) * max(best_i - 1, 0) / (n - 1))
    b = math.exp(l_lo + (l_hi - l_lo) * min(best_i + 1, n - 1) / (n - 1))
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c = b - g * (b - a)
    d = a + g * (b - a)
    fc = _mu_at(law, 0, c, speed)
    fd = _mu_at(law, 0, d, speed)
    for _ in range(80):
        if fc > fd:
            b = d
            d = c
            fd = fc
            c = b - g * (b - a)
            fc = _mu_at(law, 0, c, speed)
        else:
            a = c
            c = d
            fc = fd
            d = a + g * (b - a)
            fd = _mu_at(law, 0, d, speed)
    lam = 0.5 * (a + b)
    m = _mu_at(law, 0, lam, speed)
    if best_mu > m:
        return best_mu, math.exp(l_lo + (l_hi - l_lo) * best_i / (n - 1))
    return m, lam


@njit(cache=True, inline="always")
def _peak_at(q: np.ndarray, o: int, speed: float) -> tuple[float, float]:
    t = int(q[o + L_TYPE])
    if t != LAW_POLACH:
        return q[o + L_PEAK_MU], q[o + L_PEAK_LAM]
    ng = int(q[o + L_P0 + 6])
    v0 = q[o + L_P0 + 7]
    dv = q[o + L_P0 + 8]
    o_mu = o + L_P0 + 9
    o_lam = o_mu + ng
    s = (speed - v0) / dv
    if s <= 0.0:
        return q[o_mu], q[o_lam]
    if s >= ng - 1:
        return q[o_mu + ng - 1], q[o_lam + ng - 1]
    i = int(s)
    f = s - i
    return (
        q[o_mu + i] * (1.0 - f) + q[o_mu + i + 1] * f,
        q[o_lam + i] * (1.0 - f) + q[o_lam + i + 1] * f,
    )


@njit(cache=True)
def peak_eval(law: np.ndarray, speed: float) -> tuple[float, float]:
    """(adhesion coefficient, creepage at the peak) of a packed law at a speed (m/s)."""
    return _peak_at(law, 0, speed)


# --------------------------------------------------------------------------------------------
# Contact kinematics: THE place where creepages and rolling radii are computed.


@njit(cache=True, inline="always")
def contact_kinematics(
    flag: int,
    omega_l: float,
    omega_r: float,
    v: float,
    v_den: float,
    r0: float,
    y_w: float,
    y_dot_w: float,
    yaw: float,
    yaw_rate: float,
    y_t: float,
    y_dot_t: float,
    conicity: float,
    half_gauge: float,
    track_velocity: float,
) -> tuple[float, float, float, float, float]:
    """(lambda_xl, lambda_xr, lambda_y, r_l, r_r) for the current state.

    flag 0 (section 3.1.4): lambda_x = (omega r_0 - v) / v_den, no lateral creepage.
    flag 1 (eqs 3.1-3.14): comprehensive.comprehensive_contact with the kinematics slots
    [conicity, half_gauge, mass, yaw_inertia, yaw_stiffness, include_track_velocity, ...]
    (slots 0, 1 and 5 here). v_den = max(|v|, v_floor) is the regularised speed of every
    creepage denominator.
    """
    if flag == KIN_COMPREHENSIVE:
        ydt = y_dot_t if track_velocity > 0.5 else 0.0
        res = comprehensive_contact(
            omega_l,
            omega_r,
            v,
            v_den,
            y_w,
            y_dot_w,
            yaw,
            yaw_rate,
            y_t,
            ydt,
            r0,
            conicity,
            half_gauge,
        )
        return res[2], res[3], res[4], res[5], res[6]
    iv = 1.0 / v_den
    return (omega_l * r0 - v) * iv, (omega_r * r0 - v) * iv, 0.0, r0, r0


@njit(cache=True, inline="always")
def lateral_rhs(
    flag: int,
    y_dot_w: float,
    yaw: float,
    yaw_rate: float,
    fx_l: float,
    fx_r: float,
    fy_l: float,
    fy_r: float,
    mass: float,
    yaw_inertia: float,
    yaw_stiffness: float,
    half_gauge: float,
) -> tuple[float, float, float, float]:
    """Derivatives of [y_w, y_w', psi_w, psi_w'] (zero for flag 0; eqs 3.22-3.23 via
    comprehensive.lateral_yaw_accelerations for flag 1), kinematics slots 2, 3, 4 and 1."""
    if flag == KIN_COMPREHENSIVE:
        ydd, psidd = lateral_yaw_accelerations(
            fx_l, fx_r, fy_l, fy_r, yaw, mass, yaw_inertia, yaw_stiffness, half_gauge
        )
        return y_dot_w, ydd, yaw_rate, psidd
    return 0.0, 0.0, 0.0, 0.0


@njit(cache=True)
def _track(q: np.ndarray, o: int, pos: float, v: float) -> tuple[float, float]:
    n = int(q[o + 1])
    if n < 2:
        return 0.0, 0.0
    dxs = q[o]
    s = pos / dxs
    if s <= 0.0:
        return q[o + 2], 0.0
    if s >= n - 1:
        return q[o + 2 + n - 1], 0.0
    i = int(s)
    f = s - i
    y0 = q[o + 2 + i]
    y1 = q[o + 3 + i]
    return y0 + (y1 - y0) * f, v * (y1 - y0) / dxs


# --------------------------------------------------------------------------------------------
# Right-hand side and integrator. Only two arrays reach the hot path: the work buffer w
# (state, controller state, outputs, RK4 stages; W_* offsets below) and the parameter
# buffer q (p, then [[A B], [C D]] row-major, both laws and the track; offsets in q[P_O*]).
# numba increfs/decrefs every array argument of an inlined function, which cost ~60 % of the
# right-hand side when it took ten arrays.


@njit(cache=True)
def _rhs(w: np.ndarray, ox: int, odx: int, q: np.ndarray, va: float, vb: float, oaux: int) -> None:
    """dx = f(x) with x = w[ox:ox+m], dx into w[odx:odx+m]; auxiliary quantities into
    w[oaux:oaux+AUX_SIZE] if oaux >= 0."""
    n = int(q[P_NMECH])
    o_ss = int(q[P_OSS])
    nc = n + 3
    o_c = o_ss + n * nc
    ia = w[ox]
    ib = w[ox + 1]
    pa = w[ox + 2]
    pb = w[ox + 3]
    thl = 0.0
    thr = 0.0
    wl = 0.0
    wr = 0.0
    for j in range(n):
        xj = w[ox + 4 + j]
        thl += q[o_c + j] * xj
        thr += q[o_c + nc + j] * xj
        wl += q[o_c + 2 * nc + j] * xj
        wr += q[o_c + 3 * nc + j] * xj
    gear = q[P_GEAR]
    w_e = q[P_NP] * gear * wr
    bc = q[P_BC]
    ac = q[P_AC]
    te = q[P_NP] * bc * (ib * pa - ia * pb)
    ilsig = q[P_INV_LSIG]
    rt = q[P_RT]
    it2 = q[P_INV_T2]
    lm = q[P_LM]
    w[odx] = (va - rt * ia + ac * pa + bc * w_e * pb) * ilsig
    w[odx + 1] = (vb - rt * ib + ac * pb - bc * w_e * pa) * ilsig
    w[odx + 2] = (lm * ia - pa) * it2 - w_e * pb
    w[odx + 3] = (lm * ib - pb) * it2 + w_e * pa

    v = w[ox + 4 + n]
    pos = w[ox + 5 + n]
    o_lat = 6 + n
    vden = max(abs(v), q[P_VFLOOR])
    yt = 0.0
    ydt = 0.0
    o_tr = int(q[P_OTR])
    if q[o_tr + 1] >= 2.0:
        yt, ydt = _track(q, o_tr, pos, v)
    flag = int(q[P_KFLAG])
    lxl, lxr, ly, rl, rr = contact_kinematics(
        flag,
        wl,
        wr,
        v,
        vden,
        q[P_R0],
        w[ox + o_lat],
        w[ox + o_lat + 1],
        w[ox + o_lat + 2],
        w[ox + o_lat + 3],
        yt,
        ydt,
        q[P_KIN0],
        q[P_KIN0 + 1],
        q[P_KIN0 + 5],
    )
    o_ll = int(q[P_OLL])
    o_lr = int(q[P_OLR])
    fxl = 0.0
    fyl = 0.0
    fxr = 0.0
    fyr = 0.0
    if ly == 0.0:
        lam_l = abs(lxl)
        lam_r = abs(lxr)
    else:
        lam_l = math.sqrt(lxl * lxl + ly * ly)
        lam_r = math.sqrt(lxr * lxr + ly * ly)
    p0 = o_ll + L_P0
    t_l = q[o_ll + L_TYPE]
    if t_l == LAW_TABLE:
        mu_l = _table_mu(q, o_ll, lam_l)
    else:
        mu_l = _mu_scalar(
            t_l, q[p0], q[p0 + 1], q[p0 + 2], q[p0 + 3], q[p0 + 4], q[p0 + 5], lam_l, vden
        )
    p0 = o_lr + L_P0
    t_r = q[o_lr + L_TYPE]
    if t_r == LAW_TABLE:
        mu_r = _table_mu(q, o_lr, lam_r)
    else:
        mu_r = _mu_scalar(
            t_r, q[p0], q[p0 + 1], q[p0 + 2], q[p0 + 3], q[p0 + 4], q[p0 + 5], lam_r, vden
        )
    if ly == 0.0:
        fxl = math.copysign(mu_l * q[P_NL], lxl)
        fxr = math.copysign(mu_r * q[P_NR], lxr)
    else:
        if lam_l > _TINY:
            f = mu_l * q[P_NL] / lam_l
            fxl = f * lxl
            fyl = -f * ly
        if lam_r > _TINY:
            f = mu_r * q[P_NR] / lam_r
            fxr = f * lxr
            fyr = -f * ly
    u0 = gear * te
    u1 = -fxl * rl
    u2 = -fxr * rr
    o_y = o_c + 4 * nc
    ts = q[o_y + n] * u0 + q[o_y + n + 1] * u1 + q[o_y + n + 2] * u2
    for i in range(n):
        o_a = o_ss + i * nc
        s = q[o_a + n] * u0 + q[o_a + n + 1] * u1 + q[o_a + n + 2] * u2
        for j in range(n):
            s += q[o_a + j] * w[ox + 4 + j]
        w[odx + 4 + i] = s
        ts += q[o_y + i] * w[ox + 4 + i]
    res = 0.0
    if q[P_RES_ON] > 0.5:
        res = q[P_RES_GRADE] + q[P_RES_A] * math.tanh(v / 0.01) + q[P_RES_B] * v
        res += q[P_RES_C] * v * abs(v)
    w[odx + 4 + n] = (fxl + fxr - res) * q[P_INV_MASS]
    w[odx + 5 + n] = v
    d0, d1, d2, d3 = lateral_rhs(
        flag,
        w[ox + o_lat + 1],
        w[ox + o_lat + 2],
        w[ox + o_lat + 3],
        fxl,
        fxr,
        fyl,
        fyr,
        q[P_KIN0 + 2],
        q[P_KIN0 + 3],
        q[P_KIN0 + 4],
        q[P_KIN0 + 1],
    )
    w[odx + o_lat] = d0
    w[odx + o_lat + 1] = d1
    w[odx + o_lat + 2] = d2
    w[odx + o_lat + 3] = d3
    if oaux >= 0:
        w[oaux + A_TE] = te
        w[oaux + A_TS] = ts
        w[oaux + A_THL] = thl
        w[oaux + A_THR] = thr
        w[oaux + A_WL] = wl
        w[oaux + A_WR] = wr
        w[oaux + A_LAMXL] = lxl
        w[oaux + A_LAMXR] = lxr
        w[oaux + A_LAMY] = ly
        w[oaux + A_FXL] = fxl
        w[oaux + A_FXR] = fxr
        w[oaux + A_FYL] = fyl
        w[oaux + A_FYR] = fyr
        w[oaux + A_RL] = rl
        w[oaux + A_RR] = rr
        w[oaux + A_YT] = yt
        w[oaux + A_VDEN] = vden


@njit(cache=True, inline="always")
def _work_layout(q: np.ndarray) -> tuple[int, int, int, int, int]:
    """(m, offset of c, of out, of aux, of the RK4 stages k1..k4, xt) in the work buffer."""
    m = 10 + int(q[P_NMECH])
    o_c = m
    o_out = o_c + C_SIZE
    o_aux = o_out + N_OUT
    o_k = o_aux + AUX_SIZE
    return m, o_c, o_out, o_aux, o_k


def work_size(n_mech: int) -> int:
    """Length of the kernel's work buffer for a torsional model with n_mech states."""
    m = 10 + n_mech
    return m + C_SIZE + N_OUT + AUX_SIZE + 5 * m


@njit(cache=True)
def _integrate(
    w: np.ndarray,
    q: np.ndarray,
    trace: np.ndarray,
    t0: float,
    length: float,
    h_max: float,
    va: float,
    vb: float,
) -> None:
    """RK4 over [t0, t0 + length] with constant stator voltage (va, vb)."""
    if length <= 0.0:
        return
    nsteps = math.ceil(length / h_max - 1e-9)
    nsteps = min(max(nsteps, 1), _MAX_SUBSTEPS)
    h = length / nsteps
    m, o_c, _, _, o_k = _work_layout(q)
    k1 = o_k
    k2 = o_k + m
    k3 = o_k + 2 * m
    k4 = o_k + 3 * m
    xt = o_k + 4 * m
    do_trace = q[P_TRACE] > 0.5
    for s in range(nsteps):
        _rhs(w, 0, k1, q, va, vb, -1)
        for i in range(m):
            w[xt + i] = w[i] + 0.5 * h * w[k1 + i]
        _rhs(w, xt, k2, q, va, vb, -1)
        for i in range(m):
            w[xt + i] = w[i] + 0.5 * h * w[k2 + i]
        _rhs(w, xt, k3, q, va, vb, -1)
        for i in range(m):
            w[xt + i] = w[i] + h * w[k3 + i]
        _rhs(w, xt, k4, q, va, vb, -1)
        for i in range(m):
            w[i] += h / 6.0 * (w[k1 + i] + 2.0 * w[k2 + i] + 2.0 * w[k3 + i] + w[k4 + i])
        if do_trace:
            k = int(w[o_c + C_NTRACE])
            if k < trace.shape[0]:
                trace[k, 0] = t0 + (s + 1) * h
                trace[k, 1] = q[P_NP] * q[P_BC] * (w[1] * w[2] - w[0] * w[3])
                trace[k, 2] = w[0]
                trace[k, 3] = w[1]
                trace[k, 4] = va
                trace[k, 5] = vb
                w[o_c + C_NTRACE] = k + 1


# --------------------------------------------------------------------------------------------
# Drive: indirect rotor-flux-oriented control (eqs 1.24-1.42) and the inverter demand


@njit(cache=True)
def _rotor_angle_used(p: np.ndarray, theta_wheel: float) -> float:
    """Mechanical rotor angle given to the FOC: R_g theta_wheel, or eq 1.42 from the encoder."""
    gear = p[P_GEAR]
    if int(p[P_ANGLE_SRC]) == ANGLE_ENCODER:
        ppr = p[P_ENC_PPR]
        n_p = math.floor(theta_wheel * ppr / _TWO_PI)
        return n_p * gear * _TWO_PI / ppr
    return gear * theta_wheel


@njit(cache=True)
def _controller(ts: float, th: float, w: np.ndarray, q: np.ndarray, torque_cmd: float) -> None:
    """One controller sample at time ts; the demand is held for th seconds."""
    n = int(q[P_NMECH])
    c = n + 10
    nc = n + 3
    o_y = int(q[P_OSS]) + n * nc
    thr = 0.0
    wr = 0.0
    for j in range(n):
        thr += q[o_y + nc + j] * w[4 + j]
        wr += q[o_y + 3 * nc + j] * w[4 + j]
    npp = q[P_NP]
    lm = q[P_LM]
    lr = q[P_LR]
    t2 = q[P_T2]
    lsig = q[P_LSIG]
    psi_ref = q[P_FLUX_REF] if ts >= q[P_FLUX_T] - 1e-9 else 0.0
    th_mech = _rotor_angle_used(q, thr)
    th1 = npp * th_mech + w[c + C_TH_SLIP]
    co = math.cos(th1)
    si = math.sin(th1)
    i_d = co * w[0] + si * w[1]
    i_q = -si * w[0] + co * w[1]

    psi_hat = w[c + C_PSI_HAT]
    psi_eff = max(psi_hat, q[P_PSI_MIN])
    t_ref = min(max(torque_cmd, -q[P_TLIM]), q[P_TLIM])
    id_ref = psi_ref / lm
    iq_ref = lr * t_ref / (npp * lm * psi_eff)
    iq_max = math.sqrt(max(q[P_IMAX] * q[P_IMAX] - id_ref * id_ref, 0.0))
    iq_ref = min(max(iq_ref, -iq_max), iq_max)
    w_s = lm * iq_ref / (t2 * psi_eff)
    w_re = npp * q[P_GEAR] * wr
    w1 = w_re + w_s

    e_d = id_ref - i_d
    e_q = iq_ref - i_q
    ff_d = 0.0
    ff_q = 0.0
    if q[P_DECOUPLE] > 0.5:
        ff_d = -w1 * lsig * iq_ref - q[P_AC] * psi_hat
        ff_q = w1 * lsig * id_ref + q[P_BC] * w_re * psi_hat
    kp = q[P_KP]
    vd = kp * e_d + w[c + C_XI_D] + ff_d
    vq = kp * e_q + w[c + C_XI_Q] + ff_q
    mag = math.sqrt(vd * vd + vq * vq)
    vmax = q[P_VMAX]
    if mag > vmax:
        scale = vmax / mag
        vd *= scale
        vq *= scale
    else:
        w[c + C_XI_D] += q[P_KI] * e_d * th
        w[c + C_XI_Q] += q[P_KI] * e_q * th
    ang = th1
    if q[P_ADVANCE] > 0.5:
        ang += 0.5 * w1 * th
    ca = math.cos(ang)
    sa = math.sin(ang)
    w[c + C_VA] = ca * vd - sa * vq
    w[c + C_VB] = sa * vd + ca * vq
    w[c + C_VD] = vd
    w[c + C_VQ] = vq
    w[c + C_ID_REF] = id_ref
    w[c + C_IQ_REF] = iq_ref
    w[c + C_WS] = w_s
    w[c + C_TH_USED] = th_mech
    w[c + C_PSI_REF] = psi_ref
    w[c + C_T_REF] = t_ref
    w[c + C_PSI_HAT] = psi_hat + (lm * id_ref - psi_hat) * (1.0 - math.exp(-th / t2))
    th_s = w[c + C_TH_SLIP] + w_s * th
    w[c + C_TH_SLIP] = th_s - _TWO_PI * math.floor(th_s / _TWO_PI)


@njit(cache=True, inline="always")
def _leg_voltage(high: bool, vdc: float) -> float:
    return 0.5 * vdc if high else -0.5 * vdc


@njit(cache=True)
def step_kernel(w: np.ndarray, q: np.ndarray, trace: np.ndarray, torque_cmd: float) -> bool:
    """Advance the plant by one control period q[P_DT] and fill the outputs (OUT_FIELDS
    order, at work-buffer offset _work_layout()[2]); False if any output is not finite.

    w: work buffer (work_size(n) floats: state x, controller state, outputs, scratch),
    q: parameter buffer (P_* slots, then ss, laws and track; plant.pack_buffer)."""
    _, o_c, o_out, _, _ = _work_layout(q)
    n_half = int(q[P_NHALF])
    dt = q[P_DT]
    th = dt / n_half
    k_step = w[o_c + C_STEP]
    t0 = k_step * dt
    w[o_c + C_NTRACE] = 0.0
    vdc = q[P_VDC]
    switched = int(q[P_INV_MODEL]) == INV_SWITCHED
    n = int(q[P_NMECH])
    o_ll = int(q[P_OLL])
    o_lr = int(q[P_OLR])
    r0sq = q[P_R0] * q[P_R0]
    stiff = max(q[o_ll + L_SLOPE] * q[P_NL] / q[P_IL], q[o_lr + L_SLOPE] * q[P_NR] / q[P_IR]) * r0sq
    for j in range(n_half):
        ts = t0 + j * th
        _controller(ts, th, w, q, torque_cmd)
        vden = max(abs(w[4 + n]), q[P_VFLOOR])
        h_max = q[P_HMAX]
        if stiff > 0.0:
            h_max = min(h_max, q[P_CFACT] * vden / stiff)
        va_d = w[o_c + C_VA]
        vb_d = w[o_c + C_VB]
        if not switched:
            _integrate(w, q, trace, ts, th, h_max, va_d, vb_d)
            continue
        half = 0.5 * vdc
        ma = min(max(_SQ23 * va_d / half, -1.0), 1.0)
        mb = min(max(_SQ23 * (-0.5 * va_d + _SQ32 * vb_d) / half, -1.0), 1.0)
        mc = min(max(_SQ23 * (-0.5 * va_d - _SQ32 * vb_d) / half, -1.0), 1.0)
        descending = (int(k_step) * n_half + j) % 2 == 0
        if descending:
            ta = 0.5 * (1.0 - ma) * th
            tb = 0.5 * (1.0 - mb) * th
            tc = 0.5 * (1.0 - mc) * th
        else:
            ta = 0.5 * (1.0 + ma) * th
            tb = 0.5 * (1.0 + mb) * th
            tc = 0.5 * (1.0 + mc) * th
        t_lo = min(ta, tb, tc)
        t_hi = max(ta, tb, tc)
        times = (0.0, t_lo, ta + tb + tc - t_lo - t_hi, t_hi, th)
        for k in range(4):
            t_a = times[k]
            t_b = times[k + 1]
            if t_b - t_a <= 0.0:
                continue
            tm = 0.5 * (t_a + t_b)
            if descending:
                ha = tm > ta
                hb = tm > tb
                hc = tm > tc
            else:
                ha = tm < ta
                hb = tm < tb
                hc = tm < tc
            v_a0 = _leg_voltage(ha, vdc)
            v_b0 = _leg_voltage(hb, vdc)
            v_c0 = _leg_voltage(hc, vdc)
            va = _SQ23 * (v_a0 - 0.5 * v_b0 - 0.5 * v_c0)
            vb = _INV_SQ2 * (v_b0 - v_c0)
            _integrate(w, q, trace, ts + t_a, t_b - t_a, h_max, va, vb)
    w[o_c + C_STEP] = k_step + 1.0
    _fill_output(w, q)
    for i in range(N_OUT):  # noqa: SIM110 (numba: no generator expressions)
        if not math.isfinite(w[o_out + i]):
            return False
    return True


@njit(cache=True)
def _fill_output(w: np.ndarray, q: np.ndarray) -> None:
    """Evaluate the state at the current time into the outputs (OUT_FIELDS order)."""
    n = int(q[P_NMECH])
    _, c, o, a, o_k = _work_layout(q)
    _rhs(w, 0, o_k, q, w[c + C_VA], w[c + C_VB], a)
    vden = w[a + A_VDEN]
    mu_l, lp_l = _peak_at(q, int(q[P_OLL]), vden)
    mu_r, lp_r = _peak_at(q, int(q[P_OLR]), vden)
    th_used_now = _rotor_angle_used(q, w[a + A_THR])
    th1 = q[P_NP] * th_used_now + w[c + C_TH_SLIP]
    co = math.cos(th1)
    si = math.sin(th1)
    o_lat = 6 + n
    w[o] = w[c + C_STEP] * q[P_DT]
    w[o + 1] = w[a + A_WL]
    w[o + 2] = w[a + A_WR]
    w[o + 3] = w[a + A_THL]
    w[o + 4] = w[a + A_THR]
    w[o + 5] = w[a + A_THR] - w[a + A_THL]
    w[o + 6] = w[a + A_TS]
    w[o + 7] = w[4 + n]
    w[o + 8] = w[5 + n]
    w[o + 9] = w[a + A_LAMXL]
    w[o + 10] = w[a + A_LAMXR]
    w[o + 11] = w[a + A_FXL]
    w[o + 12] = w[a + A_FXR]
    w[o + 13] = q[P_NL]
    w[o + 14] = q[P_NR]
    w[o + 15] = mu_l
    w[o + 16] = mu_r
    w[o + 17] = lp_l
    w[o + 18] = lp_r
    w[o + 19] = w[o_lat]
    w[o + 20] = w[o_lat + 1]
    w[o + 21] = w[o_lat + 2]
    w[o + 22] = w[o_lat + 3]
    w[o + 23] = w[a + A_YT]
    w[o + 24] = w[a + A_RL]
    w[o + 25] = w[a + A_RR]
    w[o + 26] = w[a + A_LAMY]
    w[o + 27] = w[a + A_FYL]
    w[o + 28] = w[a + A_FYR]
    w[o + 29] = w[a + A_TE]
    w[o + 30] = w[c + C_T_REF]
    w[o + 31] = q[P_GEAR] * w[a + A_TE]
    w[o + 32] = q[P_GEAR] * w[a + A_WR]
    w[o + 33] = w[c + C_TH_USED]
    w[o + 34] = co * w[0] + si * w[1]
    w[o + 35] = -si * w[0] + co * w[1]
    w[o + 36] = w[c + C_ID_REF]
    w[o + 37] = w[c + C_IQ_REF]
    w[o + 38] = w[0]
    w[o + 39] = w[1]
    w[o + 40] = math.sqrt(w[2] * w[2] + w[3] * w[3])
    w[o + 41] = w[c + C_PSI_REF]
    w[o + 42] = q[P_VDC]
    w[o + 43] = w[c + C_VD]
    w[o + 44] = w[c + C_VQ]
    w[o + 45] = w[c + C_WS]


# --------------------------------------------------------------------------------------------
# Motor alone on a sinusoidal supply (thesis section 2.1.2)


@njit(cache=True)
def simulate_direct_online(
    mp: np.ndarray,
    v_amp_ab: float,
    omega_supply: float,
    inertia: float,
    load_torque: float,
    t_load: float,
    t_end: float,
    h: float,
    decimation: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motor fed by a balanced sinusoidal supply with alpha-beta amplitude v_amp_ab (V),
    load step at t_load; eqs 1.19-1.23 with the motion eq 1.14. Returns (t, omega_mech, T_e)
    sampled every `decimation` RK4 steps. mp uses the P_R1..P_T2 layout."""
    nsteps = round(t_end / h)
    nout = nsteps // decimation + 1
    t_out = np.empty(nout)
    w_out = np.empty(nout)
    te_out = np.empty(nout)
    x = np.zeros(5)
    k = np.zeros((4, 5))
    xt = np.zeros(5)
    npp = mp[P_NP]
    j = 0
    for s in range(nsteps + 1):
        t = s * h
        if s % decimation == 0 and j < nout:
            t_out[j] = t
            w_out[j] = x[4]
            te_out[j] = npp * mp[P_BC] * (x[1] * x[2] - x[0] * x[3])
            j += 1
        if s == nsteps:
            break
        for stage in range(4):
            if stage == 0:
                ts = t
                for i in range(5):
                    xt[i] = x[i]
            elif stage < 3:
                ts = t + 0.5 * h
                for i in range(5):
                    xt[i] = x[i] + 0.5 * h * k[stage - 1, i]
            else:
                ts = t + h
                for i in range(5):
                    xt[i] = x[i] + h * k[2, i]
            va = v_amp_ab * math.cos(omega_supply * ts)
            vb = v_amp_ab * math.sin(omega_supply * ts)
            ia, ib, pa, pb, wm = xt[0], xt[1], xt[2], xt[3], xt[4]
            w_e = npp * wm
            te = npp * mp[P_BC] * (ib * pa - ia * pb)
            k[stage, 0] = (va - mp[P_RT] * ia + mp[P_AC] * pa + mp[P_BC] * w_e * pb) / mp[P_LSIG]
            k[stage, 1] = (vb - mp[P_RT] * ib + mp[P_AC] * pb - mp[P_BC] * w_e * pa) / mp[P_LSIG]
            k[stage, 2] = (mp[P_LM] * ia - pa) / mp[P_T2] - w_e * pb
            k[stage, 3] = (mp[P_LM] * ib - pb) / mp[P_T2] + w_e * pa
            tl = load_torque if ts >= t_load else 0.0
            k[stage, 4] = (te - tl) / inertia
        for i in range(5):
            x[i] += h / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    return t_out[:j], w_out[:j], te_out[:j]
