"""Every node of a plan in its own process, started through its installed executable exactly
as `ros2 run PACKAGE EXECUTABLE` finds it (the ament index), with its parameters in a YAML
file; the runner starts, watches and stops them.

The plant starts stepping only when it sees every link of the graph discovered (its
``expected_subscribers``), so start-up order does not matter; a node that dies early ends the
run with an error naming it.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import IO, Any

import yaml
from ament_index_python.packages import get_package_prefix

from readhesion_bringup.graph import NODE_KINDS, GraphPlan, NodePlan, ros_parameter_list
from readhesion_bringup.harness import RunResult
from readhesion_bringup.interrupts import EXIT_STATUS, stop_requested
from readhesion_common.shell import REPORT_PREFIX

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Child-side: get SIGTERM when the runner dies, so no node outlives a killed run."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a live process (all threads), from /proc; None if gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text(encoding="ascii")
    except OSError:
        return None
    fields = stat.rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def ros2_run_path(package: str, executable: str) -> Path:
    """Where `ros2 run` finds an executable: PREFIX/lib/PACKAGE/EXECUTABLE."""
    return Path(get_package_prefix(package)) / "lib" / package / executable


def nested(values: dict[str, Any]) -> dict[str, Any]:
    """Dotted parameter names as the nested mapping a ROS parameter file holds."""
    out: dict[str, Any] = {}
    for key, value in ros_parameter_list(values):
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def parameter_file(node: NodePlan, directory: Path, extra: dict[str, Any]) -> Path:
    """Write the node's parameters as a ROS 2 parameter YAML file."""
    values = {**node.parameters, **extra}
    path = directory / f"{node.name}.yaml"
    path.write_text(
        yaml.safe_dump({node.name: {"ros__parameters": nested(values)}}, sort_keys=True),
        encoding="utf-8",
    )
    return path


def bracketed_cpu(
    samples: list[tuple[float, dict[str, float]]], window: list[float]
) -> dict[str, float]:
    """CPU seconds each process spent between the last sample before ``window[0]`` and the
    first sample after ``window[1]`` (Unix times; the samples are 50 ms apart)."""
    if not samples or not window[1]:
        return {}
    before = [s for t, s in samples if t <= window[0]] or [samples[0][1]]
    after = [s for t, s in samples if t >= window[1]] or [samples[-1][1]]
    first, last = before[-1], after[0]
    return {name: last[name] - first[name] for name in last if name in first}


