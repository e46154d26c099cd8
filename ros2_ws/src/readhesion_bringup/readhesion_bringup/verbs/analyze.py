"""`readhesion analyze eigen|modes|migrate|plots`: the thesis's linear analyses, reproduced.

- eigen: eigenvalues of the linearised lumped wheelset A_2 (eq 4.9) for given k1, k2;
  `--appendix-a` reproduces Tables 2 and 3 of the UKACC 2006 paper (thesis Appendix A).
- modes: natural frequencies and modal coefficients of the distributed shaft (eqs 3.44-3.47,
  Table 3.3) for Table 3.2's geometry or any other.
- migrate: eigenvalue migration as the operating point moves along a named creep curve at a
  speed (section 4.2.2, Figs 4.23-4.26).
- plots: PNGs of the migration (Figs 4.23-4.26), the band-pass Bode diagram (Fig 5.4) and the
  speed-calculation methods on the ramp test signal (Figs 5.38-5.41).

The computations are public functions (numbers in, dicts of floats out) so tests call them.
"""

from __future__ import annotations

import argparse
import json
import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from readhesion_common.axle import frequency_for_stiffness, stiffness_for_frequency

APPENDIX_A_INERTIA_LEFT = 62.8
APPENDIX_A_INERTIA_RIGHT = 133.2
APPENDIX_A_FN_HZ = 40.0
"""Appendix A, Table 1: J_r = 133.2, J_l = 62.8 kg m^2, c = 0, f_n = 40 Hz."""
APPENDIX_A_TABLES: dict[str, dict[str, Any]] = {
    "table_2_stable": {"k1": 2.43e5, "k2": 2.43e5, "eigenvalues": [-22.39, -1813.0, -3835.0]},
    "table_3_slip": {
        "k1": -2175.8,
        "k2": -2175.8,
        "eigenvalues": [22.23, complex(14.38, 250.77), complex(14.38, -250.77)],
    },
}
"""The paper's printed values (Appendix A, Tables 2 and 3)."""
EQ_3_47_HZ = (0.0, 60.0, 1.12e3, 2.24e3, 3.37e3, 4.49e3, 5.60e3, 6.73e3, 7.85e3, 8.97e3)
"""Thesis eq 3.47: the first ten natural frequencies of the Table 3.2 shaft [Hz]."""
EQ_3_46_BETA = (0.0, 0.1169, 2.1955, 4.3848, 6.574, 8.7633, 10.953, 13.142, 15.331, 17.52)
"""Thesis eq 3.46: the first ten wavenumbers beta_n [rad/m]."""


def _finite_positive(name: str, value: float, unit: str) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value} {unit}: must be finite and > 0")


def _complex_json(z: complex) -> dict[str, float]:
    return {"re": float(z.real), "im": float(z.imag)}


def describe_eigenvalues(eig: np.ndarray) -> list[dict[str, float]]:
    """Each eigenvalue with its frequency |Im|/2pi [Hz] and damping ratio -Re/|z|."""
    out = []
    for z in eig:
        mag = abs(z)
        out.append(
            {
                "re": float(z.real),
                "im": float(z.imag),
                "frequency_hz": float(abs(z.imag) / (2 * math.pi)),
                "damping_ratio": float(-z.real / mag) if mag > 0 else 0.0,
            }
        )
    return out


