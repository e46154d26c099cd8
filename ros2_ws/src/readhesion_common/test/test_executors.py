"""Executor choice: EventsExecutor where rclpy has it, READHESION_EXECUTOR=single overrides."""

from __future__ import annotations

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from readhesion_common.executors import executor_kind, make_executor


def test_environment_override_and_bad_value(monkeypatch: pytest.MonkeyPatch) -> None:
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        monkeypatch.setenv("READHESION_EXECUTOR", "single")
        assert isinstance(make_executor(context), SingleThreadedExecutor)
        monkeypatch.setenv("READHESION_EXECUTOR", "events")
        kind = executor_kind(make_executor(context))
        assert kind in ("EventsExecutor", "SingleThreadedExecutor")  # fallback on Humble
        monkeypatch.setenv("READHESION_EXECUTOR", "fast")
        with pytest.raises(ValueError, match="READHESION_EXECUTOR = 'fast'"):
            make_executor(context)
    finally:
        rclpy.shutdown(context=context)
