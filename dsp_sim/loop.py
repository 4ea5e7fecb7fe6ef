"""The simulated DSP's compiled serial loop: bytes in, one ACTUATION frame out per sample.

:func:`dsp_sim.process.serve` decodes every frame into a message object and handles it in
Python — tens of microseconds per period, most of a 100 µs period at 10 kHz. Here the
period frames (REFERENCE, TRUTH_*, SENSOR_POS, SENSOR_CUR) are split, checked and
assembled, the controller runs on the sample (timed around its step, as in the
reference path) and the answer is framed, all in one numba call
(:func:`dsp_sim.kernels.feed`); the answers are written once. Everything else — HELLO, CONTROL, PARAM_*, a bad CRC, garbage — goes through the
reference decoder and :meth:`SimulatedDsp.handle`, counted by the link as ``recv``
counts it: the two paths share the state machine, so they answer alike
(tests/test_dsp_loop.py feeds both the same bytes).
"""

from __future__ import annotations

import logging
import os

import numpy as np

from drivers import fd_kernels as FD
from drivers.errors import FrameError
from drivers.framing import MAX_PACKET, decode_packet, encode_frame
from drivers.wire_kernels import ByteQueue

from dsp_sim import kernels as K

log = logging.getLogger("dsp_sim.process")

#: the kernel comes back to Python after this much silence (the idle clock, signals:
#: a SIGINT or SIGTERM handler runs within this time)
WAIT_SLICE_MS = 100


class CompiledDspLoop:
    """A :class:`~dsp_sim.process.SimulatedDsp` fed raw bytes (no I/O of its own: tests
    drive it directly; :func:`serve_compiled` connects it to a serial link)."""

    def __init__(self, dsp, link=None):
        self.dsp = dsp
        self.link = link            # counts what the reference decoder judges (optional)
        self.rx = ByteQueue()
        self.tx = np.zeros(1 << 16, dtype=np.uint8)
        self.raw = np.zeros(16, dtype=np.uint8)
        self.f64 = np.zeros(1)
        #: frames taken, frames answered, over-long runs dropped (kernels.C_*)
        self.counts = np.zeros(3, dtype=np.int64)
        self.clock = np.zeros(2, dtype=np.int64)      # timespec scratch for the kernel
        self.pfd = np.zeros(2, dtype=np.int32)        # struct pollfd for the kernel
        self.stopped = False

    def feed(self, data: bytes) -> bytes:
        """Take ``data``; return the bytes to write back (answers, IDENT, PARAM_VALUE …)."""
        rx, dsp = self.rx, self.dsp
        rx.push(data)
        out = []
        tx_n = 0
        while not self.stopped:
            result, rx.start, end, tx_n = K.feed(rx.buf, rx.start, rx.end, dsp.asm, dsp.meas,
                                                 self.raw, self.f64, self.tx, tx_n,
                                                 self.counts, dsp.c, dsp.x, dsp.out,
                                                 self.clock)
            if result == K.NEED_BYTES:
                rx.trim(MAX_PACKET)
                break
            if result == K.TX_FULL:
                out.append(self.tx[:tx_n].tobytes())
                tx_n = 0
                continue
            packet = rx.buf[rx.start:end].tobytes()      # FOR_PYTHON
            rx.start = end + 1
            reply = self._reference(packet)
            if reply is None:
                continue
            if tx_n:                                       # keep the order of answers
                out.append(self.tx[:tx_n].tobytes())
                tx_n = 0
            out.append(reply)
        if tx_n:
            out.append(self.tx[:tx_n].tobytes())
        self._count()
        return b"".join(out)

    def _reference(self, packet: bytes) -> bytes | None:
        """One packet the kernel did not take, through the readable path."""
        if self.link is not None:
            msg = self.link.judge(decode_packet, packet)
        else:
            try:
                msg = decode_packet(packet)
            except FrameError:                     # (CrcError too): dropped
                return None
        if msg is None:
            return None
        reply = self.dsp.handle(msg)
        if reply == "stop":
            self.stopped = True
            return None
        if reply is None:
            return None
        replies = reply if isinstance(reply, tuple) else (reply,)
        if self.link is not None:
            self.link.stats.sent += len(replies)
        return b"".join(encode_frame(m) for m in replies)

    def _count(self) -> None:
        if self.link is not None:
            self.link.stats.received += int(self.counts[K.C_TAKEN])
            self.link.stats.sent += int(self.counts[K.C_ANSWERED])
        self.rx.overruns += int(self.counts[K.C_OVERRUNS])
        self.counts[:] = 0

    def serve_fd(self, link, idle_timeout_s: float | None) -> int:
        """Serve ``link`` through its descriptor in :func:`dsp_sim.kernels.serve` (reads,
        periods and writes in numba), coming back here only for what the reference path
        handles, a write that waits, a failed read and, every :data:`WAIT_SLICE_MS`
        of silence, the idle clock and signals. Returns 0 after STOP, 4 on the idle
        time-out; link loss raises LinkError, worded by the link's own read or write."""
        rx, dsp, fd = self.rx, self.dsp, link.fileno
        spin_ns = int(getattr(link, "spin_s", 0.0) * 1e9) if not os.get_blocking(fd) else -1
        quiet_s = 0.0
        while not self.stopped:
            result, rx.start, rx.end, a, b = K.serve(
                fd, rx.buf, rx.start, rx.end, dsp.asm, dsp.meas, self.raw, self.f64,
                self.tx, self.counts, dsp.c, dsp.x, dsp.out, self.clock, self.pfd,
                spin_ns, WAIT_SLICE_MS)
            self._count()
            if result == K.S_IDLE:
                quiet_s = quiet_s + WAIT_SLICE_MS / 1e3 if a == 0 else WAIT_SLICE_MS / 1e3
                if idle_timeout_s is not None and quiet_s >= idle_timeout_s:
                    log.error("no frame for %.1f s: bench gone, exiting", idle_timeout_s)
                    return 4
                continue
            quiet_s = 0.0
            if result == K.FOR_PYTHON:
                packet = rx.buf[rx.start:a].tobytes()
                rx.start = a + 1
                reply = self._reference(packet)
                if reply:
                    link.write_raw(reply)
            elif result == K.S_WRITE_STUCK:
                link.write_raw(self.tx[a:b].tobytes())     # waits, or raises LinkError
            else:                                          # S_READ_FAILED: ask again
                data = link.read_available(0)              # raises LinkError if gone
                if data:
                    rx.push(data)
        return 0


