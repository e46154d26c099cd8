"""The stage shell's pure logic without rclpy: the stamp join, the start-up hold, the drop fault
and the shell's settings."""

from __future__ import annotations

import pytest

from readhesion_common.join import (
    DropFault,
    ShellConfig,
    StartupHold,
    StepJoiner,
    reader_counts,
)
from readhesion_common.topics import STEP_NS

MS = STEP_NS


def joiner(*inputs: str, may_miss: tuple[str, ...] = (), wait: int = 20, **kw: int) -> StepJoiner:
    j = StepJoiner(wait, **kw)
    for key in inputs:
        j.expect(key, key in may_miss)
    return j


def stamps(steps: tuple[tuple[int, dict], ...]) -> list[int]:
    return [s for s, _ in steps]


def test_complete_steps_join_by_stamp_in_any_input_order() -> None:
    j = joiner("demand", "speed")
    assert j.offer("demand", 1 * MS, "d1") == ()
    assert j.offer("speed", 1 * MS, "s1") == ((1 * MS, {"demand": "d1", "speed": "s1"}),)
    assert j.offer("speed", 2 * MS, "s2") == ()
    assert j.offer("demand", 2 * MS, "d2") == ((2 * MS, {"demand": "d2", "speed": "s2"}),)
    assert (j.last_step, j.open_steps, j.incomplete_steps) == (2 * MS, 0, 0)


def test_interleaved_stamps_each_step_gets_its_own_inputs() -> None:
    j = joiner("a", "b")
    out = [j.offer("a", 1 * MS, "a1"), j.offer("a", 2 * MS, "a2"), j.offer("a", 3 * MS, "a3")]
    assert out == [(), (), ()] and j.open_steps == 3
    assert j.offer("b", 1 * MS, "b1") == ((1 * MS, {"a": "a1", "b": "b1"}),)
    assert j.offer("b", 2 * MS, "b2") == ((2 * MS, {"a": "a2", "b": "b2"}),)
    assert j.offer("b", 3 * MS, "b3") == ((3 * MS, {"a": "a3", "b": "b3"}),)
    assert j.incomplete_steps == 0


def test_a_later_step_completing_first_leaves_the_older_one_behind() -> None:
    j = joiner("a", "b")
    j.offer("a", 1 * MS, "a1")
    j.offer("a", 2 * MS, "a2")
    assert stamps(j.offer("b", 2 * MS, "b2")) == [2 * MS]
    assert j.incomplete_steps == 1 and j.open_steps == 0
    assert j.offer("b", 1 * MS, "b1") == ()  # its step is closed: dropped


def test_duplicate_stamp_replaces_while_open_and_is_dropped_once_run() -> None:
    j = joiner("a", "b")
    j.offer("a", 5 * MS, "first")
    j.offer("a", 5 * MS, "second")
    assert j.offer("b", 5 * MS, "b5") == ((5 * MS, {"a": "second", "b": "b5"}),)
    assert j.offer("a", 5 * MS, "again") == ()
    assert j.offer("b", 5 * MS, "again") == ()
    assert (j.open_steps, j.last_step) == (0, 5 * MS)


def test_may_miss_input_stops_gating_once_wait_steps_late_and_gates_again_when_back() -> None:
    j = joiner("demand", "speed", may_miss=("speed",), wait=3)
    assert [j.offer("demand", k * MS, k) for k in (1, 2, 3)] == [(), (), ()]
    # Step 4 is 3 steps past step 1: steps 1..4 run without the speed, oldest first.
    ran = j.offer("demand", 4 * MS, 4)
    assert stamps(ran) == [1 * MS, 2 * MS, 3 * MS, 4 * MS]
    assert all("speed" not in inputs for _, inputs in ran)
    assert stamps(j.offer("demand", 5 * MS, 5)) == [5 * MS]  # stalled: no wait any more
    assert j.steps_without == {"speed": 5}
    # The speed is back: it gates step 6 again.
    assert j.offer("speed", 6 * MS, "s6") == ()
    assert j.offer("demand", 6 * MS, 6) == ((6 * MS, {"speed": "s6", "demand": 6}),)
    assert j.offer("demand", 7 * MS, 7) == ()
    assert j.steps_without == {"speed": 5} and j.incomplete_steps == 0


