"""`scripts/readhesion <verb>`: the project's command line.

Each verb lives in its own module exposing ``configure(parser)`` and ``run(args) -> int``; this
file only lists them, so `--help` stays fast and a broken verb cannot break the others.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

VERBS: dict[str, tuple[str, str]] = {
    "run": ("readhesion_bringup.verbs.run", "run a scenario through the ROS 2 graph, record it"),
    "check": ("readhesion_bringup.verbs.check", "KPIs and invariants of a recorded bag"),
    "recover": ("readhesion_bringup.verbs.recover", "rewrite a complete bag from a killed one"),
    "campaign": ("readhesion_bringup.verbs.campaign", "run a scenario x controller matrix, report"),
    "sweep": ("readhesion_bringup.verbs.sweep", "run a sweep spec on Dask: table and report"),
    "replay": (
        "readhesion_bringup.verbs.replay",
        "publish a bag back in sim time; --rerun compares",
    ),
    "analyze": ("readhesion_bringup.verbs.analyze", "eigenvalues, modes, eigenvalue migration"),
    "bench": ("readhesion_bringup.verbs.bench", "measure plant, ring and graph speed as ratios"),
    "scenarios": ("readhesion_bringup.verbs.scenarios", "list or validate scenario files"),
    "detection_map": ("readhesion_bringup.verbs.detection_map", "detection vs speed, encoder"),
    "demo": ("readhesion_bringup.verbs.demo", "the thesis's headline case vs no control, KPIs"),
    "ring": ("readhesion_bringup.verbs.ring", "the bare message ring (middleware floor)"),
    "info": ("readhesion_bringup.verbs.info", "what is installed: rclpy, executor, packages"),
}


def available_verbs() -> dict[str, tuple[str, str]]:
    """The verbs whose module is present in this checkout."""
    found = {}
    for name, (module, text) in VERBS.items():
        if importlib.util.find_spec(module) is not None:
            found[name] = (module, text)
    return found


def main(argv: list[str] | None = None) -> int:
    """Parse the verb, import its module, run it; exit status is the verb's."""
    verbs = available_verbs()
    parser = argparse.ArgumentParser(
        prog="readhesion",
        description="readhesion-hil: wheel-slip detection and re-adhesion control test bench.",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    modules = {}
    for name, (module_name, text) in verbs.items():
        module = importlib.import_module(module_name)
        modules[name] = module
        module.configure(sub.add_parser(name, help=text, description=text))
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return 2
    try:
        return int(modules[args.verb].run(args) or 0)
    except KeyboardInterrupt:
        print(f"readhesion {args.verb}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError) as exc:
        print(f"readhesion {args.verb}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
