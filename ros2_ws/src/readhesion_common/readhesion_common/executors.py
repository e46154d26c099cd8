"""Executor choice, with a fallback where rclpy has no EventsExecutor (Humble)."""

from __future__ import annotations

import os

from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor


def make_executor(context: Context | None = None, prefer_events: bool = True) -> Executor:
    """The EventsExecutor where the installed rclpy has it, else a SingleThreadedExecutor.

    The EventsExecutor is several times cheaper per callback (ROS2_TOOLCHAIN.md: 7.1 kHz against
    0.72 kHz for a 5-node ring in one process) but lives in rclpy.experimental since Jazzy.
    READHESION_EXECUTOR=single in the environment picks the SingleThreadedExecutor anyway.
    """
    choice = os.environ.get("READHESION_EXECUTOR", "events")
    if choice not in ("events", "single"):
        raise ValueError(f"READHESION_EXECUTOR = {choice!r}: must be 'events' or 'single'")
    if prefer_events and choice == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def executor_kind(executor: Executor) -> str:
    """Short name of an executor's class, for run summaries."""
    return type(executor).__name__