def eigen(
    k1: float,
    k2: float,
    stiffness: float,
    inertia_left: float,
    inertia_right: float,
    damping: float = 0.0,
) -> dict[str, Any]:
    """Eigenvalues of A_2 (eq 4.9), sorted by real part descending, and eq 4.10's coefficients."""
    from traction_plant.linearise import characteristic_polynomial, wheelset_matrix

    _finite_positive("--inertia-left", inertia_left, "kg m^2")
    _finite_positive("--inertia-right", inertia_right, "kg m^2")
    _finite_positive("--stiffness", stiffness, "N m/rad")
    for name, value in (("--k1", k1), ("--k2", k2), ("--damping", damping)):
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value}: must be finite")
    if damping < 0:
        raise ValueError(f"--damping = {damping} N m s/rad: must be >= 0")
    a2 = wheelset_matrix(k1, k2, stiffness, inertia_left, inertia_right, damping)
    eig = np.linalg.eigvals(a2)
    eig = eig[np.lexsort((-eig.imag, -eig.real))]
    return {
        "k1": k1,
        "k2": k2,
        "stiffness": stiffness,
        "inertia_left": inertia_left,
        "inertia_right": inertia_right,
        "damping": damping,
        "natural_frequency_hz": frequency_for_stiffness(stiffness, inertia_left, inertia_right),
        "eigenvalues": describe_eigenvalues(eig),
        "stable": bool(np.all(eig.real < 0)),
        "characteristic_polynomial": characteristic_polynomial(
            k1, k2, stiffness, inertia_left, inertia_right
        ).tolist()
        if damping == 0.0
        else None,
    }


def _match(computed: list[complex], printed: list[complex]) -> list[float]:
    """Relative error |z - z_thesis| / |z_thesis| of each printed eigenvalue against the
    nearest computed one."""
    errors = []
    for p in printed:
        nearest = min(computed, key=lambda z: abs(z - p))
        errors.append(float(abs(nearest - p) / abs(p)))
    return errors


def appendix_a() -> dict[str, Any]:
    """Tables 2 and 3 of Appendix A recomputed at its Table 1 parameters (40 Hz)."""
    il, ir = APPENDIX_A_INERTIA_LEFT, APPENDIX_A_INERTIA_RIGHT
    ks = stiffness_for_frequency(APPENDIX_A_FN_HZ, il, ir)
    out: dict[str, Any] = {"stiffness": ks, "fn_hz": APPENDIX_A_FN_HZ, "tables": {}}
    for name, row in APPENDIX_A_TABLES.items():
        res = eigen(row["k1"], row["k2"], ks, il, ir)
        computed = [complex(e["re"], e["im"]) for e in res["eigenvalues"]]
        printed = [complex(z) for z in row["eigenvalues"]]
        out["tables"][name] = {
            **res,
            "thesis_eigenvalues": [_complex_json(z) for z in printed],
            "relative_error": _match(computed, printed),
            "trace": float(sum(computed).real),
            "thesis_trace": float(sum(printed).real),
        }
    return out


def shaft_from_args(args: argparse.Namespace) -> Any:
    """ShaftParameters (Table 3.2 defaults) with the options given."""
    from traction_plant.distributed import ShaftParameters

    d = ShaftParameters()
    return ShaftParameters(
        density=args.density if args.density is not None else d.density,
        shear_modulus=args.shear_modulus if args.shear_modulus is not None else d.shear_modulus,
        radius=args.radius if args.radius is not None else d.radius,
        length=args.length if args.length is not None else d.length,
        inertia_left=args.inertia_left if args.inertia_left is not None else d.inertia_left,
        inertia_right=args.inertia_right if args.inertia_right is not None else d.inertia_right,
    )


def modes(shaft: Any, n_modes: int = 10) -> dict[str, Any]:
    """beta_n, f_n, phi_n0, phi_nL of the distributed shaft (eqs 3.44-3.47, Table 3.3), with
    the thesis's eq 3.46/3.47 values beside them when the shaft is Table 3.2's."""
    from traction_plant.distributed import (
        ShaftParameters,
        modal_coefficients,
        natural_frequencies,
        natural_wavenumbers,
        table_3_4,
    )

    if not (isinstance(n_modes, int) and 1 <= n_modes <= 50):
        raise ValueError(f"--modes = {n_modes}: must be an int in [1, 50]")
    betas = natural_wavenumbers(shaft, n_modes)
    freqs = natural_frequencies(shaft, n_modes)
    phi0, phil = modal_coefficients(shaft, n_modes)
    thesis = shaft == ShaftParameters()
    rows = []
    for i in range(n_modes):
        row: dict[str, Any] = {
            "n": i + 1,
            "beta_per_m": float(betas[i]),
            "frequency_hz": float(freqs[i]),
            "phi_n0": float(phi0[i]),
            "phi_nL": float(phil[i]),
        }
        if thesis and i < len(EQ_3_47_HZ):
            row["thesis_frequency_hz"] = EQ_3_47_HZ[i]
            row["thesis_beta_per_m"] = EQ_3_46_BETA[i]
            row["relative_error"] = (
                abs(freqs[i] - EQ_3_47_HZ[i]) / EQ_3_47_HZ[i] if EQ_3_47_HZ[i] > 0 else 0.0
            )
        rows.append(row)
    t34 = table_3_4(shaft)
    return {
        "shaft": {
            "density": shaft.density,
            "shear_modulus": shaft.shear_modulus,
            "radius": shaft.radius,
            "length": shaft.length,
            "inertia_left": shaft.inertia_left,
            "inertia_right": shaft.inertia_right,
            "polar_moment": shaft.polar_moment,
            "static_stiffness": shaft.static_stiffness,
            "shaft_inertia": shaft.shaft_inertia,
        },
        "table_3_2_geometry": thesis,
        "modes": rows,
        "equivalent_lumped_stiffness": t34.lumped_stiffness,
    }


