"""The node graph of one run: which nodes, their parameters, and who publishes and subscribes
what. Shared by both placements (all nodes in one process, or each in its own process), so they
start the same graph with the same parameters.

Data flow of one 1 ms step (lockstep):
    plant --WheelsetState, MotorState, /clock--> encoder, trailer_encoder, driver, recorder
    encoder --WheelSpeed--> estimator --TorsionEstimate--> detector --VibrationStatus--> controller
    driver --DriverDemand--> controller --TorqueCommand--> plant (releases step k+1)
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from readhesion_common import topics as tp
from readhesion_controller.registry import REFERENCE_SPEED, controller_spec


@dataclass(frozen=True)
class NodeKind:
    """An executable of the graph and the class behind it."""

    package: str
    executable: str
    factory: str  # "module:Class"

    def load(self) -> Any:
        """The node class."""
        module, _, attr = self.factory.partition(":")
        return getattr(importlib.import_module(module), attr)


NODE_KINDS: dict[str, NodeKind] = {
    "plant": NodeKind("traction_plant", "plant_node", "traction_plant.plant_node:PlantNode"),
    "encoder": NodeKind(
        "encoder_emulator", "encoder_node", "encoder_emulator.encoder_node:EncoderNode"
    ),
    "estimator": NodeKind(
        "readhesion_controller",
        "estimator_node",
        "readhesion_controller.estimator_node:EstimatorNode",
    ),
    "detector": NodeKind(
        "readhesion_controller", "detector_node", "readhesion_controller.detector_node:DetectorNode"
    ),
    "controller": NodeKind(
        "readhesion_controller",
        "controller_node",
        "readhesion_controller.controller_node:ControllerNode",
    ),
    "driver": NodeKind(
        "readhesion_bringup", "driver_node", "readhesion_bringup.driver_node:DriverNode"
    ),
    "recorder": NodeKind(
        "readhesion_recording", "recorder_node", "readhesion_recording.recorder:BagRecorder"
    ),
}


PLACEMENTS = ("in-process", "rig-dut", "processes", "rig")
"""Where a run's nodes go: all in this process; the rig (plant, encoders, driver, recorder)
here and the device under test (estimator, detector, controller) in one other process; every
node in its own process; or the rig alone, waiting for a device under test someone else
starts (``readhesion_bringup dut_node`` or a user's controller)."""
RIG_KINDS = frozenset({"plant", "encoder", "driver", "recorder"})
DUT_KINDS = frozenset({"estimator", "detector", "controller"})


@dataclass
class NodePlan:
    """One node of a run: its ROS name, kind and parameters (plain values, dotted names).

    No node of the graph runs with use_sim_time: the plant owns sim time and publishes
    /clock, and every other node is clocked by the stamps of its inputs (the lockstep join),
    which carry the same time. Six TimeSource subscriptions to /clock would add six deliveries
    and six rosidl Clock objects to each 1 ms step and change no output. A user may still start
    any node with use_sim_time:=true (its clock then follows /clock; replay --rerun does)."""

    name: str
    kind: str
    parameters: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, str] = field(default_factory=dict)
    """Recorder only: facts about the run stored in the bag (custom_data)."""

    def subscribes(self) -> list[str]:
        """Topics this node subscribes, from its kind and parameters."""
        p = self.parameters
        if self.kind == "plant":
            return [tp.TORQUE_COMMAND.name]
        if self.kind == "encoder":
            return [tp.WHEELSET_STATE.name]
        if self.kind == "driver":
            return [tp.MOTOR_STATE.name]
        if self.kind == "estimator":
            return [tp.WHEEL_SPEED.name]
        if self.kind == "detector":
            if p.get("detector.input", "kalman") == "kalman":
                return [tp.TORSION_ESTIMATE.name]
            return [tp.WHEELSET_STATE.name]
        if self.kind == "controller":
            subs = [tp.DRIVER_DEMAND.name, tp.VIBRATION_STATUS.name, tp.WHEEL_SPEED.name]
            if controller_spec(str(p.get("controller", "peak_seeking"))).needs(REFERENCE_SPEED):
                subs.append(tp.REFERENCE_SPEED.name)
            return subs
        if self.kind == "recorder":
            return list(p.get("topics", [t.name for t in tp.ALL_TOPICS]))
        raise ValueError(f"node {self.name}: unknown kind {self.kind!r}")

    def publishes(self) -> list[str]:
        """Per-step topics this node publishes."""
        if self.kind == "plant":
            timing = [tp.STEP_TIMING.name] if self.parameters.get("mode") == "realtime" else []
            return [tp.CLOCK.name, tp.WHEELSET_STATE.name, tp.MOTOR_STATE.name, *timing]
        if self.kind == "encoder":
            return [f"/{self.name}/pulses", f"/{self.name}/wheel_speed"]
        return {
            "driver": [tp.DRIVER_DEMAND.name],
            "estimator": [tp.TORSION_ESTIMATE.name],
            "detector": [tp.VIBRATION_STATUS.name],
            "controller": [tp.TORQUE_COMMAND.name],
            "recorder": [],
        }[self.kind]


