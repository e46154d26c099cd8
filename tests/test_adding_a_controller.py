"""docs/adding_a_controller.md kept honest: its python blocks, run in order, register a
constant-fraction torque limiter and a saturated linear contact law; its yaml blocks are the
scenarios. Both go through scenario validation and the core loop, and the results are
checked against the rigid wheelset's balance (thesis eqs 3.93-3.96)."""

from __future__ import annotations

import math
import re
import sys
import types
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from readhesion_bringup.core_loop import run_core_loop
from readhesion_bringup.plan import build_plan, equivalent_mass, plant_node_parameters
from readhesion_bringup.scenario import Scenario, ScenarioError, load_scenario
from readhesion_controller import registry
from traction_plant import laws
from traction_plant.contact import ParametricCurve, law_by_name

DOC = Path(__file__).resolve().parent.parent / "docs" / "adding_a_controller.md"
STEADY = (5.0, 8.0)
"""Window [s] after the demand has reached 1500 N m (3.5 s) and the drop (4 s) has settled."""


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", DOC.read_text(encoding="utf-8"), re.M | re.S)


@pytest.fixture(scope="module")
def walkthrough() -> Iterator[types.ModuleType]:
    """The page's python blocks executed as one module; its registrations undone after."""
    module = types.ModuleType("adding_a_controller_doc")
    sys.modules[module.__name__] = module
    try:
        exec(compile("\n".join(_blocks("python")), str(DOC), "exec"), module.__dict__)
        yield module
    finally:
        registry.unregister("fraction_limiter")
        laws.unregister_law("saturated_linear")
        sys.modules.pop(module.__name__, None)


def _scenario(tmp_path: Path, index: int, **changes: object) -> Scenario:
    data = yaml.safe_load(_blocks("yaml")[index])
    path = tmp_path / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    s = load_scenario(str(path))
    return replace(s, **changes) if changes else s  # type: ignore[arg-type]


def _rigid_balance(s: Scenario, torque: float) -> tuple[float, float]:
    """Vehicle acceleration a = n T / (r m_eq + J / r) [m/s^2] and mu = m_eq a / N of the
    wheelset rolling without slip under motor torque ``torque`` (both wheels on one law)."""
    p = plant_node_parameters(s)
    n, r = float(p["gear_ratio"]), float(p["wheelset.wheel_radius"])
    j = float(p["wheelset.inertia_left"]) + float(p["wheelset.inertia_right"])
    m = equivalent_mass(p)
    a = n * torque / (r * m + j / r)
    return a, m * a / (m * float(p["vehicle.gravity"]))


def _window(out: dict[str, np.ndarray], name: str) -> np.ndarray:
    t = out["t"]
    return out[name][(t >= STEADY[0]) & (t < STEADY[1])]


def test_doc_registers_both(walkthrough: types.ModuleType) -> None:
    """After the page's code the limiter is a controller name like the built-ins (in the
    scenario's choices and the node's parameters) and the law a law name."""
    assert "fraction_limiter" in registry.controller_names()
    spec = registry.controller_spec("fraction_limiter")
    assert spec.prefix == "fraction_limiter." and spec.inputs == ()
    from readhesion_controller.stages import ControllerStage

    assert ControllerStage.default_parameters()["fraction_limiter.fraction"] == 0.3
    assert laws.is_law_name("saturated_linear")
    assert isinstance(law_by_name("saturated_linear"), walkthrough.SaturatedLinearLaw)


def test_scenario_validation_reads_the_registry(walkthrough: types.ModuleType, tmp_path: Path):
    """The page's scenario loads and plans; a bad parameter value, an unknown parameter and
    an unregistered name are one-line errors naming the field."""
    s = _scenario(tmp_path, 0)
    assert s.controller == "fraction_limiter" and s.controller_params == {"fraction": 0.3}
    plan = build_plan(s, record=False)
    params = {n.name: n.parameters for n in plan.nodes}["controller"]
    assert params["controller"] == "fraction_limiter" and params["fraction_limiter.fraction"] == 0.3
    assert "trailer_encoder" not in {n.name for n in plan.nodes}
    with pytest.raises(ScenarioError, match=r"fraction_limiter.fraction = 1.5: must be in"):
        build_plan(replace(s, controller_params={"fraction": 1.5}), record=False)
    with pytest.raises(ScenarioError, match=r"controller.params.gain: unknown parameter"):
        build_plan(replace(s, controller_params={"gain": 2.0}), record=False)
    data = yaml.safe_load(_blocks("yaml")[0])
    data["controller"]["name"] = "fraction_limitr"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"controller.name = 'fraction_limitr'.*fraction_lim"):
        load_scenario(str(bad))


