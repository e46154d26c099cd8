"""ROS node `plant_node`: the traction plant, owner of simulated time.

Each step it publishes /clock, the drive state and the wheelset truth stamped t_k, then
- lockstep (default): waits for the TorqueCommand stamped t_k and only then integrates to
  t_{k+1}, so a run is deterministic whatever the machine load; a command that does not come
  within ``command_timeout_s`` of wall time ends the node with a clear error (exit 3);
- realtime: once the command for t_0 is in (or 2 s have passed), step k is released at
  t0 + k ms of a monotonic clock (readhesion_common.pacer); between releases the executor
  runs the step's events until the command for the step is in or the next deadline comes,
  and the process sleeps to that deadline; each step is advanced with the newest command
  (zero-order hold) and described on /plant/step_timing (release lateness, command age,
  loop latency, late flag, slips).
  ``drive(executor)`` runs either loop; the process that holds the plant calls it.
"""

from __future__ import annotations

import operator
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from readhesion_common.codec import clock_cdr, codec_for
from readhesion_common.diagnostics import HealthSchedule, health_cdr
from readhesion_common.flat import config_from_values
from readhesion_common.host_noise import steal_s
from readhesion_common.pacer import DeadlinePacer, Release, age_histogram, command_age
from readhesion_common.parameters import declare_config, declare_values
from readhesion_common.publishers import PublisherWatch
from readhesion_common.rt_sched import settle_heap
from readhesion_common.shell import (
    STEP_QOS,
    ThrottledLog,
    expected_publishers_parameter,
    run_node,
    step_qos,
)
from readhesion_common.topics import (
    CLOCK,
    DIAGNOSTICS,
    MOTOR_STATE,
    REALTIME_INPUT_DEPTH,
    STEP_NS,
    STEP_TIMING,
    TORQUE_COMMAND,
    WHEELSET_STATE,
)
from readhesion_common.validation import PLAUSIBLE_TORQUE, InputValidator, in_range, not_after
from readhesion_msgs.msg import MotorState, StepTiming, TorqueCommand, WheelsetState
from traction_plant.plant import TractionPlant
from traction_plant.plant_parameters import (
    PlantRunConfig,
    default_plant_parameters,
    plant_config_from_values,
    plant_parameter_specs,
)

# Messages go out as CDR bytes and commands come in as bytes: rclpy's Python message objects
# would cost more than the plant step itself (readhesion_common/codec.py).
WHEELSET_CODEC = codec_for(WheelsetState)
MOTOR_CODEC = codec_for(MotorState)
COMMAND_CODEC = codec_for(TorqueCommand)
TIMING_CODEC = codec_for(StepTiming)
WHEELSET_FIELDS = tuple(f for f in WHEELSET_CODEC.field_names if f != "lateral_model_active")
"""WheelsetState fields read off the PlantSample (lateral_model_active is derived)."""
LATERAL_FLAG_INDEX = WHEELSET_CODEC.field_names.index("lateral_model_active")
_wheelset_values = operator.attrgetter(*WHEELSET_FIELDS)
_motor_values = operator.attrgetter(*MOTOR_CODEC.field_names)


HANDSHAKE_WAIT_S = 2.0
"""Real time: how long the plant waits for the answer to t_0 before its clock starts."""


