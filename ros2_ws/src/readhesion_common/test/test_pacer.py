"""Deadline pacer: release times, lateness and slip accounting on a fake clock (no sleeping)."""

from __future__ import annotations

import pytest

from readhesion_common.pacer import DeadlinePacer, age_histogram, command_age

MS = 1_000_000


class FakeClock:
    """A monotonic clock in ns that moves only when told to; sleeping jumps to the deadline
    plus an injected wake-up delay."""

    def __init__(self, now: int = 5_000 * MS) -> None:
        self.now = now
        self.wake_delay = 0
        self.sleeps: list[int] = []

    def __call__(self) -> int:
        return self.now

    def sleep_until(self, deadline: int) -> None:
        self.sleeps.append(deadline)
        self.now = max(self.now, deadline) + self.wake_delay


def pacer(clock: FakeClock) -> DeadlinePacer:
    return DeadlinePacer(MS, clock=clock, sleep_until=clock.sleep_until)


def test_deadlines_come_from_t0_not_from_the_last_wake_up() -> None:
    """Step k is due at t0 + k ms; a wake-up 30 us late every step does not accumulate."""
    clock = FakeClock()
    p = pacer(clock)
    t0 = clock.now
    first = p.start()
    assert (first.step, first.deadline_ns, first.lateness_ns) == (0, t0, 0)
    clock.wake_delay = 30_000
    for k in range(1, 1001):
        clock.now += 200_000  # the step's work
        r = p.release()
        assert r.step == k and r.deadline_ns == t0 + k * MS
        assert r.lateness_ns == 30_000 and r.slipped == 0
    assert clock.sleeps[-1] == t0 + 1000 * MS
    assert p.slipped_steps == 0


def test_no_sleep_when_the_deadline_has_passed() -> None:
    """A step whose work overran its deadline by less than a period is released at once,
    late by the overrun, and nothing is given up."""
    clock = FakeClock()
    p = pacer(clock)
    t0 = clock.now
    p.start()
    clock.now = t0 + MS + 400_000
    r = p.release()
    assert clock.sleeps == []
    assert (r.lateness_ns, r.slipped) == (400_000, 0)
    assert p.deadline_ns(2) == t0 + 2 * MS  # the schedule is unchanged


def test_stall_is_given_up_and_counted() -> None:
    """A 3.5 ms stall before step 5's release: 3 whole periods are lost; the schedule moves by
    3 periods, so step 6 is due at t0 + 9 ms and sim time lags wall time by 3 ms."""
    clock = FakeClock()
    p = pacer(clock)
    t0 = clock.now
    p.start()
    for _ in range(4):
        p.release()
    clock.now = t0 + 5 * MS + 3_500_000
    r = p.release()
    assert (r.step, r.lateness_ns, r.slipped) == (5, 3_500_000, 3)
    assert p.slipped_steps == 3 and p.late_releases == 1
    assert p.next_deadline_ns() == t0 + 9 * MS
    assert p.remaining_ns() == 500_000
    r = p.release()
    assert (r.step, r.deadline_ns, r.lateness_ns, r.slipped) == (6, t0 + 9 * MS, 0, 0)


def test_exactly_one_period_late_is_a_slip() -> None:
    """Released at the next step's deadline: that period is gone too."""
    clock = FakeClock()
    p = pacer(clock)
    t0 = clock.now
    p.start()
    clock.now = t0 + 2 * MS
    assert p.release().slipped == 1
    assert p.deadline_ns(2) == t0 + 3 * MS


def test_wall_time_accounts_for_every_step_and_slip() -> None:
    """Whatever the stalls, release n happens no earlier than t0 + (n + slipped) periods."""
    clock = FakeClock()
    p = pacer(clock)
    t0 = clock.now
    p.start()
    stalls = {10: 2_700_000, 20: 999_999, 30: 12 * MS}
    for k in range(1, 50):
        clock.now += stalls.get(k, 100_000)
        p.release()
        assert clock.now >= t0 + (k + p.slipped_steps) * MS
        assert p.remaining_ns() > 0  # after a slip the schedule is ahead of the clock again
    # step 10: 2.7 ms after step 9's on-time release, 1.7 ms late: 1 period lost; step 20:
    # 0.999999 ms, just inside its period: none; step 30: 12 ms, 11 ms late: 11 lost.
    assert p.slipped_steps == 1 + 0 + 11
    assert p.late_releases == 2


def test_release_before_start_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="before start"):
        pacer(FakeClock()).release()
    with pytest.raises(ValueError, match="period_ns"):
        DeadlinePacer(0)


def test_command_age_and_histogram() -> None:
    """Age = step advanced minus the applied command's step; no command yet is -1."""
    assert command_age(7, 7) == 0
    assert command_age(7, 5) == 2
    assert command_age(3, -1) == -1
    ages = [-1, 0, 0, 1, 2, 12, 10, 0]
    assert age_histogram(ages) == {"-1": 1, "0": 3, "1": 1, "2": 1, ">=10": 2}
