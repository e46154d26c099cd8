"""InputValidator's stamp rules: never backwards, and a far-ahead stamp is a corrupt message
unless the next one confirms the new timeline (a publisher restarted after a long gap)."""

from __future__ import annotations

from types import SimpleNamespace

from readhesion_common.validation import MAX_STAMP_AHEAD_NS, InputValidator


class _Speed:
    """Stands in for a rosidl class: the validator reads only its field table."""

    @staticmethod
    def get_fields_and_field_types() -> dict[str, str]:
        return {"header": "std_msgs/Header", "omega": "double"}


def msg(stamp_ns: int, omega: float = 1.0) -> SimpleNamespace:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec)), omega=omega
    )


MS = 1_000_000


def test_single_corrupt_far_stamp_is_rejected_and_the_stream_goes_on() -> None:
    v = InputValidator("/speed", _Speed)
    assert [v.accept(msg(k * MS)) for k in range(3)] == [0, MS, 2 * MS]
    assert v.accept(msg(10_000 * MS)) == -1 and "more than 1 s ahead" in v.last_reason
    assert v.accept(msg(3 * MS)) == 3 * MS  # the genuine stream is not taken for "backwards"
    assert v.accept(msg(4 * MS)) == 4 * MS
    assert (v.accepted, v.rejected) == (5, 1)


def test_a_restarted_publisher_is_followed_from_its_second_message() -> None:
    """A gap of 3 s (an upstream node killed and restarted): the first message after it could
    be a corrupt stamp, so it is rejected; the next one continues it within 1 s and the new
    timeline is accepted from there on."""
    v = InputValidator("/speed", _Speed)
    v.accept(msg(2_500 * MS))
    assert v.accept(msg(5_500 * MS)) == -1
    assert v.accept(msg(5_501 * MS)) == 5_501 * MS
    assert v.accept(msg(5_502 * MS)) == 5_502 * MS
    assert v.rejected == 1


def test_two_unrelated_far_stamps_are_both_rejected() -> None:
    v = InputValidator("/speed", _Speed)
    v.accept(msg(0))
    assert v.accept(msg(5_000 * MS)) == -1
    assert v.accept(msg(5_000 * MS + 2 * MAX_STAMP_AHEAD_NS)) == -1  # does not continue it
    assert v.accept(msg(MS)) == MS


def test_a_clock_near_the_jump_accepts_it_at_once() -> None:
    """With the node's sim clock (use_sim_time, or another input of the node) at the new
    timeline, the first message after the gap is within 1 s of it and accepted."""
    v = InputValidator("/speed", _Speed, now_ns=lambda: 5_400 * MS)
    v.accept(msg(2_500 * MS))
    assert v.accept(msg(5_500 * MS)) == 5_500 * MS
    assert v.rejected == 0
