"""Real-time scheduling settings: refusals are one line naming the setting; nothing half-way.
The kernel calls are injected, so these tests change nothing in the test process."""

from __future__ import annotations

import errno
import os

import pytest

from readhesion_common import rt_sched
from readhesion_common.rt_sched import RealtimeRefusedError, apply_realtime, parse_cpus


def refuse(*_: object) -> None:
    raise PermissionError(errno.EPERM, os.strerror(errno.EPERM))


def nothing(*_: object) -> None:
    return None


def test_fifo_refused_with_reason() -> None:
    with pytest.raises(RealtimeRefusedError, match=r"--rt-priority 10: SCHED_FIFO not permitted"):
        apply_realtime(10, setscheduler=refuse, mlockall=nothing)


def test_mlockall_refused_with_reason() -> None:
    def no_memory() -> None:
        raise OSError(errno.ENOMEM, os.strerror(errno.ENOMEM))

    with pytest.raises(RealtimeRefusedError, match="mlockall: not permitted"):
        apply_realtime(10, setscheduler=nothing, mlockall=no_memory)


def test_priority_and_cpu_ranges() -> None:
    with pytest.raises(RealtimeRefusedError, match=r"--rt-priority 0: must be in \[1, 99\]"):
        apply_realtime(0, setscheduler=nothing, mlockall=nothing)
    with pytest.raises(RealtimeRefusedError, match="this machine has CPUs"):
        apply_realtime(cpus=[os.cpu_count() or 1], setaffinity=nothing)
    with pytest.raises(RealtimeRefusedError, match="must be like"):
        parse_cpus("a-b")
    assert parse_cpus("0-2,5") == [0, 1, 2, 5]


def test_settings_reported_when_granted() -> None:
    """With the calls granted the report is what the process has (here: unchanged policy,
    since the injected calls do nothing) and whether memory was locked."""
    calls: list[object] = []
    settings = apply_realtime(
        20,
        cpus=[0],
        setscheduler=lambda *a: calls.append(("fifo", a[2].sched_priority)),
        setaffinity=lambda *a: calls.append(("cpus", list(a[1]))),
        mlockall=lambda: calls.append("mlockall"),
        cpu_latency=False,
    )
    assert calls == [("cpus", [0]), ("fifo", 20), "mlockall"]
    assert settings["mlockall"] is True
    assert settings["policy"] in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR")


def test_cpu_latency_request_held_with_a_priority_and_reported(monkeypatch) -> None:
    """With a priority the 0 us CPU latency request is held (once per process); where the
    device cannot be opened the run goes on and the settings say why."""
    monkeypatch.setattr(rt_sched, "_held_latency_fd", None)
    opened: list[int] = []

    def fake_open() -> int:
        opened.append(1)
        return 99

    settings = apply_realtime(20, setscheduler=nothing, mlockall=nothing, open_latency=fake_open)
    assert settings["cpu_dma_latency_us"] == 0 and "cpu_dma_latency_note" not in settings
    apply_realtime(20, setscheduler=nothing, mlockall=nothing, open_latency=fake_open)
    assert opened == [1]  # held once, not reopened
    monkeypatch.setattr(rt_sched, "_held_latency_fd", None)
    settings = apply_realtime(
        20, setscheduler=nothing, mlockall=nothing, open_latency=lambda: refuse()
    )
    assert settings["cpu_dma_latency_us"] is None
    assert settings["cpu_dma_latency_note"] == "/dev/cpu_dma_latency: Operation not permitted"
    no_priority = apply_realtime(cpus=None, open_latency=fake_open)
    assert no_priority["cpu_dma_latency_us"] is None and opened == [1]
