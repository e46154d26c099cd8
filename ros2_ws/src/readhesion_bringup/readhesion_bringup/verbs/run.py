"""`readhesion run SCENARIO --out DIR`: one scenario through the ROS 2 graph, recorded."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from readhesion_bringup.graph import PLACEMENTS
from readhesion_common.topics import TORQUE_COMMAND
from readhesion_recording.live import DEFAULT_PORT


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("scenario", help="built-in name (S1..S14, see `scenarios`) or a YAML file")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--controller", help="override the controller (a registered name)")
    parser.add_argument(
        "--placement",
        choices=PLACEMENTS,
        default=None,
        help="in-process (default): every node here; rig-dut: rig (plant, encoders, driver, "
        "recorder) here, device under test (estimator, detector, controller) in one child "
        "process; processes: every node in its own process (ros2 run); rig: only the rig, "
        "waiting for a device under test someone else starts",
    )
    parser.add_argument("--processes", action="store_true", help="alias of --placement processes")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    parser.add_argument(
        "--rt-priority",
        type=int,
        metavar="N",
        help="SCHED_FIFO priority N (1-99) and mlockall for this process and the node "
        "processes it starts, and the 0 us CPU latency request (/dev/cpu_dma_latency) while "
        "the run lasts; refused (exit 2) where FIFO or mlockall is not permitted",
    )
    parser.add_argument("--cpus", help="CPU affinity of the run, e.g. 1 or 0-1")
    parser.add_argument(
        "--wait",
        type=float,
        default=120.0,
        help="--placement rig: seconds to wait for the device under test (default 120)",
    )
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
    parser.add_argument(
        "--domain",
        type=int,
        help="ROS domain id of the run (default: ROS_DOMAIN_ID if set, else a free one; "
        "--placement rig: else 0)",
    )


def realtime_settings(args: argparse.Namespace) -> dict[str, object]:
    """Apply --rt-priority / --cpus to this process (children inherit); what is in force."""
    from readhesion_common.rt_sched import apply_realtime, current_settings, parse_cpus

    priority, cpus_text = getattr(args, "rt_priority", None), getattr(args, "cpus", None)
    if priority is None and cpus_text is None:
        return {**current_settings(), "mlockall": False, "cpu_dma_latency_us": None}
    cpus = parse_cpus(cpus_text) if cpus_text is not None else None
    return apply_realtime(priority, cpus)


def run(args: argparse.Namespace) -> int:
    """Run, then check the bag and plot it."""
    from readhesion_bringup.interrupts import stop_on_signals
    from readhesion_bringup.runner import run_scenario
    from readhesion_bringup.scenario import load_scenario
    from readhesion_common.domains import domain_from_environment

    if args.out.exists() and not args.out.is_dir():
        raise FileExistsError(f"--out {args.out}: is a file, must be a directory")
    scenario = load_scenario(args.scenario)
    if args.controller:
        scenario = scenario.with_controller(args.controller)
    if args.duration is not None:
        if not 0 < args.duration <= 600:
            raise ValueError(f"--duration {args.duration}: must be in (0, 600] s")
        scenario = replace(scenario, duration_s=args.duration)
    if args.processes and args.placement not in (None, "processes"):
        raise ValueError(f"--processes contradicts --placement {args.placement}")
    placement = "processes" if args.processes else args.placement or "in-process"
    if not 0 < args.wait <= 3600:
        raise ValueError(f"--wait {args.wait}: must be in (0, 3600] s")
    from readhesion_bringup.plan import sensor_support

    refusal, note = sensor_support(scenario)
    if refusal:
        raise ValueError(f"scenario {scenario.name}: {refusal}")
    if note:
        print(f"readhesion run: note: {note}", file=sys.stderr)
    domain = domain_from_environment(args.domain)
    settings = realtime_settings(args)

    def waiting(domain_id: int) -> None:
        print(
            f"rig waiting up to {args.wait:g} s for a device under test on ROS domain "
            f"{domain_id}: it must publish {TORQUE_COMMAND.name} (see README, 'Testing your "
            "own controller')",
            flush=True,
        )

    if args.foxglove is not None and not 1 <= args.foxglove <= 65535:
        raise ValueError(f"--foxglove {args.foxglove}: must be a port in [1, 65535]")
    if args.foxglove_rate is not None and not 0 < args.foxglove_rate <= 1000:
        raise ValueError(f"--foxglove-rate {args.foxglove_rate}: must be in (0, 1000] Hz")
    if args.foxglove is not None:
        print(f"live view: open ws://localhost:{args.foxglove} in Foxglove", flush=True)
    with stop_on_signals():
        summary = run_scenario(
            scenario,
            args.out,
            placement=placement,
            mode=args.mode,
            live_port=args.foxglove,
            live_rate_hz=args.foxglove_rate,
            domain_id=domain,
            wait_s=args.wait,
            on_waiting=waiting,
            realtime_settings=settings,
        )
    where = (
        "--domain"
        if args.domain is not None
        else "ROS_DOMAIN_ID"
        if domain is not None
        else "default"
        if placement == "rig"
        else "leased"
    )
    shared = ", shared with another local run" if summary["domain_shared"] else ""
    print(
        f"{scenario.name} / {scenario.controller} ({placement}, {args.mode}, ROS domain "
        f"{summary['domain_id']} ({where}{shared})): "
        f"{summary['steps']} steps in {summary['wall_s']:.2f} s wall, "
        f"real-time factor {summary['real_time_factor']:.2f}"
    )
    if summary["interrupted"]:
        print(
            f"readhesion run: interrupted by {summary['interrupted']} after {summary['steps']} "
            f"of {summary['planned_steps']} steps; bag and summary.json in {args.out}",
            file=sys.stderr,
        )
        return int(summary["exit_code"])
    if args.mode == "realtime" and summary["release_lateness_p99_s"] is not None:

        def ms(key: str) -> str:
            value = summary[key]
            return "-" if value is None else f"{1e3 * value:.2f}"

        print(
            f"loop latency p50 {ms('latency_p50_s')} ms, p99 {ms('latency_p99_s')} ms, "
            f"max {ms('latency_max_s')} ms; stale-command steps "
            f"{summary['stale_steps']}/{summary['steps']}, late (age > 1) "
            f"{summary['late_steps']}, slipped {summary['slipped_steps']}; release lateness "
            f"p99 {ms('release_lateness_p99_s')} ms"
        )
    if summary["error"]:
        print(f"readhesion run: {summary['error']}", file=sys.stderr)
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
