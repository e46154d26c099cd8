"""Real-time pacing of the plant node: which steps are due when (wall clock arithmetic)."""

from __future__ import annotations

from traction_plant.plant_node import MAX_CATCH_UP_STEPS, steps_due

PERIOD = 1e-3


def test_on_time_timer_advances_one_step() -> None:
    """Step k + 1 is due k + 1 periods after the start: a timer 0.2 periods late does one."""
    assert steps_due(3.2e-3, PERIOD, 2) == (1, 0)
    assert steps_due(2.9e-3, PERIOD, 2) == (0, 0)  # early wake-up: nothing is due yet


def test_late_timer_catches_up_back_to_back() -> None:
    """A timer 2 periods late (scheduling jitter) makes up both steps at once, so sim time
    keeps wall time; with a larger limit a later timer is made up for in full."""
    assert steps_due(5.5e-3, PERIOD, 3) == (2, 0)
    assert steps_due(10.5e-3, PERIOD, 3, max_catch_up=20) == (7, 0)


def test_long_stall_is_given_up_not_raced() -> None:
    """Beyond the catch-up limit the rest of the stall is given up and counted."""
    done = 100
    due, slipped = steps_due((done + 250) * PERIOD + 1e-5, PERIOD, done)
    assert due == MAX_CATCH_UP_STEPS
    assert due + slipped == 250
