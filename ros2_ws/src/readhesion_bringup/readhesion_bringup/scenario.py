"""Scenario files: one YAML file per test case, validated with errors that name the bad field.

A scenario says what the world is (axle, speed, contact schedule, track, drive, driver, sensor,
faults) and which controller runs; `plan.py` turns it into the graph's node parameters, using
the controller package's tuning rules for everything a scenario does not fix.

    name: S2
    description: S1 with the 100 pulses/rev axle encoder
    duration_s: 8.0
    initial_speed_kmh: 10
    wheelset: {model: lumped, natural_frequency_hz: 60}
    contact:
      both: [{t: 0.0, law: group1_good}, {t: 4.0, law: group1_poor}]
    speed_sensor: {type: encoder, pulses_per_rev: 100, mounting: axle, method: 3}
    controller: {name: thesis}

Units are SI except the one key railway people give in km/h, ``initial_speed_kmh`` (the
loader converts it; ``initial_speed_mps`` may be given instead).
"""

from __future__ import annotations

import math
import re
import reprlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from readhesion_controller.registry import controller_names
from traction_plant.laws import describe_names, is_law_name

CURVE_GROUPS = tuple(f"group{g}_{c}" for g in (1, 2, 3) for c in ("good", "poor"))
"""The thesis's curve groups: the laws a ramp (ContactChange.ramp_s) can blend."""

BUILTIN_DIR = Path(__file__).resolve().parent.parent / "scenarios"
MAX_FILE_BYTES = 1 << 20
"""A scenario is a few hundred bytes; a larger file is refused before it is parsed."""
MAX_EXPANDED_NODES = 100_000
"""YAML aliases may share a schedule; a document whose aliases expand to more nodes than this
(a 'billion laughs' file) is refused before anything walks or prints it."""
_EXPONENT_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")
"""YAML 1.1 (PyYAML) reads 1.0e7 as a string: it wants a dot and a signed exponent."""
_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 60
_SHORT.maxlist = _SHORT.maxdict = _SHORT.maxtuple = 4
_SHORT.maxlevel = 2


def short_repr(value: Any) -> str:
    """A repr of at most 80 characters, so an error message never prints a huge value."""
    text = _SHORT.repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class ScenarioError(ValueError):
    """A scenario file is malformed: the message names the file and the field."""


@dataclass(frozen=True)
class ContactChange:
    """From time ``t`` [s] on, the wheel runs on contact law ``law``."""

    t: float
    law: str  # a registered law name (traction_plant.laws), e.g. group1_good or table:PATH.csv
    ramp_s: float = 0.0
    """0: the law switches at t; > 0: it blends linearly from the previous law over
    [t, t + ramp_s] (both must be curve groups: traction_plant.contact.blend_laws)."""


@dataclass(frozen=True)
class SpeedSensorSpec:
    """The motor-side wheel speed sensor (section 5.3)."""

    type: str = "ideal"  # ideal | encoder
    pulses_per_rev: int = 100
    mounting: str = "axle"  # axle | motor
    method: int = 3  # 1 fixed period, 2 moving window, 3 pulse timing
    counter_clock_s: float = 1e-5
    quadrature: bool = False
    count_both_edges: bool = False
    noise_rms_rad_s: float = 0.0  # ideal sensor only
    missing_pulse_probability: float = 0.0
    pitch_error_rms_rad: float = 0.0
    jitter_rms_s: float = 0.0


FAULT_NODES = ("encoder", "driver", "estimator", "detector", "controller")
"""Nodes a fault may drop the output of or kill (the plant owns time, the recorder records)."""


@dataclass(frozen=True)
class FaultSpec:
    """Faults injected into a run; docs/robustness.md lists what each does.

    Speed-signal faults act in simulated time in the encoder stage (lockstep and real time).
    Message loss and a killed node need real time (``--mode realtime``; a node kill also
    ``--processes``): in lockstep a lost message would stop the loop by design.
    """

    speed_freeze_at_s: float | None = None  # the speed signal stops changing from this time
    speed_freeze_for_s: float = 0.0
    speed_dropout_at_s: float | None = None  # the speed sensor reports invalid from this time
    speed_dropout_for_s: float = 0.0
    drop_output: tuple[tuple[str, float], ...] = ()  # (node, probability a publish is lost)
    kill_node: str | None = None  # this node's process is killed (SIGKILL) at kill_at_s
    kill_at_s: float = 1.0  # [s of wall time after the plant starts, ~ sim time in real time]
    restart_after_s: float = 0.5  # then started again with the same command; < 0: never

    @property
    def needs_realtime(self) -> bool:
        """Message loss and node kills only make sense in real time."""
        return bool(self.drop_output) or self.kill_node is not None


