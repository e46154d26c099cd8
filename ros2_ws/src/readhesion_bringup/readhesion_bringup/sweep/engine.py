"""One row of a sweep, run on a worker: the pure core loop or the ROS graph in lockstep, and the
same figures from both (KPIs, invariants, detection counts) as one flat row.

The core engine calls readhesion_bringup.core_loop in the worker process. The graph engine runs
`readhesion run` in a child process (one rclpy context per process, never forked; the child
leases its own ROS domain from readhesion_common.domains, so concurrent runs never share one),
then reads the bag. Both hand the joined arrays to readhesion_analysis.check.figures_from_series,
so a row's figures do not depend on the engine (the graph records exactly what the loop
computes).
An exception or a failed child becomes the row's ``error``, never a lost row.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from readhesion_bringup.scenario import Scenario
from readhesion_bringup.sweep.spec import RunSpec

KPI_NAMES = (
    "detection_latency_s",
    "peak_creepage",
    "peak_slip_velocity_mps",
    "recovery_time_s",
    "adhesion_utilisation",
    "demand_limited_utilisation",
    "traction_loss_vs_ideal",
    "slip_energy_J",
    "peak_torsional_torque_Nm",
    "false_alarms",
    "slip_episodes_after_recovery",
    "torque_cmd_violations",
)
"""KPIS.md figures, one column each (readhesion_analysis.kpis.compute_kpis)."""
EXTRA_NAMES = (
    "t_event_s",
    "detections_after_event",
    "slipped",
    "detector_threshold_Nm",
    "detector_latency_s",
    "detector_false_alarms",
    "detector_false_alarm_before_event",
)
"""Beside the KPIs: the controller's 'reducing' episodes from t_event on (the campaign's
'slips caught'), whether a wheel passed lambda* after t_event, and the thesis detector's own
flag judged alone (the detection map's figures)."""


@lru_cache(maxsize=1)
def code_version() -> str:
    """`git describe --always --dirty --tags` of the checkout this worker imports, else
    'unknown' (an installed copy without its .git)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=20,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def _clean(x: Any) -> Any:
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if np.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def row_figures(series: dict[str, Any], custom: dict[str, str], threshold: float) -> dict:
    """KPIs and the extra figures of a run's joined arrays (as readhesion_analysis.check
    builds them)."""
    from readhesion_analysis.check import figures_from_series
    from readhesion_analysis.kpis import compute_kpis, rising_edges

    figures = figures_from_series(series, custom)
    t = series["t"]
    t_event = figures.get("t_event_s")
    row: dict[str, Any] = {k: _clean(figures.get(k)) for k in KPI_NAMES}
    row["t_event_s"] = _clean(t_event)
    flag = np.asarray(series["slip"]) > 0.5
    detector = series.get("detector_slip", series["slip"])
    after = t >= (t_event if t_event is not None else 0.0)
    if t_event is None:
        row["detections_after_event"] = None
    else:
        edges = rising_edges(flag)
        row["detections_after_event"] = int(np.sum(t[edges] >= t_event - 1e-9))
    slipping = np.zeros_like(t, dtype=bool)
    for side in ("left", "right"):
        slipping |= np.asarray(series[f"creepage_{side}"]) > np.asarray(
            series[f"creepage_at_peak_{side}"]
        )
    row["slipped"] = bool(np.any(slipping[after]))
    row["detector_threshold_Nm"] = _clean(threshold)
    alone = dict(series)
    alone["slip"] = detector
    judged = compute_kpis(alone, t_event, _float(custom, "wheel_radius"))
    row["detector_latency_s"] = _clean(judged["detection_latency_s"])
    row["detector_false_alarms"] = _clean(judged["false_alarms"])
    row["detector_false_alarm_before_event"] = bool(np.any((np.asarray(detector) > 0.5)[~after]))
    return row


def _float(custom: dict[str, str], key: str) -> float | None:
    try:
        return float(custom[key])
    except (KeyError, ValueError):
        return None


def core_series(out: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The core loop's arrays as readhesion_analysis.check.kpi_series gives a bag's: t from integer
    nanosecond stamps, ``slip`` the controller's state, ``detector_slip`` the detector's."""
    from readhesion_analysis.check import KPI_TOPICS
    from readhesion_common.topics import STEP_NS

    n = len(out["t"])
    series: dict[str, np.ndarray] = {"t": (np.arange(n, dtype=np.int64) * STEP_NS) / 1e9}
    for names in KPI_TOPICS.values():
        for name in names:
            series[name] = np.asarray(out[name], dtype=float)
    series["detector_slip"] = series["slip"]
    series["slip"] = np.asarray(out["reducing"], dtype=float)
    return series


def run_core(run: RunSpec) -> dict[str, Any]:
    """The row's scenario through the pure core loop."""
    return core_figures(run.scenario)


