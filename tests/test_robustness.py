"""Issue 10: the controller's fail-safe watchdog, speed-signal faults, parameter and scenario
refusal, and (ROS) the same faults through the graph.

Expected numbers come from the watchdog's definition (docs/robustness.md): an input bad from
t_bad on trips the fail-safe at the first step where t - t_last_good >= timeout_s; the
command then falls at ramp_down_rate per second to safe_fraction x demand; after
recovery_hold_s of healthy inputs it rises at restore_rate to the controller's command.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from readhesion_bringup.core_loop import run_core_loop
from readhesion_bringup.plan import build_plan
from readhesion_bringup.scenario import (
    ContactChange,
    FaultSpec,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
)
from readhesion_controller import stages
from readhesion_controller.stages import ControllerStage
from readhesion_controller.watchdog import Watchdog, WatchdogConfig

ROOT = Path(__file__).resolve().parents[1]

# S2 (100 pulses/rev encoder) shortened: constant 1500 N m, good adhesion, 1.0 s.
SHORT = replace(
    load_scenario("S2"),
    name="S2_faults",
    duration_s=1.0,
    driver_profile="constant",
    contact_left=(ContactChange(0.0, "group1_good"),),
    contact_right=(ContactChange(0.0, "group1_good"),),
)


def _commands(scenario):
    """Run the core loop and collect every TorqueCommand the controller stage returned."""
    seen: list = []
    original = ControllerStage.step

    def spy(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        seen.append((args[0], out))
        return out

    stages.ControllerStage.step = spy  # type: ignore[method-assign]
    try:
        run_core_loop(build_plan(scenario, record=False))
    finally:
        stages.ControllerStage.step = original  # type: ignore[method-assign]
    return seen


def test_watchdog_trips_at_timeout_ramps_and_recovers() -> None:
    """Speed invalid from t = 0.100 s: last good 0.099 s, so the fail-safe starts at 0.149 s
    (age = timeout 0.050 s); the command falls 15 N m per 1 ms step (15000 N m/s) from the
    1500 N m demand, reaching 0 after 100 steps; healthy again from 0.300 s, it recovers at
    0.400 s (hold 0.1 s) and rises 0.3 N m per step (300 N m/s)."""
    wd = Watchdog(WatchdogConfig())
    demand, command, log = 1500.0, 1500.0, []
    for k in range(600):
        t = k * 1e-3
        good = not (0.100 - 1e-9 <= t < 0.300 - 1e-9)
        state = wd.update(t, True, 10.0 + k * 1e-3, good, 1e-3 * (k % 7 + 1), True)
        command = wd.shape(demand, demand, command) if state != "normal" else demand
        log.append((t, wd.state, command, wd.reason))
    first = next(i for i, row in enumerate(log) if row[1] == "failsafe")
    assert log[first][0] == pytest.approx(0.149)
    assert log[first][3] == "speed signal invalid for 0.050 s"
    assert log[first][2] == pytest.approx(1500.0 - 15.0)
    assert log[first + 99][2] == pytest.approx(0.0, abs=1e-9)
    recovered = next(i for i, row in enumerate(log) if row[1] == "recovering")
    assert log[recovered][0] == pytest.approx(0.400)
    assert log[recovered + 10][2] == pytest.approx(0.3 * 11, abs=1e-9)
    assert all(0.0 <= row[2] <= demand for row in log)
    assert wd.episodes == 1


def test_watchdog_missing_estimator_and_frozen_speed() -> None:
    """Estimator output absent from 0.2 s trips at 0.249 s with its own reason; a repeated
    (omega, time since edge) pair is 'frozen' and trips after the same 50 ms."""
    wd = Watchdog()
    for k in range(300):
        wd.update(k * 1e-3, True, 5.0 + k * 1e-4, True, (k % 5 + 1) * 1e-3, k < 200)
    assert wd.state == "failsafe" and wd.reason == "estimator output missing for 0.050 s"
    wd = Watchdog()
    for k in range(300):
        omega, tau = (5.0 + k * 1e-4, (k % 5 + 1) * 1e-3) if k < 100 else (7.0, 0.004)
        wd.update(k * 1e-3, True, omega, True, tau, True)
    assert wd.state == "failsafe" and wd.reason.startswith("speed signal frozen for 0.05")


def test_watchdog_ignores_start_up_and_ideal_sensor_standstill() -> None:
    """No fault before the first good sample (pulse timing needs two edges); an ideal sensor
    (time since edge 0) at exactly constant speed is not 'frozen'."""
    wd = Watchdog()
    for k in range(500):
        wd.update(k * 1e-3, True, 0.0, False, 0.0, k > 400)
    assert wd.state == "normal"
    for k in range(500, 800):
        wd.update(k * 1e-3, True, 2.5, True, 0.0, True)
    assert wd.state == "normal"


def test_watchdog_config_refuses_bad_values() -> None:
    for field, value in (("timeout_s", 0.0), ("safe_fraction", 1.5), ("ramp_down_rate", -1.0)):
        with pytest.raises(ValueError, match=f"watchdog.{field} = "):
            WatchdogConfig(**{field: value})


@pytest.mark.parametrize("kind", ["speed_dropout", "speed_freeze"])
def test_speed_fault_in_core_loop_gives_one_failsafe_episode(kind: str) -> None:
    """A 0.2 s speed fault from 0.4 s: fail-safe from 0.449 s (last good sample 0.399 s),
    reason names the fault, command ramps to 0 within 0.1 s, recovery at 0.700 s (healthy from
    0.600 s + 0.1 s hold), then 'restoring'; every command finite and <= demand."""
    faults = FaultSpec(**{f"{kind}_at_s": 0.4, f"{kind}_for_s": 0.2})  # type: ignore[arg-type]
    seen = _commands(replace(SHORT, faults=faults))
    modes = [(t, o.mode) for t, o in seen]
    fs = [t for t, m in modes if m == "failsafe"]
    assert fs[0] == pytest.approx(0.449) and fs[-1] == pytest.approx(0.699)
    word = "invalid" if kind == "speed_dropout" else "frozen"
    reasons = {o.failsafe_reason for _, o in seen if o.mode == "failsafe"}
    assert reasons == {f"speed signal {word} for 0.050 s"}
    at = {round(t, 3): o for t, o in seen}
    assert at[0.549].command == pytest.approx(0.0, abs=1e-9)
    assert at[0.700].mode == "restoring"
    assert all(math.isfinite(o.command) and o.command <= o.driver_demand + 1e-9 for _, o in seen)
    healthy = _commands(SHORT)
    assert {o.mode for _, o in healthy} <= {"normal", "reducing", "holding", "restoring"}


def test_lockstep_only_faults_are_refused_with_one_line() -> None:
    s = replace(SHORT, faults=FaultSpec(drop_output=(("estimator", 0.1),)))
    with pytest.raises(ScenarioError, match=r"faults.drop_output / faults.kill_node: need"):
        build_plan(s)
    plan = build_plan(s, mode="realtime")
    assert plan.node("estimator").parameters["drop_output_probability"] == 0.1


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"name": "x", "faults": {"speed_freeze_at_s": -1}}, "faults.speed_freeze_at_s"),
        ({"name": "x", "faults": {"kill_node": "plant"}}, "faults.kill_node"),
        ({"name": "x", "faults": {"drop_output": {"estimator": 1.5}}}, "faults.drop_output.est"),
        ({"name": "x", "faults": {"drop_output": {"nobody": 0.1}}}, "faults.drop_output.nobody"),
        ({"name": "x", "faults": {"speed_dropout_for_s": "long"}}, "faults.speed_dropout_for_s"),
    ],
)
def test_bad_fault_sections_name_the_field(data, field) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data)
    assert str(info.value).startswith(field) and "\n" not in str(info.value)


# ---- executables: bad parameters and bad scenario files ---------------------------------


def _env_python() -> str:
    return sys.executable


@pytest.mark.ros
@pytest.mark.parametrize(
    ("package", "executable", "arg", "name"),
    [
        ("readhesion_controller", "estimator_node", "kalman.q:=-1.0", "kalman.q"),
        ("readhesion_controller", "estimator_node", "kalman.q:=fast", "kalman.q"),
        ("readhesion_controller", "controller_node", "watchdog.timeout_s:=0.0", "watchdog."),
        ("encoder_emulator", "encoder_node", "fault.freeze_at_s:=-5.0", "fault.freeze_at_s"),
        ("readhesion_controller", "detector_node", "drop_output_probability:=2.0", "drop_output"),
        ("encoder_emulator", "encoder_node", "input_queue_depth:=0", "input_queue_depth"),
    ],
)
def test_node_refuses_bad_parameter_with_exit_2(ros_domain, package, executable, arg, name):
    """A bad value or type ends the node at start-up: exit 2, one stderr line naming it."""
    from readhesion_bringup.processes import ros2_run_path

    exe = str(ros2_run_path(package, executable))
    proc = subprocess.run(
        [exe, "--ros-args", "-p", arg], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and name in lines[0], proc.stderr


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("name: bad\nduration_s: -3\n", "duration_s"),
        ("name: bad\nspeed_sensor: {pulses_per_rev: zero}\n", "speed_sensor.pulses_per_rev"),
        ("name: bad\nwheelset: {natural_frequency_hz: 5000}\n", "wheelset.natural_frequency_hz"),
        ("name: [unclosed\n", "not valid YAML"),
    ],
)
def test_run_refuses_malformed_scenario_file(tmp_path, text, field) -> None:
    """`readhesion run BAD.yaml` exits 2 with one line naming the field (before any ROS)."""
    bad = tmp_path / "bad.yaml"
    bad.write_text(text, encoding="utf-8")
    proc = subprocess.run(
        [str(ROOT / "scripts" / "readhesion"), "run", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and field in lines[0], proc.stderr
    assert not (tmp_path / "o" / "bag").exists()


def test_finite_outputs_of_faulty_core_loop() -> None:
    """Pulse dropouts (20 %), jitter and pitch errors with a freeze: the loop's every output
    array is finite (no stage lets NaN/inf through)."""
    sensor = replace(
        SHORT.speed_sensor,
        missing_pulse_probability=0.2,
        jitter_rms_s=2e-5,
        pitch_error_rms_rad=1e-3,
    )
    s = replace(
        SHORT, speed_sensor=sensor, faults=FaultSpec(speed_freeze_at_s=0.3, speed_freeze_for_s=0.1)
    )
    out = run_core_loop(build_plan(s, record=False))
    for name, values in out.items():
        assert np.isfinite(values).all(), name


def test_contact_ramps_and_patches_are_validated_and_expanded() -> None:
    """S12's seeded patches expand deterministically (same seed, same schedule; poor patch
    lengths and good gaps inside their ranges); a ramp needs curve groups on both ends, may
    not start the schedule and must end by the next change; each refusal names the field."""
    base = {"name": "x", "contact": {}}
    patches = {"patches": {"first_s": 4.0, "until_s": 20.0, "poor_s": [0.3, 1.0],
                           "gap_s": [1.0, 3.0], "seed": 5}}  # fmt: skip
    a = scenario_from_dict({**base, "contact": {"both": patches}}).contact_left
    b = scenario_from_dict({**base, "contact": {"both": patches}}).contact_left
    assert a == b and a[0].law == "group1_good" and a[1].t == 4.0
    lengths = [a[i + 1].t - a[i].t for i in range(1, len(a) - 1)]
    assert all(0.3 - 1e-3 <= x <= 1.0 + 1e-3 for x in lengths[0::2])
    assert all(1.0 - 1e-3 <= x <= 3.0 + 1e-3 for x in lengths[1::2])
    ramp = [{"t": 0.0, "law": "group1_good"}, {"t": 4.0, "law": "group1_poor", "ramp_s": 3.0}]
    s = scenario_from_dict({**base, "contact": {"both": ramp}})
    assert s.contact_left[1].ramp_s == 3.0 and s.event_time_s == 4.0
    bad = [
        ([{"t": 0.0, "law": "group1_good", "ramp_s": 1.0}], "ramp_s"),
        ([{"t": 0.0, "law": "polach_dry"}, {"t": 1.0, "law": "group1_poor", "ramp_s": 1.0}],
         "curve groups"),
        ([{"t": 0.0, "law": "group1_good"}, {"t": 1.0, "law": "group1_poor", "ramp_s": 2.0},
          {"t": 2.0, "law": "group1_good"}], "previous ramp"),
    ]  # fmt: skip
    for items, match in bad:
        with pytest.raises(ScenarioError, match=match):
            scenario_from_dict({**base, "contact": {"both": items}})
    with pytest.raises(ScenarioError, match="poor_s"):
        scenario_from_dict({**base, "contact": {"both": {"patches": {"poor_s": [1.0, 0.2]}}}})
