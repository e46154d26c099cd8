"""Starts from standstill and sensors too coarse for the controller (docs/robustness.md).

A pulse sensor resolves nothing below one count per speed timeout (0.1 s): 1.13 km/h with
100 pulses/rev on a 0.5 m wheel. Below that floor the speed is invalid because the wheel is
slow, not because the sensor failed; the watchdog takes it as healthy (low_speed_rad_s), so
the driver's torque reaches the wheel and the train leaves the floor. A sensor whose floor is
above the scenario's speed and above walking pace is refused by `scenarios --validate`.
"""

from __future__ import annotations

import math
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from readhesion_bringup.core_loop import run_core_loop
from readhesion_bringup.plan import build_plan, encoder_configs, sensor_floor_rad_s
from readhesion_bringup.scenario import load_scenario
from readhesion_controller import stages
from readhesion_controller.stages import ControllerStage
from readhesion_controller.watchdog import Watchdog, WatchdogConfig

ROOT = Path(__file__).resolve().parents[1]


def _run(kmh: float, ppr: int = 100, method: int = 3, duration: float = 2.0, ctl: str = "thesis"):
    base = load_scenario("S2").with_controller(ctl)
    s = replace(
        base,
        initial_speed_mps=kmh / 3.6,
        duration_s=duration,
        speed_sensor=replace(base.speed_sensor, pulses_per_rev=ppr, method=method),
    )
    modes: list[str] = []
    original = ControllerStage.step

    def spy(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        modes.append(out.mode)
        return out

    stages.ControllerStage.step = spy  # type: ignore[method-assign]
    try:
        out = run_core_loop(build_plan(s, record=False))
    finally:
        stages.ControllerStage.step = original  # type: ignore[method-assign]
    return s, modes, out


def test_sensor_floor_is_one_count_per_timeout() -> None:
    encoder, speed = encoder_configs(load_scenario("S2"))
    assert sensor_floor_rad_s(encoder, speed) == pytest.approx(2 * math.pi / 100 / 0.1)


def test_watchdog_takes_a_wheel_below_the_floor_as_healthy_not_a_fault_above_it() -> None:
    floor = 2 * math.pi / 100 / 0.1
    for last_valid, expected in ((0.3, "normal"), (5.6, "failsafe")):
        dog = Watchdog(WatchdogConfig(low_speed_rad_s=2 * floor))
        dog.update(0.0, True, last_valid, True, 0.01, True)
        for k in range(1, 200):  # 0.2 s without an edge: the sensor says invalid
            state = dog.update(k * 1e-3, True, 0.0, False, 0.1 + k * 1e-3, True)
        assert state == expected


@pytest.mark.parametrize("method", [1, 2, 3])
@pytest.mark.parametrize("kmh", [0.0, 0.5])
def test_start_from_standstill_needs_no_failsafe_and_the_train_moves(kmh, method) -> None:
    """The driver's thesis profile from (near) rest on good adhesion: no fail-safe step, and
    the train gains speed. With pulse timing (method 3) it gains what the unprotected drive
    ('none': command = demand) gains, within 5 % (no slip, the demand passes); the counting
    methods hold at most one count per window there, their quantisation spikes look like
    slips to the detector, which takes torque off (validate notes it), so only a gain of at
    least a third of the free one is asked of them."""
    s, modes, out = _run(kmh, method=method)
    assert modes.count("failsafe") == 0
    _, _, free = _run(kmh, method=method, ctl="none")
    gained, gained_free = (o["vehicle_speed"][-1] - s.initial_speed_mps for o in (out, free))
    assert gained_free > 0.0
    if method == 3:
        assert gained == pytest.approx(gained_free, rel=0.05)
    else:
        assert gained > gained_free / 3


def test_before_the_floor_rule_a_slow_start_stalled_in_failsafe() -> None:
    """The same 0.5 km/h start with the rule off: the controller sits in fail-safe, the
    command stays 0 and the train never leaves the floor (what the rule fixes)."""
    original = WatchdogConfig.__init__

    def no_floor(self, *args, **kwargs):
        original(self, *args, **kwargs)
        object.__setattr__(self, "low_speed_rad_s", 0.0)

    WatchdogConfig.__init__ = no_floor  # type: ignore[method-assign]
    try:
        _, modes, out = _run(0.5)
    finally:
        WatchdogConfig.__init__ = original  # type: ignore[method-assign]
    assert modes.count("failsafe") > 0.5 * len(modes)
    assert np.max(out["vehicle_speed"]) < 1.13 / 3.6


def _validate(tmp_path: Path, text: str) -> subprocess.CompletedProcess[str]:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return subprocess.run(
        [str(ROOT / "scripts" / "readhesion"), "scenarios", "--validate", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_validate_refuses_a_sensor_that_cannot_support_the_controller(tmp_path) -> None:
    proc = _validate(
        tmp_path,
        "name: c\ninitial_speed_kmh: 10\nspeed_sensor: {type: encoder, pulses_per_rev: 1}\n",
    )
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("[setup]")]
    assert len(lines) == 1 and "resolves nothing below 113 km/h" in lines[0], proc.stderr
    assert "cannot be supported" in lines[0]


def test_validate_notes_a_start_below_the_floor(tmp_path) -> None:
    proc = _validate(
        tmp_path,
        "name: s\ninitial_speed_kmh: 0.5\nspeed_sensor: {type: encoder, pulses_per_rev: 100}\n",
    )
    assert proc.returncode == 0, proc.stderr
    assert "note:" in proc.stderr and "below 1.13 km/h" in proc.stderr
    assert "quantisation" not in proc.stderr
    proc = _validate(
        tmp_path,
        "name: s\ninitial_speed_kmh: 10\nspeed_sensor: {type: encoder, pulses_per_rev: 100, "
        "method: 1}\n",
    )
    assert proc.returncode == 0, proc.stderr
    assert "counts over 5 ms: below 22.6 km/h" in proc.stderr
