"""Launch-free harness: compose a run's nodes in this process on one executor, run it for its
simulated duration and shut it down cleanly (tests and `readhesion run` both use it).

    with InProcessGraph(plan, bag_dir=out / "bag", domain_id=lease.domain_id) as graph:
        result = graph.run()
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.task import Future

from readhesion_bringup.graph import (
    NODE_KINDS,
    GraphPlan,
    external_dut_conditions,
    ros_parameter_list,
)
from readhesion_bringup.interrupts import EXIT_STATUS, on_stop, stop_requested
from readhesion_common.executors import executor_kind, make_executor


@dataclass
class RunResult:
    """What a run did, for summary.json."""

    steps: int
    sim_time_s: float
    wall_s: float
    executor: str
    placement: str
    exit_code: int = 0
    error: str = ""
    message_counts: dict[str, int] = field(default_factory=dict)
    rejected_inputs: dict[str, int] = field(default_factory=dict)
    latency_s: list[float] = field(default_factory=list)
    stale_steps: int = 0
    command_age_steps: dict[str, int] = field(default_factory=dict)
    """Real time: how many steps old the applied command was, counted over the steps."""
    cpu_s: float = 0.0
    """CPU time of every process of the run (all threads) over the stepping, the figure a
    busy machine disturbs least."""
    cpu_by_process: dict[str, float] = field(default_factory=dict)
    """The same per process (or node)."""
    late_steps: int = 0
    """Real time: steps advanced with a command older than the previous step (age > 1)."""
    slipped_steps: int = 0
    """Real time: periods given up because a release came a whole period late or more."""
    release_lateness_s: list[float] = field(default_factory=list)
    """Real time: per step, release time minus its deadline."""
    realtime_settings: dict[str, Any] = field(default_factory=dict)
    """Real time: scheduling settings in force in the process that stepped the plant."""
    host_steal_s: float | None = None
    """Real time: CPU time the hypervisor took from this machine's CPUs over the stepping
    (/proc/stat steal, 10 ms resolution; None where the kernel does not report it)."""
    planned_steps: int = 0
    unexpected_publishers: list[str] = field(default_factory=list)
    """Publishers the plan does not have, seen on an input topic (validation.PublisherGate)."""
    ignored_inputs: dict[str, int] = field(default_factory=dict)
    """Per node, messages from such publishers that it ignored (none listed: none ignored)."""
    interrupted: str = ""
    """The signal (SIGINT, SIGTERM) that stopped the run early, '' if it ran to its end."""

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_time_s / self.wall_s if self.wall_s > 0 else 0.0


def node_parameters(plan_parameters: dict[str, Any], sim_time: bool) -> list[Parameter]:
    """rclpy Parameter overrides for one node."""
    params = [Parameter(k, value=v) for k, v in ros_parameter_list(plan_parameters)]
    if sim_time:
        params.append(Parameter("use_sim_time", value=True))
    return params


class InProcessGraph:
    """All nodes of a plan in one process, one executor, one ROS context."""

    def __init__(
        self,
        plan: GraphPlan,
        bag_dir: Path | None = None,
        domain_id: int | None = None,
        prefer_events: bool = True,
        timeout_s: float | None = None,
        kinds: frozenset[str] | None = None,
        external_dut: bool = False,
        placement: str = "in-process",
    ) -> None:
        """``kinds``: host only the nodes of these kinds (the rest of ``plan`` runs in other
        processes); ``external_dut``: the device under test is not in ``plan``'s hands, the
        plant starts once the rig is linked and someone publishes the torque command."""
        self.plan = plan
        self.kinds = kinds
        self.external_dut = external_dut
        self.placement = placement
        self.on_stepping: Callable[[bool], None] | None = None
        """Called with True right before the stepping and False right after it."""
        self.bag_dir = bag_dir
        self.domain_id = domain_id
        self.prefer_events = prefer_events
        self.timeout_s = timeout_s if timeout_s is not None else 60.0 + 20.0 * plan.duration_s
        self.nodes: dict[str, Any] = {}
        self.context: rclpy.Context | None = None

    def __enter__(self) -> InProcessGraph:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        try:
            self.executor = make_executor(self.context, self.prefer_events)
            for node_plan in self.plan.nodes:
                if node_plan.kind == "recorder" and self.bag_dir is None:
                    continue
                if self.kinds is not None and node_plan.kind not in self.kinds:
                    continue
                parameters = dict(node_plan.parameters)
                if self.external_dut and "expected_publishers" in parameters:
                    parameters["expected_publishers"] = self._own_publishers(
                        parameters["expected_publishers"]
                    )
                if node_plan.kind == "plant" and self.external_dut:
                    subscribers, publishers = external_dut_conditions(self.launched_plan())
                    parameters.setdefault("expected_subscribers", subscribers)
                    parameters.setdefault("awaited_publishers", publishers)
                elif node_plan.kind == "plant":
                    parameters.setdefault("expected_subscribers", self.start_conditions())
                elif node_plan.kind != "recorder":
                    parameters["expected_readers"] = self.launched_plan().expected_readers(
                        node_plan
                    )
                if node_plan.kind == "recorder":
                    parameters["output"] = str(self.bag_dir)
                cls = NODE_KINDS[node_plan.kind].load()
                extra = {"custom_data": node_plan.metadata} if node_plan.metadata else {}
                node = cls(
                    node_name=node_plan.name,
                    context=self.context,
                    parameter_overrides=node_parameters(parameters, sim_time=False),
                    **extra,
                )
                self.nodes[node_plan.name] = node
                self.executor.add_node(node)
        except BaseException:
            self._teardown()
            raise
        return self

    def _own_publishers(self, entries: list[str]) -> list[str]:
        """``expected_publishers`` entries naming nodes this harness starts: the device under
        test is someone else's, its node names are not the plan's, so the first publisher of
        each of its outputs claims that input (validation.PublisherGate)."""
        started = {
            f"/{n.name}" for n in self.plan.nodes if self.kinds is None or n.kind in self.kinds
        }
        kept = [e for e in entries if e and e.partition("=")[2] in started]
        return kept or [""]

    def launched_plan(self) -> GraphPlan:
        """The nodes this harness starts (the recorder only when it records)."""
        if self.bag_dir is None:
            return GraphPlan(
                [n for n in self.plan.nodes if n.kind != "recorder"], self.plan.duration_s
            )
        return self.plan

    def start_conditions(self) -> list[str]:
        """The plant waits for every link, the recorder's included when it records."""
        return self.launched_plan().start_conditions()

    @property
    def plant(self) -> Any:
        """The plant node."""
        return self.nodes[self.plan.node("plant").name]

    def serve(self, stop: Future) -> None:
        """A group without the plant (the device under test): answer until ``stop`` is done
        or the context shuts down."""
        assert self.context is not None
        try:
            while self.context.ok() and not stop.done():
                self.executor.spin_until_future_complete(stop, timeout_sec=0.5)
        except ExternalShutdownException:
            pass

    @property
    def recorder(self) -> Any | None:
        """The recorder node, if recording."""
        for plan in self.plan.nodes:
            if plan.kind == "recorder" and plan.name in self.nodes:
                return self.nodes[plan.name]
        return None

    def run(self) -> RunResult:
        """Spin until the plant has done its steps (or failed); then let the recorder catch up."""
        plant = self.plant
        deadline = time.monotonic() + self.timeout_s
        while (
            not plant.started
            and not plant.done.done()
            and time.monotonic() < deadline
            and not stop_requested()
        ):
            self.executor.spin_once(timeout_sec=0.01)
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        if self.on_stepping is not None:
            self.on_stepping(True)
        with on_stop(plant.request_stop):  # a signal ends the run after the current step
            if plant.started and not stop_requested():
                plant.drive(self.executor, timeout_s=max(deadline - time.monotonic(), 0.1))
        interrupted = stop_requested()
        wall = plant.wall_s or (time.perf_counter() - t0)
        cpu = time.process_time() - cpu0
        if self.on_stepping is not None:
            self.on_stepping(False)
        error = plant.error
        if interrupted:
            pass
        elif not plant.started and not error:
            error = "the graph was not discovered in time (plant never started)"
        elif not plant.finished:
            error = f"run did not finish within {self.timeout_s:g} s of wall time"
        self._drain(plant.step_index + 1 if plant.started else 0)
        recorder = self.recorder
        failed = getattr(recorder, "failed", "")
        if failed and recorder is not None:
            recorder.close()
            error = failed
        steps = plant.step_index + 1 if plant.started else 0
        return RunResult(
            steps=steps,
            sim_time_s=steps * 1e-3,
            wall_s=wall,
            executor=executor_kind(self.executor),
            placement=self.placement,
            exit_code=EXIT_STATUS.get(interrupted)
            or (5 if failed else 0)
            or (plant.exit_code if not error or plant.exit_code else 4),
            error=error,
            message_counts=recorder.counts() if recorder is not None else {},
            rejected_inputs={
                name: int(getattr(node, "rejected", 0)) for name, node in self.nodes.items()
            },
            latency_s=list(plant.latencies_s),
            stale_steps=plant.stale_steps,
            command_age_steps=plant.report()["command_age_steps"],
            cpu_s=cpu,
            cpu_by_process={self.placement: cpu},
            late_steps=plant.late_steps,
            slipped_steps=plant.slipped_steps,
            release_lateness_s=list(plant.release_lateness_s),
            host_steal_s=plant.host_steal_s,
            planned_steps=plant.total_steps,
            unexpected_publishers=[
                line
                for node in self.nodes.values()
                for line in getattr(node, "unexpected_publishers", [])
            ],
            ignored_inputs={
                name: count
                for name, node in self.nodes.items()
                if (count := int(getattr(node, "ignored_messages", 0)))
            },
            interrupted=interrupted,
        )

    def _drain(self, steps: int, timeout_s: float = 5.0) -> None:
        """Spin until the recorder has every per-step message of the run (or a timeout)."""
        recorder = self.recorder
        if recorder is None:
            return
        wanted = [t for t in self.plan.per_step_topics() if t in recorder.counts()]
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            counts = recorder.counts()
            if all(counts.get(t, 0) >= steps for t in wanted):
                break
            self.executor.spin_once(timeout_sec=0.01)

    def __exit__(self, *exc: object) -> None:
        self._teardown()

    def _teardown(self) -> None:
        for node in reversed(list(self.nodes.values())):
            close = getattr(node, "close", None)
            if close is not None:
                close()
        if hasattr(self, "executor"):
            self.executor.shutdown()
        for node in self.nodes.values():
            node.destroy_node()
        self.nodes.clear()
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
            self.context = None