class ProcessGraph:
    """The plan's nodes as child processes; a context manager like InProcessGraph."""

    def __init__(
        self,
        plan: GraphPlan,
        bag_dir: Path | None = None,
        domain_id: int | None = None,
        timeout_s: float | None = None,
        log_dir: Path | None = None,
    ) -> None:
        self.plan = plan
        self.log_dir = log_dir
        self.bag_dir = bag_dir
        self.domain_id = domain_id
        self.timeout_s = timeout_s if timeout_s is not None else 60.0 + 20.0 * plan.duration_s
        self.procs: dict[str, subprocess.Popen[str]] = {}
        self.logs: dict[str, IO[str]] = {}
        self._tmp = tempfile.TemporaryDirectory(prefix="readhesion_params_")

    def environment(self) -> dict[str, str]:
        """The children's environment: this one plus the run's ROS domain, localhost only."""
        env = dict(os.environ)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        if self.domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env.setdefault("PYTHONUNBUFFERED", "1")
        return env

    def command(self, node: NodePlan) -> list[str]:
        """The command line of one node."""
        kind = NODE_KINDS[node.kind]
        exe = str(ros2_run_path(kind.package, kind.executable))
        if node.kind == "recorder":
            args = [exe, str(self.bag_dir), "--topics", *node.parameters["topics"]]
            for key, value in node.metadata.items():
                args += ["--meta", f"{key}={value}"]
            args += ["--ros-args", "-r", f"__node:={node.name}"]
            if "foxglove_port" in node.parameters:
                args += ["-p", f"foxglove_port:={int(node.parameters['foxglove_port'])}"]
            if "foxglove_rate_hz" in node.parameters:
                rate = float(node.parameters["foxglove_rate_hz"])
                args += ["-p", f"foxglove_rate_hz:={rate}"]
            return args
        extra: dict[str, Any] = {}
        plan = self.plan
        if self.bag_dir is None:
            plan = GraphPlan([n for n in plan.nodes if n.kind != "recorder"], plan.duration_s)
        if node.kind == "plant":
            extra["expected_subscribers"] = plan.start_conditions()
        else:
            extra["expected_readers"] = plan.expected_readers(node)
        params = parameter_file(node, Path(self._tmp.name), extra)
        return [exe, "--ros-args", "-r", f"__node:={node.name}", "--params-file", str(params)]

    def __enter__(self) -> ProcessGraph:
        env = self.environment()
        order = sorted(self.plan.nodes, key=lambda n: n.kind == "plant")
        for node in order:
            if node.kind == "recorder" and self.bag_dir is None:
                continue
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                log = open(self.log_dir / f"{node.name}.log", "w+")
            else:
                log = tempfile.TemporaryFile("w+", prefix=f"{node.name}_")
            self.logs[node.name] = log
            self.procs[node.name] = subprocess.Popen(
                self.command(node),
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                text=True,
                preexec_fn=_die_with_parent,
                # Its own process group: a Ctrl-C reaches the runner only, which then stops the
                # nodes in order (the recorder last, gracefully); see _stop.
                process_group=0,
            )
        return self

    def output(self, name: str) -> str:
        """Everything a node printed so far."""
        log = self.logs[name]
        log.flush()
        log.seek(0)
        text = log.read()
        log.seek(0, os.SEEK_END)
        return text

    def run(self) -> RunResult:
        """Wait for the plant to finish, stop the rest, collect the plant's and recorder's
        reports."""
        plant_name = self.plan.node("plant").name
        plant = self.procs[plant_name]
        deadline = time.monotonic() + self.timeout_s
        error = ""
        cpu_samples: list[tuple[float, dict[str, float]]] = []
        """(Unix time, CPU seconds per other node) at every poll, to bracket the stepping."""
        interrupted = ""
        while plant.poll() is None:
            cpu_samples.append((time.time(), self._cpu_now(exclude=plant_name)))
            interrupted = stop_requested()
            if interrupted:
                break
            dead = [n for n, p in self.procs.items() if n != plant_name and p.poll() is not None]
            if dead:
                error = f"node {dead[0]} exited early: {self.output(dead[0]).strip()[-300:]}"
                break
            if time.monotonic() > deadline:
                error = f"run did not finish within {self.timeout_s:g} s of wall time"
                break
            time.sleep(0.05)
        if interrupted and plant.poll() is None:  # no further step, then stop the rest
            plant.send_signal(signal.SIGTERM)
            try:
                plant.wait(timeout=10)
            except subprocess.TimeoutExpired:
                plant.kill()
                plant.wait()
        cpu_samples.append((time.time(), self._cpu_now(exclude=plant_name)))
        counts = self._stop()
        report: dict[str, Any] = {}
        for line in self.output(plant_name).splitlines():  # an interrupted plant reports at exit
            if line.startswith(REPORT_PREFIX):
                report = json.loads(line[len(REPORT_PREFIX) :])
        if not error and not interrupted and plant.returncode not in (0, None):
            error = report.get("error") or self.output(plant_name).strip()[-300:]
        cpu = {plant_name: float(report.get("cpu_s", 0.0))}
        cpu.update(bracketed_cpu(cpu_samples, report.get("stepping_unix", [0.0, 0.0])))
        steps = int(report.get("steps", 0))
        return RunResult(
            steps=steps,
            sim_time_s=steps * 1e-3,
            wall_s=float(report.get("wall_s", 0.0)),
            executor="per-process",
            placement="processes",
            exit_code=EXIT_STATUS.get(interrupted)
            or int(report.get("exit_code", 0))
            or (4 if error else 0),
            error=error,
            message_counts=counts,
            rejected_inputs={"plant": int(report.get("rejected", 0))},
            latency_s=list(report.get("latency_s", [])),
            stale_steps=int(report.get("stale_steps", 0)),
            command_age_steps=dict(report.get("command_age_steps", {})),
            late_steps=int(report.get("late_steps", 0)),
            slipped_steps=int(report.get("slipped_steps", 0)),
            release_lateness_s=list(report.get("release_lateness_s", [])),
            host_steal_s=report.get("host_steal_s"),
            cpu_s=sum(cpu.values()),
            cpu_by_process=cpu,
            planned_steps=round(self.plan.duration_s / 1e-3),
            unexpected_publishers=list(report.get("unexpected_publishers", [])),
            ignored_inputs={"plant": n} if (n := int(report.get("ignored_commands", 0))) else {},
            interrupted=interrupted,
        )

    def _cpu_now(self, exclude: str) -> dict[str, float]:
        out = {}
        for name, proc in self.procs.items():
            if name != exclude and (value := process_cpu_s(proc.pid)) is not None:
                out[name] = value
        return out

    def _stop(self) -> dict[str, int]:
        """SIGTERM every node (recorder last, so it gets the final messages) and wait: every
        node ends gracefully on it (a node still importing, before its handler, just ends)."""
        recorder = [
            n.name for n in self.plan.nodes if n.kind == "recorder" and n.name in self.procs
        ]
        others = [n for n in self.procs if n not in recorder]
        if recorder:
            time.sleep(0.5)  # the last step's messages are in flight to the recorder
        for group in (others, recorder):
            for name in group:
                if self.procs[name].poll() is None:
                    self.procs[name].send_signal(signal.SIGTERM)
            for name in group:
                try:
                    # the recorder drains its backlog for up to recorder.DRAIN_MAX_S first
                    self.procs[name].wait(timeout=20)
                except subprocess.TimeoutExpired:
                    self.procs[name].kill()
                    self.procs[name].wait()
        counts: dict[str, int] = {}
        for name in recorder:
            for line in self.output(name).splitlines():
                if line.startswith("{") and '"counts"' in line:
                    counts = json.loads(line)["counts"]
        return counts

    def __exit__(self, *exc: object) -> None:
        # After an error: the same graceful SIGTERM first (the recorder finalises its bag),
        # SIGKILL only for a node still alive 10 s later.
        alive = [p for p in self.procs.values() if p.poll() is None]
        for proc in alive:
            proc.send_signal(signal.SIGTERM)
        for proc in alive:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for log in self.logs.values():
            log.close()
        self._tmp.cleanup()
