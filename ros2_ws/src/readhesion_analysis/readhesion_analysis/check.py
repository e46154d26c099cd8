"""Invariants and KPI figures of a recorded run, from the bag alone (what `readhesion check`
prints and writes).

The KPI figures (KPIS.md) come from readhesion_analysis.kpis; the scenario facts they need and
the bag cannot know are read from the bag's custom_data: t_event_s, gear_ratio, wheel_radius,
equivalent_mass (see docs/recording.md).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from readhesion_analysis import kpis
from readhesion_analysis.invariants import InvariantReport, check_invariants
from readhesion_analysis.reader import RecordedRun
from readhesion_analysis.robustness import robustness_summary
from readhesion_analysis.run_health import run_health

# What compute_kpis needs (kpis.REQUIRED), by the topic that carries it; the wheel speeds and
# rolling radii give the surface speeds.
_OTHER_KPI_TOPICS = {
    "/detector/vibration": ("slip",),
    "/controller/torque_command": ("command", "driver_demand"),
}
KPI_TOPICS = {
    "/plant/wheelset_state": (
        *(
            name
            for name in kpis.REQUIRED
            if name != "t" and all(name not in v for v in _OTHER_KPI_TOPICS.values())
        ),
        "omega_left",
        "omega_right",
        "rolling_radius_left",
        "rolling_radius_right",
    ),
    **_OTHER_KPI_TOPICS,
}


def _float(custom: dict[str, str], key: str) -> float | None:
    try:
        value = float(custom[key])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


def controller_reducing(run: Any) -> tuple[Any, Any] | None:
    """(stamps [ns], reducing) of each step's first TorqueCommand: the controller's own slip
    state, mode 'reducing' (KPIS.md's "controller's slip flag"); None if it reports no mode."""
    import numpy as np

    command = run.topics.get("/controller/torque_command")
    modes = command.strings.get("mode") if command is not None else None
    if modes is None or len(modes) != len(command.stamp_ns) or not len(modes):
        return None
    stamps, first = np.unique(command.stamp_ns, return_index=True)
    return stamps, np.array([modes[i] == "reducing" for i in first], dtype=bool)


def kpi_series(run: Any) -> dict[str, Any] | None:
    """The arrays compute_kpis needs from a RecordedRun (None if the run lacks the topics): the
    three per-step topics joined on equal stamps, t = stamp [ns] / 1e9, ``slip`` the
    controller's own slip state and ``detector_slip`` the thesis detector's flag."""
    import numpy as np

    if any(topic not in run.topics or len(run.topics[topic]) == 0 for topic in KPI_TOPICS):
        return None
    stamps = None
    for topic in KPI_TOPICS:
        s = np.unique(run.topics[topic].stamp_ns)
        stamps = s if stamps is None else np.intersect1d(stamps, s)
    assert stamps is not None
    if stamps.size < 2:
        return None
    series: dict[str, np.ndarray] = {"t": stamps / 1e9}
    for topic, names in KPI_TOPICS.items():
        data = run.topics[topic]
        _, first = np.unique(data.stamp_ns, return_index=True)
        rows = first[np.searchsorted(data.stamp_ns[first], stamps)]
        for name in names:
            if name in data.fields:
                series[name] = np.asarray(data.fields[name], dtype=float)[rows]
    # KPIS.md judges "the controller's slip flag": a controller's own state, not the thesis
    # detector's (which runs beside every controller). A controller flags slip while its
    # mode is 'reducing'; the detector's flag is kept as detector_slip.
    reducing = controller_reducing(run)
    if reducing is not None:
        command_stamps, state = reducing
        series["detector_slip"] = series["slip"]
        series["slip"] = state[np.searchsorted(command_stamps, stamps)].astype(float)
    return series


def figures_from_series(series: dict[str, Any], custom: dict[str, str]) -> dict[str, Any]:
    """KPIS.md figures of a run's joined arrays (:func:`kpi_series`, or the core loop's) and
    the scenario facts the recording carries in its custom_data (t_event_s, gear_ratio,
    wheel_radius, equivalent_mass, rotating_inertia): the event time, the ideal controller's
    speed gain, then readhesion_analysis.kpis.compute_kpis."""
    import numpy as np

    t = series["t"]
    t_event = _float(custom, "t_event_s")
    gear, radius = _float(custom, "gear_ratio"), _float(custom, "wheel_radius")
    if t_event is None:
        t_event = kpis.event_time_adhesion_drop(
            t, np.vstack([series["adhesion_max_left"], series["adhesion_max_right"]])
        )
    if t_event is None and gear is not None and radius is not None:
        t_event = kpis.event_time_poor_start(
            t,
            series["driver_demand"],
            gear,
            radius,
            series["adhesion_max_left"],
            series["adhesion_max_right"],
            series["normal_load_left"],
            series["normal_load_right"],
        )
    mass = _float(custom, "equivalent_mass")
    inertia = _float(custom, "rotating_inertia")
    share = 1.0
    if inertia is not None and mass is not None and radius is not None:
        share = kpis.rotating_share(inertia, mass, radius)
    ideal = None
    if t_event is not None and gear is not None and radius is not None and mass is not None:
        ideal = kpis.ideal_speed_gain(
            t,
            t_event,
            series["driver_demand"],
            series["adhesion_max_left"],
            series["adhesion_max_right"],
            series["normal_load_left"],
            series["normal_load_right"],
            gear,
            radius,
            mass,
            share,
        )
    figures = dict(kpis.compute_kpis(series, t_event, radius, ideal, gear, share))
    figures["t_event_s"] = t_event
    return figures


def kpi_figures(run: Any) -> dict[str, Any] | None:
    """KPIS.md figures of a RecordedRun (None if the run lacks the topics)."""
    series = kpi_series(run)
    return None if series is None else figures_from_series(series, run.custom_data)


def check_run(
    run: RecordedRun, expected_topics: Iterable[str] | None = None
) -> tuple[InvariantReport, dict[str, Any]]:
    """(InvariantReport, the kpis.json mapping) of a recorded run: invariants (with the run's
    health: fail-safe domination, unexpected publishers), KPI figures (``partial`` for a run
    with fewer steps than planned), message counts and the robustness summary."""
    report = check_invariants(run, expected_topics)
    health = run_health(run, report.span_end_ns)
    report.problems += health.problems()
    figures = kpi_figures(run)
    if figures is not None and not health.complete:
        figures["partial"] = True
    out: dict[str, Any] = {
        "bag": str(run.path),
        "invariants": report.passed,
        "torque_cmd_violations": report.torque_cmd_violations,
        "message_counts": run.counts(),
        "invariant_details": report.to_json(),
        "run": health.to_json(),
    }
    if figures is not None:
        out["kpis"] = figures
    gaps = {name: step.gaps for name, step in report.per_step.items()}
    out["robustness"] = robustness_summary(run, gaps)
    return report, out
