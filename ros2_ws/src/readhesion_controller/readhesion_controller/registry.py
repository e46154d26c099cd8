"""The controllers by name: one entry per controller, read by everything that chooses one.

An entry (:class:`ControllerSpec`) holds the controller's config dataclass, its core class, its
tuning rule (the config from the run's facts, :class:`TuningInputs`), the inputs it needs
beyond the common three (driver demand, vibration status, measured wheel speed) and so its
ROS parameter prefix. Scenario validation, the planner, the controller stage and node and the
graph's topic wiring all look the controller up here; adding one is a module with its config,
core and rule plus one :func:`register` call (docs/adding_a_controller.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from . import _validate as v
from . import controllers as c
from . import tuning
from .controllers import Controller
from .peak_seeking import PeakSeekingConfig, PeakSeekingController

REFERENCE_SPEED = "reference_speed"
"""Optional input: the trailer axle's measured speed (the vehicle speed reference)."""
OPTIONAL_INPUTS = (REFERENCE_SPEED,)


@dataclass(frozen=True)
class TuningInputs:
    """What a run states and a tuning rule may use (readhesion_bringup.plan fills it)."""

    natural_frequency_hz: float
    """The axle's torsional natural frequency f_n [Hz]."""
    threshold: float
    """The detector's threshold for the run's sensor [N m or rad/s]."""
    speed_quantum: tuple[float, float] = (0.0, 0.0)
    """The measured wheel speed's quantum (tuning.speed_quantum) [rad/s, s]."""
    encoder_pulse_rate_hz: float | None = None
    """Pulse rate of the wheel encoder at the initial speed [Hz]; None for an ideal sensor."""
    reference_quantum: tuple[float, float] = (0.0, 0.0)
    """The trailer axle's speed quantum (tuning.speed_quantum) [rad/s, s]."""
    speed_error: tuple[float, float] = (0.0, 0.0)
    """The wheel encoder's pitch-error and jitter share of the quantum, coefficients of omega
    and omega^2 (tuning.speed_error_terms) [1, s]."""
    count_angle_rad: float = 0.0
    """Wheel angle of one count of a pulse-timed wheel speed (method 3, eq 4.33) [rad]; 0 for
    any other speed sensor."""


@dataclass(frozen=True)
class ControllerSpec:
    """One registered controller."""

    name: str
    """Scenario and node name; also the ROS parameter prefix (``name.``)."""
    core: Callable[[Any], Controller]
    """Builds the controller from its config (from nothing when ``config`` is None)."""
    config: type | None = None
    """Frozen config dataclass with a ``dt`` field; None: the controller has no parameters."""
    tuning: Callable[[TuningInputs], Any] | None = None
    """The config for a run (None: the config's defaults)."""
    inputs: tuple[str, ...] = ()
    """Inputs beyond demand, vibration and speed, from :data:`OPTIONAL_INPUTS`."""
    watchdog: bool = True
    """The input watchdog guards the command (off for the unprotected 'none' baseline)."""

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"controller name = {self.name!r}: must be an identifier")
        for item in self.inputs:
            v.one_of(f"controller {self.name} input", item, OPTIONAL_INPUTS)

    @property
    def prefix(self) -> str:
        """ROS parameter prefix of the config's fields."""
        return f"{self.name}."

    def needs(self, item: str) -> bool:
        """True if the controller reads the optional input ``item``."""
        return item in self.inputs

    def tuned(self, facts: TuningInputs) -> Any:
        """The run's config: the tuning rule, else the defaults; None without a config."""
        if self.config is None:
            return None
        return self.tuning(facts) if self.tuning is not None else self.config()

    def build(self, config: Any = None, dt: float = 1e-3) -> Controller:
        """The controller with ``config`` (None: the defaults at ``dt``)."""
        if self.config is None:
            if config is not None:
                raise ValueError(f"config = {type(config).__name__}: {self.name!r} takes none")
            return self.core(None)
        cfg = config if config is not None else self.config(dt=dt)
        if not isinstance(cfg, self.config):
            raise ValueError(
                f"config = {type(cfg).__name__}: {self.name!r} needs {self.config.__name__}"
            )
        return self.core(cfg)


_REGISTRY: dict[str, ControllerSpec] = {}


def register(spec: ControllerSpec, replace: bool = False) -> ControllerSpec:
    """Add ``spec``; a second entry of the same name is an error unless ``replace``."""
    if spec.name in _REGISTRY and not replace:
        raise ValueError(f"controller {spec.name!r}: already registered")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a controller (tests that registered one clean up with this)."""
    _REGISTRY.pop(name, None)


def controller_names() -> tuple[str, ...]:
    """Every registered name, in registration order."""
    return tuple(_REGISTRY)


def controller_spec(name: str) -> ControllerSpec:
    """The entry of ``name``; an unknown name is a one-line error listing the known ones."""
    v.one_of("controller", name, controller_names())
    return _REGISTRY[name]


def make_controller(name: str, config: Any = None, dt: float = 1e-3) -> Controller:
    """Create a controller by name; ``config`` None takes the defaults."""
    return controller_spec(name).build(config, dt)


register(
    ControllerSpec(
        "peak_seeking",
        PeakSeekingController,
        PeakSeekingConfig,
        lambda f: tuning.peak_seeking_config(
            f.natural_frequency_hz,
            speed_quantum=f.speed_quantum,
            speed_error=f.speed_error,
            count_angle_rad=f.count_angle_rad,
        ),
    )
)
register(ControllerSpec("none", lambda _cfg: c.NoController(), watchdog=False))
register(
    ControllerSpec(
        "thesis",
        c.ThesisController,
        c.ReadhesionConfig,
        lambda f: tuning.readhesion_gains(f.threshold, restore_logic="thesis"),
    )
)
register(
    ControllerSpec(
        "hybrid",
        lambda cfg: c.ThesisController(cfg, "hybrid"),
        c.ReadhesionConfig,
        lambda f: tuning.readhesion_gains(f.threshold, speed_quantum=f.speed_quantum),
    )
)
register(
    ControllerSpec(
        "creep_speed",
        c.CreepSpeedController,
        c.CreepSpeedConfig,
        lambda f: tuning.creep_speed_config(
            encoder_pulse_rate_hz=f.encoder_pulse_rate_hz,
            speed_quantum=f.speed_quantum,
            reference_quantum=f.reference_quantum,
        ),
        inputs=(REFERENCE_SPEED,),
    )
)
register(
    ControllerSpec(
        "disturbance_observer",
        c.DisturbanceObserverController,
        c.DisturbanceObserverConfig,
        lambda f: tuning.disturbance_observer_config(f.natural_frequency_hz),
    )
)