@dataclass(frozen=True)
class Scenario:
    """One test case."""

    name: str
    description: str = ""
    duration_s: float = 8.0
    initial_speed_mps: float = 10.0 / 3.6
    wheelset_model: str = "lumped"  # lumped | distributed | comprehensive
    natural_frequency_hz: float = 60.0
    shaft_damping: float = 0.0  # [N m s/rad]
    distributed_modes: int = 3
    contact_left: tuple[ContactChange, ...] = (ContactChange(0.0, "group1_good"),)
    contact_right: tuple[ContactChange, ...] = (ContactChange(0.0, "group1_good"),)
    track_irregularity: bool = False
    track_seed: int = 0
    inverter: str = "switched"  # switched | averaged
    rotor_angle: str = "true"  # true | encoder (eq 1.42)
    driver_profile: str = "thesis"  # thesis (section 4.1.2) | constant
    driver_torque_nm: float = 1500.0
    speed_sensor: SpeedSensorSpec = SpeedSensorSpec()
    detector_input: str = "kalman"  # kalman | torque_sensor | speed_difference
    detector_method: str = "bandpass"  # bandpass | fft
    detector_threshold: float | None = None  # None: tuning rule for the sensor
    controller: str = "peak_seeking"
    controller_params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    faults: FaultSpec = FaultSpec()
    source: str = ""  # file the scenario came from

    @property
    def event_time_s(self) -> float | None:
        """First time either wheel's contact law changes (the 'sudden drop'), else None."""
        changes = [c.t for c in (*self.contact_left[1:], *self.contact_right[1:])]
        return min(changes) if changes else None

    def with_controller(self, name: str) -> Scenario:
        """The same case with another controller (its parameters reset to the rules)."""
        if name not in controller_names():
            known = ", ".join(controller_names())
            raise ScenarioError(f"controller = {name!r}: must be one of {known}")
        return replace(self, controller=name, controller_params={})


# ---- loading -------------------------------------------------------------------------------


class _Reader:
    """Pops typed, range-checked fields from a mapping; unknown keys are errors."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(f"{where}: must be a mapping, got {type(data).__name__}")
        self.data = dict(data)
        self.where = where

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def take(
        self,
        key: str,
        kind: type,
        default: Any,
        low: float | None = None,
        high: float | None = None,
        choices: tuple[Any, ...] | None = None,
    ) -> Any:
        if key not in self.data:
            return default
        value: Any = self.data.pop(key)
        name = self._name(key)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if kind is float and isinstance(value, str) and _EXPONENT_FLOAT.fullmatch(value):
            value = float(value)
        if kind is str and isinstance(value, bool):
            value = str(value).lower()
        shown = short_repr(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ScenarioError(f"{name} = {shown}: must be {kind.__name__}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"{name} = {shown}: must be finite")
        if low is not None or high is not None:
            number = float(value)  # type: ignore[arg-type]  # int or float, checked above
            if (low is not None and number < low) or (high is not None and number > high):
                raise ScenarioError(f"{name} = {shown}: must be in [{low}, {high}]")
        if choices is not None and value not in choices:
            known = ", ".join(map(str, choices))
            raise ScenarioError(f"{name} = {shown}: must be one of {known}")
        return value

    def section(self, key: str) -> _Reader:
        return _Reader(self.data.pop(key, {}) or {}, self._name(key))

    def done(self) -> None:
        if self.data:
            key = sorted(self.data)[0]
            name = key if isinstance(key, str) and len(key) <= 60 else short_repr(key)
            raise ScenarioError(f"{self._name(name)}: unknown field")


def _table_law(law: str, where: str, base: Path) -> str:
    """``table:PATH`` with PATH resolved from the scenario file's folder and checked."""
    path = Path(law[len("table:") :]).expanduser()
    if not path.is_absolute():
        path = base / path
    if path.is_dir():
        raise ScenarioError(f"{where} = {short_repr(law)}: {path} is a directory, not a CSV file")
    if not path.is_file():
        raise ScenarioError(f"{where} = {short_repr(law)}: contact table {path} not found")
    return f"table:{path.resolve()}"


