"""One CPU per real-time session on this host: the bench loop and its DUT process share
it, no other session's loop does.

Why share at all: on the 2-core machines we measured, a DUT blocked in select() on its
own idle core answered 50–100 µs late (the core has to be woken), while a DUT woken on
the bench's core runs at once when the bench yields — 10 kHz went from 11–27 % to
0.03–0.3 % late periods (docs/performance.md). Why one per session: two spinning
real-time loops on one CPU would take turns with each other's deadlines. A CPU is
claimed by an ``flock`` on ``<tempdir>/pmsm-hil-cpu/cpu<N>.lock`` for as long as the
target lives; the kernel drops the lock of a process that dies, so a killed session
never keeps its CPU.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from plant_rt.errors import ConfigError

LOCK_DIR_NAME = "pmsm-hil-cpu"


def lock_dir() -> Path:
    return Path(tempfile.gettempdir()) / LOCK_DIR_NAME


@dataclass
class CpuClaim:
    """A CPU this process holds for its real-time loop; ``release`` is idempotent."""

    cpu: int
    _fd: int | None = field(default=None, repr=False)

    def release(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)                       # closing drops the flock

    @property
    def held(self) -> bool:
        return self._fd is not None


def check_cpu(cpu) -> None:
    """A CPU this process may run on, or ConfigError naming the ones it may."""
    allowed = sorted(os.sched_getaffinity(0))
    if isinstance(cpu, bool) or not isinstance(cpu, int) or cpu not in allowed:
        raise ConfigError(f"cpu = {cpu!r} is not a CPU this process may run on: choose one "
                          f"of {', '.join(map(str, allowed))}")


def claim_cpu(folder: Path | None = None) -> CpuClaim | None:
    """The highest-numbered CPU this process may use that no other live session holds,
    or None when every one is held (the loop then runs unpinned) or locks cannot be
    taken here (not POSIX, no writable temp folder)."""
    try:
        import fcntl
    except ImportError:
        return None
    folder = folder or lock_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    for cpu in sorted(os.sched_getaffinity(0), reverse=True):
        try:
            fd = os.open(folder / f"cpu{cpu}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return CpuClaim(cpu, fd)
    return None
