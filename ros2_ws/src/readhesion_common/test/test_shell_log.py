"""ThrottledLog: one line per level and period, the rest counted into the next line."""

from __future__ import annotations

import time

from readhesion_common.shell import ThrottledLog


class _Lines:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def warning(self, text: str) -> None:
        self.lines.append(("warning", text))

    def error(self, text: str) -> None:
        self.lines.append(("error", text))


def test_one_line_per_period_and_level_with_skipped_count() -> None:
    sink = _Lines()
    log = ThrottledLog(sink, period_s=0.05)
    for i in range(100):
        log("warning", f"bad {i}")
    log("error", "broken")
    assert sink.lines == [("warning", "bad 0"), ("error", "broken")]
    time.sleep(0.06)
    log("warning", "bad again")
    assert sink.lines[-1] == ("warning", "bad again (99 similar lines left out)")
