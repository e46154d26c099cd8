"""`readhesion bench --realtime`: each placement in real time, as a table and JSON.

Per run: release lateness p50/p99/max, command-age histogram and the shares answered within
0, 1 and 2 steps, loop latency p50/p99/max, stale (age > 0), late (age > 1) and slipped
steps, CPU per simulated second (every process of the run, over the stepping), and the
scenario's KPIs beside the lockstep run's. ``--hog`` adds a busy loop pinned to one CPU for
the loaded-machine table. The 1-minute load average is recorded before and after each run:
the machine is shared, so read each figure with the load beside it.

After each repeat of placements the host floor runs: the plant's own pacer for as many
steps, doing the in-process run's CPU per step as a calibrated loop and nothing else (no
ROS), under the same scheduling settings (host_noise.host_floor). Its slipped steps are what
this machine takes from any loop of that duty in the same minutes; the hypervisor's steal
time is given beside every row.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

KPI_KEYS = ("peak_creepage", "recovery_time_s")
TARGETS = {
    "in-process": "0 slipped; age 0 >= 99 %; latency p99 < 1 ms; lateness p99 < 0.2 ms; "
    "CPU < 0.5 core",
    "rig-dut": "0 slipped; age <= 1 >= 99 %; latency p99 < 2 ms",
    "processes": "age <= 2 >= 95 %",
}


def _hog(cpu: int) -> None:
    """A Python busy loop on one CPU (the loaded-machine case)."""
    os.sched_setaffinity(0, [cpu])
    while True:
        pass


def kpis_of(bag: Path) -> dict[str, Any]:
    """The KPI figures the bench compares (KPIS.md), read from a bag."""
    from readhesion_analysis.check import kpi_figures
    from readhesion_analysis.reader import read_bag

    figures = kpi_figures(read_bag(bag)) or {}
    return {key: figures.get(key) for key in KPI_KEYS}


def share(ages: dict[str, int], limit: int) -> float:
    """Fraction of steps whose command age is in [0, limit]."""
    total = sum(ages.values())
    within = sum(
        n for key, n in ages.items() if key.lstrip("-").isdigit() and 0 <= int(key) <= limit
    )
    return within / total if total else 0.0


def realtime_row(
    scenario: Any,
    placement: str,
    lockstep_kpis: dict[str, Any],
    settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One real-time run of ``scenario`` in ``placement`` and its figures."""
    from readhesion_bringup.runner import run_scenario

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="readhesion_rtbench_") as tmp:
        summary = run_scenario(
            scenario,
            Path(tmp),
            placement=placement,
            mode="realtime",
            realtime_settings=settings,
        )
        kpis = kpis_of(Path(tmp) / "bag") if not summary["error"] else {}
    if summary["error"] or summary["release_lateness_p50_s"] is None:
        return {
            "placement": placement,
            "error": summary["error"] or "no step was paced",
            "load_before": load_before,
            "load_after": os.getloadavg()[0],
        }
    ages = summary["command_age_steps"]
    sim_s = summary["sim_time_s"] or 1.0
    steal = summary.get("host_steal_s")
    row: dict[str, Any] = {
        "placement": placement,
        "error": summary["error"],
        "steps": summary["steps"],
        "wall_s": summary["wall_s"],
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "release_lateness_ms": {
            k: 1e3 * summary[f"release_lateness_{k}_s"] for k in ("p50", "p99", "max")
        },
        "latency_ms": {
            k: 1e3 * v if v is not None else None
            for k, v in (
                ("p50", summary["latency_p50_s"]),
                ("p99", summary["latency_p99_s"]),
                ("max", summary["latency_max_s"]),
            )
        },
        "command_age_steps": ages,
        "age_0_share": share(ages, 0),
        "age_le_1_share": share(ages, 1),
        "age_le_2_share": share(ages, 2),
        "stale_steps": summary["stale_steps"],
        "late_steps": summary["late_steps"],
        "slipped_steps": summary["slipped_steps"],
        "host_steal_ms": None if steal is None else 1e3 * steal,
        "cpu_per_sim_s": summary["cpu_s"] / sim_s,
        "cpu_by_process_per_sim_s": {k: v / sim_s for k, v in summary["cpu_by_process"].items()},
        "realtime_settings": summary["realtime_settings"],
        "kpis": kpis,
        "kpis_vs_lockstep": {
            key: (kpis[key] / lockstep_kpis[key] - 1.0)
            if kpis.get(key) and lockstep_kpis.get(key)
            else None
            for key in KPI_KEYS
        },
    }
    return row


