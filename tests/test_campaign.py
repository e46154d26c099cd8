"""`readhesion campaign` on a tiny matrix (S1 x {none, thesis}, 0.5 s), and the report's thesis
comparison rules (PHYSICS_AND_PARAMETERS.md, thesis results table)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from readhesion_analysis import report
from readhesion_bringup.cli import main as cli_main


@pytest.mark.ros
def test_tiny_campaign_writes_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two real runs in child processes (each on its own ROS domain) pass the checker; report.md
    has one row per run with the checker's figures (no torque-command violation, recording
    complete), links each run's plot, and states the campaign wall time; report.json agrees."""
    out = tmp_path / "camp"
    args = ["campaign", "--scenarios", "S1", "--controllers", "none", "thesis"]
    code = cli_main([*args, "--duration", "0.5", "--jobs", "2", "--out", str(out)])
    progress = capsys.readouterr().out
    assert code == 0, (out / "report.md").read_text() if (out / "report.md").exists() else progress
    assert "[2/2]" in progress
    md = (out / "report.md").read_text()
    lines = [line for line in md.splitlines() if line.startswith("| S1 |")]
    assert len(lines) == 2
    for ctrl, line in zip(("none", "thesis"), lines, strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:4] == ["S1", ctrl, "ok", "yes"]
        heads = [
            c.strip() for c in md.split("| scenario |")[1].splitlines()[0].strip("|").split("|")
        ]
        row = dict(zip(["scenario", *heads], cells, strict=True))
        assert row["cmd violations"] == "0" and row["false alarms"] == "0"
        assert (out / f"runs/S1/{ctrl}/run_overview.png").stat().st_size > 20_000
        assert f"(runs/S1/{ctrl}/run_overview.png)" in line
    assert "Campaign wall time" in md
    data = json.loads((out / "report.json").read_text())
    assert [(r["scenario"], r["controller"]) for r in data["runs"]] == [
        ("S1", "none"),
        ("S1", "thesis"),
    ]
    for r in data["runs"]:
        assert r["invariants"] is True and r["kpis"]["torque_cmd_violations"] == 0
        assert r["real_time_factor"] > 0
    assert data["wall_s"] > 0


def test_thesis_comparison_rules() -> None:
    """S2's bounds (< 0.7 creepage, < 1.5 s) are judged; S1's 'about' values are ratios, not
    verdicts; a never-recovering run fails a recovery bound; S4 needs a second detection; the
    comparison appears only on the thesis controller's rows."""
    _, ok = report.thesis_comparison("S2", "thesis", {"peak_creepage": 0.5, "recovery_time_s": 1.2})
    assert ok.endswith("PASS")
    _, bad = report.thesis_comparison(
        "S2", "thesis", {"peak_creepage": 0.9, "recovery_time_s": 1.2}
    )
    assert bad.endswith("FAIL") and "0.9 >= 0.7" in bad
    _, never = report.thesis_comparison(
        "S2", "thesis", {"peak_creepage": 0.5, "recovery_time_s": None}
    )
    assert never.endswith("FAIL")
    _, about = report.thesis_comparison(
        "S1", "thesis", {"peak_creepage": 0.35, "recovery_time_s": 0.8}
    )
    assert "0.5 x thesis ~0.7" in about and "PASS" not in about and "FAIL" not in about
    _, s4 = report.thesis_comparison("S4", "thesis", {"recovery_time_s": 1.0}, detections=1)
    assert s4.endswith("FAIL")
    _, s4b = report.thesis_comparison("S4", "thesis", {"recovery_time_s": 1.0}, detections=2)
    assert s4b.endswith("PASS")
    assert report.thesis_comparison("S2", "none", {"peak_creepage": 7.6}) == ("", "")
    assert report.thesis_comparison("S10", "thesis", {}) == ("", "")