def test_an_input_that_may_not_miss_keeps_holding_the_steps() -> None:
    j = joiner("demand", "speed", may_miss=("speed",), wait=3)
    assert all(j.offer("speed", k * MS, k) == () for k in range(1, 50))
    assert j.open_steps == 49 and j.last_step == -1
    assert stamps(j.offer("demand", 1 * MS, "d1")) == [1 * MS]


def test_memory_stays_bounded_when_an_input_never_arrives() -> None:
    j = joiner("demand", "speed", max_open_steps=50)
    for k in range(1, 10_001):
        j.offer("speed", k * MS, k)
        assert j.open_steps <= 50
    assert j.open_steps == 50 and j.incomplete_steps == 10_000 - 50
    assert j.offer("demand", 100 * MS, "given up") == ()
    assert stamps(j.offer("demand", 9_990 * MS, "open")) == [9_990 * MS]
    assert j.incomplete_steps == 10_000 - 50 + 39  # the open steps 9951..9989 left behind
    assert j.open_steps == 10


def test_an_old_stamp_beyond_the_bound_is_given_up_at_once() -> None:
    j = joiner("a", "b", max_open_steps=2)
    j.offer("a", 10 * MS, "a10")
    j.offer("a", 11 * MS, "a11")
    assert j.offer("a", 3 * MS, "a3") == () and j.open_steps == 2
    assert j.offer("b", 3 * MS, "b3") == ()
    assert stamps(j.offer("b", 10 * MS, "b10")) == [10 * MS]


def test_startup_hold_keeps_order_until_the_readers_are_matched() -> None:
    matched = [0]
    hold: StartupHold[str] = StartupHold(2, lambda: matched[0])
    assert [hold.admit(m) for m in ("m1", "m2")] == [False, False]
    matched[0] = 1
    assert hold.release() == [] and hold.held == 2
    matched[0] = 2
    assert hold.admit("m3") is False  # behind the held ones, even though matched now
    assert hold.release() == ["m1", "m2", "m3"] and hold.held == 0
    assert hold.admit("m4") is True
    matched[0] = 0  # matched once: a reader leaving does not hold the output again
    assert hold.admit("m5") is True and hold.release() == []


def test_startup_hold_without_expected_readers_passes_through() -> None:
    hold: StartupHold[bytes] = StartupHold(0, lambda: 0)
    assert hold.admit(b"x") is True and hold.held == 0


def test_expected_reader_entries() -> None:
    assert reader_counts(["", "/a=2", "/b/c=0"]) == {"/a": 2, "/b/c": 0}
    with pytest.raises(ValueError, match="'/a:2': must be topic=N"):
        reader_counts(["/a:2"])


def test_drop_fault_is_seeded_and_off_by_default() -> None:
    assert not any(DropFault(0.0, 1).takes() for _ in range(100))
    a, b = DropFault(0.3, 7), DropFault(0.3, 7)
    draws = [a.takes() for _ in range(2000)]
    assert draws == [b.takes() for _ in range(2000)]
    assert 0.25 < sum(draws) / len(draws) < 0.35  # binomial sd 0.010: 5 sd either side


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("input_wait_steps", 0, "input_wait_steps = 0 steps: must be an integer in [1, 100000]"),
        ("drop_output_probability", 1.0, "drop_output_probability = 1.0: must be in [0, 1)"),
        ("drop_seed", -1, "drop_seed = -1: must be an integer >= 0"),
        ("input_queue_depth", 2.5, "input_queue_depth = 2.5 steps: must be an integer in"),
    ],
)
def test_shell_settings_refuse_out_of_range_values(field: str, value: object, needle: str) -> None:
    with pytest.raises(ValueError) as err:
        ShellConfig(**{field: value})  # type: ignore[arg-type]
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_the_join_module_imports_no_rclpy() -> None:
    import subprocess
    import sys

    code = "import sys, readhesion_common.join; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
