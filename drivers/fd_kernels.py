"""Reading, writing and waiting on a file descriptor from inside a numba kernel (libc).

Why: a DUT loop that leaves compiled code for every read and every write pays Python's
call overhead several times a period. Measured for the simulated DSP at 10 kHz with the
bench on the same CPU: its answer came 75 µs (p50) after the sample, against 34 µs for
the C firmware's host build, whose loop is the same work in C; most of the difference
was the Python around the kernel (select, read, the byte queue, write).

These kernels see no ``errno``. They never decide an error: a failed call, a time-out
or a signal (``EINTR``) returns a code, and the Python caller repeats the call itself
(``os.read`` and friends raise with the system's own words) or runs its signal handlers.
The descriptor's order of bytes is the kernel's only contract: nothing is read ahead
or dropped here.
"""

from __future__ import annotations

import os
import sys

from numba import njit, types

#: poll(2) event bits (Linux, BSD, macOS agree)
POLLIN, POLLOUT = 1, 4
#: read_some results besides a byte count (≥ 0)
FAILED, TIMED_OUT = -1, -2

# (fd, buffer address, byte count) → ssize_t; (struct pollfd *, nfds, ms) → int
_read = types.ExternalFunction("read", types.intp(types.int32, types.intp, types.uintp))
_write = types.ExternalFunction("write", types.intp(types.int32, types.intp, types.uintp))
_poll = types.ExternalFunction("poll", types.int32(types.intp, types.uint64, types.int32))
_sched_yield = types.ExternalFunction("sched_yield", types.int32())
_clock_gettime = types.ExternalFunction("clock_gettime",
                                        types.int32(types.int32, types.intp))
CLOCK_MONOTONIC = 1

#: ``HIL_FD_KERNELS=0``: both ends read and write their descriptor from Python, as before
#: these kernels (the same bytes; benchmarks/realtime.py measures both ways in one run)
ENV = "HIL_FD_KERNELS"
#: a ``struct pollfd`` is (int fd, short events, short revents): an int32[2] array whose
#: second element holds events in its low half, which only holds on a little-endian host
AVAILABLE = sys.byteorder == "little" and sys.platform != "win32" and \
    os.environ.get(ENV, "1") != "0"


@njit(cache=True, nogil=True)
def monotonic_ns(ts):
    """time.perf_counter_ns() inside a kernel; ``ts`` is an int64[2] scratch array."""
    _clock_gettime(CLOCK_MONOTONIC, ts.ctypes.data)
    return ts[0] * 1_000_000_000 + ts[1]


@njit(cache=True, nogil=True)
def wait_for(fd, events, pfd, wait_ms):
    """poll(2) one descriptor: 1 ready (or hung up: the read or write says which), 0 on
    the time-out, < 0 on an error or a signal."""
    pfd[0] = fd
    pfd[1] = events                      # revents (the high half) cleared too
    return _poll(pfd.ctypes.data, 1, wait_ms)


@njit(cache=True, nogil=True)
def read_some(fd, buf, pos, pfd, clock, spin_ns, wait_ms):
    """Read what is there into buf[pos:]: a byte count (0: end of file after poll said
    ready), TIMED_OUT after ``wait_ms`` with nothing, FAILED (Python asks again).

    ``spin_ns`` < 0: the descriptor blocks, so it is read only once poll(2) says so.
    Else it is read at once, then polled for up to ``spin_ns``, handing the CPU to any
    other runnable task between two tries (``sched_yield``, as
    :func:`drivers.link.give_way`); a read of 0 bytes before poll(2) is an empty tty
    (VMIN 0), not an end of file, as :meth:`SerialLink._spin_read` reads it."""
    room = buf.size - pos
    if spin_ns >= 0:                     # non-blocking: what is there costs no poll
        n = _read(fd, buf.ctypes.data + pos, room)
        if n > 0:
            return n
    if spin_ns > 0:
        t_end = monotonic_ns(clock) + spin_ns
        while True:
            n = _read(fd, buf.ctypes.data + pos, room)
            if n > 0:
                return n
            if monotonic_ns(clock) >= t_end:
                break
            _sched_yield()
    r = wait_for(fd, POLLIN, pfd, wait_ms)
    if r == 0:
        return TIMED_OUT
    if r < 0:
        return FAILED
    n = _read(fd, buf.ctypes.data + pos, room)
    return n if n >= 0 else FAILED


@njit(cache=True, nogil=True)
def write_all(fd, buf, n, pfd, wait_ms):
    """Write buf[:n], waiting up to ``wait_ms`` for room each time the descriptor is
    full; returns how many bytes went (< n: Python writes the rest and says why)."""
    off = 0
    while off < n:
        w = _write(fd, buf.ctypes.data + off, n - off)
        if w > 0:
            off += w
            continue
        if wait_for(fd, POLLOUT, pfd, wait_ms) <= 0:
            break
    return off
