"""The encoder stage of the graph as plain Python: what the encoder node computes each step,
shared by the node and the pure-Python loop so both give the same numbers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from encoder_emulator.encoder import EncoderConfig, EncoderStep, ToothedWheelEncoder
from encoder_emulator.speed import SpeedConfig, SpeedMeasurement, make_speed_sensor
from readhesion_common.flat import (
    FieldSpec,
    check_fields,
    config_from_values,
    field_specs,
    flatten,
    spec,
)

STEP_S = 1e-3
SOURCES = ("wheel", "trailer")


@dataclass(frozen=True)
class SignalFaults:
    """Faults of the speed signal, in simulated time; a negative start = off."""

    freeze_at_s: float = spec(-1.0, "s", -1.0, 3600.0)
    """From here the published speed repeats the last sample before the fault (a stuck
    sensor or interface: value, valid flag and time since the last edge all stand still)."""
    freeze_for_s: float = spec(0.0, "s", 0.0, 3600.0)
    """Length of the freeze."""
    dropout_at_s: float = spec(-1.0, "s", -1.0, 3600.0)
    """From here the speed is reported invalid (omega 0, valid false), as a disconnected
    sensor would be."""
    dropout_for_s: float = spec(0.0, "s", 0.0, 3600.0)
    """Length of the dropout."""

    def __post_init__(self) -> None:
        check_fields(self, "fault.")

    @staticmethod
    def _active(at: float, length: float, t: float) -> bool:
        return at >= 0.0 and at - 1e-9 <= t < at + length - 1e-9

    def frozen(self, t: float) -> bool:
        """The freeze is on at t."""
        return self._active(self.freeze_at_s, self.freeze_for_s, t)

    def dropped(self, t: float) -> bool:
        """The dropout is on at t."""
        return self._active(self.dropout_at_s, self.dropout_for_s, t)


@dataclass(slots=True)
class EncoderOutput:
    """One step of the stage: the pulses and the measured speed."""

    step: EncoderStep
    speed: SpeedMeasurement
    fresh: bool
    """A new edge updated the value in this step (always true for the ideal sensor)."""


class EncoderStage:
    """Toothed wheel plus speed calculation on the motor-side wheel or on a trailer axle.

    ``source='trailer'``: an unpowered axle rolling at the vehicle speed (angle = position / r),
    the vehicle-speed reference of the conventional creep-speed controller (KPIS.md).
    """

    def __init__(
        self,
        encoder: EncoderConfig,
        speed: SpeedConfig,
        source: str = "wheel",
        wheel_radius: float = 0.5,
        faults: SignalFaults | None = None,
    ) -> None:
        if source not in SOURCES:
            raise ValueError(f"source = {source!r}: must be 'wheel' or 'trailer'")
        if not wheel_radius > 0:
            raise ValueError(f"wheel_radius = {wheel_radius}: must be > 0 m")
        self.encoder_config, self.speed_config = encoder, speed
        self.source, self.wheel_radius = source, wheel_radius
        self._wheel = source == "wheel"
        self.encoder = ToothedWheelEncoder(encoder)
        self.sensor = make_speed_sensor(speed, encoder)
        self._previous: tuple[float, float, float] | None = None
        self.faults = faults if faults is not None else SignalFaults()
        self._has_faults = self.faults != SignalFaults()
        self._last_output: EncoderOutput | None = None

    @staticmethod
    def default_parameters() -> dict[str, Any]:
        """Every parameter of the stage with its default (flat, dotted)."""
        return {
            **flatten(EncoderConfig(), "encoder."),
            **flatten(SpeedConfig(), "speed."),
            "source": "wheel",
            "wheel_radius": 0.5,
            **flatten(SignalFaults(), "fault."),
        }

    @staticmethod
    def parameter_specs() -> dict[str, FieldSpec]:
        """Unit, range and meaning of each parameter that comes from a config field."""
        return {
            **field_specs(EncoderConfig(), "encoder."),
            **field_specs(SpeedConfig(), "speed."),
            **field_specs(SignalFaults(), "fault."),
        }

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> EncoderStage:
        """The stage a flat parameter dict describes."""
        return cls(
            config_from_values(EncoderConfig(), values, "encoder."),
            config_from_values(SpeedConfig(), values, "speed."),
            str(values.get("source", "wheel")),
            float(values.get("wheel_radius", 0.5)),
            config_from_values(SignalFaults(), values, "fault."),
        )

    def step(
        self,
        t: float,
        theta_right: float,
        omega_right: float,
        vehicle_position: float,
        vehicle_speed: float,
    ) -> EncoderOutput:
        """Advance from the previous plant sample to this one (stamped t [s])."""
        if self._wheel:
            theta, omega = theta_right, omega_right
        else:
            theta = vehicle_position / self.wheel_radius
            omega = vehicle_speed / self.wheel_radius
        if self._previous is None:
            # The wheel is taken to have turned at constant speed during the step before t_0.
            self._previous = (t - STEP_S, theta - omega * STEP_S, omega)
        step = self.encoder.step(*self._previous, t, theta, omega)
        self._previous = (t, theta, omega)
        speed = self.sensor.update(t, step)
        out = EncoderOutput(step, speed, speed.method == 0 or step.new_edges > 0)
        if self._has_faults:
            out = self._apply_faults(t, out)
        return out

    def _apply_faults(self, t: float, out: EncoderOutput) -> EncoderOutput:
        """The speed signal as the faults leave it (the pulses and the sensor run on)."""
        s = out.speed
        if self.faults.dropped(t):
            gone = SpeedMeasurement(t, 0.0, False, s.method, s.time_since_last_edge_s)
            return EncoderOutput(out.step, gone, False)
        if self.faults.frozen(t):
            if self._last_output is None:
                self._last_output = out
            held = self._last_output.speed
            frozen = SpeedMeasurement(
                t, held.omega, held.valid, held.method, held.time_since_last_edge_s
            )
            return EncoderOutput(out.step, frozen, False)
        self._last_output = out
        return out
