"""The sweep engine: specs expand and validate, both engines give the same figures, the table
survives a killed worker and resumes by scenario hash, a failed run is a row with its error.

Rows are short S2 cases (constant 1500 N m from 1.5 s, adhesion 0.4 -> 0.04 at 1.6 s, 2 s in
all) so the wheel slips and the controllers act within a fraction of a second of CPU per row.
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest

from readhesion_bringup.cli import main as cli_main
from readhesion_bringup.sweep import table
from readhesion_bringup.sweep.engine import EXTRA_NAMES, KPI_NAMES, execute, scenario_yaml
from readhesion_bringup.sweep.spec import (
    SpecError,
    expand,
    load_spec,
    scenario_hash,
    spec_from_dict,
)

SHORT = {
    "duration_s": 2.0,
    "driver.profile": "constant",
    "contact.both": [{"t": 0.0, "law": "group1_good"}, {"t": 1.6, "law": "group1_poor"}],
}


def short_spec(**extra: Any) -> dict[str, Any]:
    spec: dict[str, Any] = {"name": "short", "scenarios": ["S2"], "set": dict(SHORT)}
    spec.update(extra)
    return spec


@pytest.mark.parametrize("name", ["S12", "S14"])
def test_graph_row_scenario_file_reproduces_the_scenario(tmp_path: Path, name: str) -> None:
    """The scenario file a graph row writes reads back to the row's scenario (same hash): S14's
    contact ramp (ramp_s) and S12's patch schedule included; a file without the ramp would be
    S2's sudden drop."""
    import yaml

    from readhesion_bringup.scenario import load_scenario

    run = expand(spec_from_dict({"name": "x", "scenarios": [name]}, str(tmp_path / "s.yaml")))[0]
    f = tmp_path / "scenario.yaml"
    f.write_text(yaml.safe_dump(scenario_yaml(run), sort_keys=False), "utf-8")
    assert scenario_hash(load_scenario(str(f))) == run.scenario_hash


def test_spec_expands_every_combination_in_order(tmp_path: Path) -> None:
    """2 controllers x 2 cases x (2 x 3 grid) x 2 seeds = 48 rows; overrides reach the
    scenario; seeds set every listed field; another controller drops the base's params."""
    base = tmp_path / "tuned.yaml"
    base.write_text(
        "name: tuned\nspeed_sensor: {type: encoder}\n"
        "controller: {name: thesis, params: {restore_rate: 200.0}}\n"
    )
    spec = spec_from_dict(
        {
            "name": "x",
            "scenarios": ["tuned.yaml"],
            "controllers": ["thesis", "none"],
            "cases": [{"label": "ideal", "speed_sensor.type": "ideal"}, {"label": "enc"}],
            "grid": {"initial_speed_kmh": [10, 40], "speed_sensor.pulses_per_rev": [60, 100, 200]},
            "seeds": {"count": 2, "start": 5, "fields": ["seed", "track.seed"]},
        },
        str(tmp_path / "spec.yaml"),
    )
    runs = expand(spec)
    assert len(runs) == 48
    assert spec.axis_names() == [
        "controller",
        "case",
        "initial_speed_kmh",
        "speed_sensor.pulses_per_rev",
        "seed",
    ]
    first, last = runs[0], runs[-1]
    assert first.scenario.speed_sensor.type == "ideal" and first.scenario.seed == 5
    assert first.scenario.track_seed == 5 and first.scenario.controller_params
    assert last.controller == "none" and last.scenario.controller_params == {}
    assert last.scenario.initial_speed_mps == pytest.approx(40 / 3.6)
    assert last.scenario.speed_sensor.pulses_per_rev == 200 and last.seed == 6
    assert len({r.scenario_hash for r in runs}) == 48
    assert len({r.run_id for r in runs}) == 48
    again = expand(spec)
    assert [r.scenario_hash for r in again] == [r.scenario_hash for r in runs]


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"name": "x"}, "scenarios: missing"),
        ({"name": "x", "scenarios": ["S2"], "engine": "fast"}, "engine = 'fast'"),
        (
            {"name": "x", "scenarios": ["S2"], "grid": {"speed_sensor.pulses_per_rev": [0]}},
            "speed_sensor.pulses_per_rev",
        ),
        (
            {"name": "x", "scenarios": ["S2"], "grid": {"wheelset.colour": ["red"]}},
            "wheelset.colour: unknown field",
        ),
        ({"name": "x", "scenarios": ["S2"], "keep": "bags"}, "needs engine: graph"),
        ({"name": "x", "scenarios": ["S2"], "seeds": {"count": 0}}, "seeds.count"),
        ({"name": "x", "scenarios": ["S2"], "oops": 1}, "oops: unknown field"),
    ],
)
def test_bad_specs_are_refused_with_the_field(spec: dict[str, Any], needle: str) -> None:
    with pytest.raises(SpecError) as info:
        expand(spec_from_dict(spec, "bad.yaml"))
    text = str(info.value)
    assert needle in text and "\n" not in text


