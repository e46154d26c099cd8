"""`readhesion recover BAG`: rewrite a complete bag from what a killed recorder left.

A bag whose recorder died (kill -9, power cut) has an MCAP file with no summary or footer and
no metadata.yaml. Every chunk written before the crash is complete and checksummed; this verb
reads them in file order, stops at the first cut-off record, and writes a complete MCAP and
metadata.yaml in place (the damaged file is kept as NAME.mcap.truncated) or in --output.
Exit status 0 when something was salvaged (or the bag was complete), 2 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of the verb."""
    parser.add_argument("bag", help="bag folder left by the recorder, or a bare .mcap file")
    parser.add_argument("--output", metavar="DIR", help="write the repaired bag here instead")
    parser.add_argument("--json", metavar="PATH", help="also write the report as JSON")


def run(args: argparse.Namespace) -> int:
    """Recover, print messages salvaged per topic."""
    from readhesion_recording.bag import BagError
    from readhesion_recording.recovery import recover_bag

    try:
        report = recover_bag(args.bag, args.output)
    except BagError as exc:
        print(f"readhesion recover: {exc}", file=sys.stderr)
        return 2
    if report.already_complete:
        print(f"{report.bag}: already complete, nothing to recover")
    else:
        where = report.output
        print(
            f"{report.bag}: salvaged {sum(report.counts.values())} messages from "
            f"{report.chunks} complete chunks ({report.bad_chunks} damaged chunks skipped; "
            f"file {report.reason or 'complete'}) -> {where}"
        )
    for topic, count in sorted(report.counts.items()):
        print(f"  {topic:<32} {count:>9}")
    if args.json:
        data = asdict(report)
        data = {k: (str(v) if isinstance(v, Path) else v) for k, v in data.items()}
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
    if not report.already_complete and sum(report.counts.values()) == 0:
        print(f"readhesion recover: {report.bag}: nothing readable to salvage", file=sys.stderr)
        return 2
    return 0
