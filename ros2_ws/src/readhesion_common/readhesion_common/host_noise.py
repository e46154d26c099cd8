"""What the machine itself takes from a real-time run (no rclpy): the hypervisor's steal time
and the host floor, a bare deadline-paced loop with no ROS in it.

On a virtual machine the host can stop a virtual CPU for milliseconds while the guest believes
its thread is running; no setting inside the guest prevents it. A real-time run's slipped
steps are only the graph's own when they exceed what the same pacer, with the same CPU work
per step and the same scheduling settings, loses on the same machine in the same minutes.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

from readhesion_common.pacer import DeadlinePacer, percentiles

PROC_STAT = "/proc/stat"


def parse_cpu_ticks(text: str) -> list[int]:
    """The clock ticks of /proc/stat's all-CPU line, in its order: user nice system idle
    iowait irq softirq steal ... (as many as the kernel reports; [] without the line)."""
    for line in text.splitlines():
        fields = line.split()
        if fields and fields[0] == "cpu":
            return [int(x) for x in fields[1:]]
    return []


def parse_steal_ticks(text: str) -> int | None:
    """Steal ticks of the all-CPU line of /proc/stat (its 8th value); None when the kernel
    reports no steal field."""
    ticks = parse_cpu_ticks(text)
    return ticks[7] if len(ticks) > 7 else None


def steal_s(path: str = PROC_STAT) -> float | None:
    """CPU time the hypervisor has taken from this machine's CPUs since boot, summed over the
    CPUs, in seconds (/proc/stat counts it in clock ticks, 10 ms at USER_HZ 100); None where
    the file or the field is missing (bare metal kernels report 0)."""
    try:
        with open(path, encoding="ascii") as f:
            ticks = parse_steal_ticks(f.read())
    except OSError:
        return None
    return None if ticks is None else ticks / os.sysconf("SC_CLK_TCK")


def spin_iterations(count: int) -> None:
    """Stand-in for a step's computation: a fixed amount of work (a loop of ``count`` empty
    iterations). Unlike spinning until a time, a stall in the middle delays its end by the
    stall, as it delays a real step."""
    for _ in range(count):
        pass


def calibrate_spin(
    work_ns: int, trials: int = 5, clock: Callable[[], int] = time.perf_counter_ns
) -> int:
    """Iterations of spin_iterations that take ``work_ns`` on this CPU (the fastest of
    ``trials`` timed runs of 20 000, so a stall during calibration does not count)."""
    sample = 20_000
    best = None
    for _ in range(trials):
        t = clock()
        spin_iterations(sample)
        elapsed = max(clock() - t, 1)
        best = elapsed if best is None else min(best, elapsed)
    return max(1, round(work_ns * sample / (best or 1)))


def host_floor(
    steps: int,
    work_ns: int,
    period_ns: int = 1_000_000,
    pacer: DeadlinePacer | None = None,
    work: Callable[[int], None] | None = None,
    steal: Callable[[], float | None] = steal_s,
) -> dict[str, Any]:
    """Release ``steps`` steps on the plant's own pacer and do ``work_ns`` of CPU work in each
    (``work(work_ns)``; by default a loop calibrated to take that long), with no ROS and no
    messages: what this machine's scheduling alone costs a loop of that duty. Returns
    lateness percentiles [s], the slipped periods, the releases later than half a period and
    the steal time over the loop [s]."""
    if work is None:
        iterations = calibrate_spin(work_ns)

        def work(_: int) -> None:
            spin_iterations(iterations)

    pacer = pacer or DeadlinePacer(period_ns)
    lateness = [0] * steps
    steal0 = steal()
    released = pacer.start()
    lateness[0] = released.lateness_ns
    work(work_ns)
    for k in range(1, steps):
        lateness[k] = pacer.release().lateness_ns
        work(work_ns)
    steal1 = steal()
    stats = percentiles([1e-9 * v for v in lateness])
    return {
        "steps": steps,
        "work_ms": 1e-6 * work_ns,
        "release_lateness_s": stats,
        "slipped_steps": pacer.slipped_steps,
        "late_releases_half_period": sum(v > period_ns // 2 for v in lateness),
        "host_steal_s": None if steal0 is None or steal1 is None else steal1 - steal0,
    }
