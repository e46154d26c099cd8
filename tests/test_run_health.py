"""`check` on runs that are cut short or dominated by fail-safe (run_health.py): a real
lockstep run through the ROS graph, recorded, read back by rosbags."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from readhesion_analysis.run_health import RunHealth, planned_steps
from readhesion_bringup.scenario import ContactChange, FaultSpec, load_scenario


def test_planned_steps_come_from_the_plant_duration() -> None:
    params = {"plant": {"kind": "plant", "parameters": {"duration_s": 8.0}}}
    assert planned_steps({"node_parameters": json.dumps(params)}) == 8000
    assert planned_steps({}) is None
    assert RunHealth(8000, 7420, 0.0).complete is False
    assert RunHealth(None, 10, None).complete is True
    assert RunHealth(8000, 8000, 0.6).problems()[0].startswith("fail-safe for 60 %")


@pytest.mark.ros
def test_check_fails_a_run_dominated_by_failsafe(tmp_path, ros_domain) -> None:
    """Constant demand from t0 = 1.5 s on, a speed dropout from 2.0 s to the end of a 3 s run:
    the fail-safe holds from 2.0 s + the 0.05 s timeout (first step 2.049 s) to 2.999 s, 951
    of the 1500 demanded steps (63 %), above the 50 % limit: check exits 1."""
    from readhesion_bringup.cli import main as cli_main
    from readhesion_bringup.runner import run_scenario
    from traction_plant.demand import DriverDemandProfile

    s = replace(
        load_scenario("S2"),
        duration_s=3.0,
        driver_profile="constant",
        contact_left=(ContactChange(0.0, "group1_good"),),
        contact_right=(ContactChange(0.0, "group1_good"),),
        faults=FaultSpec(speed_dropout_at_s=2.0, speed_dropout_for_s=1.0),
    )
    summary = run_scenario(s, tmp_path, domain_id=ros_domain.domain_id)
    assert summary["exit_code"] == 0, summary["error"]
    assert cli_main(["check", str(tmp_path / "bag")]) == 1
    run = json.loads((tmp_path / "bag" / "kpis.json").read_text())["run"]
    assert run["complete"] is True and run["failsafe_dominated"] is True
    demanded = round((3.0 - DriverDemandProfile().t0) * 1e3)
    assert run["failsafe_fraction"] == pytest.approx(951 / demanded, abs=0.002)
