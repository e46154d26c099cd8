"""health_cdr writes what rclpy writes for health_array, in canonical form (zeroed padding)."""

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import deserialize_message, serialize_message

from readhesion_common.cdr import canonical
from readhesion_common.diagnostics import HealthSchedule, health_array, health_cdr

TYPE = "diagnostic_msgs/msg/DiagnosticArray"
CASES = [
    (1_000_000_000, "controller", 1000, 0, "", 1000, ""),  # OK
    (2_500_000_000, "plant", 5, 3, "stamp 12 ns after the newest state (ü)", 7, ""),  # WARN
    (3_000_000_001, "encoder", 0, 0, "", 0, "/x: not published, y is not finite"),  # ERROR
    (0, "a", 1, 2, "bc", 3, "d"),  # one-byte strings: every alignment case
    (123, "ab", 1, 1, "", 3, ""),
]


@pytest.mark.parametrize("case", CASES)
def test_health_cdr_is_rclpy_serialisation(case: tuple) -> None:
    data = health_cdr(*case)
    assert canonical(TYPE, data) == data  # zero padding, length a multiple of 4
    assert canonical(TYPE, serialize_message(health_array(*case))) == data
    msg = deserialize_message(data, DiagnosticArray)
    assert msg == health_array(*case)


def test_levels_follow_problem_then_rejections() -> None:
    levels = [deserialize_message(health_cdr(*c), DiagnosticArray).status[0].level for c in CASES]
    assert levels[:3] == [DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR]


def test_schedule_each_sim_second_from_one() -> None:
    schedule = HealthSchedule()
    sent = [t for t in range(0, 3_000_000_001, 1_000_000) if schedule.on_step(t)]
    assert sent == [1_000_000_000, 2_000_000_000, 3_000_000_000]
