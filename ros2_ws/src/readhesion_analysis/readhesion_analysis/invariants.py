"""Invariants of a recorded run, from the recording alone (KPIS.md, "invariants" and
"torque_cmd_violations"); no ROS here.

- every expected topic is present and has messages;
- each per-step (1 kHz) topic has exactly one message per 1 ms step over the common time span
  of the per-step topics: no gap, no duplicate stamp, no stamp off the step grid (stamps are
  compared as integer nanoseconds);
- no NaN or inf in any floating-point field (scalars and sequences) of any topic;
- torque_cmd_violations = 0: samples where the commanded torque exceeded the driver's demand or
  was not finite.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from readhesion_analysis.reader import RecordedRun
from readhesion_common.topics import ALL_TOPICS, REFERENCE_SPEED, STEP_NS, TORQUE_COMMAND

DEFAULT_EXPECTED_TOPICS: tuple[str, ...] = tuple(
    t.name for t in ALL_TOPICS if t.per_step and t.publisher != REFERENCE_SPEED.publisher
)
"""Per-step topics every closed-loop run has; the trailer encoder exists only for the
conventional baseline, so a run names its topics (custom_data "expected_topics", as the runner
writes it, or --expected-topics)."""
PER_STEP_TOPICS: frozenset[str] = frozenset(t.name for t in ALL_TOPICS if t.per_step)

TORQUE_RELATIVE_TOLERANCE = 1e-9
"""A command above the demand by less than 1e-9 x max(1 N m, |demand|) is rounding, as in
kpis.compute_kpis (far below any physical torque step)."""


@dataclass
class StepCheck:
    """One per-step topic over the common span."""

    messages: int  # messages inside the span
    expected: int  # steps in the span
    gaps: int  # grid steps with no message
    duplicates: int  # messages whose stamp repeats an earlier one
    off_grid: int  # stamps not on span_start + k x 1 ms
    out_of_order: int  # stamps lower than their predecessor

    @property
    def ok(self) -> bool:
        """One message per step, in order."""
        return not (self.gaps or self.duplicates or self.off_grid or self.out_of_order)


@dataclass
class InvariantReport:
    """What check_invariants found; ``passed`` is the KPIS.md ``invariants`` figure."""

    expected_topics: list[str]
    missing_topics: list[str] = field(default_factory=list)
    empty_topics: list[str] = field(default_factory=list)
    span_start_ns: int | None = None
    span_end_ns: int | None = None
    per_step: dict[str, StepCheck] = field(default_factory=dict)
    non_finite: dict[str, int] = field(default_factory=dict)  # "topic field" -> samples
    torque_cmd_violations: int | None = None  # None when the topic is absent
    problems: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """All invariants hold and no torque command violated the demand."""
        return not self.problems

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready mapping (stamps in ns and s)."""
        data = asdict(self)
        data["passed"] = self.passed
        for name, check in self.per_step.items():
            data["per_step"][name]["ok"] = check.ok
        for key in ("span_start", "span_end"):
            ns = data[f"{key}_ns"]
            data[f"{key}_s"] = None if ns is None else ns / 1e9
        return data


def _step_check(stamps: np.ndarray, start: int, end: int) -> StepCheck:
    inside = stamps[(stamps >= start) & (stamps <= end)]
    expected = (end - start) // STEP_NS + 1
    diffs = np.diff(inside)
    on_grid = (inside - start) % STEP_NS == 0
    unique_on_grid = np.unique(inside[on_grid])
    return StepCheck(
        messages=int(inside.size),
        expected=int(expected),
        gaps=int(expected - unique_on_grid.size),
        duplicates=int(inside.size - np.unique(inside).size),
        off_grid=int(np.count_nonzero(~on_grid)),
        out_of_order=int(np.count_nonzero(diffs < 0)),
    )