def _schedule(items: Any, where: str, base: Path) -> tuple[ContactChange, ...]:
    if isinstance(items, dict) and "patches" in items:
        items = _patches(items, where)
    if not isinstance(items, list) or not items:
        raise ScenarioError(f"{where}: must be a non-empty list of {{t, law}} or {{patches: ...}}")
    out: list[ContactChange] = []
    for i, item in enumerate(items):
        r = _Reader(item, f"{where}[{i}]")
        t = r.take("t", float, 0.0, low=0.0, high=3600.0)
        law = r.take("law", str, None)
        ramp = r.take("ramp_s", float, 0.0, low=0.0, high=3600.0)
        r.done()
        if law is None:
            raise ScenarioError(f"{where}[{i}].law: missing")
        if law.startswith("table:"):
            law = _table_law(law, f"{where}[{i}].law", base)
        elif not is_law_name(law):
            raise ScenarioError(
                f"{where}[{i}].law = {short_repr(law)}: unknown contact law "
                f"(known: {describe_names()})"
            )
        if out and t <= out[-1].t:
            raise ScenarioError(f"{where}[{i}].t = {t}: must be after the previous {out[-1].t}")
        if ramp > 0.0:
            if not out:
                raise ScenarioError(f"{where}[{i}].ramp_s: the first law has nothing to ramp from")
            if law not in CURVE_GROUPS or out[-1].law not in CURVE_GROUPS:
                raise ScenarioError(
                    f"{where}[{i}].ramp_s: a ramp needs curve groups on both ends "
                    f"({out[-1].law} -> {law})"
                )
        if out and out[-1].ramp_s > 0.0 and out[-1].t + out[-1].ramp_s > t + 1e-12:
            raise ScenarioError(
                f"{where}[{i}].t = {t}: the previous ramp runs until {out[-1].t + out[-1].ramp_s}"
            )
        out.append(ContactChange(t, law, ramp))
    if out[0].t != 0.0:
        raise ScenarioError(f"{where}[0].t = {out[0].t}: the first law must start at t = 0")
    return tuple(out)


def _patches(spec: dict[str, Any], where: str) -> list[dict[str, Any]]:
    """Expand ``{patches: {good, poor, first_s, until_s, gap_s: [lo, hi], poor_s: [lo, hi],
    seed}}`` into a schedule: good from 0, then poor patches whose lengths and the good gaps
    between them are drawn uniformly from the ranges with numpy's default_rng(seed), from
    first_s until until_s (wet leaves: deterministic for a seed)."""
    outer = _Reader(spec, where)
    r = outer.section("patches")
    good = r.take("good", str, "group1_good")
    poor = r.take("poor", str, "group1_poor")
    for key, law in (("good", good), ("poor", poor)):
        if not is_law_name(law):
            raise ScenarioError(
                f"{r._name(key)} = {law!r}: unknown contact law (known: {describe_names()})"
            )
    first = r.take("first_s", float, 4.0, low=0.0, high=3600.0)
    until = r.take("until_s", float, 10.0, low=0.0, high=3600.0)
    gap = _range(r, "gap_s", (1.0, 3.0))
    length = _range(r, "poor_s", (0.3, 1.0))
    seed = r.take("seed", int, 0, low=0)
    r.done()
    outer.done()
    rng = np.random.default_rng(seed)
    items: list[dict[str, Any]] = [{"t": 0.0, "law": good}]
    t = first
    while t < until:
        items.append({"t": round(t, 3), "law": poor})
        t += float(rng.uniform(*length))
        items.append({"t": round(t, 3), "law": good})
        t += float(rng.uniform(*gap))
    return items


def _range(r: _Reader, key: str, default: tuple[float, float]) -> tuple[float, float]:
    value = r.data.pop(key, list(default))
    name = r._name(key)
    ok = isinstance(value, list) and len(value) == 2
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    if not ok or not (0.001 <= float(value[0]) <= float(value[1]) <= 3600.0):
        raise ScenarioError(
            f"{name} = {value!r}: must be [low, high] seconds, 0.001 <= low <= high"
        )
    return float(value[0]), float(value[1])


