"""`readhesion sweep SPEC`: run a sweep spec on Dask, write the table and the report.

SPEC is a YAML file or a built-in spec's name (`--list` shows them). Without `--scheduler` an
embedded LocalCluster runs one single-threaded worker process per CPU (`--workers N`); with
`--scheduler tcp://HOST:8786` the rows go to an existing cluster whose workers have the
workspace installed (docs/sweeps.md). Writes OUT/sweep.parquet, OUT/sweep.csv, OUT/rows.jsonl,
OUT/report.md and OUT/plots/*.png; exit 0 when every row ran and passed its invariants.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("spec", nargs="?", help="sweep spec YAML file or built-in name")
    parser.add_argument("--out", type=Path, help="output directory (default runs/sweep/<name>)")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler")
    parser.add_argument("--workers", type=int, help="local worker processes (default: CPUs)")
    parser.add_argument("--resume", action="store_true", help="skip rows already in the table")
    parser.add_argument("--engine", choices=("core", "graph"), help="override the spec's engine")
    parser.add_argument("--limit", type=int, help="run only the first N rows")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--list", action="store_true", help="list the built-in specs")


def command_text(args: argparse.Namespace, out: Path) -> str:
    """The command line that reproduces this sweep."""
    parts = ["readhesion", "sweep", str(args.spec), "--out", str(out)]
    for flag in ("scheduler", "workers", "engine", "limit"):
        value = getattr(args, flag)
        if value is not None:
            parts += [f"--{flag}", str(value)]
    if args.resume:
        parts.append("--resume")
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    """Expand the spec, run it, write table and report."""
    from readhesion_bringup.sweep.report import make_plots, write_report
    from readhesion_bringup.sweep.runner import run_sweep
    from readhesion_bringup.sweep.spec import builtin_specs, expand, load_spec

    if args.list:
        for name, path in builtin_specs().items():
            spec = load_spec(str(path))
            print(f"{name:<16} {len(expand(spec)):>6} runs  {spec.description}")
        return 0
    if not args.spec:
        raise ValueError("SPEC: missing (a sweep spec YAML file or built-in name; see --list)")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise ValueError(f"--workers {args.workers}: must be in [1, 256]")
    if args.workers is not None and args.scheduler:
        raise ValueError("--workers: only for the local cluster (not with --scheduler)")
    if args.limit is not None and args.limit < 1:
        raise ValueError(f"--limit {args.limit}: must be >= 1")
    spec = load_spec(args.spec)
    if args.engine:
        spec.engine = args.engine
        if spec.keep == "bags" and spec.engine == "core":
            raise ValueError("--engine core: the spec keeps bags, which only the graph records")
    runs = expand(spec)
    if args.limit is not None:
        runs = runs[: args.limit]
    out: Path = args.out or Path("runs/sweep") / spec.name
    where = args.scheduler or f"a local cluster of {args.workers or 'one worker per CPU'}"
    print(f"sweep {spec.name}: {len(runs)} runs, engine {spec.engine}, on {where}, into {out}")
    result = run_sweep(
        runs,
        out,
        scheduler=args.scheduler,
        workers=args.workers,
        resume=args.resume,
        progress=not args.no_progress and sys.stderr.isatty(),
    )
    plots = make_plots(spec, result.rows, out)
    md = write_report(spec, result, out, command_text(args, out), plots)
    failed = len(result.failed)
    bad = sum(1 for r in result.rows if r.get("status") != "ok")
    print(
        f"sweep {spec.name}: {result.ran} run, {result.resumed} kept, {failed} failed, "
        f"{bad - failed} failed invariants, in {result.wall_s:.1f} s on {result.workers} "
        f"worker(s); load {result.load_before[0]:.2f} -> {result.load_after[0]:.2f}"
    )
    for path in (*result.paths, md, *plots):
        print(f"wrote {path}")
    for r in result.failed[:10]:
        print(f"failed: {r.get('run_id')}: {r.get('error')}", file=sys.stderr)
    return 0 if bad == 0 else 1