def floor_row(steps: int, work_ms: float) -> dict[str, Any]:
    """The host floor (host_noise.host_floor) in the bench's own process and settings."""
    from readhesion_common.host_noise import host_floor

    load_before = os.getloadavg()[0]
    floor = host_floor(steps, round(work_ms * 1e6))
    lateness, steal = floor["release_lateness_s"], floor["host_steal_s"]
    return {
        "placement": "host floor",
        "error": "",
        "steps": steps,
        "work_ms": work_ms,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "release_lateness_ms": {k: 1e3 * v for k, v in lateness.items()},
        "slipped_steps": floor["slipped_steps"],
        "late_releases_half_period": floor["late_releases_half_period"],
        "host_steal_ms": None if steal is None else 1e3 * steal,
    }


def _fmt(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def print_table(rows: list[dict[str, Any]], lockstep_kpis: dict[str, Any]) -> None:
    """The table of the verb's output."""
    head = (
        f"{'placement':<11} {'load':>9} {'lateness p50/p99/max ms':>24} "
        f"{'latency p50/p99/max ms':>23} {'age0 %':>6} {'<=1 %':>6} {'<=2 %':>6} "
        f"{'stale':>5} {'late':>5} {'slip':>5} {'steal ms':>8} {'CPU/sim s':>9} "
        f"{'peak cr.':>8} {'recov s':>8}"
    )
    print(head)
    for r in rows:
        if r["error"]:
            print(f"{r['placement']:<11} error: {r['error']}")
            continue
        rel = r["release_lateness_ms"]
        lateness = _fmt(rel["p50"], 3) + "/" + _fmt(rel["p99"], 3) + "/" + _fmt(rel["max"], 1)
        load = f"{r['load_before']:>4.1f}-{r['load_after']:<4.1f}"
        steal = _fmt(r["host_steal_ms"], 0)
        if r["placement"] == "host floor":
            work = f"pacer + {r['work_ms']:.2f} ms of work a step, no ROS"
            print(
                f"{'host floor':<11} {load} {lateness:>24} {work:>23} {'':>6} {'':>6} {'':>6} "
                f"{'':>5} {'':>5} {r['slipped_steps']:>5} {steal:>8}"
            )
            continue
        lat = r["latency_ms"]
        print(
            f"{r['placement']:<11} {load} {lateness:>24} "
            f"{_fmt(lat['p50']) + '/' + _fmt(lat['p99']) + '/' + _fmt(lat['max'], 1):>23} "
            f"{100 * r['age_0_share']:>6.1f} {100 * r['age_le_1_share']:>6.1f} "
            f"{100 * r['age_le_2_share']:>6.1f} {r['stale_steps']:>5} {r['late_steps']:>5} "
            f"{r['slipped_steps']:>5} {steal:>8} {r['cpu_per_sim_s']:>9.2f} "
            f"{_fmt(r['kpis'].get('peak_creepage'), 4):>8} "
            f"{_fmt(r['kpis'].get('recovery_time_s'), 4):>8}"
        )
    print(
        f"{'lockstep':<11} {'':>9} {'':>24} {'':>23} {'':>6} {'':>6} {'':>6} {'':>5} {'':>5} "
        f"{'':>5} {'':>8} {'':>9} {_fmt(lockstep_kpis.get('peak_creepage'), 4):>8} "
        f"{_fmt(lockstep_kpis.get('recovery_time_s'), 4):>8}"
    )
    for r in rows:
        if not r["error"] and r["placement"] != "host floor":
            ages = ", ".join(
                f"{k}: {v}" for k, v in sorted(r["command_age_steps"].items(), key=_age_key)
            )
            diff = ", ".join(
                f"{k} {100 * v:+.1f} %" for k, v in r["kpis_vs_lockstep"].items() if v is not None
            )
            print(f"  {r['placement']}: ages {ages}; KPIs vs lockstep: {diff or '-'}")
    print(
        "lateness: release after its deadline; latency: state out to command in; age: steps "
        "between a step and the command that advanced it (0 = answered in its own step); "
        "stale: age > 0; late: age > 1; slip: periods given up; steal: CPU time the "
        "hypervisor took from the machine over the stepping (10 ms resolution); CPU: every "
        "process of the run over the stepping, per simulated second; load: 1-min load "
        "average before-after; host floor: the same pacer and settings with a calibrated loop of "
        "the in-process run's CPU per step and no ROS, what the machine alone costs"
    )
    print("targets (idle machine): " + "; ".join(f"{k}: {v}" for k, v in TARGETS.items()))


def _age_key(item: tuple[str, int]) -> int:
    key = item[0]
    return 10**6 if key.startswith(">=") else int(key)


def run_realtime_bench(args: argparse.Namespace) -> int:
    """Lockstep once for the KPIs, then each placement ``--repeat`` times in real time."""
    from readhesion_bringup.runner import run_scenario
    from readhesion_bringup.scenario import load_scenario
    from readhesion_bringup.verbs.run import realtime_settings

    placements = [p.strip() for p in args.placements.split(",") if p.strip()]
    for p in placements:
        if p not in TARGETS:
            raise ValueError(f"--placements {p!r}: must be among {', '.join(TARGETS)}")
    scenario = load_scenario(args.scenario)
    if args.seconds is not None:
        scenario = replace(scenario, duration_s=args.seconds)
    with tempfile.TemporaryDirectory(prefix="readhesion_rtbench_") as tmp:
        lockstep = run_scenario(scenario, Path(tmp), placement="in-process")
        if lockstep["error"]:
            raise RuntimeError(f"bench --realtime: lockstep run failed: {lockstep['error']}")
        lockstep_kpis = kpis_of(Path(tmp) / "bag")
    hog = None
    if args.hog is not None:  # started first: it must not inherit the real-time settings
        hog = multiprocessing.get_context("fork").Process(
            target=_hog, args=(args.hog,), daemon=True
        )
        hog.start()
        time.sleep(0.5)
    steps = round(scenario.duration_s * 1000)
    rows = []
    try:
        settings = realtime_settings(args)
        for _ in range(args.repeat):
            work_ms = args.floor_work_ms
            for placement in placements:
                row = realtime_row(scenario, placement, lockstep_kpis, settings)
                rows.append(row)
                if placement == "in-process" and not row["error"]:
                    work_ms = row["cpu_per_sim_s"]  # CPU seconds per simulated second = ms/step
            if not args.no_floor:
                rows.append(floor_row(steps, work_ms))
    finally:
        if hog is not None:
            hog.terminate()
            hog.join()
    policy = rows[0].get("realtime_settings", {}) if rows else {}
    print(
        f"{scenario.name}, {steps} steps per run in real time, "
        f"{os.cpu_count()} CPUs, {policy.get('policy', '?')} priority "
        f"{policy.get('priority', '?')}, mlockall {policy.get('mlockall', '?')}, CPU latency "
        + (
            f"{policy['cpu_dma_latency_us']} us held"
            if policy.get("cpu_dma_latency_us") is not None
            else f"not held ({policy.get('cpu_dma_latency_note', 'no --rt-priority')})"
        )
        + (f", busy-loop hog on CPU {args.hog}" if args.hog is not None else "")
    )
    print_table(rows, lockstep_kpis)
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "scenario": scenario.name,
                    "steps": steps,
                    "hog_cpu": args.hog,
                    "lockstep_kpis": lockstep_kpis,
                    "runs": rows,
                    "targets": TARGETS,
                },
                indent=2,
            )
        )
    return 1 if any(r["error"] for r in rows) else 0