def test_limiter_in_the_core_loop_follows_the_rigid_balance(
    walkthrough: types.ModuleType, tmp_path: Path
) -> None:
    """S1's sudden drop with the limiter at 0.3: command = 0.3 x demand at every step; after
    the drop the wheel rolls on group1_poor's rising branch at the creepage the rigid balance
    gives (docs, step 4), and the vehicle accelerates at n T / (r m_eq + J / r).

    Tolerances: 2 % on the mean creepage and 1 % on the acceleration over 5-8 s (the motor
    torque follows the command within ms; the 60 Hz torsional ring averages out over 3 s; the
    rigid balance neglects the wheel's extra acceleration lambda a / r, 0.4 % here)."""
    s = _scenario(tmp_path, 0)
    out = run_core_loop(build_plan(s, record=False))
    assert np.max(np.abs(out["command"] - 0.3 * out["driver_demand"])) < 1e-9
    assert np.all(_window(out, "driver_demand") == 1500.0)
    a, mu = _rigid_balance(s, 0.3 * 1500.0)
    poor = ParametricCurve.group(1, "poor")
    m = mu / poor.mu_peak
    assert m < 1.0  # below the poor contact's peak: an equilibrium on the rising branch exists
    creepage = poor.creepage_peak * (1.0 - math.sqrt(1.0 - m * m)) / m
    assert float(np.mean(_window(out, "creepage_right"))) == pytest.approx(creepage, rel=0.02)
    dv = np.diff(_window(out, "vehicle_speed")) / 1e-3
    assert float(np.mean(dv)) == pytest.approx(a, rel=0.01)


def test_limiter_above_the_poor_contacts_limit_slips(
    walkthrough: types.ModuleType, tmp_path: Path
) -> None:
    """At 0.6 (900 N m) the demand exceeds what group1_poor carries (rigid balance at mu_p:
    662 N m): no equilibrium on the rising branch, the wheel runs away past 10 lambda_p."""
    s = _scenario(tmp_path, 0, controller_params={"fraction": 0.6})
    poor = ParametricCurve.group(1, "poor")
    _, mu_at_900 = _rigid_balance(s, 900.0)
    assert mu_at_900 > poor.mu_peak
    out = run_core_loop(build_plan(replace(s, duration_s=6.0), record=False))
    after = out["creepage_right"][out["t"] > 4.0]
    assert float(np.max(after)) > 10.0 * poor.creepage_peak


def test_saturated_linear_law_matches_its_formula(walkthrough: types.ModuleType) -> None:
    """mu(lambda) through the compiled kernel equals min(k lambda, mu_max) (k = 20,
    mu_max = 0.05; 1e-12, interpolation rounding), odd in the creepage; peak reported at the
    knee mu_max / k."""
    law = law_by_name("saturated_linear")
    for lam in (0.0, 1e-4, 0.001, 0.0024, 0.0025, 0.01, 0.3):
        assert law.mu(lam) == pytest.approx(min(20.0 * lam, 0.05), abs=1e-12)
        assert law.mu(-lam) == pytest.approx(-min(20.0 * lam, 0.05), abs=1e-12)
    assert law.peak() == pytest.approx((0.05, 0.0025))


def test_saturated_linear_law_in_the_core_loop(walkthrough: types.ModuleType, tmp_path: Path):
    """Both wheels on the page's law with the limiter at 0.3: the wheel creeps at
    lambda = mu / k with mu from the rigid balance (linear branch: mu = 0.027 < 0.05), 2 %
    over 5-8 s, and the plant reports the law's name and peak."""
    s = _scenario(tmp_path, 1)
    out = run_core_loop(build_plan(s, record=False))
    _, mu = _rigid_balance(s, 0.3 * 1500.0)
    assert mu < 0.05
    assert float(np.mean(_window(out, "creepage_right"))) == pytest.approx(mu / 20.0, rel=0.02)
    assert np.all(out["adhesion_max_right"] == 0.05)


@pytest.mark.ros
def test_registered_in_the_run_they_drive_the_in_process_graph(
    walkthrough: types.ModuleType, tmp_path: Path, ros_domain
) -> None:
    """The in-process lockstep graph (real rclpy/DDS, nodes in this process) builds the
    controller node and the plant from the same registries: 0.5 s of the law scenario record
    exactly the core loop's command and creepage (no tolerance)."""
    from readhesion_analysis.reader import read_bag
    from readhesion_bringup.harness import InProcessGraph

    s = replace(_scenario(tmp_path, 1), duration_s=0.5, driver_profile="constant")

    def plan(record: bool):  # the full demand from 0.1 s (t0 1.5 s by default)
        p = build_plan(s, record=record)
        p.node("driver").parameters["demand.t0"] = 0.1
        return p

    bag = tmp_path / "bag"
    with InProcessGraph(plan(True), bag_dir=bag, domain_id=ros_domain.domain_id) as g:
        result = g.run()
    assert result.error == "" and result.steps == 500
    run = read_bag(bag)
    loop = run_core_loop(plan(False))
    command = run.topics["/controller/torque_command"]
    state = run.topics["/plant/wheelset_state"]
    assert set(command["controller"]) == {"fraction_limiter"}
    assert set(state["contact_right"]) == {"saturated_linear"}
    assert np.array_equal(np.asarray(command["command"]), loop["command"])
    assert np.array_equal(np.asarray(state["creepage_right"]), loop["creepage_right"])
    assert loop["command"].max() == pytest.approx(450.0)
