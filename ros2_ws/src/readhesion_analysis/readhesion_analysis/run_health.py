"""Whether a recorded run is whole and meaningful (no rclpy): planned against recorded steps,
runs dominated by the controller's fail-safe, publishers the plan does not have. `check`
reports each; a cut run's KPIs are marked partial."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from readhesion_common.diagnostics import LAST_REASON, status_values
from readhesion_common.topics import DIAGNOSTICS, STEP_NS
from readhesion_common.validation import UNEXPECTED_PUBLISHER

FAILSAFE_DOMINATED = 0.5
"""A run whose controller was in fail-safe for more than half of the steps the driver
demanded torque measured its sensor's failure, not the controller."""


@dataclass
class RunHealth:
    """What `check` adds to the invariants."""

    planned_steps: int | None
    recorded_steps: int
    failsafe_fraction: float | None
    unexpected_publishers: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """False when fewer steps were recorded than planned (interrupted, killed, cut)."""
        return self.planned_steps is None or self.recorded_steps >= self.planned_steps

    @property
    def failsafe_dominated(self) -> bool:
        """True when fail-safe covered more than FAILSAFE_DOMINATED of the demanded steps."""
        return self.failsafe_fraction is not None and self.failsafe_fraction > FAILSAFE_DOMINATED

    def problems(self) -> list[str]:
        """Failed invariants: fail-safe domination and unexpected publishers."""
        out = []
        if self.failsafe_dominated:
            out.append(
                f"fail-safe for {100 * self.failsafe_fraction:.0f} % of the steps with torque "  # type: ignore[operator]
                f"demanded (more than {100 * FAILSAFE_DOMINATED:.0f} %): the speed sensor or "
                "estimator did not support the controller"
            )
        out += self.unexpected_publishers
        return out

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready mapping."""
        return {
            "planned_steps": self.planned_steps,
            "recorded_steps": self.recorded_steps,
            "complete": self.complete,
            "failsafe_fraction": self.failsafe_fraction,
            "failsafe_dominated": self.failsafe_dominated,
            "unexpected_publishers": self.unexpected_publishers,
        }


def planned_steps(custom_data: dict[str, str]) -> int | None:
    """Steps the run was planned for: the plant's duration_s in the bag's node_parameters."""
    try:
        nodes = json.loads(custom_data["node_parameters"])
        plant = next(n for n in nodes.values() if n.get("kind") == "plant")
        return round(float(plant["parameters"]["duration_s"]) * 1e9 / STEP_NS)
    except (KeyError, ValueError, TypeError, StopIteration):
        return None


def run_health(run: Any, span_end_ns: int | None) -> RunHealth:
    """RunHealth of a RecordedRun whose per-step span ends at ``span_end_ns``."""
    recorded = 0 if span_end_ns is None else int(span_end_ns // STEP_NS) + 1
    fraction = None
    command = run.topics.get("/controller/torque_command")
    if command is not None and len(command) and "mode" in command.strings:
        demand = np.asarray(command.fields.get("driver_demand", np.ones(len(command))))
        modes = np.asarray(command.strings["mode"]) == "failsafe"
        demanded = demand > 0.0
        if demanded.any():
            fraction = float(np.count_nonzero(modes & demanded) / np.count_nonzero(demanded))
    seen: list[str] = []
    diagnostics = run.topics.get(DIAGNOSTICS.name)
    if diagnostics is not None:
        for statuses in diagnostics.nested.get("status", []):
            for status in statuses:
                reason = status_values(status).get(LAST_REASON, "")
                if reason.startswith(UNEXPECTED_PUBLISHER) and reason not in seen:
                    seen.append(reason)
    return RunHealth(planned_steps(run.custom_data), recorded, fraction, seen)
