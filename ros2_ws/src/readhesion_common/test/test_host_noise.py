"""Host noise: the steal field of /proc/stat and the host-floor loop on a fake clock."""

from __future__ import annotations

import os
from pathlib import Path

from readhesion_common.host_noise import (
    calibrate_spin,
    host_floor,
    parse_cpu_ticks,
    parse_steal_ticks,
    steal_s,
)
from readhesion_common.pacer import DeadlinePacer

MS = 1_000_000
STAT = """cpu  1818897 661377 285638 988442 3386 0 3300 3198 0 0
cpu0 909448 330688 142819 494221 1693 0 1650 1600 0 0
cpu1 909449 330689 142819 494221 1693 0 1650 1598 0 0
intr 1 2 3
"""


def test_the_all_cpu_line_gives_the_steal_ticks() -> None:
    """The 8th value of the 'cpu' line, not a per-CPU line (their sum here: 3198)."""
    assert parse_steal_ticks(STAT) == 3198
    assert parse_cpu_ticks(STAT)[:8] == [1818897, 661377, 285638, 988442, 3386, 0, 3300, 3198]
    assert parse_cpu_ticks("intr 1 2\n") == []


def test_a_kernel_without_the_steal_field_reports_none() -> None:
    assert parse_steal_ticks("cpu  1 2 3 4 5 6 7\n") is None
    assert parse_steal_ticks("intr 1 2\n") is None


def test_steal_seconds_from_a_stat_file(tmp_path: Path) -> None:
    """Ticks over the clock-tick rate (USER_HZ)."""
    stat = tmp_path / "stat"
    stat.write_text(STAT)
    assert steal_s(str(stat)) == 3198 / os.sysconf("SC_CLK_TCK")
    assert steal_s(str(tmp_path / "missing")) is None


class Clock:
    """A clock in ns that moves when work is done or when sleeping; one chosen sleep wakes
    late by ``stall_ns`` (a host that stops the CPU)."""

    def __init__(self, stall_at: int, stall_ns: int) -> None:
        self.now = 1_000 * MS
        self.sleeps = 0
        self.stall_at, self.stall_ns = stall_at, stall_ns

    def __call__(self) -> int:
        return self.now

    def sleep_until(self, deadline: int) -> None:
        self.sleeps += 1
        self.now = max(self.now, deadline)
        if self.sleeps == self.stall_at:
            self.now += self.stall_ns

    def work(self, duration_ns: int) -> None:
        self.now += duration_ns


def test_the_floor_counts_what_a_stall_costs_and_nothing_else() -> None:
    """1000 steps of 0.4 ms work at 1 ms: no lateness, no slip, except one wake-up stopped
    2.5 ms, which gives up floor(2.5) = 2 periods and is the one release late by more than
    half a period."""
    clock = Clock(stall_at=300, stall_ns=2_500_000)
    pacer = DeadlinePacer(MS, clock=clock, sleep_until=clock.sleep_until)
    steals = iter([10.0, 10.05])
    floor = host_floor(1000, 400_000, pacer=pacer, work=clock.work, steal=lambda: next(steals))
    assert floor["slipped_steps"] == 2
    assert floor["late_releases_half_period"] == 1
    assert floor["release_lateness_s"]["max"] == 2.5e-3
    assert floor["release_lateness_s"]["p99"] == 0.0
    assert abs(floor["host_steal_s"] - 0.05) < 1e-12


def test_work_longer_than_the_period_slips_every_step() -> None:
    """1.5 ms of work per 1 ms period: each release comes 0.5 ms late or more and the
    schedule gives up one period in every two steps (1.5 periods used per step)."""
    clock = Clock(stall_at=-1, stall_ns=0)
    pacer = DeadlinePacer(MS, clock=clock, sleep_until=clock.sleep_until)
    floor = host_floor(101, 1_500_000, pacer=pacer, work=clock.work, steal=lambda: None)
    assert floor["slipped_steps"] == 50
    assert floor["host_steal_s"] is None


def test_calibration_takes_the_fastest_trial() -> None:
    """20 000 iterations timed at 2 ms (and once at 6 ms: a stall) give 5000 iterations for
    0.5 ms of work: the stalled trial does not count."""
    ticks = iter(
        [0, 2 * MS, 10 * MS, 16 * MS, 20 * MS, 22 * MS, 30 * MS, 32 * MS, 40 * MS, 42 * MS]
    )
    assert calibrate_spin(MS // 2, clock=lambda: next(ticks)) == 5000
