#!/usr/bin/env python3
"""Why were real-time releases late? One real-time run of a scenario, traced: every
subscription and timer callback of the runner's process, the plant's own publishing, the bag
writer's chunk flushes and the garbage collector are timed, and each release that came more
than --late-ms after its deadline is told apart (the step before it overran the deadline, or
the process woke late from its sleep) and listed with what ran in the 20 ms before it.

At every release the stepping thread's scheduler counters (/proc/thread-self/schedstat: time
on the CPU, time runnable but waiting for it) are read as well, so a late wake-up is also
told apart by who held the CPU: this machine's own tasks (the thread was runnable and waited)
or nobody the guest kernel knows of (not runnable until the timer fired late: the host held
the virtual CPU; the hypervisor's steal time of the run is printed beside).

Only the runner's process is traced (in-process: the whole graph; rig-dut: the rig). The
wrappers add a few microseconds per callback; the run's own figures are printed beside.
Not a unit test.

    .venv/bin/python scripts/bench/rt_trace.py [S2] [--placement rig-dut] [--rt-priority 50]
"""

from __future__ import annotations

import argparse
import gc
import os
import shutil
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from rclpy.node import Node

from readhesion_bringup.runner import run_scenario
from readhesion_bringup.scenario import load_scenario
from readhesion_common import pacer as pacer_module
from readhesion_common.rt_sched import apply_realtime
from readhesion_recording.bag import BagWriter
from traction_plant.plant_node import PlantNode

Event = tuple[int, str, int]  # start [ns, monotonic], what, duration [ns]


class Trace:
    """Timing wrappers on the bench's own classes and on rclpy's Node factory methods."""

    def __init__(self, slow_ns: int) -> None:
        self.slow_ns = slow_ns
        self.events: list[Event] = []
        self.releases: list[tuple[int, int, int]] = []  # deadline, lateness, slipped
        self.schedstat: list[tuple[int, int, int]] = []  # before each release: now, on-CPU, waiting
        self._schedstat_fd = -1
        self.slept: set[int] = set()  # deadlines the pacer slept to
        self._gc_start = 0

    def timed(self, label: str, fn: Any, keep_all: bool = False) -> Any:
        events, slow = self.events, self.slow_ns

        def wrapper(*args: Any) -> Any:
            t = time.monotonic_ns()
            result = fn(*args)
            d = time.monotonic_ns() - t
            if keep_all or d > slow:
                events.append((t, label, d))
            return result

        return wrapper

    def install(self) -> None:
        trace = self
        create_subscription, create_timer = Node.create_subscription, Node.create_timer

        def subscription(node: Node, msg_type: Any, topic: str, cb: Any, *a: Any, **k: Any) -> Any:
            label = f"{node.get_name()}: {topic}"
            return create_subscription(node, msg_type, topic, trace.timed(label, cb), *a, **k)

        def timer(node: Node, period: float, cb: Any, *a: Any, **k: Any) -> Any:
            label = f"{node.get_name()}: timer {getattr(cb, '__name__', '?')}"
            inner = trace.timed(label, cb)
            return create_timer(node, period, lambda: inner(), *a, **k)

        Node.create_subscription = subscription  # type: ignore[method-assign]
        Node.create_timer = timer  # type: ignore[method-assign]
        flush = BagWriter.flush_chunk
        BagWriter.flush_chunk = lambda w: trace.timed("bag: flush_chunk", flush, True)(w)  # type: ignore[method-assign]
        publish = PlantNode._publish_sample
        PlantNode._publish_sample = lambda n, s: trace.timed("plant: publish state", publish)(n, s)  # type: ignore[method-assign]
        release = pacer_module.DeadlinePacer.release

        def traced_release(pacer: Any) -> Any:
            trace.schedstat.append(trace.read_schedstat())
            r = release(pacer)
            trace.releases.append((r.deadline_ns, r.lateness_ns, r.slipped))
            return r

        pacer_module.DeadlinePacer.release = traced_release  # type: ignore[method-assign]
        sleep = pacer_module.sleep_until_ns

        def traced_sleep(deadline_ns: int, clock: Any = time.monotonic_ns) -> None:
            trace.slept.add(deadline_ns)
            sleep(deadline_ns, clock)

        pacer_module.sleep_until_ns = traced_sleep
        gc.callbacks.append(self._on_gc)

    def read_schedstat(self) -> tuple[int, int, int]:
        """Now [ns], and the calling thread's time on the CPU and runnable-waiting [ns]."""
        if self._schedstat_fd < 0:
            self._schedstat_fd = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        now = time.monotonic_ns()
        on_cpu, waiting = os.pread(self._schedstat_fd, 64, 0).split()[:2]
        return now, int(on_cpu), int(waiting)

    def _on_gc(self, phase: str, info: dict[str, Any]) -> None:
        now = time.monotonic_ns()
        if phase == "start":
            self._gc_start = now
        else:
            self.events.append(
                (self._gc_start, f"gc: generation {info['generation']}", now - self._gc_start)
            )