def torque_cmd_violations(command: np.ndarray, driver_demand: np.ndarray) -> int:
    """Samples with command > driver_demand (beyond TORQUE_RELATIVE_TOLERANCE) or non-finite
    command/demand (KPIS.md torque_cmd_violations)."""
    command = np.asarray(command, dtype=float)
    demand = np.asarray(driver_demand, dtype=float)
    finite = np.isfinite(command) & np.isfinite(demand)
    over = np.zeros_like(finite)
    tol = TORQUE_RELATIVE_TOLERANCE * np.maximum(1.0, np.abs(demand[finite]))
    over[finite] = command[finite] > demand[finite] + tol
    return int(np.count_nonzero(~finite | over))


def expected_topics_of(run: RecordedRun, explicit: Iterable[str] | None = None) -> list[str]:
    """``explicit``, else the bag's custom_data "expected_topics" (comma-separated), else
    DEFAULT_EXPECTED_TOPICS."""
    if explicit is not None:
        return list(explicit)
    listed = run.custom_data.get("expected_topics", "")
    return [t for t in listed.split(",") if t] or list(DEFAULT_EXPECTED_TOPICS)


def check_invariants(
    run: RecordedRun,
    expected_topics: Iterable[str] | None = None,
    per_step_topics: Iterable[str] | None = None,
) -> InvariantReport:
    """Check a recorded run (KPIS.md invariants); see the module docstring.

    ``expected_topics`` defaults to the bag's custom_data "expected_topics" (comma-separated)
    or else DEFAULT_EXPECTED_TOPICS; ``per_step_topics`` to the per-step topics of the graph.
    """
    expected = expected_topics_of(run, expected_topics)
    per_step_names = PER_STEP_TOPICS if per_step_topics is None else frozenset(per_step_topics)
    report = InvariantReport(expected_topics=expected)
    report.missing_topics = [t for t in expected if t not in run.topics]
    report.empty_topics = [t for t in run.topics if len(run.topics[t]) == 0]
    for topic in report.missing_topics:
        report.problems.append(f"missing topic {topic}")
    for topic in report.empty_topics:
        if topic in expected or topic in per_step_names:
            report.problems.append(f"topic {topic} has no messages")

    stepped = {
        name: np.asarray(data.stamp_ns, dtype=np.int64)
        for name, data in run.topics.items()
        if name in per_step_names and len(data)
    }
    if stepped:
        start = max(int(s.min()) for s in stepped.values())
        end = min(int(s.max()) for s in stepped.values())
        if start > end:
            report.problems.append(
                f"per-step topics share no time span (latest first stamp {start} ns "
                f"> earliest last stamp {end} ns)"
            )
        else:
            report.span_start_ns, report.span_end_ns = start, end
            for name in sorted(stepped):
                check = _step_check(stepped[name], start, end)
                report.per_step[name] = check
                if not check.ok:
                    report.problems.append(
                        f"{name}: {check.gaps} gaps, {check.duplicates} duplicate stamps, "
                        f"{check.off_grid} off-grid stamps, {check.out_of_order} out of order "
                        f"over {check.expected} steps"
                    )

    for name, data in sorted(run.topics.items()):
        for key, values in data.fields.items():
            if values.dtype.kind == "f":
                bad = int(np.count_nonzero(~np.isfinite(values)))
                if bad:
                    report.non_finite[f"{name} {key}"] = bad
        for key, seqs in data.sequences.items():
            bad = sum(int(np.count_nonzero(~np.isfinite(v))) for v in seqs if v.dtype.kind == "f")
            if bad:
                report.non_finite[f"{name} {key}"] = bad
    for key, bad in report.non_finite.items():
        report.problems.append(f"{key}: {bad} non-finite samples")

    if TORQUE_COMMAND.name in run.topics and len(run.topics[TORQUE_COMMAND.name]):
        cmd = run.topics[TORQUE_COMMAND.name]
        report.torque_cmd_violations = torque_cmd_violations(
            cmd.fields["command"], cmd.fields["driver_demand"]
        )
        if report.torque_cmd_violations:
            report.problems.append(
                f"{TORQUE_COMMAND.name}: {report.torque_cmd_violations} torque command "
                "violations (command > driver_demand or not finite)"
            )
    return report
