"""A process graph that kills one node mid-run and starts it again: real time, one
process per node, so the rest of the graph runs on while the node is gone and its watchdog
(the controller's) has to notice."""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from typing import Any

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from readhesion_bringup.graph import GraphPlan
from readhesion_bringup.harness import RunResult
from readhesion_bringup.processes import ProcessGraph, _die_with_parent
from readhesion_common.shell import REPORT_PREFIX


def node_reports(output: str) -> list[dict[str, Any]]:
    """The READHESION_REPORT JSON lines a node printed (one per process lifetime)."""
    return [
        json.loads(line[len(REPORT_PREFIX) :])
        for line in output.splitlines()
        if line.startswith(REPORT_PREFIX)
    ]


class ClockWatcher:
    """The graph's sim time, from /clock, in its own ROS context and thread."""

    def __init__(self, domain_id: int | None) -> None:
        self.context = rclpy.Context()
        if domain_id is None:
            rclpy.init(context=self.context)
        else:
            rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("fault_clock_watcher", context=self.context)
        self.sim_ns = -1
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(Clock, "/clock", self._on_clock, qos)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_clock(self, msg: Clock) -> None:
        self.sim_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec

    def _spin(self) -> None:
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        while not self._stop.is_set() and self.context.ok():
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()

    def close(self) -> None:
        """Stop the thread and the context."""
        self._stop.set()
        self._thread.join(timeout=2)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class FaultInjectingProcessGraph(ProcessGraph):
    """ProcessGraph whose ``run`` SIGKILLs ``kill_node`` once the graph's sim time reaches
    ``kill_at_s`` and starts it again with the same command ``restart_after_s`` of wall time
    later (< 0: never). ``events`` says what was done, at which sim time."""

    def __init__(
        self,
        plan: GraphPlan,
        *args: Any,
        kill_node: str,
        kill_at_s: float,
        restart_after_s: float = 0.5,
        **kwargs: Any,
    ) -> None:
        super().__init__(plan, *args, **kwargs)
        self.kill_node, self.kill_at_s, self.restart_after_s = kill_node, kill_at_s, restart_after_s
        self.events: list[dict[str, Any]] = []
        self._commands: dict[str, list[str]] = {}

    def __enter__(self) -> FaultInjectingProcessGraph:
        super().__enter__()
        return self

    def command(self, node: Any) -> list[str]:
        """Remember each node's command line so the restart uses the very same one."""
        cmd: list[str] = super().command(node)
        self._commands[node.name] = cmd
        return cmd

    def run(self) -> RunResult:
        """Inject the kill (and restart) while the plant runs, then finish as ProcessGraph."""
        plant = self.procs[self.plan.node("plant").name]
        watcher = ClockWatcher(self.domain_id)
        deadline = time.monotonic() + self.timeout_s
        try:
            kill_ns = round(self.kill_at_s * 1e9)
            while plant.poll() is None and watcher.sim_ns < kill_ns:
                if time.monotonic() > deadline:
                    break
                time.sleep(0.002)
            if plant.poll() is None and watcher.sim_ns >= kill_ns:
                self.procs[self.kill_node].send_signal(signal.SIGKILL)
                self.procs[self.kill_node].wait()
                self._event("killed", watcher)
                if self.restart_after_s >= 0:
                    time.sleep(self.restart_after_s)
                    if plant.poll() is None:
                        self.procs[self.kill_node] = subprocess.Popen(
                            self._commands[self.kill_node],
                            env=self.environment(),
                            stdout=self.logs[self.kill_node],
                            stderr=subprocess.STDOUT,
                            text=True,
                            preexec_fn=_die_with_parent,
                        )
                        self._event("restarted", watcher)
        finally:
            watcher.close()
        if self.restart_after_s < 0:
            # A node killed for good is the fault under test, not an early exit.
            self.procs.pop(self.kill_node, None)
        return super().run()

    def _event(self, what: str, watcher: ClockWatcher) -> None:
        self.events.append(
            {"event": what, "node": self.kill_node, "sim_time_s": watcher.sim_ns * 1e-9}
        )
