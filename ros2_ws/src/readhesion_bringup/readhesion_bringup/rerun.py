"""Re-run the controllers against a recorded bag and compare their outputs.

`rerun_bag` replays the plant, encoder and driver topics of a recorded run
(readhesion_recording.replay) into fresh estimator, detector and controller nodes built from the
node parameters stored in the bag, records their outputs and compares them with the recorded
ones in canonical CDR.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from readhesion_recording.replay import ReplayNode, canonical_payloads, load_steps

CONTROLLER_OUTPUTS = ("/estimator/torsion", "/detector/vibration", "/controller/torque_command")


@dataclass
class RerunReport:
    """How the fresh controller nodes' outputs compare with the recorded ones."""

    steps: int
    compared: dict[str, int]
    mismatches: dict[str, int]
    first_mismatch: dict[str, float]
    wall_s: float

    @property
    def identical(self) -> bool:
        """Every compared message equal in canonical CDR, and every step compared."""
        return all(v == 0 for v in self.mismatches.values()) and all(
            n == self.steps for n in self.compared.values()
        )


def rerun_bag(bag: Path, out_dir: Path, domain_id: int | None = None) -> RerunReport:
    """Replay the inputs of a recorded run into fresh controller-side nodes and compare."""
    import rclpy

    from readhesion_bringup.graph import NODE_KINDS
    from readhesion_bringup.harness import node_parameters
    from readhesion_common.executors import make_executor
    from readhesion_common.graph import wait_for_endpoints
    from readhesion_recording.recorder import BagRecorder

    steps_all = load_steps(bag)
    plans = json.loads(steps_all.custom_data.get("node_parameters", "{}"))
    if not plans:
        raise ValueError(
            f"{bag}: no node_parameters in the bag's metadata (recorded before replay support?)"
        )
    outputs = [t for t in CONTROLLER_OUTPUTS if t in steps_all.types]
    inputs = [t for t in steps_all.types if t not in outputs and not t.startswith("/diagnostics")]
    replayed = load_steps(bag, inputs)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    nodes: list[Any] = []
    try:
        executor = make_executor(context)
        for name in ("estimator", "detector", "controller"):
            entry = plans[name]
            cls = NODE_KINDS[entry["kind"]].load()
            nodes.append(
                cls(
                    node_name=name,
                    context=context,
                    parameter_overrides=node_parameters(entry["parameters"], True),
                )
            )
        recorder = BagRecorder(
            str(out_dir / "bag"), outputs, node_name="rerun_recorder", context=context
        )
        replay = ReplayNode(
            replayed,
            rate="max",
            wait_for="/controller/torque_command",
            wait_for_type=steps_all.types["/controller/torque_command"],
            context=context,
        )
        nodes += [recorder, replay]
        for node in nodes:
            executor.add_node(node)
        for topic in outputs:
            wait_for_endpoints(replay, executor, topic, publishers=1, subscriptions=1)
        for topic in ("/encoder/wheel_speed", "/driver/demand"):
            if topic in replay.pubs:
                wait_for_endpoints(replay, executor, topic, publishers=1, subscriptions=1)
        t0 = time.perf_counter()
        replay.start()
        executor.spin_until_future_complete(replay.done, timeout_sec=600.0)
        end = time.monotonic() + 5.0
        total = len(replayed.steps)
        while time.monotonic() < end and any(recorder.count(t) < total for t in outputs):
            executor.spin_once(timeout_sec=0.01)
        wall = time.perf_counter() - t0
        recorder.close()
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
    original = canonical_payloads(bag, outputs)
    fresh = canonical_payloads(out_dir / "bag", outputs)
    compared, mismatches, first = {}, {}, {}
    for topic in outputs:
        stamps = sorted(original[topic])
        compared[topic] = sum(1 for s in stamps if s in fresh[topic])
        bad = [s for s in stamps if fresh[topic].get(s) != original[topic][s]]
        mismatches[topic] = len(bad)
        if bad:
            first[topic] = bad[0] * 1e-9
    return RerunReport(len(replayed.steps), compared, mismatches, first, wall)
