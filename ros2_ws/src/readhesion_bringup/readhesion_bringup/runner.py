"""One run of a scenario: plan the graph, run it (in one process or one process per node),
record it, and write summary.json. `readhesion run`, the campaign and the tests call this."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from readhesion_bringup.graph import PLACEMENTS, RIG_KINDS
from readhesion_bringup.harness import InProcessGraph, RunResult
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import Scenario
from readhesion_common.domains import acquire_domain, domain_from_environment
from readhesion_common.pacer import percentiles
from readhesion_common.topics import TORQUE_COMMAND


def run_scenario(
    scenario: Scenario,
    out_dir: Path,
    placement: str = "in-process",
    mode: str = "lockstep",
    record: bool = True,
    live_port: int | None = None,
    live_rate_hz: float | None = None,
    domain_id: int | None = None,
    wait_s: float | None = None,
    on_waiting: Callable[[int], None] | None = None,
    realtime_settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` into ``out_dir`` (bag/ and summary.json); return the summary.

    ``live_port``: the recorder also serves the run to the Foxglove app on that port, the
    per-step topics at ``live_rate_hz`` (default recorder.LIVE_RATE_HZ). ``placement`` is one
    of graph.PLACEMENTS. The run leases a free ROS domain unless ``domain_id`` names one;
    ``rig`` runs on ``domain_id`` (None: ROS_DOMAIN_ID, else 0: the device under test is
    someone else's) and waits up to ``wait_s`` for the device under test, calling
    ``on_waiting(domain_id)`` once it listens. A SIGINT/SIGTERM ends the run early with its
    summary (interrupts.py)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    bag_dir = out_dir / "bag"
    if record and bag_dir.exists():
        raise FileExistsError(f"{bag_dir}: already exists (choose another --out or remove it)")
    plan = build_plan(scenario, mode=mode)
    if placement not in PLACEMENTS:
        raise ValueError(f"placement = {placement!r}: must be one of {', '.join(PLACEMENTS)}")
    if live_port is not None:
        if not record:
            raise ValueError("live view: needs the recorder (record=True)")
        plan.node("recorder").parameters["foxglove_port"] = int(live_port)
        if live_rate_hz is not None:
            plan.node("recorder").parameters["foxglove_rate_hz"] = float(live_rate_hz)
    if scenario.faults.kill_node is not None and placement != "processes":
        raise ValueError("faults.kill_node: needs --processes (a node is killed by its process)")
    if placement == "rig" and domain_id is None:
        domain_id = domain_from_environment() or 0
    lease = acquire_domain(f"{scenario.name}:{scenario.controller}:{out_dir}", domain_id)
    started = time.time()
    try:
        if placement == "in-process":
            with InProcessGraph(
                plan, bag_dir=bag_dir if record else None, domain_id=lease.domain_id
            ) as graph:
                result = graph.run()
        elif placement == "rig":
            if record:  # someone else's DUT need not publish the project's DUT topics
                rig_topics = plan.subset(RIG_KINDS).per_step_topics()
                recorder = plan.node("recorder")
                recorder.metadata["expected_topics"] = ",".join([*rig_topics, TORQUE_COMMAND.name])
            # The device under test is someone else's: the user's ROS domain and discovery
            # settings, not a private one.
            with InProcessGraph(
                plan,
                bag_dir=bag_dir if record else None,
                domain_id=lease.domain_id,
                kinds=RIG_KINDS,
                external_dut=True,
                placement="rig",
                timeout_s=wait_s + 20.0 * plan.duration_s if wait_s is not None else None,
            ) as graph:
                if on_waiting is not None:
                    on_waiting(graph.context.get_domain_id() if graph.context else -1)
                result = graph.run()
        elif placement == "rig-dut":
            from readhesion_bringup.dut import RigDutGraph

            with RigDutGraph(
                plan,
                bag_dir=bag_dir if record else None,
                domain_id=lease.domain_id,
                log_dir=out_dir / "logs",
            ) as rgraph:
                result = rgraph.run()
        elif placement == "processes":
            from readhesion_bringup.processes import ProcessGraph

            kill: dict[str, Any] = {}
            graph_cls: type = ProcessGraph
            if scenario.faults.kill_node is not None:
                from readhesion_bringup.fault_graph import FaultInjectingProcessGraph

                graph_cls = FaultInjectingProcessGraph
                f = scenario.faults
                kill = dict(
                    kill_node=f.kill_node, kill_at_s=f.kill_at_s, restart_after_s=f.restart_after_s
                )
            with graph_cls(
                plan,
                bag_dir=bag_dir if record else None,
                domain_id=lease.domain_id,
                log_dir=out_dir / "logs",
                **kill,
            ) as pgraph:
                result = pgraph.run()
    finally:
        lease.release()
    if realtime_settings is not None:
        result.realtime_settings = realtime_settings
    summary = make_summary(scenario, result, mode, started)
    summary.update(domain_id=lease.domain_id, domain_shared=not lease.exclusive)
    path = out_dir / "summary.json"
    try:
        path.write_text(json.dumps(summary, indent=2), encoding="utf-8")
    except OSError as exc:  # a full disk: say what failed before, too
        also = f"; {summary['error']}" if summary["error"] else ""
        raise OSError(exc.errno, f"{exc.strerror}{also}", str(path)) from None
    return summary


def make_summary(
    scenario: Scenario, result: RunResult, mode: str, started: float
) -> dict[str, Any]:
    """What ran, how long it took, what was recorded."""
    data = asdict(result)
    latency = percentiles(data.pop("latency_s"))
    lateness = percentiles(data.pop("release_lateness_s"))
    data.update(
        scenario=scenario.name,
        scenario_file=scenario.source,
        description=scenario.description,
        controller=scenario.controller,
        mode=mode,
        real_time_factor=result.real_time_factor,
        started_unix=started,
        host=platform.node(),
        latency_p50_s=latency["p50"],
        latency_p99_s=latency["p99"],
        latency_max_s=latency["max"],
    )
    if mode == "realtime":
        data.update(
            release_lateness_p50_s=lateness["p50"],
            release_lateness_p99_s=lateness["p99"],
            release_lateness_max_s=lateness["max"],
        )
    return data