def migration(
    curve: str,
    speed_kmh: float,
    fn_hz: float = 60.0,
    creepages: np.ndarray | None = None,
    other_curve: str | None = None,
    other_creepage: float | None = None,
    moving: str = "both",
    inertia_left: float = APPENDIX_A_INERTIA_LEFT,
    inertia_right: float = APPENDIX_A_INERTIA_RIGHT,
    wheel_radius: float = 0.5,
) -> dict[str, Any]:
    """Eigenvalues of A_2 as the operating point moves along ``curve`` (section 4.2.2).

    ``moving='both'``: both wheels share the curve and the creepage (Figs 4.23-4.25).
    ``moving='left'`` or ``'right'``: that wheel moves along ``curve`` while the other sits at
    ``other_creepage`` on ``other_curve`` (Fig 4.26; default the other wheel at half the
    creepage of its curve's peak, i.e. on the stable branch).
    """
    from traction_plant.contact import law_by_name
    from traction_plant.linearise import linearise_wheelset
    from traction_plant.wheelset import LumpedWheelset

    _finite_positive("--speed", speed_kmh, "km/h")
    if moving not in ("both", "left", "right"):
        raise ValueError(f"--moving = {moving!r}: must be both, left or right")
    law = law_by_name(curve)
    v = speed_kmh / 3.6
    mu_peak, lam_peak = law.peak(v)
    lam = np.geomspace(1e-3, 0.39, 80) if creepages is None else np.asarray(creepages, dtype=float)
    if lam.ndim != 1 or lam.size < 2 or np.any(~np.isfinite(lam)) or np.any(lam < 0):
        raise ValueError("creepages: must be a 1-D array of >= 2 finite values >= 0")
    wheelset = LumpedWheelset.from_frequency(
        fn_hz, inertia_left, inertia_right, wheel_radius=wheel_radius
    )
    other = law_by_name(other_curve) if other_curve else law
    if other_creepage is None:
        other_creepage = 0.5 * other.peak(v)[1]
    rows: list[dict[str, Any]] = []
    for x in lam:
        if moving == "both":
            ll, lr, law_l, law_r = x, x, law, law
        elif moving == "left":
            ll, lr, law_l, law_r = x, other_creepage, law, other
        else:
            ll, lr, law_l, law_r = other_creepage, x, other, law
        lin = linearise_wheelset(wheelset, law_l, law_r, float(ll), float(lr), v)
        eig = lin.eigenvalues
        rows.append(
            {
                "creepage": float(x),
                "k1": lin.k1,
                "k2": lin.k2,
                "eigenvalues": [_complex_json(z) for z in eig],
                "max_real": float(max(z.real for z in eig)),
                "torsional_hz": float(max(abs(z.imag) for z in eig) / (2 * math.pi)),
            }
        )
    unstable = [r for r in rows if r["max_real"] > 0]
    return {
        "curve": curve,
        "speed_kmh": speed_kmh,
        "fn_hz": fn_hz,
        "moving": moving,
        "other_curve": other_curve or curve,
        "other_creepage": other_creepage if moving != "both" else None,
        "adhesion_max": mu_peak,
        "creepage_at_peak": lam_peak,
        "first_unstable_creepage": unstable[0]["creepage"] if unstable else None,
        "points": rows,
    }


