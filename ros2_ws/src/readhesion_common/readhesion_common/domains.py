"""Exclusive ROS domain ids for concurrent test processes and campaign runs (no rclpy here).

Each holder takes an advisory lock on a file named after the domain id, so two processes on
one machine never share a domain while both are alive; the lock dies with its process. A
released lease removes its file (while still holding the lock); a taker checks after locking
that its file is still the one at that path, so removal never lets two holders in.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO

# Fast DDS maps a domain id to UDP ports 7400 + 250 * id; ids above 101 leave the 16-bit
# port range for some participant ids, so the usable set is 0..101. 0 is left to the user.
FIRST_DOMAIN = 1
LAST_DOMAIN = 101
LOCK_DIR = Path(os.environ.get("READHESION_DOMAIN_LOCK_DIR", "/tmp/readhesion_domains"))


@dataclass
class DomainLease:
    """A domain id held exclusively until release() or process exit."""

    domain_id: int
    _handle: IO[str]
    path: Path | None = None
    exclusive: bool = True
    """False for a domain the user chose that another local holder already has."""

    def release(self) -> None:
        """Give the domain back and remove its lock file."""
        if not self._handle.closed:
            if self.path is not None and self.exclusive:
                with contextlib.suppress(OSError):
                    self.path.unlink()
            if self.exclusive:
                fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()

    def environment(self) -> dict[str, str]:
        """Environment variables that put a child process on this domain, localhost only."""
        return {"ROS_DOMAIN_ID": str(self.domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def _is_current(handle: IO[str], path: Path) -> bool:
    """True if ``path`` still names the file ``handle`` has open."""
    try:
        return os.stat(path).st_ino == os.fstat(handle.fileno()).st_ino
    except FileNotFoundError:
        return False


def _lock(domain_id: int) -> DomainLease | None:
    path = LOCK_DIR / f"{domain_id}.lock"
    handle = open(path, "a")  # noqa: SIM115 - held by the lease
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    if not _is_current(handle, path):  # released and removed between open and lock
        handle.close()
        return None
    handle.truncate(0)
    handle.write(str(os.getpid()))
    handle.flush()
    return DomainLease(domain_id, handle, path)


def domain_from_environment(option: int | None = None) -> int | None:
    """The domain the user asked for: ``option`` (a --domain flag), else ROS_DOMAIN_ID, else
    None (lease a free one). ValueError names a bad value."""
    if option is not None:
        value, where = str(option), "--domain"
    else:
        value, where = os.environ.get("ROS_DOMAIN_ID", "").strip(), "ROS_DOMAIN_ID"
        if not value:
            return None
    if not value.isdigit() or not 0 <= int(value) <= 232:
        raise ValueError(f"{where} = {value!r}: must be an integer in [0, 232]")
    return int(value)


def acquire_domain(hint: str = "", domain_id: int | None = None) -> DomainLease:
    """Lock the first free domain id, searching from a position derived from ``hint``; or,
    with ``domain_id``, that domain (shared, ``exclusive`` False, if another holder has it)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    if domain_id is not None:
        lease = _lock(domain_id)
        if lease is not None:
            return lease
        return DomainLease(domain_id, open(os.devnull), None, exclusive=False)
    span = LAST_DOMAIN - FIRST_DOMAIN + 1
    start = zlib.crc32(f"{hint}:{os.getpid()}".encode()) % span
    for offset in range(span):
        lease = _lock(FIRST_DOMAIN + (start + offset) % span)
        if lease is not None:
            return lease
    raise RuntimeError(f"no free ROS domain id in {FIRST_DOMAIN}..{LAST_DOMAIN}")
