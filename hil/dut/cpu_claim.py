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

Lockstep sessions claim too, differently: a lockstep period is a ping-pong (the bench
waits while the DUT computes, then the other way round), and each end polls its link
before it blocks, so a polling session keeps two cores busy. Two polling sessions on a
2-core host took turns with each other's polls: E7 took 15.5 s each instead of 2.9 s
alone; with one polling and one blocking, 2.4 s and 4.2 s. So a lockstep session polls
only when it holds one of the host's ``cpus // 2`` poll slots (``spin<N>.lock``, same
folder), and otherwise blocks in ``select()`` at once.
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
    return _claim_first("cpu", sorted(os.sched_getaffinity(0), reverse=True), folder)


def claim_poll_slot(folder: Path | None = None) -> CpuClaim | None:
    """One of this host's ``cpus // 2`` lockstep poll slots that no other live session
    holds (``cpu`` is the slot's number), or None: every slot is held, the host has one
    CPU, or locks cannot be taken here. Without a slot a lockstep session does not poll."""
    return _claim_first("spin", range(len(os.sched_getaffinity(0)) // 2), folder)


def _claim_first(kind: str, numbers, folder: Path | None) -> CpuClaim | None:
    try:
        import fcntl
    except ImportError:
        return None
    folder = folder or lock_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    for n in numbers:
        try:
            fd = os.open(folder / f"{kind}{n}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return CpuClaim(n, fd)
    return None
