"""TractionPlant API: validation, determinism, finiteness, contact schedule, demand profile,
and convergence of the inner integration."""

from __future__ import annotations

import math
from dataclasses import asdict, replace

import numpy as np
import pytest

from traction_plant import (
    DriveParams,
    DriverDemandProfile,
    InverterParams,
    LumpedWheelset,
    MotorParams,
    ParametricCurve,
    PlantConfig,
    PlantSample,
    PolachLaw,
    SolverParams,
    TractionPlant,
    VehicleParams,
)
from traction_plant.scenarios import run_open_loop, sudden_drop_config


def test_step_advances_exactly_one_period() -> None:
    """plant.time is k * 1 ms exactly (no accumulated rounding) and sample() is the last
    returned state."""
    plant = TractionPlant(PlantConfig())
    for _ in range(1234):
        s = plant.step(0.0)
    assert plant.time == s.t == 1.234
    assert plant.sample() is s
    assert isinstance(s, PlantSample)
    assert s.contact_left == "group1_good" and s.wheelset_model == "lumped"
    assert s.inverter_model == "switched"


def test_deterministic() -> None:
    """Same config and commands give bit-identical samples (no hidden state or randomness)."""

    def run() -> list[dict[str, object]]:
        plant = TractionPlant(sudden_drop_config(60.0, drop_time=0.3))
        return [asdict(plant.step(800.0 if k > 100 else 0.0)) for k in range(600)]

    assert run() == run()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_refused(bad: float) -> None:
    """A NaN/inf torque command raises ValueError naming torque_command; state untouched."""
    plant = TractionPlant(PlantConfig())
    with pytest.raises(ValueError, match="torque_command") as err:
        plant.step(bad)
    assert "\n" not in str(err.value)
    assert plant.time == 0.0


@pytest.mark.parametrize(
    ("factory", "needle"),
    [
        (lambda: LumpedWheelset(inertia_left=-62.8), "wheelset.inertia_left"),
        (lambda: LumpedWheelset(stiffness=0.0), "wheelset.stiffness"),
        (lambda: ParametricCurve.group(7, "good"), "contact curve group"),
        (lambda: MotorParams(r1=-0.1), "motor.r1"),
        (lambda: DriveParams(rotor_angle_source="hall"), "drive.rotor_angle_source"),  # type: ignore[arg-type]
        (lambda: InverterParams(model="ideal"), "inverter.model"),  # type: ignore[arg-type]
        (
            lambda: (
                InverterParams(carrier_frequency=1300.0)
                and PlantConfig(inverter=InverterParams(carrier_frequency=1300.0))
            ),
            "carrier_frequency",
        ),
        (lambda: VehicleParams(vehicle_mass=-1.0), "vehicle.vehicle_mass"),
        (lambda: SolverParams(max_step=0.0), "solver.max_step"),
        (lambda: PlantConfig(gear_ratio=0.0), "config.gear_ratio"),
        (lambda: PlantConfig(contact_left=((1.0, ParametricCurve()),)), "config.contact_left"),
        (lambda: PlantConfig(initial_vehicle_speed=math.nan), "initial_vehicle_speed"),
        (lambda: DriverDemandProfile(torque_max=-5.0), "demand.torque_max"),
    ],
)
def test_bad_parameters_refused(factory: object, needle: str) -> None:
    """Each bad parameter raises a one-line ValueError naming it."""
    with pytest.raises(ValueError, match=needle) as err:
        factory()  # type: ignore[operator]
    assert "\n" not in str(err.value)


def test_outputs_finite_under_abuse() -> None:
    """Extreme but finite commands (clamped by the drive) at standstill, a Polach law and a
    crash stop from +torque to -torque never produce NaN or inf."""
    cfg = PlantConfig(
        initial_vehicle_speed=0.0,
        contact_left=PolachLaw.wet(),
        contact_right=PolachLaw.dry(),
        inverter=InverterParams(model="averaged"),
    )
    plant = TractionPlant(cfg)
    for k in range(3000):
        s = plant.step(1e9 if k < 2000 else -1e9)
        vals = [v for v in asdict(s).values() if isinstance(v, float)]
        assert all(math.isfinite(v) for v in vals)
    assert s.torque_reference == -DriveParams().torque_limit