def report(trace: Trace, late_ns: int, top: int) -> None:
    releases = trace.releases
    if not releases:
        print("no releases traced (did the run step in real time?)")
        return
    t0 = releases[0][0]
    late = [r for r in releases if r[1] > late_ns]
    overran = [r for r in late if r[0] not in trace.slept]
    print(
        f"{len(releases)} releases, {len(late)} more than {late_ns / 1e6:g} ms late: "
        f"{len(overran)} after a step that overran its deadline, "
        f"{len(late) - len(overran)} woke late from the sleep; "
        f"{sum(r[2] for r in releases)} periods slipped"
    )
    during = [e for e in trace.events if e[0] >= t0 - 1_000_000]
    by_kind: dict[str, list[int]] = defaultdict(list)
    for _, kind, d in during:
        by_kind[kind].append(d)
    slow_ms = trace.slow_ns / 1e6
    print(f"\nduring the stepping (callbacks over {slow_ms:g} ms, every flush and collection):")
    for kind, ds in sorted(by_kind.items(), key=lambda kv: -sum(kv[1])):
        ds.sort()
        p50, top_ms = ds[len(ds) // 2] / 1e6, ds[-1] / 1e6
        print(f"  {kind:48s} {len(ds):5d} x  p50 {p50:6.3f}  max {top_ms:6.3f} ms")
    woke_late = [i for i, r in enumerate(releases) if r in late and r[0] in trace.slept]
    if len(trace.schedstat) == len(releases) and woke_late:
        guest, host = [], []
        for i in woke_late:
            # from the end of the step before (schedstat read) to the next read: the sleep,
            # the late wake-up and the released step
            if i + 1 >= len(releases):
                continue
            waited = trace.schedstat[i + 1][2] - trace.schedstat[i][2]
            (guest if waited > releases[i][1] // 2 else host).append(releases[i][1])
        print(
            f"of the {len(woke_late)} late wake-ups: {len(guest)} runnable in this machine and "
            f"waiting for its CPU (another task of the guest had it), {len(host)} not runnable "
            "until the timer fired late (nothing in the guest held the CPU: the host did), "
            f"lateness of those p50 {_median_ms(host)} ms"
        )
    overran_at = [i for i, r in enumerate(releases) if r in late and r[0] not in trace.slept]
    if len(trace.schedstat) == len(releases) and overran_at:
        walls, on_cpu, waits = [], [], []
        for i in overran_at:
            if i == 0:
                continue
            start = releases[i - 1][0] + releases[i - 1][1]
            walls.append(trace.schedstat[i][0] - start)
            on_cpu.append(trace.schedstat[i][1] - trace.schedstat[i - 1][1])
            waits.append(trace.schedstat[i][2] - trace.schedstat[i - 1][2])
        print(
            f"the {len(walls)} steps that overran: median {_median_ms(walls)} ms of wall time, "
            f"{_median_ms(on_cpu)} ms on the CPU, {_median_ms(waits)} ms runnable and waiting "
            "(the rest neither: blocked, or the host held the virtual CPU)"
        )
    print(f"\nthe {top} latest releases, with the longest events of the 20 ms before them:")
    for deadline, lateness, slipped in sorted(late, key=lambda r: -r[1])[:top]:
        near = [e for e in during if deadline - 20_000_000 < e[0] < deadline + lateness]
        near.sort(key=lambda e: -e[2])
        shown = ", ".join(
            f"{k} {d / 1e6:.2f} ms at {(t - deadline) / 1e6:+.2f}" for t, k, d in near[:3]
        )
        step = (deadline - t0) // 1_000_000
        what = shown or "nothing traced"
        print(f"  step ~{step:5d}: {lateness / 1e6:5.2f} ms late, {slipped} slipped; {what}")


def _median_ms(values: list[int]) -> str:
    return f"{sorted(values)[len(values) // 2] / 1e6:.2f}" if values else "-"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="S2")
    ap.add_argument(
        "--placement", default="in-process", choices=("in-process", "rig-dut", "processes")
    )
    ap.add_argument("--rt-priority", type=int, help="SCHED_FIFO priority (and mlockall)")
    ap.add_argument(
        "--late-ms", type=float, default=0.2, help="a release this late counts (default 0.2)"
    )
    ap.add_argument(
        "--slow-ms",
        type=float,
        default=0.15,
        help="callbacks longer than this are kept (default 0.15)",
    )
    ap.add_argument("--top", type=int, default=10)
    args = ap.parse_args()
    settings = apply_realtime(priority=args.rt_priority) if args.rt_priority else None
    trace = Trace(int(args.slow_ms * 1e6))
    trace.install()
    out = Path(tempfile.mkdtemp(prefix="rt_trace_"))
    try:
        summary = run_scenario(
            load_scenario(args.scenario),
            out / "run",
            placement=args.placement,
            mode="realtime",
            realtime_settings=settings,
        )
    finally:
        shutil.rmtree(out, ignore_errors=True)
    print(
        f"{args.scenario} {args.placement}: exit {summary['exit_code']}, "
        f"latency p99 {summary['latency_p99_s'] * 1e3:.2f} ms, "
        f"lateness p99 {summary['release_lateness_p99_s'] * 1e3:.3f} ms, "
        f"slipped {summary['slipped_steps']}, ages {summary['command_age_steps']}, "
        f"host steal {summary['host_steal_s']} s"
    )
    report(trace, int(args.late_ms * 1e6), args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
