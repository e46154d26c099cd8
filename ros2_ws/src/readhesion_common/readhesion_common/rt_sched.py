"""Optional real-time scheduling of the process that steps the plant (no rclpy): SCHED_FIFO
at a priority, all memory locked (mlockall), a CPU set. Each is asked of the kernel and
refused with a one-line reason where the machine does not permit it; nothing is applied
half-way silently. Child processes started afterwards inherit the policy and the CPU set
(not the memory lock)."""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
from collections.abc import Callable
from typing import Any

MCL_CURRENT, MCL_FUTURE = 1, 2


def settle_heap() -> int:
    """Collect once, then move every object made so far out of the cyclic collector's reach
    (gc.freeze): a collection during the run then scans only what the run allocates. Set-up
    (rclpy, numba, scipy) leaves about 150 000 objects; a full collection over them takes
    40-100 ms here, 40-100 steps lost in real time. Returns the objects frozen."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class RealtimeRefusedError(ValueError):
    """A requested real-time setting the machine does not permit (one line, the reason)."""


def parse_cpus(text: str) -> list[int]:
    """'0', '1,3' or '0-2' to a sorted list of CPU numbers."""
    cpus: set[int] = set()
    try:
        for part in text.split(","):
            lo, sep, hi = part.partition("-")
            cpus.update(range(int(lo), int(hi) + 1) if sep else [int(lo)])
    except ValueError:
        raise RealtimeRefusedError(f"--cpus {text!r}: must be like 1 or 0,1 or 0-1") from None
    if not cpus or min(cpus) < 0:
        raise RealtimeRefusedError(f"--cpus {text!r}: must name CPUs >= 0")
    return sorted(cpus)


def _mlockall() -> None:
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err))


CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
_held_latency_fd: int | None = None


def _open_cpu_latency() -> int:
    """Ask the kernel's PM QoS for 0 us CPU wake-up latency (what cyclictest does): while the
    file stays open no CPU enters an idle state it cannot leave at once."""
    fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
    try:
        os.write(fd, (0).to_bytes(4, "little", signed=True))
    except OSError:
        os.close(fd)
        raise
    return fd


def hold_cpu_latency(open_latency: Callable[[], int] = _open_cpu_latency) -> str:
    """Hold the 0 us CPU latency request for the rest of this process (every process of the
    run benefits: the request is system-wide); '' once held, else why not (one line). Not
    a refusal: a machine without the device still runs, and summary.json says so."""
    global _held_latency_fd
    if _held_latency_fd is not None:
        return ""
    try:
        _held_latency_fd = open_latency()
    except OSError as exc:
        return f"{CPU_LATENCY_DEVICE}: {exc.strerror or exc}"
    return ""


def current_settings() -> dict[str, Any]:
    """The scheduling policy, priority and CPU set of this process."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
    return {
        "policy": names.get(policy, str(policy)),
        "priority": os.sched_getparam(0).sched_priority,
        "cpus": sorted(os.sched_getaffinity(0)),
    }


def apply_realtime(
    priority: int | None = None,
    cpus: list[int] | None = None,
    lock_memory: bool | None = None,
    setscheduler: Callable[[int, int, Any], None] = os.sched_setscheduler,
    setaffinity: Callable[[int, Any], None] = os.sched_setaffinity,
    mlockall: Callable[[], None] = _mlockall,
    cpu_latency: bool | None = None,
    open_latency: Callable[[], int] = _open_cpu_latency,
) -> dict[str, Any]:
    """Apply the requested settings to this process; return what is in force.

    ``lock_memory`` and ``cpu_latency`` default to on with a priority: a page fault in a FIFO
    thread stalls the step, and so does a CPU that has to leave a halt state (on this VM a
    halted virtual CPU returns through the hypervisor) each time a deadline wakes the loop.
    Raises RealtimeRefusedError naming the setting and the reason (the CPU latency request
    is reported instead: ``cpu_dma_latency_us`` None and ``cpu_dma_latency_note``)."""
    if priority is not None:
        top = os.sched_get_priority_max(os.SCHED_FIFO)
        if not 1 <= priority <= top:
            raise RealtimeRefusedError(f"--rt-priority {priority}: must be in [1, {top}]")
    if cpus:
        available = os.cpu_count() or 1
        if max(cpus) >= available:
            raise RealtimeRefusedError(f"--cpus {cpus}: this machine has CPUs 0..{available - 1}")
        try:
            setaffinity(0, cpus)
        except OSError as exc:
            raise RealtimeRefusedError(f"--cpus {cpus}: not permitted ({exc.strerror})") from None
    if priority is not None:
        try:
            setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            raise RealtimeRefusedError(
                f"--rt-priority {priority}: SCHED_FIFO not permitted ({exc.strerror}; needs "
                "CAP_SYS_NICE or an rtprio limit, ulimit -r)"
            ) from None
    locked = False
    if lock_memory if lock_memory is not None else priority is not None:
        try:
            mlockall()
        except OSError as exc:
            raise RealtimeRefusedError(
                f"mlockall: not permitted ({exc.strerror}; needs CAP_IPC_LOCK or ulimit -l "
                "above the process size)"
            ) from None
        locked = True
    settings = {**current_settings(), "mlockall": locked, "cpu_dma_latency_us": None}
    if cpu_latency if cpu_latency is not None else priority is not None:
        note = hold_cpu_latency(open_latency)
        settings["cpu_dma_latency_us"] = None if note else 0
        if note:
            settings["cpu_dma_latency_note"] = note
    return settings