def _eig_array(result: dict[str, Any]) -> np.ndarray:
    return np.array(
        [[complex(e["re"], e["im"]) for e in r["eigenvalues"]] for r in result["points"]]
    )


def bandpass_minus_3db(f0_hz: float, bandwidth_hz: float = 3.0, dt: float = 1e-3) -> dict[str, Any]:
    """-3 dB points of the detector's digital band-pass (eq 4.11 by the prewarped bilinear
    transform) and of the analog eq 4.11 itself (f_lo f_hi = f0^2, f_hi - f_lo = beta/2pi)."""
    from scipy.optimize import brentq

    from readhesion_controller.filters import BiquadBandPass

    bp = BiquadBandPass(f0_hz, bandwidth_hz, 1.0, dt)

    def excess(f: float) -> float:
        return float(abs(bp.frequency_response(np.array([f]), dt)[0]) ** 2 - 0.5)

    lo = brentq(excess, f0_hz - 10 * bandwidth_hz, f0_hz, xtol=1e-10)
    hi = brentq(excess, f0_hz, min(f0_hz + 10 * bandwidth_hz, 0.499 / dt), xtol=1e-10)
    half = bandwidth_hz / 2.0
    analog_lo = -half + math.sqrt(half * half + f0_hz * f0_hz)
    return {
        "f0_hz": f0_hz,
        "gain_at_f0": float(abs(bp.frequency_response(np.array([f0_hz]), dt)[0])),
        "lower_hz": float(lo),
        "upper_hz": float(hi),
        "bandwidth_hz": float(hi - lo),
        "analog_lower_hz": analog_lo,
        "analog_upper_hz": analog_lo + bandwidth_hz,
    }


@lru_cache(maxsize=4)
def encoder_ramp(duration_s: float = 2.5) -> dict[str, Any]:
    """Methods 1-3 (and the multi-pulse extension of Fig 5.42) on the ramp test signal
    (section 5.3.1): 100 pulses/rev on the axle, 5 ms / 5 x 1 ms / 10 us clock. Cached: the
    result is shared, do not modify its arrays."""
    from encoder_emulator import (
        EncoderConfig,
        SpeedConfig,
        ToothedWheelEncoder,
        make_speed_sensor,
        ramp_test_signal,
        run_offline,
    )

    t = np.arange(round(duration_s / 1e-3) + 1) * 1e-3
    theta, omega = ramp_test_signal(t)
    cases = [
        ("method 1: count over 5 ms (Fig 5.38)", SpeedConfig(method=1)),
        ("method 2: 5 x 1 ms moving window (Fig 5.40)", SpeedConfig(method=2)),
        ("method 3: one pulse width, 10 us clock (Fig 5.41)", SpeedConfig(method=3)),
        (
            "method 3 extended: up to 20 pulses spanning >= 1 ms (Fig 5.42)",
            SpeedConfig(method=3, max_pulses_per_measurement=20),
        ),
    ]
    out: dict[str, Any] = {"t": t, "omega": omega, "methods": []}
    for label, sc in cases:
        ec = EncoderConfig()
        run = run_offline(ToothedWheelEncoder(ec), make_speed_sensor(sc, ec), t, theta, omega)
        err = np.where(run.valid, run.omega - omega, np.nan)
        rms = {}
        for lo, hi in ((10.0, 100.0), (100.0, 200.1)):
            sel = np.isfinite(err) & (omega >= lo) & (omega < hi)
            rms[f"{lo:g}-{min(hi, 200):g} rad/s"] = float(np.sqrt(np.mean(err[sel] ** 2)))
        out["methods"].append(
            {"label": label, "omega": run.omega, "valid": run.valid, "rms_error": rms}
        )
    return out


