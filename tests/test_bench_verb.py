"""`readhesion bench` runs every row and writes its JSON (figures are reported, never asserted:
speed is measured by the verb, not judged by a test)."""

from __future__ import annotations

import argparse
import json

import pytest

from readhesion_bringup.foxglove_layout import layout_topics
from readhesion_bringup.verbs import bench

pytestmark = pytest.mark.ros


def test_bench_writes_every_one_process_row(ros_domain, tmp_path, capfd) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "bench.json"
    args = argparse.Namespace(
        scenario="S1", seconds=0.2, json=out, skip_processes=True, repeat=2, realtime=False
    )
    assert bench.run(args) == 0
    data = json.loads(out.read_text())
    assert data["steps"] == 200
    rows = data["rows"]
    graph = rows["graph, lockstep, one process, recording"]
    assert len(graph["runs_wall_s"]) == len(graph["x_ring_per_pair"]) == 2
    assert graph["messages"] >= 9 * 200  # nine per-step topics recorded, every step
    for row in rows.values():
        assert row["per_step_us"] > 0 and row["real_time_factor"] > 0
    assert rows["bare ring, 5 hops, one process"]["x_ring"] == 1.0
    for name in (bench.LIVE_ROW_LAYOUT, bench.LIVE_ROW_ALL):
        live = rows[name]
        assert len(live["x_graph_per_pair"]) == 2 and live["messages"] == graph["messages"]
        # A 0.2 s run can end before the viewer has subscribed: its share is reported only.
        assert 0 <= live["viewer_messages"] <= live["messages"]
    assert rows[bench.LIVE_ROW_LAYOUT]["viewer_topics"] == layout_topics()
    printed = capfd.readouterr().out
    assert "alternated pairs" in printed and f"{bench.LIVE_ROW_ALL} / without" in printed


def test_bench_refuses_bad_repeat() -> None:
    args = argparse.Namespace(
        scenario="S1", seconds=0.2, json=None, skip_processes=True, repeat=0, realtime=False
    )
    with pytest.raises(ValueError, match="--repeat 0"):
        bench.run(args)


def test_realtime_bench_reports_every_figure(ros_domain, tmp_path, capfd) -> None:  # type: ignore[no-untyped-def]
    """`bench --realtime` on a short S2: one row per placement asked for, each with the
    lateness, latency, age shares, step counts, CPU and the KPIs beside lockstep's; the age
    histogram covers every step; then the host floor, as many steps of the bare pacer with the
    in-process run's CPU per step as its work. Figures are reported, not judged."""
    out = tmp_path / "rt.json"
    args = argparse.Namespace(
        scenario="S2",
        seconds=0.5,
        json=out,
        skip_processes=True,
        repeat=1,
        realtime=True,
        placements="in-process",
        hog=None,
        floor_work_ms=0.5,
        no_floor=False,
    )
    assert bench.run(args) == 0
    data = json.loads(out.read_text())
    row, floor = data["runs"]
    assert floor["placement"] == "host floor" and floor["steps"] == 500
    assert floor["work_ms"] == row["cpu_per_sim_s"]
    assert 0 <= floor["late_releases_half_period"] <= 500 and floor["slipped_steps"] >= 0
    assert 0 <= floor["release_lateness_ms"]["p50"] <= floor["release_lateness_ms"]["max"]
    assert row["placement"] == "in-process" and row["error"] == ""
    assert sum(row["command_age_steps"].values()) == row["steps"] == 500
    assert 0.0 <= row["age_0_share"] <= row["age_le_1_share"] <= row["age_le_2_share"] <= 1.0
    for key in ("p50", "p99", "max"):
        assert row["release_lateness_ms"][key] >= 0
    assert row["cpu_per_sim_s"] > 0
    assert set(row["kpis"]) == set(data["lockstep_kpis"]) == {"peak_creepage", "recovery_time_s"}
    assert "targets (idle machine)" in capfd.readouterr().out
