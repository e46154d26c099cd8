"""Input watchdog of the torque controller (no rclpy): in simulated time it tracks
how long the measured wheel speed and the estimator/detector output have been missing,
invalid or frozen; beyond ``timeout_s`` the controller goes to a fail-safe mode that ramps the
command down to a safe level and says why, and it leaves that mode only after the inputs have
been healthy for ``recovery_hold_s``, ramping the command back up to the normal controller's.

The thesis's re-adhesion method (section 6.1) is blind without these inputs: the detector's
magnitude comes from the Kalman estimate of the measured speed (section 5.2), so a dead speed
signal or estimator would leave a slip undetected. The watchdog is the conventional answer of
a traction control unit to a lost sensor: reduce tractive effort, report, recover carefully.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from readhesion_common.flat import check_fields, spec

SPEED = "speed signal"
ESTIMATOR = "estimator output"


@dataclass(frozen=True)
class WatchdogConfig:
    """Watchdog parameters (not in the thesis; each default's reason is given)."""

    enabled: bool = True
    """False: the controller's command passes unchanged whatever the inputs."""
    timeout_s: float = spec(0.05, "s", 1e-3, 10.0)
    """An input missing, invalid or frozen for this long (sim time) trips the fail-safe.
    50 ms = 50 steps: three periods of the 60 Hz torsional mode (a slip's vibration builds up
    over several periods, thesis Fig 6.3), well under the thesis's 0.133 s slip recovery, and
    above every healthy gap of the scenarios' sensors (first valid pulse-timing sample after
    ~22 ms at 10 km/h with 100 pulses/rev, 19 ms between pulses at 60 pulses/rev)."""
    recovery_hold_s: float = spec(0.1, "s", 0.0, 10.0)
    """Inputs healthy for this long before the fail-safe is left: two timeouts, so a signal
    that flickers between good and bad stays in fail-safe instead of toggling."""
    ramp_down_rate: float = spec(15000.0, "N m/s", 0.0, low_open=True)
    """[N m/s, motor side] fail-safe ramp: the rated 1500 N m falls to 0 in 0.1 s, six periods
    of the 60 Hz mode, so the ramp itself hardly excites the axle, and faster than the
    controller's own slip recovery, so a slip that starts while blind is cut as quickly."""
    safe_fraction: float = spec(0.0, "", 0.0, 1.0)
    """Fail-safe level as a fraction of the driver's demand: 0 = no tractive torque. Without
    speed or estimate nothing can tell adhesion is available; coasting is always safe."""
    restore_rate: float = spec(300.0, "N m/s", 0.0, low_open=True)
    """[N m/s] ramp back up to the normal controller's command after recovery: the thesis
    controller's restore_rate (20 % of the rated torque per second), so a slip on the way up
    is caught by the (again working) detector."""
    low_speed_rad_s: float = spec(0.0, "rad/s", 0.0, 1000.0)
    """An invalid speed signal whose last valid value (at the axle) was at most this is a
    wheel slower than the sensor resolves (no edge within its timeout, e.g. a start from
    standstill), not a fault: the watchdog takes it as healthy, else fail-safe would hold the
    torque at 0 and the train could never leave that speed. The plan sets twice the sensor's
    floor (one count per speed timeout: 1.26 rad/s with 100 pulses/rev); 0 = off. A sensor
    that dies below this speed is not noticed until the wheel is seen moving again."""
    dt: float = spec(1e-3, "s", 1e-5, 1e-2)
    """Control step."""

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"watchdog.enabled = {self.enabled!r}: must be true or false")
        check_fields(self, "watchdog.")


@dataclass
class _Signal:
    """Health history of one input."""

    name: str
    last_good_t: float | None = None
    state: str = "ok"  # ok | missing | invalid | frozen