def make_plots(out_dir: Path) -> list[Path]:
    """Migration (Figs 4.23-4.26), Bode (Fig 5.4), encoder ramp (Figs 5.38-5.41) PNGs."""
    from readhesion_analysis import plots
    from readhesion_controller.filters import BiquadBandPass

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    cases = []
    for label, kw in (
        ("Fig 4.23: 10 km/h, 60 Hz, both wheels on c11", dict(speed_kmh=10.0, fn_hz=60.0)),
        ("Fig 4.24: 100 km/h, 60 Hz, both wheels on c11", dict(speed_kmh=100.0, fn_hz=60.0)),
        ("Fig 4.25: 10 km/h, 40 Hz, both wheels on c11", dict(speed_kmh=10.0, fn_hz=40.0)),
        (
            "Fig 4.26: 10 km/h, 60 Hz, left wheel along c11, right at lambda*/2",
            dict(speed_kmh=10.0, fn_hz=60.0, moving="left"),
        ),
    ):
        res = migration("group1_good", **kw)  # type: ignore[arg-type]
        cases.append(
            {
                "label": label,
                "eigenvalues": _eig_array(res),
                "creepages": np.array([p["creepage"] for p in res["points"]]),
                "creepage_at_peak": res["creepage_at_peak"],
            }
        )
    paths.append(
        plots.plot_eigen_migration(
            cases,
            out_dir / "eigen_migration.png",
            "Eigenvalue migration of the linearised wheelset (eq 4.9) along the creep curve",
        )
    )
    f = np.unique(np.concatenate((np.geomspace(5.0, 499.0, 3000), np.linspace(30.0, 90.0, 6001))))
    dt = 1e-3
    responses = []
    for f0 in (40.0, 60.0, 80.0):
        bp = BiquadBandPass(f0, 3.0, 1.0, dt)
        pts = bandpass_minus_3db(f0)
        responses.append(
            (
                f"digital, f0 {f0:g} Hz",
                bp.frequency_response(f, dt),
                f0,
                (pts["lower_hz"], pts["upper_hz"]),
            )
        )
    w0, beta = 2 * math.pi * 60.0, 2 * math.pi * 3.0
    s = 1j * 2 * math.pi * f
    analog = beta * s / (s * s + beta * s + w0 * w0)
    pts = bandpass_minus_3db(60.0)
    responses.append(
        ("analog eq 4.11, f0 60 Hz", analog, 60.0, (pts["analog_lower_hz"], pts["analog_upper_hz"]))
    )
    paths.append(
        plots.plot_bode(
            f,
            responses,
            out_dir / "bandpass_bode.png",
            "Fig 5.4: band-pass of the detector (eq 4.11, H0 = 1, 3 Hz, 1 ms sampling)",
        )
    )
    ramp = encoder_ramp()
    paths.append(
        plots.plot_encoder_ramp(
            ramp["t"],
            ramp["omega"],
            [(m["label"], m["omega"], m["valid"]) for m in ramp["methods"]],
            out_dir / "encoder_ramp.png",
            "Figs 5.38-5.41: speed from a 100 pulses/rev axle encoder on the ramp test signal",
        )
    )
    return paths


