"""Sweep specs: a base scenario (or several), the axes to vary, the engine, what to keep.

    name: speed_map
    scenarios: [S2]                 # built-in names or YAML files (relative to this file)
    controllers: [thesis]           # or all; default: each scenario's own
    engine: core                    # core: the pure loop | graph: the ROS graph in lockstep
    keep: kpis                      # kpis | bags (graph: bag, summary, kpis.json per run)
    duration_s: 8.0                 # optional, every run
    set: {detector.input: kalman}   # fixed overrides of every run
    grid:                           # every combination, in this order
      initial_speed_kmh: [5, 10, 20]
      speed_sensor.pulses_per_rev: [60, 100, 200]
    cases:                          # optional list of override sets, crossed with the grid
      - {label: ideal, speed_sensor.type: ideal}
    seeds: {count: 100, start: 0, fields: [seed, track.seed]}
    report: {kpis: [peak_creepage, recovery_time_s], heatmap: [a, b]}

An override key is a dotted path into the scenario's YAML (``speed_sensor.pulses_per_rev``,
``controller.params.restore_rate``, ``contact.both``); every run's merged mapping is validated
by scenario.scenario_from_dict, so a bad value is refused before anything runs, naming the row
and the field. Rows are scenarios x controllers x cases x grid x seeds.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from readhesion_bringup.scenario import (
    Scenario,
    ScenarioError,
    scenario_data,
    scenario_from_dict,
)
from readhesion_controller.registry import controller_names

ENGINES = ("core", "graph")
KEEPS = ("kpis", "bags")
PLACEMENTS = ("in-process", "processes")
BUILTIN_DIR = Path(__file__).resolve().parent.parent.parent / "sweeps"
SPEED_KEYS = ("initial_speed_kmh", "initial_speed_mps")


class SpecError(ValueError):
    """A sweep spec is malformed: the message names the file and the field."""


@dataclass(frozen=True)
class RunSpec:
    """One row of a sweep: what runs, where its files go, how it is identified."""

    index: int
    run_id: str
    scenario: Scenario
    base: str
    controller: str
    case: str
    axes: dict[str, Any]
    overrides: dict[str, Any]
    seed: int
    engine: str
    keep: str
    plots: bool
    placement: str
    timeout_s: float
    scenario_hash: str

    @property
    def key(self) -> tuple[str, str]:
        """What --resume matches: the scenario hash and the engine."""
        return self.scenario_hash, self.engine


@dataclass
class SweepSpec:
    """A parsed spec (see the module docstring)."""

    name: str
    scenarios: list[str]
    controllers: list[str] | None = None
    engine: str = "core"
    keep: str = "kpis"
    plots: bool = False
    placement: str = "in-process"
    duration_s: float | None = None
    timeout_s: float = 7200.0
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    cases: list[dict[str, Any]] = field(default_factory=list)
    seeds: list[int] | None = None
    seed_fields: list[str] = field(default_factory=lambda: ["seed"])
    report_kpis: list[str] | None = None
    heatmap: list[str] | None = None
    description: str = ""
    source: str = ""
    labels: list[str] = field(default_factory=list)
    """Row label of each scenario entry (default: the built-in's name or the file's stem)."""
    scenario_sets: list[dict[str, Any]] = field(default_factory=list)
    """Overrides of each scenario entry alone (``set`` of a mapping entry)."""

    def __post_init__(self) -> None:
        if not self.labels:
            self.labels = [_label(s) for s in self.scenarios]
        if not self.scenario_sets:
            self.scenario_sets = [{} for _ in self.scenarios]

    def axis_names(self) -> list[str]:
        """The columns that vary between rows, in table order."""
        names: list[str] = []
        if len(self.scenarios) > 1:
            names.append("scenario")
        if self.controllers is not None and len(self.controllers) > 1:
            names.append("controller")
        if self.cases:
            names.append("case")
        names += list(self.grid)
        if self.seeds is not None and len(self.seeds) > 1:
            names.append("seed")
        return names


def _fail(where: str, text: str) -> SpecError:
    return SpecError(f"{where}: {text}" if where else text)


def _take_list(data: dict[str, Any], key: str, where: str, kind: type | None = None) -> list:
    value = data.pop(key)
    if not isinstance(value, list) or not value:
        raise _fail(where, f"{key} = {value!r}: must be a non-empty list")
    if kind is not None:
        for v in value:
            if not isinstance(v, kind) or isinstance(v, bool):
                raise _fail(where, f"{key}: {v!r} must be {kind.__name__}")
    return value


def _override_key(key: Any, where: str) -> str:
    if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
        raise _fail(where, f"{key!r}: must be a dotted scenario field such as speed_sensor.method")
    if key in ("name", "description"):
        raise _fail(where, f"{key}: set by the sweep, not overridable")
    return key


def spec_from_dict(data: Any, source: str = "") -> SweepSpec:
    """Validate a parsed spec mapping (SpecError names the bad field)."""
    where = source or "spec"
    if not isinstance(data, dict):
        raise _fail(where, f"must be a mapping, got {type(data).__name__}")
    d = dict(data)
    name = d.pop("name", None)
    if not isinstance(name, str) or not name:
        raise _fail(where, "name: missing")
    if "scenarios" not in d:
        raise _fail(where, "scenarios: missing (a list of built-in names or YAML files)")
    base_dir = Path(source).parent if source else Path.cwd()
    scenarios, labels, sets = [], [], []
    for i, entry in enumerate(_take_list(d, "scenarios", where)):
        item = dict(entry) if isinstance(entry, dict) else {"scenario": entry}
        scen = item.pop("scenario", None)
        if not isinstance(scen, str) or not scen:
            raise _fail(where, f"scenarios[{i}]: a name, a YAML file or {{scenario, label, set}}")
        label = str(item.pop("label", "") or _label(scen))
        extra = item.pop("set", None) or {}
        if not isinstance(extra, dict):
            raise _fail(where, f"scenarios[{i}].set: must be a mapping of fields to values")
        if item:
            raise _fail(where, f"scenarios[{i}].{sorted(item)[0]}: unknown field")
        if label in labels:
            raise _fail(where, f"scenarios[{i}]: label {label!r} used twice")
        if Path(scen).suffix and not Path(scen).is_absolute():
            scen = str(base_dir / scen)
        scenarios.append(scen)
        labels.append(label)
        sets.append({_override_key(k, f"{where}: scenarios[{i}].set"): v for k, v in extra.items()})
    spec = SweepSpec(
        name=name, scenarios=scenarios, source=source, labels=labels, scenario_sets=sets
    )
    spec.description = str(d.pop("description", "") or "")
    known = controller_names()
    if d.get("controllers") == "all":
        d["controllers"] = list(known)
    if "controllers" in d:
        controllers = [str(c) for c in _take_list(d, "controllers", where)]
        for c in controllers:
            if c not in known:
                raise _fail(where, f"controllers: {c!r} must be one of {', '.join(known)}")
        spec.controllers = controllers
    for key, choices in (("engine", ENGINES), ("keep", KEEPS), ("placement", PLACEMENTS)):
        if key in d:
            value = d.pop(key)
            if value not in choices:
                raise _fail(where, f"{key} = {value!r}: must be one of {', '.join(choices)}")
            setattr(spec, key, value)
    if "plots" in d:
        plots = d.pop("plots")
        if not isinstance(plots, bool):
            raise _fail(where, f"plots = {plots!r}: must be true or false")
        spec.plots = plots
    for key, low, high in (("duration_s", 0.0, 600.0), ("timeout_s", 1.0, 1e6)):
        if key in d:
            value = d.pop(key)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not ok or not math.isfinite(value) or not low < value <= high:
                raise _fail(where, f"{key} = {value!r}: must be a number in ({low:g}, {high:g}]")
            setattr(spec, key, float(value))
    fixed = d.pop("set", None) or {}
    if not isinstance(fixed, dict):
        raise _fail(where, "set: must be a mapping of scenario fields to values")
    spec.fixed = {_override_key(k, f"{where}: set"): v for k, v in fixed.items()}
    grid = d.pop("grid", None) or {}
    if not isinstance(grid, dict):
        raise _fail(where, "grid: must be a mapping of scenario fields to lists of values")
    for key, values in grid.items():
        _override_key(key, f"{where}: grid")
        if not isinstance(values, list) or not values:
            raise _fail(where, f"grid.{key} = {values!r}: must be a non-empty list")
        spec.grid[key] = values
    cases = d.pop("cases", None) or []
    if not isinstance(cases, list):
        raise _fail(where, "cases: must be a list of mappings of scenario fields to values")
    case_labels: set[str] = set()
    for i, case in enumerate(cases):
        if not isinstance(case, dict) or not case:
            raise _fail(where, f"cases[{i}]: must be a non-empty mapping")
        case = dict(case)
        label = str(case.pop("label", "") or f"case{i}")
        if label in case_labels:
            raise _fail(where, f"cases[{i}].label = {label!r}: used twice")
        case_labels.add(label)
        clean = {_override_key(k, f"{where}: cases[{i}]"): v for k, v in case.items()}
        clean["label"] = label
        spec.cases.append(clean)
    seeds = d.pop("seeds", None)
    if seeds is not None:
        spec.seeds, spec.seed_fields = _seeds(seeds, where)
    report = d.pop("report", None) or {}
    if not isinstance(report, dict):
        raise _fail(where, "report: must be a mapping (kpis, heatmap)")
    report = dict(report)
    if "kpis" in report:
        spec.report_kpis = [str(k) for k in _take_list(report, "kpis", f"{where}: report")]
    if "heatmap" in report:
        heat = [str(k) for k in _take_list(report, "heatmap", f"{where}: report")]
        if len(heat) != 2:
            raise _fail(where, f"report.heatmap = {heat!r}: must name two axes")
        spec.heatmap = heat
    if report:
        raise _fail(where, f"report.{sorted(report)[0]}: unknown field")
    if d:
        raise _fail(where, f"{sorted(d)[0]}: unknown field")
    if spec.keep == "bags" and spec.engine != "graph":
        raise _fail(where, "keep = 'bags': needs engine: graph (the core loop records no bag)")
    if spec.plots and spec.keep != "bags":
        raise _fail(where, "plots = true: needs keep: bags (the plots are drawn from the bag)")
    if spec.heatmap is not None:
        for axis in spec.heatmap:
            if axis not in spec.axis_names():
                swept = ", ".join(spec.axis_names()) or "none"
                raise _fail(where, f"report.heatmap: {axis!r} is not a swept axis ({swept})")
    return spec


def _seeds(value: Any, where: str) -> tuple[list[int], list[str]]:
    if isinstance(value, list):
        data: dict[str, Any] = {"values": value}
    elif isinstance(value, dict):
        data = dict(value)
    else:
        raise _fail(where, "seeds: must be a list of seeds or {count, start, fields}")
    fields = data.pop("fields", ["seed"])
    if not isinstance(fields, list) or not fields:
        raise _fail(where, f"seeds.fields = {fields!r}: must be a non-empty list")
    fields = [_override_key(f, f"{where}: seeds.fields") for f in fields]
    if "values" in data:
        values = data.pop("values")
        if not isinstance(values, list) or not values:
            raise _fail(where, "seeds: must be a non-empty list")
    else:
        count, start = data.pop("count", None), data.pop("start", 0)
        if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= 100000:
            raise _fail(where, f"seeds.count = {count!r}: must be an integer in [1, 100000]")
        if not isinstance(start, int) or isinstance(start, bool) or start < 0:
            raise _fail(where, f"seeds.start = {start!r}: must be an integer >= 0")
        values = list(range(start, start + count))
    if data:
        raise _fail(where, f"seeds.{sorted(data)[0]}: unknown field")
    for v in values:
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            raise _fail(where, f"seeds: {v!r} must be an integer >= 0")
    return list(values), fields


def builtin_specs() -> dict[str, Path]:
    """The built-in sweep specs by name (installed share dir, or the source tree)."""
    dirs = [BUILTIN_DIR]
    try:
        from ament_index_python.packages import get_package_share_directory

        dirs.insert(0, Path(get_package_share_directory("readhesion_bringup")) / "sweeps")
    except (ImportError, LookupError, OSError):
        pass
    for d in dirs:
        if d.is_dir():
            return {p.stem: p for p in sorted(d.glob("*.yaml"))}
    return {}


def load_spec(name_or_path: str) -> SweepSpec:
    """A built-in spec by name (speed_map, false_alarms, ...) or a YAML file by path."""
    path = Path(name_or_path)
    if not path.suffix:
        specs = builtin_specs()
        if name_or_path not in specs:
            raise SpecError(
                f"sweep spec {name_or_path!r}: no such built-in (known: {', '.join(specs)})"
            )
        path = specs[name_or_path]
    if not path.is_file():
        raise SpecError(f"sweep spec {path}: not found")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f" line {mark.line + 1}" if mark is not None else ""
        raise SpecError(f"sweep spec {path}{line}: not valid YAML") from None
    return spec_from_dict(data, str(path))


def set_path(data: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted key in a nested scenario mapping (creating sections)."""
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ScenarioError(f"{key}: {part} is not a section")
        node = child
    if parts[-1] in SPEED_KEYS and len(parts) == 1:
        for other in SPEED_KEYS:
            node.pop(other, None)
    node[parts[-1]] = copy.deepcopy(value)