@dataclass
class GraphPlan:
    """All nodes of one run."""

    nodes: list[NodePlan]
    duration_s: float

    def subset(self, kinds: frozenset[str]) -> GraphPlan:
        """The nodes of these kinds (the same NodePlan objects)."""
        return GraphPlan([n for n in self.nodes if n.kind in kinds], self.duration_s)

    def to_json(self) -> dict[str, Any]:
        """Plain data for a plan file (``from_json`` reads it back)."""
        return {
            "duration_s": self.duration_s,
            "nodes": [
                {"name": n.name, "kind": n.kind, "parameters": n.parameters, "metadata": n.metadata}
                for n in self.nodes
            ],
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> GraphPlan:
        """The plan ``to_json`` wrote."""
        return cls(
            [
                NodePlan(n["name"], n["kind"], dict(n["parameters"]), dict(n["metadata"]))
                for n in data["nodes"]
            ],
            float(data["duration_s"]),
        )

    def node(self, kind: str) -> NodePlan:
        """The (first) node of a kind."""
        for n in self.nodes:
            if n.kind == kind:
                return n
        raise KeyError(kind)

    def per_step_topics(self) -> list[str]:
        """Every topic published once per step in this graph."""
        out: list[str] = []
        for n in self.nodes:
            out += [t for t in n.publishes() if t not in out]
        return out

    def expected_endpoints(self) -> dict[str, tuple[int, int]]:
        """topic -> (publishers, subscriptions) once the whole graph is discovered."""
        counts: dict[str, list[int]] = {}
        for n in self.nodes:
            for t in n.publishes():
                counts.setdefault(t, [0, 0])[0] += 1
            for t in n.subscribes():
                counts.setdefault(t, [0, 0])[1] += 1
        return {t: (c[0], c[1]) for t, c in counts.items() if c[1] > 0 and c[0] > 0}

    def expected_readers(self, node: NodePlan) -> list[str]:
        """A stage's ``expected_readers`` entries: its outputs' reader counts in this graph.

        Lockstep only: there a message lost at start-up stalls the loop, so a stage holds its
        first outputs until every reader is matched. In real time a held message would arrive
        late and stale (and a restarted node's readers would get a burst of old steps), so
        nothing is held and the watchdog deals with what is missing."""
        if self.node("plant").parameters.get("mode", "lockstep") != "lockstep":
            return [""]
        endpoints = self.expected_endpoints()
        return [f"{t}={endpoints[t][1]}" for t in node.publishes() if t in endpoints] or [""]

    def expected_publishers(self, node: NodePlan) -> list[str]:
        """A node's ``expected_publishers`` entries: for each topic it subscribes, the nodes
        of this plan that publish it (validation.PublisherGate lets only those in)."""
        entries = [
            f"{topic}=/{other.name}"
            for topic in node.subscribes()
            for other in self.nodes
            if topic in other.publishes()
        ]
        return entries or [""]

    def start_conditions(self) -> list[str]:
        """The plant's ``expected_subscribers`` entries: every link of the loop discovered."""
        return [f"{t}={subs}" for t, (_, subs) in sorted(self.expected_endpoints().items())]


def external_dut_conditions(plan: GraphPlan) -> tuple[list[str], list[str]]:
    """The plant's (expected_subscribers, awaited_publishers) when only the rig runs: the
    rig's own links, and a publisher of the torque command (the device under test)."""
    rig = plan.subset(RIG_KINDS)
    return rig.start_conditions() or [""], [f"{tp.TORQUE_COMMAND.name}=1"]


def ros_parameter_list(values: dict[str, Any]) -> Iterable[tuple[str, Any]]:
    """Parameters with tuples turned into lists (what rclpy and YAML want)."""
    for key, value in values.items():
        yield key, list(value) if isinstance(value, tuple) else value