# ---- command line --------------------------------------------------------------------------


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    sub = parser.add_subparsers(dest="what", metavar="WHAT", required=True)
    e = sub.add_parser("eigen", help="eigenvalues of the linearised wheelset (eq 4.9)")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--fn", type=float, help="torsional frequency [Hz] (default 40, Appendix A)")
    g.add_argument("--stiffness", type=float, help="shaft stiffness k_s [N m/rad]")
    e.add_argument(
        "--inertia-left",
        type=float,
        default=APPENDIX_A_INERTIA_LEFT,
        help="I_l [kg m^2] (default 62.8)",
    )
    e.add_argument(
        "--inertia-right",
        type=float,
        default=APPENDIX_A_INERTIA_RIGHT,
        help="I_r incl. reflected motor [kg m^2] (default 133.2)",
    )
    e.add_argument("--k1", type=float, help="dT_r/domega_r [N m s/rad] (right, motor side)")
    e.add_argument("--k2", type=float, help="dT_l/domega_l [N m s/rad] (left)")
    e.add_argument("--damping", type=float, default=0.0, help="shaft damping C [N m s/rad]")
    e.add_argument(
        "--appendix-a", action="store_true", help="recompute Appendix A Tables 2 and 3 and compare"
    )
    e.add_argument("--json", type=Path, metavar="PATH", help="write the result as JSON")

    m = sub.add_parser("modes", help="natural frequencies and modal coefficients (eq 3.44)")
    m.add_argument("--modes", type=int, default=10, help="number of modes incl. the rigid one")
    m.add_argument("--radius", type=float, help="shaft radius [m] (Table 3.2: 0.09)")
    m.add_argument("--length", type=float, help="shaft length [m] (1.435)")
    m.add_argument("--density", type=float, help="rho [kg/m^3] (7.8e3)")
    m.add_argument("--shear-modulus", type=float, help="G [Pa] (80.77e9)")
    m.add_argument("--inertia-left", type=float, help="I_l [kg m^2] (62.8)")
    m.add_argument("--inertia-right", type=float, help="I_r [kg m^2] (133.2)")
    m.add_argument("--json", type=Path, metavar="PATH", help="write the result as JSON")

    g2 = sub.add_parser("migrate", help="eigenvalue migration along a creep curve (Figs 4.23-26)")
    g2.add_argument(
        "--curve", default="group1_good", help="a registered contact law name (group1_good)"
    )
    g2.add_argument("--speed", type=float, default=10.0, help="vehicle speed [km/h] (10)")
    g2.add_argument("--fn", type=float, default=60.0, help="torsional frequency [Hz] (60)")
    g2.add_argument(
        "--moving",
        choices=("both", "left", "right"),
        default="both",
        help="which wheel moves along the curve (Fig 4.26: left or right)",
    )
    g2.add_argument("--other-curve", help="curve of the wheel that stays put (default --curve)")
    g2.add_argument(
        "--other-creepage",
        type=float,
        help="creepage of the wheel that stays put (default lambda*/2)",
    )
    g2.add_argument("--points", type=int, default=40, help="operating points (40)")
    g2.add_argument("--creepage-max", type=float, default=0.39, help="last creepage (0.39)")
    g2.add_argument("--json", type=Path, metavar="PATH", help="write the result as JSON")

    p = sub.add_parser("plots", help="PNGs: migration, Bode diagram, encoder ramp")
    p.add_argument("--out", type=Path, required=True, help="output directory")


def _write_json(path: Path | None, data: Any) -> None:
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        print(f"json: {path}")


def _z(e: dict[str, float]) -> str:
    if abs(e["im"]) < 1e-9:
        return f"{e['re']:.6g}"
    return f"{e['re']:.6g} {'+' if e['im'] >= 0 else '-'} {abs(e['im']):.6g}i"


def _run_eigen(args: argparse.Namespace) -> int:
    if args.appendix_a:
        res = appendix_a()
        print(
            f"Appendix A (Table 1): I_l 62.8, I_r 133.2 kg m^2, f_n 40 Hz -> "
            f"k_s {res['stiffness']:.6g} N m/rad"
        )
        for name, tab in res["tables"].items():
            print(f"{name}: k1 = k2 = {tab['k1']:g} N m s/rad")
            for e, p, err in zip(
                tab["eigenvalues"], tab["thesis_eigenvalues"], tab["relative_error"], strict=True
            ):
                print(f"  computed {_z(e):>24}   thesis {_z(p):>20}   rel. error {err:.2%}")
            print(
                f"  trace of A_2 {tab['trace']:.6g}, sum of the printed values "
                f"{tab['thesis_trace']:.6g}"
            )
        _write_json(args.json, res)
        return 0
    if args.k1 is None or args.k2 is None:
        raise ValueError("--k1 and --k2: both required (or use --appendix-a)")
    il, ir = args.inertia_left, args.inertia_right
    _finite_positive("--inertia-left", il, "kg m^2")
    _finite_positive("--inertia-right", ir, "kg m^2")
    if args.stiffness is not None:
        ks = args.stiffness
    else:
        fn = args.fn if args.fn is not None else APPENDIX_A_FN_HZ
        _finite_positive("--fn", fn, "Hz")
        ks = stiffness_for_frequency(fn, il, ir)
    res = eigen(args.k1, args.k2, ks, il, ir, args.damping)
    print(
        f"k_s {ks:.6g} N m/rad, f_n {res['natural_frequency_hz']:.4g} Hz, "
        f"k1 {args.k1:g}, k2 {args.k2:g} N m s/rad: {'stable' if res['stable'] else 'UNSTABLE'}"
    )
    for e in res["eigenvalues"]:
        print(
            f"  {_z(e):>26}   {e['frequency_hz']:8.3f} Hz   damping ratio {e['damping_ratio']:.4g}"
        )
    _write_json(args.json, res)
    return 0