def warm_up_compiled(dsp, frames: bytes) -> None:
    """Compile (or load) :func:`feed`'s and :func:`serve`'s kernels on a throw-away
    socket pair, so that the first real sample does not pay it."""
    loop = CompiledDspLoop(dsp)
    loop.feed(frames)
    if FD.AVAILABLE:
        import socket
        a, b = socket.socketpair()
        with a, b:
            b.setblocking(False)
            a.sendall(frames)
            rx = loop.rx
            K.serve(b.fileno(), rx.buf, rx.start, rx.end, dsp.asm, dsp.meas, loop.raw,
                    loop.f64, loop.tx, loop.counts, dsp.c, dsp.x, dsp.out, loop.clock,
                    loop.pfd, 0, 0)


def serve_compiled(link, dsp, idle_timeout_s: float | None = None) -> int:
    """:func:`dsp_sim.process.serve` on a serial link, with the compiled period path. Same
    exit codes: 0 after STOP, 4 on the idle time-out (link loss raises LinkError)."""
    loop = CompiledDspLoop(dsp, link)
    pending = link.take_buffered()
    if FD.AVAILABLE:
        if pending:
            answer = loop.feed(pending)
            if answer:
                link.write_raw(answer)
        return 0 if loop.stopped else loop.serve_fd(link, idle_timeout_s)
    while True:
        answer = loop.feed(pending) if pending else b""
        if answer:
            link.write_raw(answer)
        if loop.stopped:
            return 0
        pending = link.read_available(idle_timeout_s)
        if not pending and idle_timeout_s is not None:
            log.error("no frame for %.1f s: bench gone, exiting", idle_timeout_s)
            return 4