def merged_scenario(
    base: dict[str, Any], overrides: dict[str, Any], controller: str | None
) -> dict[str, Any]:
    """The base mapping with the controller and the overrides applied; another controller than
    the base's drops the base's controller params (they belong to the base's controller)."""
    data = copy.deepcopy(base)
    section = data.get("controller") or {}
    if not isinstance(section, dict):
        raise ScenarioError("controller: must be a mapping")
    if controller is not None and controller != section.get("name", "thesis"):
        section = {"name": controller}
    data["controller"] = dict(section)
    for key, value in overrides.items():
        set_path(data, key, value)
    return data


def scenario_hash(s: Scenario) -> str:
    """sha256 of what physically runs: every field but the name, description and file."""
    data = asdict(s)
    for key in ("name", "description", "source"):
        data.pop(key, None)
    text = json.dumps(data, sort_keys=True, default=str, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _label(name: str) -> str:
    return Path(name).stem if Path(name).suffix else name


def _value_text(v: Any) -> str:
    text = json.dumps(v, sort_keys=True) if isinstance(v, (list, dict)) else str(v)
    return "".join(c if c.isalnum() or c in "-." else "_" for c in text)[:40]


def expand(spec: SweepSpec) -> list[RunSpec]:
    """Every row of the sweep, validated (ScenarioError names the row and the field)."""
    bases = {name: scenario_data(name) for name in spec.scenarios}
    keys = list(spec.grid)
    combos = list(itertools.product(*(spec.grid[k] for k in keys))) if keys else [()]
    cases = spec.cases or [{"label": ""}]
    seeds: list[int | None] = list(spec.seeds) if spec.seeds is not None else [None]
    axes = spec.axis_names()
    rows: list[RunSpec] = []
    for name, label, own in zip(spec.scenarios, spec.labels, spec.scenario_sets, strict=True):
        data, source = bases[name]
        controllers: list[str | None] = list(spec.controllers) if spec.controllers else [None]
        for controller in controllers:
            for case in cases:
                for combo in combos:
                    for seed in seeds:
                        overrides: dict[str, Any] = dict(spec.fixed)
                        if spec.duration_s is not None:
                            overrides["duration_s"] = spec.duration_s
                        overrides.update(own)
                        overrides.update({k: v for k, v in case.items() if k != "label"})
                        overrides.update(zip(keys, combo, strict=True))
                        if seed is not None:
                            overrides.update({f: seed for f in spec.seed_fields})
                        index = len(rows)
                        where = f"row {index} ({label}"
                        where += f", {controller}" if controller else ""
                        where += f", case {case['label']}" if case["label"] else ""
                        where += "".join(f", {k}={v}" for k, v in zip(keys, combo, strict=True))
                        where += f", seed {seed})" if seed is not None else ")"
                        extra = [case["label"]] if case["label"] else []
                        extra += [_value_text(v) for v in combo]
                        extra += [f"seed{seed}"] if seed is not None else []
                        try:
                            merged = merged_scenario(data, overrides, controller)
                            merged["name"] = label + (f"_{index:05d}" if extra else "")
                            scenario = scenario_from_dict(merged, source)
                        except ScenarioError as exc:
                            raise SpecError(f"{spec.source or spec.name}: {where}: {exc}") from None
                        run_id = f"{label}/{scenario.controller}"
                        if extra:
                            run_id += "/" + f"{index:05d}_" + "_".join(extra)
                        values: dict[str, Any] = {
                            "scenario": label,
                            "controller": scenario.controller,
                        }
                        values["case"] = case["label"]
                        values.update(zip(keys, combo, strict=True))
                        values["seed"] = scenario.seed if seed is None else seed
                        rows.append(
                            RunSpec(
                                index=index,
                                run_id=run_id,
                                scenario=scenario,
                                base=label,
                                controller=scenario.controller,
                                case=case["label"],
                                axes={a: values[a] for a in axes if a in values},
                                overrides=overrides,
                                seed=int(values["seed"]),
                                engine=spec.engine,
                                keep=spec.keep,
                                plots=spec.plots,
                                placement=spec.placement,
                                timeout_s=spec.timeout_s,
                                scenario_hash=scenario_hash(scenario),
                            )
                        )
    return rows