def _run_modes(args: argparse.Namespace) -> int:
    res = modes(shaft_from_args(args), args.modes)
    sh = res["shaft"]
    print(
        f"shaft: r {sh['radius']:g} m, L {sh['length']:g} m, rho {sh['density']:g}, "
        f"G {sh['shear_modulus']:g} Pa, I_l {sh['inertia_left']:g}, I_r {sh['inertia_right']:g}"
        f" kg m^2; G J/L {sh['static_stiffness']:.5g} N m/rad, rho J L "
        f"{sh['shaft_inertia']:.4g} kg m^2"
    )
    head = f"{'n':>3} {'beta [rad/m]':>13} {'f [Hz]':>10} {'phi_n0':>12} {'phi_nL':>12}"
    if res["table_3_2_geometry"]:
        head += f" {'eq 3.47 [Hz]':>13} {'rel. error':>10}"
    print(head)
    for r in res["modes"]:
        line = (
            f"{r['n']:>3} {r['beta_per_m']:>13.5f} {r['frequency_hz']:>10.2f} "
            f"{r['phi_n0']:>12.7f} {r['phi_nL']:>12.7f}"
        )
        if "thesis_frequency_hz" in r:
            line += f" {r['thesis_frequency_hz']:>13g} {r['relative_error']:>10.2%}"
        print(line)
    print(
        f"equivalent lumped stiffness (same first torsional frequency): "
        f"{res['equivalent_lumped_stiffness']:.5g} N m/rad"
    )
    _write_json(args.json, res)
    return 0


def _run_migrate(args: argparse.Namespace) -> int:
    if not 2 <= args.points <= 10000:
        raise ValueError(f"--points = {args.points}: must be in [2, 10000]")
    if not 1e-3 < args.creepage_max <= 10.0:
        raise ValueError(f"--creepage-max = {args.creepage_max}: must be in (0.001, 10]")
    res = migration(
        args.curve,
        args.speed,
        args.fn,
        np.geomspace(1e-3, args.creepage_max, args.points),
        args.other_curve,
        args.other_creepage,
        args.moving,
    )
    print(
        f"curve {res['curve']} at {res['speed_kmh']:g} km/h, f_n {res['fn_hz']:g} Hz, moving "
        f"{res['moving']}: peak mu {res['adhesion_max']:.3g} at creepage "
        f"{res['creepage_at_peak']:.4g}; first unstable creepage "
        f"{res['first_unstable_creepage']}"
    )
    print(
        f"{'creepage':>10} {'k1':>11} {'k2':>11} {'max Re':>10} {'torsional Hz':>12}  eigenvalues"
    )
    for r in res["points"]:
        eig = ", ".join(_z(e) for e in r["eigenvalues"])
        print(
            f"{r['creepage']:>10.4g} {r['k1']:>11.4g} {r['k2']:>11.4g} {r['max_real']:>10.4g} "
            f"{r['torsional_hz']:>12.3f}  {eig}"
        )
    _write_json(args.json, res)
    return 0


def run(args: argparse.Namespace) -> int:
    """Dispatch to the analysis asked for."""
    if args.what == "eigen":
        return _run_eigen(args)
    if args.what == "modes":
        return _run_modes(args)
    if args.what == "migrate":
        return _run_migrate(args)
    for path in make_plots(args.out):
        print(f"plot: {path}")
    return 0


__all__ = [
    "appendix_a",
    "bandpass_minus_3db",
    "eigen",
    "encoder_ramp",
    "make_plots",
    "migration",
    "modes",
]