def scenario_from_dict(data: Any, source: str = "") -> Scenario:
    """Validate a parsed YAML mapping into a Scenario (ScenarioError names the bad field)."""
    r = _Reader(data, "")
    d = Scenario(name="")
    base = Path(source).parent if source else Path.cwd()
    name = r.take("name", str, None)
    if not name:
        raise ScenarioError("name: missing")
    kmh = r.take("initial_speed_kmh", float, None, low=0.0, high=400.0)
    mps = r.take("initial_speed_mps", float, None, low=0.0, high=120.0)
    if kmh is not None and mps is not None:
        raise ScenarioError("initial_speed_kmh and initial_speed_mps: give only one")
    speed = mps if mps is not None else (kmh / 3.6 if kmh is not None else d.initial_speed_mps)
    w = r.section("wheelset")
    wheelset = dict(
        wheelset_model=w.take(
            "model", str, d.wheelset_model, choices=("lumped", "distributed", "comprehensive")
        ),
        natural_frequency_hz=w.take(
            "natural_frequency_hz", float, d.natural_frequency_hz, low=10.0, high=200.0
        ),
        shaft_damping=w.take("damping", float, d.shaft_damping, low=0.0, high=1e5),
        distributed_modes=w.take("modes", int, d.distributed_modes, low=1, high=10),
    )
    w.done()
    c = r.section("contact")
    both = c.data.pop("both", None)
    left = c.data.pop("left", None)
    right = c.data.pop("right", None)
    c.done()
    if both is not None and (left is not None or right is not None):
        raise ScenarioError("contact.both: give either both or left/right")
    if both is not None:
        left = right = both
    contact_left = _schedule(left, "contact.left", base) if left is not None else d.contact_left
    contact_right = (
        _schedule(right, "contact.right", base) if right is not None else d.contact_right
    )
    t = r.section("track")
    track = dict(
        track_irregularity=t.take("irregularity", bool, d.track_irregularity),
        track_seed=t.take("seed", int, d.track_seed, low=0),
    )
    t.done()
    dr = r.section("drive")
    drive = dict(
        inverter=dr.take("inverter", str, d.inverter, choices=("switched", "averaged")),
        rotor_angle=dr.take("rotor_angle", str, d.rotor_angle, choices=("true", "encoder")),
    )
    dr.done()
    dv = r.section("driver")
    driver = dict(
        driver_profile=dv.take("profile", str, d.driver_profile, choices=("thesis", "constant")),
        driver_torque_nm=dv.take("torque_nm", float, d.driver_torque_nm, low=0.0, high=5000.0),
    )
    dv.done()
    s = r.section("speed_sensor")
    ds = SpeedSensorSpec()
    sensor = SpeedSensorSpec(
        type=s.take("type", str, ds.type, choices=("ideal", "encoder")),
        pulses_per_rev=s.take("pulses_per_rev", int, ds.pulses_per_rev, low=1, high=100000),
        mounting=s.take("mounting", str, ds.mounting, choices=("axle", "motor")),
        method=s.take("method", int, ds.method, choices=(1, 2, 3)),
        counter_clock_s=s.take("counter_clock_s", float, ds.counter_clock_s, low=1e-8, high=1e-3),
        quadrature=s.take("quadrature", bool, ds.quadrature),
        count_both_edges=s.take("count_both_edges", bool, ds.count_both_edges),
        noise_rms_rad_s=s.take("noise_rms_rad_s", float, ds.noise_rms_rad_s, low=0.0, high=100.0),
        missing_pulse_probability=s.take(
            "missing_pulse_probability", float, 0.0, low=0.0, high=1.0
        ),
        pitch_error_rms_rad=s.take("pitch_error_rms_rad", float, 0.0, low=0.0, high=0.1),
        jitter_rms_s=s.take("jitter_rms_s", float, 0.0, low=0.0, high=1e-3),
    )
    s.done()
    de = r.section("detector")
    detector = dict(
        detector_input=de.take(
            "input", str, d.detector_input, choices=("kalman", "torque_sensor", "speed_difference")
        ),
        detector_method=de.take("method", str, d.detector_method, choices=("bandpass", "fft")),
        detector_threshold=de.take("threshold", float, None, low=1e-6, high=1e6),
    )
    de.done()
    co = r.section("controller")
    controller = co.take("name", str, d.controller, choices=controller_names())
    params = co.data.pop("params", {}) or {}
    if not isinstance(params, dict):
        raise ScenarioError("controller.params: must be a mapping of parameter names to values")
    co.done()
    f = r.section("faults")
    drops = f.data.pop("drop_output", None) or {}
    if not isinstance(drops, dict):
        raise ScenarioError("faults.drop_output: must be a mapping of node name to probability")
    drop_output = []
    for node in sorted(drops, key=str):
        if node not in FAULT_NODES:
            raise ScenarioError(
                f"faults.drop_output.{node}: unknown node (known: {', '.join(FAULT_NODES)})"
            )
        p = _Reader({node: drops[node]}, "faults.drop_output").take(
            node, float, 0.0, low=0.0, high=0.99
        )
        drop_output.append((str(node), p))
    faults = FaultSpec(
        speed_freeze_at_s=f.take("speed_freeze_at_s", float, None, low=0.0, high=3600.0),
        speed_freeze_for_s=f.take("speed_freeze_for_s", float, 0.0, low=0.0, high=3600.0),
        speed_dropout_at_s=f.take("speed_dropout_at_s", float, None, low=0.0, high=3600.0),
        speed_dropout_for_s=f.take("speed_dropout_for_s", float, 0.0, low=0.0, high=3600.0),
        drop_output=tuple(drop_output),
        kill_node=f.take("kill_node", str, None, choices=FAULT_NODES),
        kill_at_s=f.take("kill_at_s", float, 1.0, low=0.0, high=3600.0),
        restart_after_s=f.take("restart_after_s", float, 0.5, low=-1.0, high=3600.0),
    )
    f.done()
    scenario = Scenario(
        name=name,
        description=r.take("description", str, ""),
        duration_s=r.take("duration_s", float, d.duration_s, low=0.01, high=600.0),
        initial_speed_mps=speed,
        contact_left=contact_left,
        contact_right=contact_right,
        speed_sensor=sensor,
        controller=controller,
        controller_params=dict(params),
        seed=r.take("seed", int, 0, low=0),
        faults=faults,
        source=source,
        **wheelset,
        **track,
        **drive,
        **driver,
        **detector,
    )
    r.done()
    return scenario


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that refuses documents whose aliases expand beyond MAX_EXPANDED_NODES."""

    def compose_document(self) -> yaml.Node:
        node = super().compose_document()
        sizes: dict[int, int] = {}

        def expanded(n: yaml.Node) -> int:
            key = id(n)
            if key not in sizes:
                sizes[key] = 1  # a recursive alias counts once
                if isinstance(n, yaml.SequenceNode):
                    total = 1 + sum(expanded(c) for c in n.value)
                elif isinstance(n, yaml.MappingNode):
                    total = 1 + sum(expanded(k) + expanded(v) for k, v in n.value)
                else:
                    total = 1
                sizes[key] = min(total, MAX_EXPANDED_NODES + 1)
            return sizes[key]

        if node is not None and expanded(node) > MAX_EXPANDED_NODES:
            raise ScenarioError(
                f"its aliases expand to more than {MAX_EXPANDED_NODES} YAML nodes (refused unread)"
            )
        return node


def safe_load_bounded(text: str, where: str) -> Any:
    """yaml.safe_load, refusing alias bombs (ScenarioError naming ``where``)."""
    loader = _BoundedLoader(text)
    try:
        return loader.get_single_data()
    except ScenarioError as exc:
        raise ScenarioError(f"scenario file {where}: {exc}") from None
    finally:
        loader.dispose()


def builtin_scenarios() -> dict[str, Path]:
    """The built-in scenario files by name (installed share dir, or the source tree)."""
    dirs = [BUILTIN_DIR]
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.insert(0, Path(get_package_share_directory("readhesion_bringup")) / "scenarios")
    except (ImportError, LookupError, OSError):  # not installed: the source tree serves
        pass
    for d in dirs:
        if d.is_dir():
            return {p.stem: p for p in sorted(d.glob("*.yaml"))}
    return {}


def scenario_data(name_or_path: str) -> tuple[dict[str, Any], str]:
    """The parsed YAML mapping of a built-in scenario (S1..S14) or a user's file, and the path
    it came from (unvalidated: scenario_from_dict checks it)."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        builtins = builtin_scenarios()
        if name_or_path not in builtins:
            known = ", ".join(builtins) or "none installed"
            raise ScenarioError(f"scenario {name_or_path!r}: no such built-in (known: {known})")
        path = builtins[name_or_path]
    if path.is_dir():
        raise ScenarioError(f"scenario file {path}: is a directory")
    if not path.is_file():
        raise ScenarioError(f"scenario file {path}: not found")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise ScenarioError(
            f"scenario file {path}: {size} bytes, more than the {MAX_FILE_BYTES} allowed"
        )
    try:
        data = safe_load_bounded(path.read_bytes().decode("utf-8"), str(path))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario file {path}: not UTF-8 text ({exc.reason})") from None
    except RecursionError:
        raise ScenarioError(f"scenario file {path}: nested too deeply") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise ScenarioError(f"scenario file {path}{where}: not valid YAML ({problem})") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario file {path}: must be a mapping, got {type(data).__name__}")
    return data, str(path)


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in scenario by name (S1..S14) or a user's YAML file by path."""
    data, path = scenario_data(name_or_path)
    try:
        return scenario_from_dict(data, path)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario file {path}: {exc}") from None
