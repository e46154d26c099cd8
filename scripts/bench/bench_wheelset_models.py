"""Benchmark and physics check of the wheelset models through the full TractionPlant.

Runs the thesis's "sudden change" scenario (60 Hz wheelset, 10 km/h start, torque demand of
section 4.1.2, slip curve group 1 switching from good to poor at t_drop on both wheels) with

* the lumped model (eqs 3.93-3.98, 60 Hz and the distributed model's 58.6 Hz),
* the distributed modal model with 1, 3 and 9 torsional modes (section 3.2),
* the comprehensive lateral/yaw model on the lumped torsional model, with a seeded ORE B176
  low-irregularity track input (section 6.3),

and prints, for each, the best wall time per simulated second over a few runs and the
slowdown relative to the lumped model (timed first and last; the faster of the two is the
reference, as other processes on the machine slow the first runs),
plus the physics numbers quoted in docs/wheelset_models.md: wheel-speed
agreement with the lumped model before the drop, the dominant frequency of the shaft torque
after it, and (comprehensive) the dominant frequency of the longitudinal creepage and yaw.

Usage (from the repository root):
    .venv/bin/python scripts/bench/bench_wheelset_models.py [--t-end 5.0] [--t-drop 4.0]
        [--repeats 2] [--skip-physics]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "ros2_ws" / "src" / "traction_plant"))

from traction_plant.comprehensive import (  # noqa: E402
    ComprehensiveWheelset,
    yaw_natural_frequency,
)
from traction_plant.contact import ParametricCurve  # noqa: E402
from traction_plant.demand import DriverDemandProfile  # noqa: E402
from traction_plant.distributed import DistributedWheelset  # noqa: E402
from traction_plant.params import PlantConfig  # noqa: E402
from traction_plant.plant import TractionPlant  # noqa: E402
from traction_plant.spectrum import dominant_frequency  # noqa: E402
from traction_plant.track import TrackIrregularity, sampled_track  # noqa: E402
from traction_plant.wheelset import LumpedWheelset, WheelsetModel  # noqa: E402

FIELDS = (
    "t",
    "omega_left",
    "omega_right",
    "shaft_torque",
    "creepage_left",
    "creepage_right",
    "yaw_angle",
    "lateral_displacement",
    "track_irregularity",
    "vehicle_speed",
)


def _config(model: WheelsetModel, t_drop: float, with_track: bool) -> PlantConfig:
    good = ParametricCurve.group(1, "good")
    poor = ParametricCurve.group(1, "poor")
    schedule = ((0.0, good), (t_drop, poor))
    track = sampled_track(TrackIrregularity(seed=1), distance=500.0) if with_track else None
    return PlantConfig(wheelset=model, contact_left=schedule, contact_right=schedule, track=track)


def _run(config: PlantConfig, t_end: float) -> tuple[dict[str, np.ndarray], float]:
    plant = TractionPlant(config)
    demand = DriverDemandProfile()
    plant.step(0.0)
    rows = []
    steps = round(t_end / config.control_period)
    start = time.perf_counter()
    sample = plant.sample()
    for _ in range(steps):
        sample = plant.step(demand.torque(sample.t, sample.vehicle_speed))
        rows.append([getattr(sample, f) for f in FIELDS])
    wall = time.perf_counter() - start
    data = np.asarray(rows)
    return {f: data[:, i] for i, f in enumerate(FIELDS)}, wall


def main() -> None:
    """Run the benchmark and print a table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--t-end", type=float, default=5.0, help="simulated time of the scenario, s")
    ap.add_argument("--t-drop", type=float, default=4.0, help="time of the sudden change, s")
    ap.add_argument("--repeats", type=int, default=2, help="timed runs per model (best kept)")
    ap.add_argument("--skip-physics", action="store_true", help="timing only")
    args = ap.parse_args()

    dist9 = DistributedWheelset(n_torsional_modes=9)
    f_dist = dist9.natural_frequency_hz
    models: list[tuple[str, WheelsetModel, bool]] = [
        ("lumped 60 Hz", LumpedWheelset.from_frequency(60.0), False),
        (f"lumped {f_dist:.2f} Hz", LumpedWheelset.from_frequency(f_dist), False),
        ("distributed 1 mode", DistributedWheelset(n_torsional_modes=1), False),
        ("distributed 3 modes", DistributedWheelset(n_torsional_modes=3), False),
        ("distributed 9 modes", dist9, False),
        ("comprehensive (lumped 60 Hz) + track", ComprehensiveWheelset(), True),
        (
            "comprehensive (distributed 1 mode) + track",
            ComprehensiveWheelset(DistributedWheelset(n_torsional_modes=1)),
            True,
        ),
        ("lumped 60 Hz (again)", LumpedWheelset.from_frequency(60.0), False),
    ]

    print(
        f"scenario: sudden change at {args.t_drop} s, {args.t_end} s simulated, "
        f"best of {args.repeats} timed runs after a compile warm-up"
    )
    results = {}
    timing = {}
    for name, model, with_track in models:
        config = _config(model, args.t_drop, with_track)
        _run(config, 0.01)
        walls = []
        for _ in range(args.repeats):
            data, wall = _run(config, args.t_end)
            walls.append(wall)
        results[name] = data
        timing[name] = min(walls) / args.t_end
    base = min(timing["lumped 60 Hz"], timing["lumped 60 Hz (again)"])
    for name, per_s in timing.items():
        print(f"  {name:45s} {per_s:8.3f} s wall / s simulated   x{per_s / base:6.2f}")
    if args.skip_physics:
        return
    print()
    f_yaw_model = yaw_natural_frequency(ComprehensiveWheelset().lateral)
    t = results["lumped 60 Hz"]["t"]
    before = (t > 1.0) & (t < args.t_drop)
    after = (t > args.t_drop) & (t < args.t_drop + 1.0)
    ref = results[f"lumped {f_dist:.2f} Hz"]
    for name, data in results.items():
        line = f"  {name:45s}"
        if name.startswith("distributed"):
            rel = max(
                float(np.max(np.abs(data[w][before] - ref[w][before]) / ref[w][before]))
                for w in ("omega_left", "omega_right")
            )
            line += f" max |d omega|/omega before drop vs lumped {f_dist:.2f} Hz: {rel:.2e};"
        f_ts = dominant_frequency(t[after], data["shaft_torque"][after], 20.0, 200.0)
        peak = float(np.max(data["creepage_left"][after]))
        line += f" shaft torque after drop at {f_ts:.2f} Hz; peak creepage {peak:.2f}"
        if name.startswith("comprehensive"):
            f_lam = dominant_frequency(t[after], data["creepage_left"][after], 2.0, 30.0)
            f_yaw = dominant_frequency(t[after], data["yaw_angle"][after], 2.0, 30.0)
            trend = np.polyval(np.polyfit(t[before], data["creepage_left"][before], 2), t[before])
            dist = float(np.std(data["creepage_left"][before] - trend))
            line += (
                f"; creepage after drop at {f_lam:.2f} Hz, yaw at {f_yaw:.2f} Hz "
                f"(sqrt(k_w/I_ws)/2pi = {f_yaw_model:.2f} Hz)"
                f"; creepage disturbance before drop {dist:.1e} rms"
            )
        print(line)


if __name__ == "__main__":
    main()