def test_cli_refuses_a_bad_spec_in_one_line(tmp_path: Path, capsys: Any) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: b\nscenarios: [S2]\ngrid: {initial_speed_kmh: [-5]}\n")
    assert cli_main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "initial_speed_kmh" in err[0] and "row 0" in err[0]


def test_builtin_specs_expand() -> None:
    """The built-in specs load and expand: the speed map is 10 speeds x 3 resolutions x
    2 mountings x 3 axle frequencies; the false-alarm spec is 2 cases x every controller x
    100 seeds."""
    from readhesion_controller.registry import controller_names

    sizes = {name: len(expand(load_spec(name))) for name in ("speed_map", "false_alarms")}
    assert sizes == {"speed_map": 180, "false_alarms": 2 * len(controller_names()) * 100}
    assert len(expand(load_spec("tuning_grid"))) > 9


def test_a_failed_run_is_a_row_with_its_error(tmp_path: Path) -> None:
    """A contact table that exists but is no table fails in the worker, not at expansion: the
    row carries the error and status 'failed'; no figure is invented."""
    table = tmp_path / "not_a_table.csv"
    table.write_text("this is not a creepage,adhesion table\n", encoding="utf-8")
    spec = spec_from_dict(
        short_spec(set={**SHORT, "contact.both": [{"t": 0.0, "law": f"table:{table}"}]})
    )
    row = execute(expand(spec)[0], str(tmp_path))
    assert row["status"] == "failed" and "not_a_table.csv" in row["error"], row["error"]
    assert row.get("peak_creepage") is None and row.get("invariants") is None


@pytest.mark.ros
def test_graph_engine_gives_exactly_the_core_figures(tmp_path: Path, ros_domain: Any) -> None:
    """Two rows (hybrid, creep-speed with its trailer encoder) through both engines: every
    KPI, extra figure and the invariants verdict are equal (no tolerance), since the graph
    records what the loop computes; the graph rows went through a real sweep on a local
    cluster with one worker."""
    from readhesion_bringup.sweep.runner import run_sweep

    spec = spec_from_dict(short_spec(controllers=["hybrid", "creep_speed"], duration_s=1.8))
    core = {r.index: execute(r, str(tmp_path / "core")) for r in expand(spec)}
    spec.engine = "graph"
    result = run_sweep(expand(spec), tmp_path / "graph", workers=1, progress=False)
    assert len(result.rows) == 2
    for g in result.rows:
        c = core[g["index"]]
        assert g["status"] == c["status"] == "ok", (g["error"], c["error"])
        assert g["engine"] == "graph" and c["engine"] == "core"
        for name in (*KPI_NAMES, *EXTRA_NAMES, "invariants"):
            assert g[name] == c[name], name
        assert c["peak_creepage"] > c["t_event_s"] * 0  # the figures exist
        assert c["detections_after_event"] >= 1
        assert not (Path(g["run_dir"]) / "bag").exists()  # keep: kpis
        assert (Path(g["run_dir"]) / "kpis.json").is_file()


def _worker_pid(client: Any, address: str) -> int:
    return int(client.run(os.getpid, workers=[address])[address])


