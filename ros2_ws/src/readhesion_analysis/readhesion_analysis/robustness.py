"""What a recorded run says about faults and bad input (no ROS here): the
controller's fail-safe episodes (TorqueCommand.mode / failsafe_reason), each node's input
health (/diagnostics: accepted, rejected, last reason), steps missing on the per-step topics,
and the faults the scenario injected (bag custom_data "faults"). `readhesion check` prints it.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from readhesion_analysis.reader import RecordedRun
from readhesion_common.diagnostics import ACCEPTED, LAST_REASON, REJECTED, status_values
from readhesion_common.topics import DIAGNOSTICS, STEP_NS, TORQUE_COMMAND


def failsafe_episodes(run: RecordedRun) -> list[dict[str, Any]]:
    """Contiguous runs of mode 'failsafe' on the torque command: start, end [s], reason."""
    if TORQUE_COMMAND.name not in run.topics:
        return []
    cmd = run.topics[TORQUE_COMMAND.name]
    modes = cmd.strings.get("mode", [])
    reasons = cmd.strings.get("failsafe_reason", [""] * len(modes))
    stamps = np.asarray(cmd.stamp_ns, dtype=np.int64)
    episodes: list[dict[str, Any]] = []
    for i, mode in enumerate(modes):
        if mode != "failsafe":
            continue
        gap = episodes and stamps[i] - episodes[-1]["_last"] > 2 * STEP_NS
        if not episodes or episodes[-1]["_closed"] or gap:
            episodes.append({"start_s": stamps[i] / 1e9, "reason": reasons[i], "_closed": False})
        episodes[-1].update(end_s=stamps[i] / 1e9, _last=int(stamps[i]))
        if i + 1 < len(modes) and modes[i + 1] != "failsafe":
            episodes[-1]["_closed"] = True
    for e in episodes:
        e.pop("_closed")
        e.pop("_last")
        e["steps"] = round((e["end_s"] - e["start_s"]) * 1e3) + 1
    return episodes


def input_health(run: RecordedRun) -> dict[str, dict[str, Any]]:
    """The newest /diagnostics status of each node: accepted, rejected, last rejection reason."""
    if DIAGNOSTICS.name not in run.topics:
        return {}
    d = run.topics[DIAGNOSTICS.name]
    arrays = d.nested.get("status", [])
    out: dict[str, dict[str, Any]] = {}
    for i in np.argsort(np.asarray(d.log_time_ns), kind="stable"):
        for status in arrays[i]:
            values = status_values(status)
            out[status.name] = {
                "accepted": int(values[ACCEPTED]) if ACCEPTED in values else None,
                "rejected": int(values[REJECTED]) if REJECTED in values else None,
                "last_rejection_reason": values.get(LAST_REASON, ""),
            }
    return out


def robustness_summary(run: RecordedRun, gaps: dict[str, int] | None = None) -> dict[str, Any]:
    """Fail-safe episodes, input health, missing steps per topic and injected faults."""
    faults_text = run.custom_data.get("faults", "")
    try:
        faults = json.loads(faults_text) if faults_text else {}
    except ValueError:
        faults = {"unreadable": faults_text}
    episodes = failsafe_episodes(run)
    health = input_health(run)
    return {
        "faults_injected": faults,
        "failsafe_episodes": episodes,
        "failsafe_steps": sum(e["steps"] for e in episodes),
        "rejected_inputs": {n: h["rejected"] for n, h in health.items() if h["rejected"]},
        "input_health": health,
        "missing_steps": {t: n for t, n in (gaps or {}).items() if n},
    }


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """The summary as a few human-readable lines."""
    lines = []
    if summary["faults_injected"]:
        active = {k: v for k, v in summary["faults_injected"].items() if v not in (None, [], ())}
        lines.append(f"faults injected: {json.dumps(active)}")
    episodes = summary["failsafe_episodes"]
    lines.append(f"fail-safe episodes: {len(episodes)} ({summary['failsafe_steps']} steps)")
    for e in episodes:
        lines.append(f"  {e['start_s']:.3f}..{e['end_s']:.3f} s: {e['reason']}")
    for node, h in summary["input_health"].items():
        if h["rejected"]:
            lines.append(
                f"rejected inputs: {node} {h['rejected']} of "
                f"{h['accepted'] + h['rejected']} (last: {h['last_rejection_reason']})"
            )
    for topic, n in summary["missing_steps"].items():
        lines.append(f"missing steps: {topic} {n}")
    return lines
