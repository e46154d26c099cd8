"""Fault injection: a scenario's ``faults`` section as node parameters of the plan
(no rclpy here; the node kill is readhesion_bringup.fault_graph).

- speed freeze / dropout: the encoder stage's ``fault.*`` parameters (sim time, any mode);
- message loss: ``drop_output_probability`` (seeded by the scenario seed) on the named nodes'
  publishers (real time only);
- a killed node: fault_graph.FaultInjectingProcessGraph sends SIGKILL to its process at sim
  time ``kill_at_s`` and restarts it with the same command ``restart_after_s`` of wall time
  later (real time, one process per node).
"""

from __future__ import annotations

import dataclasses
import json

from readhesion_bringup.graph import GraphPlan
from readhesion_bringup.scenario import FaultSpec, Scenario, ScenarioError


def apply_faults(plan: GraphPlan, s: Scenario, mode: str) -> None:
    """Write the scenario's faults into the plan's node parameters (in place)."""
    f = s.faults
    if f.needs_realtime and mode != "realtime":
        raise ScenarioError(
            f"scenario {s.name}: faults.drop_output / faults.kill_node: need --mode realtime "
            "(in lockstep the loop waits for every message by design)"
        )
    encoder = plan.node("encoder").parameters
    if f.speed_freeze_at_s is not None:
        encoder["fault.freeze_at_s"] = float(f.speed_freeze_at_s)
        encoder["fault.freeze_for_s"] = float(f.speed_freeze_for_s)
    if f.speed_dropout_at_s is not None:
        encoder["fault.dropout_at_s"] = float(f.speed_dropout_at_s)
        encoder["fault.dropout_for_s"] = float(f.speed_dropout_for_s)
    names = {n.name for n in plan.nodes}
    for node, probability in f.drop_output:
        if node not in names:
            raise ScenarioError(f"scenario {s.name}: faults.drop_output.{node}: not in this graph")
        params = next(n for n in plan.nodes if n.name == node).parameters
        params["drop_output_probability"] = float(probability)
        params["drop_seed"] = int(s.seed)
    if f.kill_node is not None and f.kill_node not in names:
        raise ScenarioError(f"scenario {s.name}: faults.kill_node = {f.kill_node!r}: not in graph")
    if f != FaultSpec():
        for n in plan.nodes:
            if n.kind == "recorder":
                n.metadata["faults"] = json.dumps(dataclasses.asdict(f))
