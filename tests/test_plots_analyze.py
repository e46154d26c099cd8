"""`readhesion analyze` against the thesis's own numbers, the analysis plots, the run plot of a
short real recorded run, the scenarios verb and one detection-map cell.

Expected values come from the thesis (Appendix A Tables 2-3, eq 3.47, eq 4.11) or from physics
(trace of A_2, the Rayleigh bound, the analog band-pass edges); tolerances are stated per test.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from readhesion_bringup.cli import main as cli_main
from readhesion_bringup.verbs import analyze


def test_appendix_a_tables_2_and_3() -> None:
    """Appendix A (40 Hz, I_l 62.8, I_r 133.2, k_s from eq 6): Table 3 (slip, k = -2175.8)
    matches to 0.1 % (its printed 4 digits); Table 2 (stable, k = 2.43e5) matches -22.39 and
    -1813 to 0.1 % but -3835 only to 1 %: the printed three sum to -5670, while any eigenvalues
    of this A_2 must sum to its trace -(k1/I_r + k2/I_l) = -5694 (asserted to 1e-9), so the
    paper's third value is itself 0.4 % off its matrix."""
    res = analyze.appendix_a()
    t2, t3 = res["tables"]["table_2_stable"], res["tables"]["table_3_slip"]
    assert t3["relative_error"] == pytest.approx([0, 0, 0], abs=1e-3)
    assert t2["relative_error"][:2] == pytest.approx([0, 0], abs=1e-3)
    assert t2["relative_error"][2] < 1e-2
    for tab in (t2, t3):
        trace = -(tab["k1"] / 133.2 + tab["k2"] / 62.8)
        assert tab["trace"] == pytest.approx(trace, rel=1e-9)
    assert t2["stable"] and not t3["stable"]
    torsional = max(e["frequency_hz"] for e in t3["eigenvalues"])
    # "agrees with the natural frequency": the damped pair sits 0.2 % below the undamped 40 Hz
    assert torsional == pytest.approx(40.0, rel=5e-3)


def test_modes_reproduce_eq_3_47() -> None:
    """Table 3.2 shaft: modes 3-10 within 0.5 % of eq 3.47 (three printed digits); the first
    torsional mode within 2.5 % of its '60 Hz' (the thesis read beta_2 = 0.1169 graphically,
    eq 3.44 solved exactly gives 58.6 Hz) and strictly below the lumped Rayleigh bound
    f = sqrt(GJ/L (I_l + I_r)/(I_l I_r))/2 pi, since the shaft's own inertia only lowers it."""
    from traction_plant.distributed import ShaftParameters

    res = analyze.modes(ShaftParameters(), 10)
    rows = res["modes"]
    assert rows[0]["frequency_hz"] == pytest.approx(0.0, abs=1e-6)
    assert rows[1]["relative_error"] < 0.025
    for r in rows[2:]:
        assert r["relative_error"] < 0.005, r
    sh = res["shaft"]
    il, ir = sh["inertia_left"], sh["inertia_right"]
    bound = math.sqrt(sh["static_stiffness"] * (il + ir) / (il * ir)) / (2 * math.pi)
    assert rows[1]["frequency_hz"] < bound
    assert rows[1]["frequency_hz"] > 0.99 * bound  # shaft inertia is 0.6 % of the ends'


def test_modes_other_geometry_by_options(tmp_path: Path) -> None:
    """A stiffer shaft by option: f_1 scales as sqrt(k_s) ~ r^2 to first order (Rayleigh),
    so r = 0.10 m gives 58.6 (0.10/0.09)^2 Hz within 1 %; the JSON carries the geometry."""
    out = tmp_path / "modes.json"
    assert (
        cli_main(["analyze", "modes", "--radius", "0.10", "--modes", "3", "--json", str(out)]) == 0
    )
    data = json.loads(out.read_text())
    assert data["shaft"]["radius"] == 0.10 and not data["table_3_2_geometry"]
    f1 = analyze.modes(analyze.shaft_from_args(_ns()), 2)["modes"][1]["frequency_hz"]
    assert data["modes"][1]["frequency_hz"] == pytest.approx(f1 * (0.10 / 0.09) ** 2, rel=0.01)


