"""`readhesion run SCENARIO --out DIR`: one scenario through the ROS 2 graph, recorded."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from readhesion_recording.live import DEFAULT_PORT


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("scenario", help="built-in name (S1..S14, see `scenarios`) or a YAML file")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--controller", help="override the controller (a registered name)")
    parser.add_argument(
        "--processes", action="store_true", help="every node in its own process (ros2 run)"
    )
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument("--duration", type=float, help="override the duration [s]")
    parser.add_argument("--no-check", action="store_true", help="skip the KPI check of the bag")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument(
        "--foxglove",
        nargs="?",
        type=int,
        const=DEFAULT_PORT,
        metavar="PORT",
        help=f"serve the running graph to the Foxglove app on ws://localhost:PORT "
        f"(default {DEFAULT_PORT})",
    )
    parser.add_argument(
        "--foxglove-rate",
        type=float,
        metavar="HZ",
        help="live view: rate of the 1 kHz topics (default 250; 1000 sends every step)",
    )


def run(args: argparse.Namespace) -> int:
    """Run, then check the bag and plot it."""
    from readhesion_bringup.runner import run_scenario
    from readhesion_bringup.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.controller:
        scenario = scenario.with_controller(args.controller)
    if args.duration is not None:
        if not 0 < args.duration <= 600:
            raise ValueError(f"--duration {args.duration}: must be in (0, 600] s")
        scenario = replace(scenario, duration_s=args.duration)
    placement = "processes" if args.processes else "in-process"
    if args.foxglove is not None and not 1 <= args.foxglove <= 65535:
        raise ValueError(f"--foxglove {args.foxglove}: must be a port in [1, 65535]")
    if args.foxglove_rate is not None and not 0 < args.foxglove_rate <= 1000:
        raise ValueError(f"--foxglove-rate {args.foxglove_rate}: must be in (0, 1000] Hz")
    if args.foxglove is not None:
        print(f"live view: open ws://localhost:{args.foxglove} in Foxglove", flush=True)
    summary = run_scenario(
        scenario,
        args.out,
        placement=placement,
        mode=args.mode,
        live_port=args.foxglove,
        live_rate_hz=args.foxglove_rate,
    )
    print(
        f"{scenario.name} / {scenario.controller} ({placement}, {args.mode}): "
        f"{summary['steps']} steps in {summary['wall_s']:.2f} s wall, "
        f"real-time factor {summary['real_time_factor']:.2f}"
    )
    if args.mode == "realtime" and summary["latency_p50_s"] is not None:
        print(
            f"loop latency p50 {1e3 * summary['latency_p50_s']:.2f} ms, "
            f"p99 {1e3 * summary['latency_p99_s']:.2f} ms, "
            f"max {1e3 * summary['latency_max_s']:.2f} ms; stale-command steps "
            f"{summary['stale_steps']}/{summary['steps']}; overruns {summary['overruns']}, "
            f"slipped {summary['slipped_steps']} steps"
        )
    if summary["error"]:
        print(f"readhesion run: {summary['error']}")
        return summary["exit_code"] or 1
    status = 0
    if not args.no_check:
        from readhesion_bringup.verbs import check

        status = check.run(
            argparse.Namespace(
                bag=args.out / "bag", json=args.out / "kpis.json", expected_topics=None
            )
        )
    if not args.no_plots:
        from readhesion_analysis.plots import plot_run

        for path in plot_run(args.out / "bag", args.out):
            print(f"plot: {path}")
    return status