class PlantNode(Node):
    """Publishes the plant state each step and advances on the matching torque command."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "plant"), **kwargs)

        run = config_from_values(PlantRunConfig(), declare_config(self, PlantRunConfig()))
        self.mode, self.duration_s = run.mode, run.duration_s
        self.command_timeout_s = run.command_timeout_s
        self.expected_subscribers = list(run.expected_subscribers)
        self.awaited_publishers = list(run.awaited_publishers)
        self.autostart = run.autostart
        model: str = self.declare_parameter(
            "wheelset.model",
            "lumped",
            ParameterDescriptor(
                description="lumped | distributed | comprehensive: the wheelset model",
                read_only=True,
            ),
        ).value
        defaults = default_plant_parameters(model)
        del defaults["wheelset.model"]
        values = declare_values(self, defaults, "plant", specs=plant_parameter_specs(model))
        self.plant = TractionPlant(plant_config_from_values({**values, "wheelset.model": model}))
        self.total_steps = round(self.duration_s / (STEP_NS * 1e-9))
        self.clock_pub = self.create_publisher(Clock, CLOCK.name, STEP_QOS)
        self.wheelset_pub = self.create_publisher(WheelsetState, WHEELSET_STATE.name, STEP_QOS)
        self.motor_pub = self.create_publisher(MotorState, MOTOR_STATE.name, STEP_QOS)
        self.timing_pub = self.create_publisher(StepTiming, STEP_TIMING.name, STEP_QOS)
        self.health_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, STEP_QOS)
        self._health = HealthSchedule()
        self._own_publishers = {
            CLOCK.name: self.clock_pub,
            WHEELSET_STATE.name: self.wheelset_pub,
            MOTOR_STATE.name: self.motor_pub,
        }
        self.command_input = InputValidator(
            TORQUE_COMMAND.name,
            TorqueCommand,
            (
                in_range("command", -PLAUSIBLE_TORQUE, PLAUSIBLE_TORQUE),
                not_after(self.current_stamp, "newest published state"),
            ),
        )
        self.unexpected_publishers: list[str] = []
        self.command_watch = PublisherWatch(
            self,
            TORQUE_COMMAND.name,
            expected_publishers_parameter(self).get(TORQUE_COMMAND.name, ()),
            self._on_unexpected_publisher,
        )
        command_qos = STEP_QOS
        if self.mode == "realtime":  # the newest command is what counts; never a backlog
            command_qos = step_qos(REALTIME_INPUT_DEPTH)
        self.create_subscription(
            TorqueCommand,
            TORQUE_COMMAND.name,
            self.command_watch.wrap(lambda data: self._on_command(COMMAND_CODEC.decode(data))),
            command_qos,
            raw=True,
        )
        self._log = ThrottledLog(self.get_logger())
        self.step_index = 0
        self.started = False
        self._finished = False
        self.done: Future = Future()
        """Completes when the run ends (all steps done, or an error): spin until it."""
        self.exit_code = 0
        self.error = ""
        self.latest_command = 0.0
        self.latest_command_stamp = -1
        self.stale_steps = 0
        """Real time: steps advanced with a command older than the step (age != 0)."""
        self.late_steps = 0
        """Real time: steps advanced with a command older than the previous step (age > 1)."""
        self.pacer: DeadlinePacer | None = None
        self.latencies_s: list[float] = []
        """Wall time from publishing the state stamped t_k to receiving the command t_k."""
        self.command_ages: list[int] = []
        """Real time: per step, how many steps old the command applied is (0 = fresh)."""
        self._answered: Future | None = None
        """Real time: completed when the command for the current step is in."""
        self.startup_latency_s = -1.0
        """Real time: wall time to the answer to t_0, before the clock started."""
        self.release_lateness_s: list[float] = []
        """Real time: per step, release time minus deadline."""
        self._release_lateness_ns = 0
        self._sent_at: dict[int, float] = {}
        self._published_at = 0.0
        self._waiting_since = 0.0
        self._started_at = 0.0
        self.wall_s = 0.0
        self.cpu_s = 0.0
        """CPU time of this process over the stepping."""
        self.stepping_unix = (0.0, 0.0)
        """Wall-clock (Unix) start and end of the stepping, to bracket other processes' CPU."""
        self.host_steal_s: float | None = None
        """Real time: steal time of this machine's CPUs over the stepping (host_noise.steal_s)."""
        self._cpu_at_start = 0.0
        self._steal_at_start: float | None = None
        self._unix_at_start = 0.0
        self._start_poll = self.create_timer(0.02, self._poll_start) if self.autostart else None
        self._watchdog = self.create_timer(0.1, self._check_command_timeout)

    @property
    def finished(self) -> bool:
        """True once the run has ended."""
        return self._finished

    @finished.setter
    def finished(self, value: bool) -> None:
        self._finished = value
        if value and self.started and self.wall_s == 0.0:
            self.wall_s = time.perf_counter() - self._started_at
            self.cpu_s = time.process_time() - self._cpu_at_start
            self.stepping_unix = (self._unix_at_start, time.time())
            if self._steal_at_start is not None and (steal := steal_s()) is not None:
                self.host_steal_s = steal - self._steal_at_start
        if value and not self.done.done():
            self.command_watch.final()
            self.done.set_result(self.exit_code)

    @property
    def rejected(self) -> int:
        """Torque commands rejected by validation."""
        return self.command_input.rejected

    def report(self) -> dict[str, Any]:
        """What the run did, for the runner (printed as JSON by the executable)."""
        wall = self.wall_s or (time.perf_counter() - self._started_at if self.started else 0.0)
        return {
            "steps": self.step_index + 1,
            "wall_s": wall,
            "cpu_s": self.cpu_s,
            "stepping_unix": list(self.stepping_unix),
            "host_steal_s": self.host_steal_s,
            "exit_code": self.exit_code,
            "error": self.error,
            "latency_s": self.latencies_s,
            "stale_steps": self.stale_steps,
            "command_age_steps": age_histogram(self.command_ages),
            "late_steps": self.late_steps,
            "slipped_steps": self.slipped_steps,
            "release_lateness_s": self.release_lateness_s,
            "startup_latency_s": self.startup_latency_s,
            "rejected": self.command_input.rejected,
            "unexpected_publishers": list(self.unexpected_publishers),
            "ignored_commands": self.ignored_messages,
        }

    @property
    def ignored_messages(self) -> int:
        """Commands ignored as an unexpected publisher's (PublisherGate)."""
        return self.command_watch.gate.ignored

    def request_stop(self) -> None:
        """End the run after the step under way (SIGINT/SIGTERM); what ran is reported."""
        if not self.finished:
            self.finished = True

    def _on_unexpected_publisher(self, line: str) -> None:
        """Report at once; where commands carry their sender they are ignored one by one,
        otherwise the run stops: the intruder's commands cannot be told apart (exit 3)."""
        self.unexpected_publishers.append(line)
        self.get_logger().warning(line)
        self.publish_health(self.current_stamp())
        if not self.command_watch.per_message and not self.error:
            self.error = f"{line}: run stopped, its commands cannot be told from the plan's"
            self.get_logger().error(self.error)
            self.exit_code = 3
            if not self.finished:
                self.finished = True

    # ---- start ---------------------------------------------------------------------------
    def start_conditions_met(self) -> bool:
        """True when every ``topic=N`` entry of expected_subscribers is satisfied."""
        for entry in self.expected_subscribers:
            if not entry:
                continue
            topic, _, count = entry.partition("=")
            own = self._own_publishers.get(topic)
            # For its own topics the plant asks its writer how many readers it has matched,
            # which is stronger than the graph having discovered them.
            seen = own.get_subscription_count() if own else self.count_subscribers(topic)
            if seen < int(count or 1):
                return False
        waiting_for_publishers = False
        for entry in self.awaited_publishers:
            if entry:
                topic, _, count = entry.partition("=")
                waiting_for_publishers = True
                if self.count_publishers(topic) < int(count or 1):
                    return False
        if waiting_for_publishers:  # readers of another program: each discovered one matched
            for topic, own in self._own_publishers.items():
                if own.get_subscription_count() < self.count_subscribers(topic):
                    return False
        return True

    def _poll_start(self) -> None:
        if not self.started and self.start_conditions_met():
            self.command_watch.poll()  # an intruder already there is caught before step 0
            if not self.finished:
                self.start()

    @property
    def slipped_steps(self) -> int:
        """Real time: periods given up because a release came a whole period late or more."""
        return self.pacer.slipped_steps if self.pacer is not None else 0

    def start(self) -> None:
        """Publish t_0 (lockstep); in real time ``drive`` releases t_0 on the pacer."""
        if self.started:
            return
        self.started = True
        self._started_at = time.perf_counter()
        self._cpu_at_start = time.process_time()
        self._unix_at_start = time.time()
        if self._start_poll is not None:
            self._start_poll.cancel()
        if self.mode != "lockstep":  # the command watchdog is lockstep's; real time paces itself
            self._watchdog.cancel()
        if self.mode == "lockstep":
            self._publish_sample(self.plant.sample())

    def drive(self, executor: Any, timeout_s: float | None = None) -> None:
        """Run the plant on ``executor`` until the run ends, SIGINT/shutdown or ``timeout_s``
        of wall time: lockstep spins until the last step; real time paces the steps."""
        end = float("inf") if timeout_s is None else time.monotonic() + timeout_s
        context = self.context
        while not self.started and not self.finished and context.ok() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        if not self.started or self.finished:
            return
        if self.mode == "realtime":
            self._run_realtime(executor, end)
            return
        while not self.finished and context.ok() and time.monotonic() < end:
            executor.spin_until_future_complete(self.done, timeout_sec=0.5)

    # ---- publishing ----------------------------------------------------------------------
    def current_stamp(self) -> int:
        """Stamp of the sample last published [ns]."""
        return self.step_index * STEP_NS

    def _publish_sample(self, sample: Any) -> None:
        stamp = self.current_stamp()
        self.clock_pub.publish(clock_cdr(stamp))
        self.motor_pub.publish(MOTOR_CODEC.encode_fields(stamp, _motor_values(sample)))
        wheelset = list(_wheelset_values(sample))
        wheelset.insert(LATERAL_FLAG_INDEX, sample.wheelset_model == "comprehensive")
        self.wheelset_pub.publish(WHEELSET_CODEC.encode_fields(stamp, wheelset))
        self._published_at = time.perf_counter()
        self._sent_at[stamp] = self._published_at
        if len(self._sent_at) > 2000:  # commands older than 2 s will not come any more
            self._sent_at.pop(next(iter(self._sent_at)))
        self._waiting_since = time.monotonic()
        if self._health.on_step(stamp):
            self.publish_health(stamp)

    def publish_health(self, stamp: int) -> None:
        """This node's DiagnosticStatus on /diagnostics (each sim second and on rejections)."""
        v = self.command_input
        problem = "".join(self.unexpected_publishers[-1:])  # an intruder: ERROR status
        self.health_pub.publish(
            health_cdr(
                stamp,
                self.get_name(),
                v.accepted,
                v.rejected,
                v.last_reason,
                self.step_index + 1,
                problem,
            )
        )

    # ---- commands ------------------------------------------------------------------------
    def _on_command(self, msg: Any) -> None:
        stamp = self.command_input.accept(msg)
        if stamp < 0:
            self._log("warning", f"rejected: {self.command_input.last_reason}")
            if self._health.on_rejection(self.command_input.rejected):
                self.publish_health(self.current_stamp())
            return
        sent = self._sent_at.pop(stamp, None)
        if sent is not None:
            self.latencies_s.append(time.perf_counter() - sent)
        self.latest_command = float(msg.command)
        self.latest_command_stamp = stamp
        if self._answered is not None and stamp == self.current_stamp():
            self._answered.set_result(stamp)
            self._answered = None
        lockstep_turn = self.mode == "lockstep" and self.started and not self.finished
        if lockstep_turn and stamp == self.current_stamp():
            self._advance(self.latest_command)

    def _advance(self, command: float) -> None:
        if self.step_index + 1 >= self.total_steps:
            self.finished = True
            return
        sample = self.plant.step(command)
        self.step_index += 1
        self._publish_sample(sample)

    def _check_command_timeout(self) -> None:
        if self.mode != "lockstep" or not self.started or self.finished:
            return
        waited = time.monotonic() - self._waiting_since
        if waited > self.command_timeout_s:
            t = self.current_stamp() * 1e-9
            self.error = (
                f"no TorqueCommand stamped t = {t:.3f} s within {self.command_timeout_s:g} s "
                "of wall time: is the controller node running?"
            )
            self.get_logger().error(self.error)
            self.exit_code = 3
            self.finished = True

    # ---- real time -----------------------------------------------------------------------
    def _run_realtime(self, executor: Any, end: float) -> None:
        """Release step k on its deadline (publish the state t_k), let the executor run the
        step's events until the command t_k is in (one spin_until_future_complete call, idle
        in its wait) or the next deadline has come, then sleep to that deadline and advance
        with the newest command. No timer, no busy-wait. Events that come after the command
        (the recorder's) wait in the executor's queue until the next release: measured, that
        costs 0.05 core less than serving them in the rest of the period, and the latency
        stays the same."""
        context = self.context
        spin_once = executor.spin_once
        settle_heap()
        self._publish_sample(self.plant.sample())
        # The clock starts once the device under test has answered t_0: its start-up (first
        # calls) is not a missed deadline. A t_0 lost at start-up (a reader somewhere in the
        # loop not matched yet; real-time stages hold nothing back) is never answered, so
        # after HANDSHAKE_WAIT_S the clock starts anyway and the steps until the first answer
        # count as age -1.
        wait_end = min(end, time.monotonic() + min(HANDSHAKE_WAIT_S, self.command_timeout_s))
        while (
            self.latest_command_stamp < 0
            and not self.finished
            and context.ok()
            and time.monotonic() < wait_end
        ):
            spin_once(timeout_sec=0.01)
        # The answer to t_0 measured the start-up, not the loop: kept apart (its StepTiming
        # still carries it).
        self.startup_latency_s = self.latencies_s.pop() if self.latencies_s else -1.0
        self._started_at = time.perf_counter()
        self._cpu_at_start = time.process_time()
        self._steal_at_start = steal_s()
        self._unix_at_start = time.time()
        pacer = self.pacer = DeadlinePacer(STEP_NS)
        self._released(pacer.start())
        clock = time.monotonic_ns
        spin_until = executor.spin_until_future_complete
        while True:
            stamp = self.current_stamp()
            deadline = pacer.next_deadline_ns()
            if self.latest_command_stamp != stamp:
                answered = self._answered = Future()
                left = deadline - clock()
                if left > 0:
                    spin_until(answered, timeout_sec=left * 1e-9)
            if self.finished:  # ended from outside: a signal, an unexpected publisher
                return
            release = pacer.release()
            self._step_timing(stamp, release.slipped)
            if self.step_index + 1 >= self.total_steps:
                self.finished = True
                return
            if not context.ok() or time.monotonic() > end:
                self.error = self.error or "real-time run stopped before its last step"
                self.finished = True
                return
            self._released(release)
            self._advance(self.latest_command)

    def _released(self, release: Release) -> None:
        self._release_lateness_ns = release.lateness_ns
        self.release_lateness_s.append(release.lateness_ns * 1e-9)

    def _step_timing(self, stamp: int, slipped: int) -> None:
        """Publish StepTiming for step ``stamp`` as it is advanced with the newest command."""
        step = stamp // STEP_NS
        age = command_age(step, self.latest_command_stamp // STEP_NS)
        self.command_ages.append(age)
        stale = age != 0
        late = age > 1 or age < 0
        self.stale_steps += stale
        self.late_steps += late
        latency = self.latencies_s[-1] if not stale and self.latencies_s else -1.0
        if step == 0:
            latency = self.startup_latency_s
        self.timing_pub.publish(
            TIMING_CODEC.encode_fields(
                stamp,
                (
                    self._release_lateness_ns * 1e-9,
                    age,
                    latency,
                    stale,
                    late,
                    slipped,
                    self.stale_steps,
                    self.late_steps,
                    self.slipped_steps,
                ),
            )
        )


def main(argv: list[str] | None = None) -> int:
    """Executable `plant_node`."""
    return run_node(PlantNode, argv)