class Watchdog:
    """Input health in sim time, the fail-safe state machine and its command shaping.

    States: 'normal' (command = controller's), 'failsafe' (command ramps down to
    safe_fraction x demand), 'recovering' (command ramps up to the controller's; reported as
    mode 'restoring'). An input is watched from its first good sample on (start-up is not a
    fault: the pulse-timing speed needs two pulses before its first value).
    """

    def __init__(self, config: WatchdogConfig | None = None) -> None:
        self.cfg = config if config is not None else WatchdogConfig()
        self.speed = _Signal(SPEED)
        self.estimator = _Signal(ESTIMATOR)
        self.state = "normal"
        self.reasons: dict[str, str] = {}
        self.episodes = 0
        self._healthy_since: float | None = None
        self._previous_speed: tuple[float, float] | None = None
        self._last_valid_omega: float | None = None

    @property
    def reason(self) -> str:
        """Why the fail-safe was entered (each input that tripped it), else ''."""
        return "; ".join(self.reasons.values())

    def _speed_state(
        self, present: bool, omega: float, valid: bool, time_since_last_edge: float
    ) -> str:
        if not present:
            self._previous_speed = None
            return "missing"
        if not (valid and math.isfinite(omega)):
            self._previous_speed = None
            slow = self._last_valid_omega is not None and math.isfinite(omega)
            if slow and abs(self._last_valid_omega) <= self.cfg.low_speed_rad_s:  # type: ignore[arg-type]
                return "ok"  # below the sensor's floor, not broken
            return "invalid"
        self._last_valid_omega = omega
        sample = (omega, time_since_last_edge)
        # A healthy pulse sensor's time since the last edge grows each step between edges and
        # resets at each edge, so a repeated (value, time since edge) pair means a stuck
        # signal. The ideal sensor reports 0 there and its value may stand still legitimately
        # (a coasting wheel at exactly constant speed), so it cannot be judged frozen.
        frozen = sample == self._previous_speed and time_since_last_edge > 0.0
        self._previous_speed = sample
        return "frozen" if frozen else "ok"

    def _age(self, signal: _Signal, state: str, t: float) -> float:
        signal.state = state
        if state == "ok":
            signal.last_good_t = t
            return 0.0
        if signal.last_good_t is None:
            return 0.0
        return t - signal.last_good_t

    def update(
        self,
        t: float,
        speed_present: bool,
        omega: float,
        speed_valid: bool,
        time_since_last_edge: float,
        estimator_present: bool,
    ) -> str:
        """Observe step t's inputs; return the state ('normal', 'failsafe', 'recovering')."""
        if not self.cfg.enabled:
            return self.state
        limit = self.cfg.timeout_s - 1e-9
        speed_state = self._speed_state(speed_present, omega, speed_valid, time_since_last_edge)
        speed_age = self._age(self.speed, speed_state, t)
        estimator_age = self._age(self.estimator, "ok" if estimator_present else "missing", t)
        tripped: dict[str, str] = {}
        if speed_age >= limit or estimator_age >= limit:
            ages = ((self.speed, speed_age), (self.estimator, estimator_age))
            tripped = {
                s.name: f"{s.name} {s.state} for {age:.3f} s" for s, age in ages if age >= limit
            }
        if tripped and self.state != "failsafe":
            self.state = "failsafe"
            self.episodes += 1
            self.reasons = tripped
            self._healthy_since = None
        elif self.state == "failsafe":
            for name, text in tripped.items():
                self.reasons.setdefault(name, text)
            if self.speed.state != "ok" or self.estimator.state != "ok":
                self._healthy_since = None
            elif self._healthy_since is None:
                self._healthy_since = t
            hold = self.cfg.recovery_hold_s - 1e-9
            if self._healthy_since is not None and t - self._healthy_since >= hold:
                self.state = "recovering"
                self.reasons = {}
        return self.state

    def shape(self, demand: float, controller_command: float, previous: float) -> float:
        """The command of this step: the controller's in 'normal', a ramp otherwise; always
        finite and within [0, demand] for a positive demand (a non-positive demand, braking,
        passes as the controllers pass it)."""
        if self.state == "normal" or not math.isfinite(demand) or demand <= 0.0:
            return controller_command
        if not math.isfinite(previous):
            previous = controller_command
        dt = self.cfg.dt
        if self.state == "failsafe":
            target = self.cfg.safe_fraction * demand
            cmd = max(target, previous - self.cfg.ramp_down_rate * dt)
            return min(max(cmd, 0.0), demand)
        cmd = previous + self.cfg.restore_rate * dt
        if cmd >= controller_command:
            self.state = "normal"
            return controller_command
        return min(max(cmd, 0.0), demand)