def test_killed_worker_loses_only_its_running_rows(tmp_path: Path) -> None:
    """A real worker process is SIGKILLed mid-sweep: the rows it was running are re-run on
    another worker (the scheduler's retries), the rows it had finished are kept, and the table
    is complete with every row ok."""
    from distributed import Client, LocalCluster

    from readhesion_bringup.sweep.runner import run_sweep

    spec = spec_from_dict(short_spec(duration_s=4.0, seeds=list(range(6))))
    runs = expand(spec)
    killed: dict[str, Any] = {}
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):

        def kill_one(row: dict[str, Any], done: int, total: int) -> None:
            if killed or done < 2:
                return
            for address, keys in client.processing().items():
                if keys:
                    pid = _worker_pid(client, address)
                    killed.update(pid=pid, keys=set(keys))
                    os.kill(pid, signal.SIGKILL)
                    return

        result = run_sweep(runs, tmp_path, progress=False, on_row=kill_one, client=client)
    assert killed, "no worker was busy to kill"
    rows = result.rows
    assert [r["index"] for r in rows] == list(range(6))
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    rerun = [r for r in rows if any(k.startswith(f"row-{r['index']}-") for k in killed["keys"])]
    assert rerun and all(r["worker"].split(":")[1] != str(killed["pid"]) for r in rerun)
    on_disk = table.read_table(tmp_path / table.TABLE)
    assert len(on_disk) == 6 and {r["index"] for r in on_disk} == set(range(6))


def test_resume_runs_only_the_missing_rows(tmp_path: Path) -> None:
    """A 2-row sweep, then the same spec with 4 rows and --resume: the 2 finished rows are
    kept (same scenario hash, same figures), only 2 run; the CSV has the 4 rows."""
    from distributed import Client, LocalCluster

    from readhesion_bringup.sweep.runner import run_sweep

    small = spec_from_dict(short_spec(grid={"initial_speed_kmh": [10, 20]}))
    big = spec_from_dict(short_spec(grid={"initial_speed_kmh": [10, 20, 40, 80]}))
    with (
        LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        first = run_sweep(expand(small), tmp_path, progress=False, client=client)
        assert first.ran == 2
        second = run_sweep(expand(big), tmp_path, resume=True, progress=False, client=client)
    assert second.ran == 2 and second.resumed == 2 and len(second.rows) == 4
    assert second.rows[0]["peak_creepage"] == first.rows[0]["peak_creepage"]
    assert second.rows[0]["worker"] == first.rows[0]["worker"]
    csv = (tmp_path / table.CSV).read_text().splitlines()
    assert len(csv) == 5


def test_sweep_verb_writes_table_report_and_plots(tmp_path: Path) -> None:
    """`readhesion sweep` on a 2 x 2 grid, one local worker: Parquet and CSV with one row per
    run and the override columns, report.md with the KPI table, KPI-vs-axis plots and the
    two-axis heat map as non-trivial PNGs."""
    spec = tmp_path / "grid.yaml"
    spec.write_text(
        "name: g\nscenarios: [S2]\nduration_s: 2.0\n"
        "set: {driver.profile: constant, contact.both: [{t: 0.0, law: group1_good}, "
        "{t: 1.6, law: group1_poor}]}\n"
        "grid: {initial_speed_kmh: [10, 40], wheelset.natural_frequency_hz: [40, 80]}\n"
    )
    out = tmp_path / "o"
    assert cli_main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 0
    rows = table.read_table(out / table.TABLE)
    assert len(rows) == 4
    assert {(r["initial_speed_kmh"], r["wheelset.natural_frequency_hz"]) for r in rows} == {
        (10, 40),
        (10, 80),
        (40, 40),
        (40, 80),
    }
    for r in rows:
        assert r["status"] == "ok" and r["invariants"] is True
        assert len(r["scenario_hash"]) == 64 and r["code_version"] and r["cpu_s"] > 0
    md = (out / "report.md").read_text()
    assert md.count("| S2 | peak_seeking |") == 4  # the scenario file's controller
    for name in (
        "kpi_vs_initial_speed_kmh.png",
        "kpi_vs_wheelset_natural_frequency_hz.png",
        "heatmap_initial_speed_kmh_wheelset_natural_frequency_hz.png",
    ):
        assert (out / "plots" / name).stat().st_size > 20_000
        assert f"plots/{name}" in md
    git = subprocess.run(
        ["git", "describe", "--always", "--dirty", "--tags"],
        cwd=Path(__file__).parent,
        capture_output=True,
        text=True,
        check=False,
    )
    if git.returncode == 0:
        assert rows[0]["code_version"] == git.stdout.strip()
