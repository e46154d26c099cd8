"""`readhesion scenarios [--validate FILE ...]`: list the built-in scenarios, or validate files.

Validation loads each file exactly as `readhesion run` would (scenario.load_scenario) and also
builds its graph plan, so an unknown contact law, a bad controller parameter or a plant
parameter out of range is reported before a run starts. On the first bad file it prints one
line naming the file and the field and exits 2.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument(
        "--validate", nargs="+", type=Path, metavar="FILE", help="scenario YAML file(s) to check"
    )
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the list as JSON")


def _summary(s: object) -> dict[str, object]:
    from readhesion_bringup.scenario import Scenario

    assert isinstance(s, Scenario)
    sensor = s.speed_sensor
    sensor_text = (
        "ideal"
        if sensor.type == "ideal"
        else f"{sensor.pulses_per_rev} p/rev {sensor.mounting}, method {sensor.method}"
    )
    return {
        "name": s.name,
        "description": s.description,
        "duration_s": s.duration_s,
        "initial_speed_kmh": round(s.initial_speed_mps * 3.6, 6),
        "wheelset": f"{s.wheelset_model} {s.natural_frequency_hz:g} Hz",
        "event_time_s": s.event_time_s,
        "speed_sensor": sensor_text,
        "controller": s.controller,
        "file": s.source,
    }


def _natural(name: str) -> tuple[object, ...]:
    """S2 before S10."""
    return tuple(int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name))


def run(args: argparse.Namespace) -> int:
    """List or validate."""
    from readhesion_bringup.plan import build_plan, sensor_support
    from readhesion_bringup.scenario import ScenarioError, builtin_scenarios, load_scenario

    if args.validate:
        for path in args.validate:
            try:
                scenario = load_scenario(str(path))
            except ScenarioError as exc:
                print(f"readhesion scenarios: {exc}", file=sys.stderr)
                return 2
            try:
                build_plan(scenario)
            except ValueError as exc:
                print(f"readhesion scenarios: scenario file {path}: {exc}", file=sys.stderr)
                return 2
            refusal, note = sensor_support(scenario)
            if refusal:
                print(f"readhesion scenarios: scenario file {path}: {refusal}", file=sys.stderr)
                return 2
            if note:
                print(f"readhesion scenarios: note: scenario file {path}: {note}", file=sys.stderr)
            info = _summary(scenario)
            print(
                f"{path}: OK ({info['name']}: {info['wheelset']}, {info['initial_speed_kmh']:g}"
                f" km/h, {info['speed_sensor']}, controller {info['controller']}, "
                f"{info['duration_s']:g} s)"
            )
        return 0
    rows = []
    for _, path in sorted(builtin_scenarios().items(), key=lambda kv: _natural(kv[0])):
        rows.append(_summary(load_scenario(str(path))))
    width = max((len(str(r["name"])) for r in rows), default=4)
    for r in rows:
        event = "-" if r["event_time_s"] is None else f"{r['event_time_s']:g} s"
        print(
            f"{r['name']!s:<{width}}  {r['description']}\n{'':<{width}}  "
            f"[{r['wheelset']}, {r['initial_speed_kmh']:g} km/h, {r['speed_sensor']}, "
            f"drop at {event}, {r['duration_s']:g} s, controller {r['controller']}]"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 0
