"""The plant node's parameters as a flat ``a.b`` dict, and the PlantConfig they describe.

Pure (no rclpy): the run planner writes these values, the node declares them as ROS parameters
(typed, described, read-only) and calls :func:`plant_config_from_values`, and the pure-Python
loop calls the same function, so the ROS graph and the loop build the same plant.

Sections: motor.*, drive.*, inverter.*, solver.*, vehicle.* (the params dataclasses),
gear_ratio, initial_vehicle_speed, initial_shaft_twist, wheelset.model (lumped | distributed |
comprehensive) with that model's own fields under wheelset.*, contact.left/right.times [s],
.laws (registered law names, traction_plant.laws: group1_good..group3_poor, polach_dry,
polach_wet, none, or table:PATH.csv) and .ramps [s] (0: sudden switch; > 0: a linear blend from
the previous law, both parametric), and track.*
(track.irregularity on/off plus the TrackIrregularity generator's fields).
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass
from typing import Any

from readhesion_common.flat import (
    FieldSpec,
    check_fields,
    config_from_values,
    field_specs,
    flatten,
    spec,
    unknown_keys,
)
from traction_plant.contact import ContactLaw, law_by_name
from traction_plant.params import (
    DriveParams,
    InverterParams,
    MotorParams,
    PlantConfig,
    SolverParams,
    VehicleParams,
)
from traction_plant.track import TrackIrregularity, generate_track
from traction_plant.wheelset import LumpedWheelset, SampledTrack, WheelsetModel

SECTIONS: dict[str, type] = {
    "motor": MotorParams,
    "drive": DriveParams,
    "inverter": InverterParams,
    "solver": SolverParams,
    "vehicle": VehicleParams,
}
WHEELSET_MODELS: dict[str, str] = {
    "lumped": "traction_plant.wheelset:LumpedWheelset",
    "distributed": "traction_plant.distributed:DistributedWheelset",
    "comprehensive": "traction_plant.comprehensive:ComprehensiveWheelset",
}
TOP_LEVEL = ("gear_ratio", "initial_vehicle_speed", "initial_shaft_twist")
MODES = ("lockstep", "realtime")


@dataclass(frozen=True)
class PlantRunConfig:
    """How the plant node runs: its ROS parameters beside the plant's own."""

    mode: str = "lockstep"
    """lockstep: advance on the TorqueCommand of the current step; realtime: each step is
    released on its absolute deadline and advanced with the newest command."""
    duration_s: float = spec(10.0, "s", 0.0, 3600.0, low_open=True)
    """Simulated duration."""
    command_timeout_s: float = spec(10.0, "s", 0.0, low_open=True)
    """Lockstep: wall time to wait for a command before the node ends with exit 3."""
    expected_subscribers: tuple[str, ...] = ("",)
    """topic=N entries: start only when each topic has N subscriptions."""
    awaited_publishers: tuple[str, ...] = ("",)
    """topic=N entries: start only when each topic has N publishers (an external device under
    test) and every reader discovered on the plant's own topics is matched."""
    autostart: bool = True
    """Start once the graph is discovered."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode = {self.mode!r}: must be 'lockstep' or 'realtime'")
        check_fields(self)


def wheelset_class(model: str) -> type[WheelsetModel]:
    """The WheelsetModel class of a model name."""
    if model not in WHEELSET_MODELS:
        raise ValueError(f"wheelset.model = {model!r}: must be one of {', '.join(WHEELSET_MODELS)}")
    module, _, attr = WHEELSET_MODELS[model].partition(":")
    try:
        return getattr(importlib.import_module(module), attr)  # type: ignore[no-any-return]
    except AttributeError:
        raise ValueError(f"wheelset.model = {model!r}: not available in this build") from None


def default_plant_parameters(model: str = "lumped") -> dict[str, Any]:
    """Every parameter of the plant node with its default, for wheelset ``model``."""
    base = PlantConfig()
    values: dict[str, Any] = {}
    for section in SECTIONS:
        values.update(flatten(getattr(base, section), f"{section}."))
    for key in TOP_LEVEL:
        values[key] = getattr(base, key)
    values["wheelset.model"] = model
    wheelset = flatten(wheelset_class(model)(), "wheelset.")
    wheelset.pop("wheelset.name", None)
    values.update(wheelset)
    for wheel in ("left", "right"):
        values[f"contact.{wheel}.times"] = [0.0]
        values[f"contact.{wheel}.laws"] = ["group1_good"]
        values[f"contact.{wheel}.ramps"] = [0.0]
    values["track.irregularity"] = False
    values.update(flatten(TrackIrregularity(seed=0), "track."))
    return values


def plant_parameter_specs(model: str = "lumped") -> dict[str, FieldSpec]:
    """Unit, range and meaning of the plant parameters that come from a config field."""
    specs = field_specs(PlantConfig())
    specs.update(field_specs(wheelset_class(model)(), "wheelset."))
    specs.update(field_specs(TrackIrregularity(seed=0), "track."))
    return specs


def contact_law(spec: str) -> ContactLaw:
    """A registered law by name, e.g. group1_good or ``table:PATH`` for a CSV of (creepage,
    mu) rows (traction_plant.laws)."""
    return law_by_name(spec)


def _schedule(values: dict[str, Any], wheel: str) -> tuple[tuple[float, ContactLaw, float], ...]:
    times = list(values[f"contact.{wheel}.times"])
    laws = list(values[f"contact.{wheel}.laws"])
    ramps = [float(x) for x in values[f"contact.{wheel}.ramps"]]
    if ramps == [0.0] and len(times) > 1:
        ramps = [0.0] * len(times)  # the default: every change sudden
    if not (len(times) == len(laws) == len(ramps)):
        raise ValueError(
            f"contact.{wheel}.times has {len(times)} entries, contact.{wheel}.laws "
            f"{len(laws)} and contact.{wheel}.ramps {len(ramps)}: they must pair up"
        )
    return tuple(
        (float(t), contact_law(str(law)), r) for t, law, r in zip(times, laws, ramps, strict=True)
    )


def plant_config_from_values(values: dict[str, Any]) -> PlantConfig:
    """The PlantConfig described by a (possibly partial) parameter dict; unknown keys and bad
    values raise ValueError naming the parameter."""
    model = str(values.get("wheelset.model", "lumped"))
    defaults = default_plant_parameters(model)
    typos = unknown_keys(values, defaults, "")
    if typos:
        raise ValueError(f"{typos[0]}: unknown plant parameter")
    merged = {**defaults, **values}
    base = PlantConfig()
    sections = {
        name: config_from_values(getattr(base, name), merged, f"{name}.") for name in SECTIONS
    }
    ws_default = wheelset_class(model)()
    wheelset = config_from_values(ws_default, merged, "wheelset.")
    track: SampledTrack | None = None
    if merged["track.irregularity"]:
        irregularity = config_from_values(TrackIrregularity(seed=0), merged, "track.")
        profile = generate_track(irregularity)
        track = SampledTrack(profile.spatial_step, profile.lateral)
    return PlantConfig(
        motor=sections["motor"],
        drive=sections["drive"],
        inverter=sections["inverter"],
        solver=sections["solver"],
        vehicle=sections["vehicle"],
        wheelset=wheelset,
        gear_ratio=float(merged["gear_ratio"]),
        contact_left=_schedule(merged, "left"),
        contact_right=_schedule(merged, "right"),
        initial_vehicle_speed=float(merged["initial_vehicle_speed"]),
        initial_shaft_twist=float(merged["initial_shaft_twist"]),
        track=track,
    )


def plant_parameters(config_values: dict[str, Any], model: str = "lumped") -> dict[str, Any]:
    """Defaults for ``model`` updated with ``config_values`` (validated by building it)."""
    values = {**default_plant_parameters(model), **config_values, "wheelset.model": model}
    plant_config_from_values(values)
    return values


def field_names(cls: type) -> tuple[str, ...]:
    """Init field names of a dataclass (for documentation and tests)."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


__all__ = [
    "LumpedWheelset",
    "PlantRunConfig",
    "contact_law",
    "default_plant_parameters",
    "plant_config_from_values",
    "plant_parameter_specs",
    "plant_parameters",
    "wheelset_class",
]