def core_figures(scenario: Scenario) -> dict[str, Any]:
    """A scenario through the pure core loop: the row's figures, invariants and simulated time."""
    from readhesion_analysis.kpis import check_invariants
    from readhesion_bringup.core_loop import run_core_loop
    from readhesion_bringup.plan import build_plan

    plan = build_plan(scenario, record=True)
    custom = dict(plan.node("recorder").metadata)
    threshold = float(plan.node("detector").parameters["detector.threshold"])
    out = run_core_loop(plan)
    series = core_series(out)
    row = row_figures(series, custom, threshold)
    inv = check_invariants(series["t"], out)
    problems = []
    if not inv["complete"]:
        problems.append(
            f"{inv['gaps']} gaps, {inv['duplicates']} duplicate steps, "
            f"{inv['non_finite']} non-finite samples"
        )
    if row["torque_cmd_violations"]:
        problems.append(f"{row['torque_cmd_violations']} torque command violations")
    row["invariants"] = not problems
    row["invariant_problems"] = "; ".join(problems)
    row["sim_s"] = float(len(series["t"]) * 1e-3)
    return row


WARM_UP_S = 0.2
"""Simulated time of the warm-up row: long enough to pass every stage's start-up branch."""


def warm_up() -> None:
    """Load what a core row needs (the imports, the plant's compiled kernels from numba's cache,
    the code version) by running S2 for WARM_UP_S, so that no row's times include them."""
    from readhesion_bringup.scenario import load_scenario

    code_version()
    core_figures(replace(load_scenario("S2"), duration_s=WARM_UP_S))


def child_environment() -> dict[str, str]:
    """This process's environment with its import path, so the child `readhesion run` imports
    the very same modules (pytest's pythonpath, a source tree, or the installed workspace)."""
    env = dict(os.environ)
    paths = [p for p in sys.path if p and Path(p).is_dir()]
    old = env.get("PYTHONPATH", "")
    env["PYTHONPATH"] = os.pathsep.join(paths + ([old] if old else []))
    return env


def _die_with_parent() -> None:
    """Linux: the child is killed when the worker dies, so a re-run never races an orphan."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def scenario_yaml(run: RunSpec) -> dict[str, Any]:
    """The row's scenario as a scenario file (what `readhesion run` reads back)."""
    s = run.scenario
    sensor = s.speed_sensor
    data: dict[str, Any] = {
        "name": s.name,
        "description": s.description,
        "duration_s": s.duration_s,
        "initial_speed_mps": s.initial_speed_mps,
        "wheelset": {
            "model": s.wheelset_model,
            "natural_frequency_hz": s.natural_frequency_hz,
            "damping": s.shaft_damping,
            "modes": s.distributed_modes,
        },
        "contact": {
            side: [
                {"t": c.t, "law": c.law, **({"ramp_s": c.ramp_s} if c.ramp_s > 0.0 else {})}
                for c in sched
            ]
            for side, sched in (("left", s.contact_left), ("right", s.contact_right))
        },
        "track": {"irregularity": s.track_irregularity, "seed": s.track_seed},
        "drive": {"inverter": s.inverter, "rotor_angle": s.rotor_angle},
        "driver": {"profile": s.driver_profile, "torque_nm": s.driver_torque_nm},
        "speed_sensor": {
            "type": sensor.type,
            "pulses_per_rev": sensor.pulses_per_rev,
            "mounting": sensor.mounting,
            "method": sensor.method,
            "counter_clock_s": sensor.counter_clock_s,
            "quadrature": sensor.quadrature,
            "count_both_edges": sensor.count_both_edges,
            "noise_rms_rad_s": sensor.noise_rms_rad_s,
            "missing_pulse_probability": sensor.missing_pulse_probability,
            "pitch_error_rms_rad": sensor.pitch_error_rms_rad,
            "jitter_rms_s": sensor.jitter_rms_s,
        },
        "detector": {"input": s.detector_input, "method": s.detector_method},
        "controller": {"name": s.controller, "params": dict(s.controller_params)},
        "seed": s.seed,
    }
    if s.detector_threshold is not None:
        data["detector"]["threshold"] = s.detector_threshold
    f = s.faults
    faults: dict[str, Any] = {}
    for key in ("speed_freeze_at_s", "speed_dropout_at_s", "kill_node"):
        if getattr(f, key) is not None:
            faults[key] = getattr(f, key)
    for key in ("speed_freeze_for_s", "speed_dropout_for_s"):
        if getattr(f, key):
            faults[key] = getattr(f, key)
    if f.drop_output:
        faults["drop_output"] = dict(f.drop_output)
    if f.kill_node is not None:
        faults.update(kill_at_s=f.kill_at_s, restart_after_s=f.restart_after_s)
    if faults:
        data["faults"] = faults
    return data