def test_contact_schedule_switches_at_boundary() -> None:
    """A scheduled switch takes effect at the first step boundary at or after t_start, and the
    reported adhesion follows the active law (group1_good peak 0.4 -> group1_poor peak 0.04)."""
    cfg = sudden_drop_config(60.0, drop_time=0.05)
    plant = TractionPlant(cfg)
    names = []
    for _ in range(60):
        s = plant.step(0.0)
        names.append((round(s.t * 1000), s.contact_left, s.adhesion_max_left))
    assert names[48][1] == "group1_good" and names[48][2] == pytest.approx(0.4)
    assert names[50][1] == "group1_poor" and names[50][2] == pytest.approx(0.04)
    assert names[49][1] == "group1_good"
    plant.set_contact("right", ParametricCurve.group(2, "poor"))
    assert plant.step(0.0).contact_right == "group2_poor"
    with pytest.raises(ValueError, match="wheel"):
        plant.set_contact("middle", ParametricCurve())


def test_demand_profile_regions() -> None:
    """Section 4.1.2: zero before t0 = 1.5 s, linear (jerk-limited) ramp over 2 s, 1500 N m,
    constant power T v = 1500 v_b above the base speed, zero at the top speed."""
    d = DriverDemandProfile()
    assert d.torque(1.4, 3.0) == 0.0
    assert d.torque(2.5, 3.0) == pytest.approx(750.0)
    assert d.torque(3.6, 3.0) == 1500.0
    assert d.torque(10.0, 2 * d.base_speed) == pytest.approx(750.0)
    assert d.torque(10.0, d.max_speed) == 0.0
    assert DriverDemandProfile(mode="constant").torque(1.6, 30.0) == 1500.0


def test_inner_step_convergence() -> None:
    """Halving the RK4 step (100 -> 50 -> 25 us) changes the 60 Hz sudden-drop run by less
    than 1e-3 relative in speeds and creepage at 4.5 s, and the differences shrink with the
    step (the method converges; the switching instants are exact, so there is no
    first-order switching error)."""
    res = {}
    for h in (100e-6, 50e-6, 25e-6):
        cfg = replace(sudden_drop_config(60.0, drop_time=0.6), solver=SolverParams(max_step=h))
        d = DriverDemandProfile(t0=0.3, ramp_time=0.2)
        r = run_open_loop(cfg, 0.9, d)
        res[h] = np.array([r["omega_right"][-1], r["vehicle_speed"][-1], r["creepage_left"][-1]])
    e1 = np.max(np.abs(res[100e-6] - res[25e-6]) / np.abs(res[25e-6]))
    e2 = np.max(np.abs(res[50e-6] - res[25e-6]) / np.abs(res[25e-6]))
    assert e2 < 1e-3
    assert e2 < e1


def test_contact_ramp_blends_the_peak_linearly() -> None:
    """A ramp_s entry blends the previous parametric law into the next: the published peak
    mu falls linearly from 0.4 to 0.04 over the ramp (held over each 1 ms step, so at t the
    weight is (t - dt - t0) / ramp), lambda* from 0.02 to 0.01, then the target law holds."""
    from traction_plant.contact import blend_laws, law_by_name

    good, poor = law_by_name("group1_good"), law_by_name("group1_poor")
    cfg = PlantConfig(contact_left=((0.0, good), (0.1, poor, 0.2)), contact_right=good)
    plant = TractionPlant(cfg)
    peaks = {}
    for _ in range(400):
        s = plant.step(0.0)
        peaks[round(s.t * 1000)] = (s.adhesion_max_left, s.creepage_at_peak_left, s.contact_left)
    assert peaks[100][0] == pytest.approx(0.4) and peaks[100][2] == good.name
    for ms in (150, 200, 250):
        w = (ms - 1 - 100) / 200
        assert peaks[ms][0] == pytest.approx(0.4 + w * (0.04 - 0.4), rel=1e-9)
        assert peaks[ms][1] == pytest.approx(0.02 + w * (0.01 - 0.02), rel=1e-9)
    assert peaks[200][2] == f"{good.name}>{poor.name}"
    assert peaks[350][0] == pytest.approx(0.04) and peaks[350][2] == poor.name
    with pytest.raises(ValueError, match="parametric"):
        blend_laws(good, PolachLaw.wet(), 0.5)
    with pytest.raises(ValueError, match="ramp"):
        PlantConfig(contact_left=((0.0, good), (0.1, poor, 0.5), (0.3, good)))
