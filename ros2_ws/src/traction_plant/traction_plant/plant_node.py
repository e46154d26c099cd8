"""ROS node `plant_node`: the traction plant, owner of simulated time.

Each step it publishes /clock, the drive state and the wheelset truth stamped t_k, then
- lockstep (default): waits for the TorqueCommand stamped t_k and only then integrates to
  t_{k+1}, so a run is deterministic whatever the machine load; a command that does not come
  within ``command_timeout_s`` of wall time ends the node with a clear error (exit 3);
- realtime: a 1 kHz wall-clock timer advances the plant with the newest command it has
  (zero-order hold) and publishes the loop latency and stale-command counts (StepTiming).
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
from readhesion_common.diagnostics import HealthSchedule, health_array
from readhesion_common.flat import config_from_values
from readhesion_common.parameters import declare_config, declare_values
from readhesion_common.shell import STEP_QOS, ThrottledLog, run_node, step_qos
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
from readhesion_common.validation import PLAUSIBLE_TORQUE, InputValidator, in_range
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
MAX_CATCH_UP_STEPS = 2
"""Real time: a timer up to 2 periods late is made up for by stepping back to back (the
commands of those steps are stale and counted so), which absorbs ordinary scheduling jitter;
beyond, the wall time is given up and counted (slipped steps). Measured on 2 cores: making up
20 steps kept wall time under overload but the bursts starved the other six processes (the
kill/restart test failed 2 in 11 runs against 1 in 8 with 2), so an overloaded machine now
degrades to a run slower than real time, with every slipped step reported."""


def steps_due(
    elapsed_s: float, period_s: float, steps_done: int, max_catch_up: int = MAX_CATCH_UP_STEPS
) -> tuple[int, int]:
    """Real time: (steps to advance now, periods to give up) ``elapsed_s`` after the start,
    with ``steps_done`` advanced so far; step k + 1 is due k + 1 periods after the start."""
    due = int(elapsed_s / period_s) - steps_done
    if due > max_catch_up:
        return max_catch_up, due - max_catch_up
    return max(due, 0), 0


def command_age_summary(ages: list[int]) -> dict[str, int]:
    """How many steps each real-time step's applied command lagged (-1: none yet)."""
    counts: dict[str, int] = {}
    for age in ages:
        key = str(age) if age < 10 else ">=10"
        counts[key] = counts.get(key, 0) + 1
    return counts


class PlantNode(Node):
    """Publishes the plant state each step and advances on the matching torque command."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", "plant"), **kwargs)

        run = config_from_values(PlantRunConfig(), declare_config(self, PlantRunConfig()))
        self.mode, self.duration_s = run.mode, run.duration_s
        self.command_timeout_s = run.command_timeout_s
        self.expected_subscribers = list(run.expected_subscribers)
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
            (in_range("command", -PLAUSIBLE_TORQUE, PLAUSIBLE_TORQUE),),
        )
        command_qos = STEP_QOS
        if self.mode == "realtime":  # the newest command is what counts; never a backlog
            command_qos = step_qos(REALTIME_INPUT_DEPTH)
        self.create_subscription(
            TorqueCommand,
            TORQUE_COMMAND.name,
            lambda data: self._on_command(COMMAND_CODEC.decode(data)),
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
        self.overruns = 0
        """Real time: steps advanced more than one period after they were due."""
        self.slipped_steps = 0
        """Real time: steps of wall time given up after stalls longer than the catch-up."""
        self._rt_start = 0.0
        self.latencies_s: list[float] = []
        """Wall time from publishing the state stamped t_k to receiving the command t_k."""
        self.command_ages: list[int] = []
        """Real time: per step, how many steps old the command applied is (0 = fresh)."""
        self._sent_at: dict[int, float] = {}
        self._published_at = 0.0
        self._waiting_since = 0.0
        self._started_at = 0.0
        self.wall_s = 0.0
        self._start_poll = self.create_timer(0.02, self._poll_start) if self.autostart else None
        self._watchdog = self.create_timer(0.1, self._check_command_timeout)
        self._rt_timer: Any = None

    @property
    def finished(self) -> bool:
        """True once the run has ended."""
        return self._finished

    @finished.setter
    def finished(self, value: bool) -> None:
        self._finished = value
        if value and self.started and self.wall_s == 0.0:
            self.wall_s = time.perf_counter() - self._started_at
        if value and not self.done.done():
            self.done.set_result(self.exit_code)

    @property
    def rejected(self) -> int:
        """Torque commands rejected by validation."""
        return self.command_input.rejected

    def report(self) -> dict[str, Any]:
        """What the run did, for the runner (printed as JSON by the executable)."""
        return {
            "steps": self.step_index + 1,
            "wall_s": self.wall_s,
            "exit_code": self.exit_code,
            "error": self.error,
            "latency_s": self.latencies_s,
            "stale_steps": self.stale_steps,
            "command_age_steps": command_age_summary(self.command_ages),
            "overruns": self.overruns,
            "slipped_steps": self.slipped_steps,
            "rejected": self.command_input.rejected,
        }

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
        return True

    def _poll_start(self) -> None:
        if not self.started and self.start_conditions_met():
            self.start()

    def start(self) -> None:
        """Publish t_0 (and, in real time, start the 1 kHz wall timer)."""
        if self.started:
            return
        self.started = True
        self._started_at = time.perf_counter()
        if self._start_poll is not None:
            self._start_poll.cancel()
        self._publish_sample(self.plant.sample())
        if self.mode == "realtime":
            self._rt_start = self._started_at
            self._rt_timer = self.create_timer(STEP_NS * 1e-9, self._realtime_tick)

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
        self.health_pub.publish(
            health_array(
                stamp, self.get_name(), v.accepted, v.rejected, v.last_reason, self.step_index + 1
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
    def _realtime_tick(self) -> None:
        """Advance every step that is due by the wall clock (step k+1 is due k+1 periods after
        the start). A late timer is made up for by stepping back to back, at most
        ``MAX_CATCH_UP_STEPS`` at once; a longer stall is given up on (``slipped_steps``) so
        that sim time does not race to catch up with a pause."""
        if self.finished:
            return
        period = STEP_NS * 1e-9
        now = time.perf_counter()
        due, slipped = steps_due(now - self._rt_start, period, self.step_index)
        self.slipped_steps += slipped
        self._rt_start += slipped * period
        for _ in range(due):
            if self.finished:
                break
            late = now - (self._rt_start + (self.step_index + 1) * period)
            if late > period:
                self.overruns += 1
            self._realtime_step()

    def _realtime_step(self) -> None:
        stamp = self.current_stamp()
        stale = self.latest_command_stamp != stamp
        if stale:
            self.stale_steps += 1
        age = (stamp - self.latest_command_stamp) // STEP_NS
        self.command_ages.append(int(age) if self.latest_command_stamp >= 0 else -1)
        latency = self.latencies_s[-1] if self.latencies_s and not stale else -1.0
        self.timing_pub.publish(
            TIMING_CODEC.encode_fields(stamp, (latency, stale, self.stale_steps, self.overruns))
        )
        self._advance(self.latest_command)


def main(argv: list[str] | None = None) -> int:
    """Executable `plant_node`."""
    return run_node(PlantNode, argv)