def run_graph(run: RunSpec, run_dir: Path) -> dict[str, Any]:
    """`readhesion run` of the row's scenario in a child process, then the bag's figures."""
    import yaml

    from readhesion_analysis.check import kpi_series
    from readhesion_analysis.invariants import check_invariants
    from readhesion_analysis.reader import read_bag
    from readhesion_bringup.plan import build_plan
    from readhesion_bringup.scenario import load_scenario

    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    scenario_file = run_dir / "scenario.yaml"
    scenario_file.write_text(yaml.safe_dump(scenario_yaml(run), sort_keys=False), "utf-8")
    reread = load_scenario(str(scenario_file))
    from readhesion_bringup.sweep.spec import scenario_hash
    from readhesion_recording.bag import BagError

    if scenario_hash(reread) != run.scenario_hash:
        raise RuntimeError(f"{scenario_file}: does not reproduce the row's scenario")
    cmd = [sys.executable, "-m", "readhesion_bringup.cli", "run", str(scenario_file)]
    cmd += ["--out", str(run_dir)]
    if not run.plots:
        cmd.append("--no-plots")
    if run.placement == "processes":
        cmd.append("--processes")
    row: dict[str, Any] = {}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(run_dir / "log.txt", "w", encoding="utf-8") as log:
        try:
            proc = subprocess.run(
                cmd,
                stdout=log,
                stderr=subprocess.STDOUT,
                timeout=run.timeout_s,
                check=False,
                env=child_environment(),
                preexec_fn=_die_with_parent,
            )
            row["exit_code"] = proc.returncode
        except subprocess.TimeoutExpired:
            row["exit_code"] = None
            row["error"] = f"no result within {run.timeout_s:g} s"
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    row["child_cpu_s"] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    summary_path = run_dir / "summary.json"
    if summary_path.is_file():
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
        row["graph_wall_s"] = summary.get("wall_s")
        row["real_time_factor"] = summary.get("real_time_factor")
        if summary.get("error") and not row.get("error"):
            row["error"] = str(summary["error"])
    plan = build_plan(run.scenario, record=True)
    threshold = float(plan.node("detector").parameters["detector.threshold"])
    bag = run_dir / "bag"
    try:
        recorded = read_bag(bag)
    except BagError as exc:
        row.setdefault("error", f"bag unreadable: {exc}")
        recorded = None
    if recorded is not None:
        series = kpi_series(recorded)
        if series is None:
            row.setdefault("error", "bag lacks the KPI topics")
        else:
            row.update(row_figures(series, recorded.custom_data, threshold))
            row["sim_s"] = float(len(series["t"]) * 1e-3)
        report = check_invariants(recorded)
        row["invariants"] = report.passed
        row["invariant_problems"] = "; ".join(report.problems)
    if row.get("exit_code") not in (0, 1) and not row.get("error"):
        tail = (run_dir / "log.txt").read_text(encoding="utf-8", errors="replace").strip()
        row["error"] = tail.splitlines()[-1] if tail else f"exit code {row.get('exit_code')}"
    if run.keep == "kpis":
        shutil.rmtree(bag, ignore_errors=True)
    return row


def override_cell(value: Any) -> Any:
    """An override as a table cell: scalars as they are, lists and mappings as JSON."""
    return json.dumps(value, sort_keys=True) if isinstance(value, (list, dict)) else value


def identity_row(run: RunSpec) -> dict[str, Any]:
    """The columns that say what a row ran: index, names, overrides, seed, engine, scenario hash
    and code version (shared by a finished row and one whose task never returned)."""
    return {
        "index": run.index,
        "run_id": run.run_id,
        "scenario": run.base,
        "controller": run.controller,
        "case": run.case,
        **{k: override_cell(v) for k, v in run.overrides.items()},
        "seed": run.seed,
        "engine": run.engine,
        "scenario_hash": run.scenario_hash,
        "code_version": code_version(),
    }


def execute(run: RunSpec, out_dir: str, run_dir: str | None = None) -> dict[str, Any]:
    """Run one row where this worker is; the row's identity, figures, times and error. A graph
    run's files go to ``run_dir`` (default out_dir/runs/<run_id>)."""
    started_wall = time.perf_counter()
    started_cpu = time.thread_time()
    row: dict[str, Any] = {
        **identity_row(run),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "error": "",
    }
    folder = Path(run_dir) if run_dir else Path(out_dir) / "runs" / run.run_id
    try:
        if run.engine == "core":
            figures = run_core(run)
        else:
            figures = run_graph(run, folder)
            row["run_dir"] = str(folder)
        row.update(figures)
    except Exception as exc:  # a failed run is a row with its error
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
    row["wall_s"] = time.perf_counter() - started_wall
    row["cpu_s"] = time.thread_time() - started_cpu + float(row.pop("child_cpu_s", 0.0) or 0.0)
    if row["error"]:
        row["status"] = "failed"
    elif row.get("invariants") is False:
        row["status"] = "invariants-failed"
    else:
        row["status"] = "ok"
    return row
