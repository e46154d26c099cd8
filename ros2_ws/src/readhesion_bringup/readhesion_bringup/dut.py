"""The rig / device-under-test split: the rig (plant, encoders, driver, recorder) runs in the
runner's process, the device under test (estimator, detector, controller) in one other
process, so a step crosses processes twice (state out, command back) instead of five times.

Executable ``dut_node``: the device under test of a scenario, for a rig started with
``readhesion run SCENARIO --placement rig`` or by the runner itself::

    ros2 run readhesion_bringup dut_node S2 --mode realtime [--controller thesis]
    dut_node --plan PLAN.json      (the plan the runner wrote; rig-dut placement)

It answers until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import IO, Any

from readhesion_bringup.graph import DUT_KINDS, RIG_KINDS, GraphPlan
from readhesion_bringup.harness import InProcessGraph, RunResult

STOP_TIMEOUT_S = 10.0


def dut_plan(args: argparse.Namespace) -> GraphPlan:
    """The plan from ``--plan`` or built from the scenario (with the rig's recorder, whose
    subscriptions the lockstep stages wait for)."""
    if args.plan is not None:
        return GraphPlan.from_json(json.loads(Path(args.plan).read_text(encoding="utf-8")))
    if args.scenario is None:
        raise ValueError("dut_node: give a scenario (S1..S10 or a YAML file) or --plan FILE")
    from readhesion_bringup.plan import build_plan
    from readhesion_bringup.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.controller:
        scenario = scenario.with_controller(args.controller)
    return build_plan(scenario, mode=args.mode)


def main(argv: list[str] | None = None) -> int:
    """Executable `dut_node`."""
    from rclpy.task import Future
    from rclpy.utilities import remove_ros_args

    from readhesion_bringup.scenario import ScenarioError
    from readhesion_common.rt_sched import settle_heap

    parser = argparse.ArgumentParser(prog="dut_node", description=__doc__.split("\n\n")[1])
    parser.add_argument("scenario", nargs="?", help="built-in name or YAML file")
    parser.add_argument("--plan", type=Path, help="plan file written by the runner")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="realtime")
    parser.add_argument("--controller", help="override the controller (a registered name)")
    args = parser.parse_args(remove_ros_args(argv if argv is not None else sys.argv)[1:])
    try:
        plan = dut_plan(args)
    except (ValueError, OSError, ScenarioError, KeyError) as exc:
        print(f"dut_node: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    graph = InProcessGraph(plan, bag_dir=None, kinds=DUT_KINDS, placement="dut")
    try:
        with graph:
            settle_heap()
            stop: Future = Future()

            def on_signal(*_: object) -> None:
                if not stop.done():
                    stop.set_result(True)

            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, on_signal)
            names = ", ".join(graph.nodes)
            print(f"dut_node: {names} answering (Ctrl-C to stop)", flush=True)
            with contextlib.suppress(KeyboardInterrupt):
                graph.serve(stop)
            for node in graph.nodes.values():
                print(json.dumps(node.report()), flush=True)
    except KeyboardInterrupt:
        pass
    return 0


class RigDutGraph:
    """Rig nodes on this process's executor, the device under test as a ``dut_node`` child;
    a context manager with ``run()`` like InProcessGraph."""

    def __init__(
        self,
        plan: GraphPlan,
        bag_dir: Path | None = None,
        domain_id: int | None = None,
        log_dir: Path | None = None,
    ) -> None:
        if bag_dir is None:
            plan = GraphPlan([n for n in plan.nodes if n.kind != "recorder"], plan.duration_s)
        self.plan = plan
        self.bag_dir = bag_dir
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.rig = InProcessGraph(
            plan, bag_dir=bag_dir, domain_id=domain_id, kinds=RIG_KINDS, placement="rig-dut"
        )
        self._tmp = tempfile.TemporaryDirectory(prefix="readhesion_dut_")
        self.proc: subprocess.Popen[str] | None = None
        self._dut_cpu0: float | None = None
        self.dut_cpu_s = 0.0
        """CPU seconds of the device-under-test process over the rig's stepping."""
        self.log: IO[str] | None = None

    def __enter__(self) -> RigDutGraph:
        from readhesion_bringup.processes import ProcessGraph, _die_with_parent, ros2_run_path

        plan_file = Path(self._tmp.name) / "plan.json"
        plan_file.write_text(json.dumps(self.plan.to_json()), encoding="utf-8")
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            self.log = open(self.log_dir / "dut.log", "w+")
        else:
            self.log = tempfile.TemporaryFile("w+", prefix="dut_")
        env = ProcessGraph(self.plan, domain_id=self.domain_id).environment()
        mode = self.plan.node("plant").parameters.get("mode", "lockstep")
        self.proc = subprocess.Popen(
            [
                str(ros2_run_path("readhesion_bringup", "dut_node")),
                "--plan",
                str(plan_file),
                "--mode",
                mode,
            ],
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            text=True,
            preexec_fn=_die_with_parent,
            # Its own process group: a Ctrl-C reaches the runner only, which ends the rig's
            # run first and then stops the device under test (interrupts.py).
            process_group=0,
        )
        try:
            self.rig.__enter__()
        except BaseException:
            self.__exit__()
            raise
        self.rig.on_stepping = self._dut_cpu_mark
        return self

    def _dut_cpu_mark(self, starting: bool) -> None:
        from readhesion_bringup.processes import process_cpu_s

        assert self.proc is not None
        value = process_cpu_s(self.proc.pid)
        if starting:
            self._dut_cpu0 = value
        elif value is not None and self._dut_cpu0 is not None:
            self.dut_cpu_s = value - self._dut_cpu0

    def output(self) -> str:
        """What the device-under-test process printed so far."""
        assert self.log is not None
        self.log.flush()
        self.log.seek(0)
        text = self.log.read()
        self.log.seek(0, 2)
        return text

    def run(self) -> RunResult:
        """Run the rig to its end, then stop the device under test."""
        assert self.proc is not None
        result = self.rig.run()
        early = self.proc.poll()
        result.cpu_by_process = {"rig": result.cpu_s, "dut": self.dut_cpu_s}
        result.cpu_s += self.dut_cpu_s
        self._stop()
        if early is not None and not result.error:
            result.error = f"dut_node exited early ({early}): {self.output().strip()[-300:]}"
            result.exit_code = result.exit_code or 4
        return result

    def _stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def __exit__(self, *exc: Any) -> None:
        try:
            self.rig.__exit__(*exc)
        finally:
            self._stop()
            if self.log is not None:
                self.log.close()
            self._tmp.cleanup()
