"""`scripts/readhesion <verb>`: the project's command line.

Each verb lives in its own module exposing ``configure(parser)`` and ``run(args) -> int``; this
file only lists them, so `--help` stays fast and a broken verb cannot break the others.
"""

from __future__ import annotations

import argparse
import errno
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


EXIT_CODES = {
    0: "success",
    1: "check: an invariant failed; replay --rerun: outputs differ",
    2: "bad input: a scenario, option, file or bag that cannot be used (one line says which)",
    3: "the run failed: a node stopped answering (lockstep command timeout)",
    4: "the graph failed: a node died or the run did not finish in time",
    5: "input/output error: disk full, read-only or not permitted",
    6: "out of memory",
    7: "check: the run is incomplete (interrupted or cut short)",
    130: "interrupted (SIGINT, Ctrl-C)",
    143: "terminated (SIGTERM)",
}
"""Every verb's exit codes (README, Command line)."""

_BAD_INPUT_OS = (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError)


def error_line(exc: BaseException) -> tuple[int, str]:
    """(exit code, one line) for an error that ends a verb; never a repr of a large value."""
    if type(exc).__module__.startswith("mcap"):
        return 2, f"damaged or not an MCAP file ({str(exc)[:300]})"
    if isinstance(exc, MemoryError):
        return 6, f"out of memory{': ' + str(exc)[:200] if str(exc) else ''}"
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        code = 2 if isinstance(exc, _BAD_INPUT_OS) else 5
        hint = {
            errno.ENOSPC: " (free some space or choose another --out)",
            errno.EROFS: " (choose a writable --out)",
        }.get(exc.errno or 0, "")
        return code, f"{where}{exc.strerror}{hint}"
    if isinstance(exc, (*_BAD_INPUT_OS, ValueError, ArithmeticError, EOFError)):
        return 2, str(exc)[:500] or type(exc).__name__
    if isinstance(exc, OSError):
        return 5, str(exc)[:500] or type(exc).__name__
    return 2, f"{type(exc).__name__}: {str(exc)[:500]}"


def _mcap_errors() -> tuple[type[BaseException], ...]:
    try:
        from mcap.exceptions import McapError
    except ImportError:
        return ()
    return (McapError,)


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
    handled: tuple[type[BaseException], ...] = (
        ValueError,
        OSError,
        MemoryError,
        ArithmeticError,
        EOFError,
        *_mcap_errors(),
    )
    try:
        return int(modules[args.verb].run(args) or 0)
    except KeyboardInterrupt:
        print(f"readhesion {args.verb}: interrupted", file=sys.stderr)
        return 130
    except handled as exc:
        code, line = error_line(exc)
        print(f"readhesion {args.verb}: {line}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
