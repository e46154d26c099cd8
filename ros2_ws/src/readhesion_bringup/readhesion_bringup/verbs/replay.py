"""`readhesion replay BAG`: publish a recorded run back in simulated time, with /clock, so
estimator, detector and controller nodes can run open-loop against a recorded plant;
`--rerun --out DIR` replays into fresh controller-side nodes and compares their outputs."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("bag", type=Path, help="bag folder (or .mcap) to replay")
    parser.add_argument("--topics", nargs="+", help="replay only these topics (default: all)")
    parser.add_argument("--rate", choices=("realtime", "max"), default="max")
    parser.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO")
    parser.add_argument(
        "--wait-for", metavar="TOPIC", help="lockstep: publish step k+1 after TOPIC stamped k"
    )
    parser.add_argument(
        "--rerun", action="store_true", help="re-run the controller nodes and compare outputs"
    )
    parser.add_argument("--out", type=Path, help="--rerun: where the fresh outputs are recorded")
    parser.add_argument(
        "--skip-damaged",
        action="store_true",
        help="replay the readable rest of a bag with damaged chunks (default: refuse it)",
    )
    parser.add_argument(
        "--domain",
        type=int,
        help="ROS domain id (default: ROS_DOMAIN_ID if set, else a free one of its own)",
    )


def run(args: argparse.Namespace) -> int:
    """Replay (or re-run and compare)."""
    from readhesion_common.domains import acquire_domain, domain_from_environment

    if not args.bag.exists():
        raise FileNotFoundError(f"{args.bag}: no such bag")
    lease = acquire_domain(f"replay:{args.bag}", domain_from_environment(args.domain))
    try:
        if args.rerun:
            from readhesion_bringup.rerun import rerun_bag

            if args.out is None:
                raise ValueError("--rerun needs --out DIR for the fresh outputs")
            report = rerun_bag(args.bag, args.out, domain_id=lease.domain_id)
            for topic, n in report.compared.items():
                print(f"{topic:<30} compared {n:>6}  mismatches {report.mismatches[topic]}")
            print("rerun: IDENTICAL" if report.identical else "rerun: DIFFERENT")
            (args.out / "rerun.json").write_text(json.dumps(asdict(report), indent=2))
            return 0 if report.identical else 1
        return replay_only(args, lease.domain_id)
    finally:
        lease.release()


def replay_only(args: argparse.Namespace, domain_id: int) -> int:
    """Publish the bag into whatever listens on this machine's domain."""
    import rclpy

    from readhesion_common.executors import make_executor
    from readhesion_recording.replay import ReplayNode, load_steps, parse_remaps

    steps = load_steps(args.bag, args.topics, skip_damaged=args.skip_damaged)
    for warning in steps.warnings:
        print(f"readhesion replay: warning: {warning}", file=sys.stderr)
    print(
        f"replaying {len(steps.steps)} steps of {len(steps.types)} topics on ROS domain {domain_id}"
    )
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = ReplayNode(
            steps, args.rate, parse_remaps(args.remap), args.wait_for, context=context
        )
        executor = make_executor(context)
        executor.add_node(node)
        node.start()
        while not node.done.done():
            executor.spin_until_future_complete(node.done, timeout_sec=0.5)
        print(f"published {node.published} messages")
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return 0