def _ns(**kw: float) -> object:
    import argparse

    base = dict(
        density=None,
        shear_modulus=None,
        radius=None,
        length=None,
        inertia_left=None,
        inertia_right=None,
    )
    base.update(kw)
    return argparse.Namespace(**base)


def test_eigen_cli_json_and_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`analyze eigen --fn 40 --k1 -2175.8 --k2 -2175.8` gives Table 3's pair 14.38 +- 250.77i
    (0.1 %); a negative inertia exits 2 with one line naming the option."""
    out = tmp_path / "eig.json"
    args = ["analyze", "eigen", "--fn", "40", "--k1", "-2175.8", "--k2", "-2175.8"]
    assert cli_main([*args, "--json", str(out)]) == 0
    eig = json.loads(out.read_text())["eigenvalues"]
    pair = next(e for e in eig if e["im"] > 0)
    assert pair["re"] == pytest.approx(14.38, rel=1e-3)
    assert pair["im"] == pytest.approx(250.77, rel=1e-3)
    capsys.readouterr()
    assert cli_main([*args, "--inertia-left", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--inertia-left" in err[0]


def test_migration_crosses_into_rhp_beyond_the_peak() -> None:
    """Section 4.2.2 / Fig 4.23 (10 km/h, 60 Hz, both wheels on c11): every operating point on
    the rising branch is stable; beyond the peak (slope < 0, before the held tail) a real pole
    and the torsional pair are in the right half plane, the pair within 2 % of 60 Hz."""
    lam = np.array([0.002, 0.005, 0.01, 0.015, 0.03, 0.06, 0.1])
    res = analyze.migration("group1_good", 10.0, 60.0, lam)
    peak = res["creepage_at_peak"]
    for p in res["points"]:
        eig = [complex(e["re"], e["im"]) for e in p["eigenvalues"]]
        if p["creepage"] < peak:
            assert all(z.real < 0 for z in eig), p
        else:
            assert sum(1 for z in eig if z.real > 0) == 3, p
            assert p["torsional_hz"] == pytest.approx(60.0, rel=0.02)
    assert res["first_unstable_creepage"] == pytest.approx(0.03)


def test_bandpass_minus_3db_points() -> None:
    """Eq 4.11 (H0 = 1, beta = 2 pi 3 Hz) at 40/60/80 Hz, 1 ms: unit gain at f0 (1e-9), -3 dB
    bandwidth 3 Hz (1e-6, the prewarped design's claim) and each edge within 0.01 Hz of the
    analog filter's f_lo f_hi = f0^2, f_hi - f_lo = 3 Hz (bilinear warping over +-1.5 Hz is
    of order (pi f T)^2 ~ 1e-2 relative on the 1.5 Hz offset)."""
    for f0 in (40.0, 60.0, 80.0):
        r = analyze.bandpass_minus_3db(f0)
        assert r["gain_at_f0"] == pytest.approx(1.0, abs=1e-9)
        assert r["bandwidth_hz"] == pytest.approx(3.0, rel=1e-6)
        assert r["lower_hz"] == pytest.approx(r["analog_lower_hz"], abs=0.01)
        assert r["upper_hz"] == pytest.approx(r["analog_upper_hz"], abs=0.01)
        assert r["lower_hz"] < f0 - 1.45 and r["upper_hz"] > f0 + 1.45


def _png_ok(path: Path, min_w: int = 800, min_h: int = 600) -> None:
    import matplotlib.image as mpimg

    assert path.is_file() and path.stat().st_size > 20_000, path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(path)
    h, w = img.shape[:2]
    assert w >= min_w and h >= min_h
    assert float(np.std(img[..., :3])) > 0.05  # not a blank canvas


def test_analysis_plots(tmp_path: Path) -> None:
    """`analyze plots` writes the migration, Bode and encoder-ramp PNGs; the ramp's method-3
    RMS error grows with speed above 100 rad/s (Fig 5.41's point: the 10 us clock limits it),
    and the multi-pulse extension (Fig 5.42) is at least 2x better there."""
    assert cli_main(["analyze", "plots", "--out", str(tmp_path)]) == 0
    for name in ("eigen_migration.png", "bandpass_bode.png", "encoder_ramp.png"):
        _png_ok(tmp_path / name)
    ramp = analyze.encoder_ramp()
    m3 = ramp["methods"][2]["rms_error"]
    m3x = ramp["methods"][3]["rms_error"]
    assert m3["100-200 rad/s"] > 2 * m3["10-100 rad/s"]
    assert m3x["100-200 rad/s"] < 0.5 * m3["100-200 rad/s"]


def test_scenarios_verb(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Listing names S1..S10; a file with an out-of-range field exits 2 with one line naming
    the file and the field; a good file passes."""
    assert cli_main(["scenarios"]) == 0
    listing = capsys.readouterr().out
    assert all(f"S{i} " in listing for i in range(1, 11))
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nspeed_sensor: {type: encoder, pulses_per_rev: 0}\n")
    assert cli_main(["scenarios", "--validate", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "speed_sensor.pulses_per_rev" in err[0] and "bad.yaml" in err[0]
    good = tmp_path / "good.yaml"
    good.write_text("name: good\ninitial_speed_kmh: 20\n")
    assert cli_main(["scenarios", "--validate", str(good)]) == 0


def test_detection_map_cell_ideal_sensor_10kmh() -> None:
    """The map's reference cell (S2's case with an ideal speed sensor, i.e. S1) uses the
    thesis's ideal-sensor threshold of 10 N m (6.1.2), detects within the thesis's 0.5 s and
    keeps the peak creepage under the thesis's 0.7; at 10 km/h a 100 pulses/rev axle encoder
    gives (10/3.6)/0.5/(2 pi) x 100 = 88.4 edges/s (PHYSICS_AND_PARAMETERS.md: 'about 88')."""
    from readhesion_bringup.verbs import detection_map as dm

    r = dm.evaluate_cell(dm.Cell(10.0, "ideal", None, None))
    assert r["threshold_Nm"] == pytest.approx(10.0)
    assert r["slipped"] and r["verdict"] == "ok"
    assert r["detection_latency_s"] < 0.5 and r["peak_creepage"] < 0.7
    enc = dm.scenario_for(dm.Cell(10.0, "encoder", 100, "axle"))
    assert enc.speed_sensor.pulses_per_rev == 100 and enc.initial_speed_mps == pytest.approx(
        10 / 3.6
    )
    rate = (10 / 3.6) / 0.5 / (2 * math.pi) * 100
    assert rate == pytest.approx(88.4, abs=0.05)


@pytest.mark.ros
def test_plot_run_from_a_short_recorded_run(tmp_path: Path, ros_domain: object) -> None:
    """A 1 s S1 run recorded through the ROS graph plots to a non-empty, non-blank PNG of at
    least 1200 x 900 px; the aligned series the plot uses cover every recorded step."""
    from readhesion_analysis import plots
    from readhesion_analysis.reader import read_bag
    from readhesion_bringup.runner import run_scenario
    from readhesion_bringup.scenario import load_scenario

    scenario = replace(load_scenario("S1"), duration_s=1.0)
    summary = run_scenario(scenario, tmp_path)
    assert summary["exit_code"] == 0, summary["error"]
    paths = plots.plot_run(tmp_path / "bag", tmp_path)
    assert paths == [tmp_path / "run_overview.png"]
    _png_ok(paths[0], 1200, 900)
    series = plots._aligned(read_bag(tmp_path / "bag"))
    assert series["t"].size == 1000
    for key in ("vehicle_speed", "creepage_right", "magnitude", "command", "torsional_torque"):
        assert np.all(np.isfinite(series[key])), key
