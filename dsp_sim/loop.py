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

import numpy as np

from drivers.errors import FrameError
from drivers.framing import MAX_PACKET, decode_packet, encode_frame
from drivers.wire_kernels import ByteQueue

from dsp_sim import kernels as K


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
        self.counts = np.zeros(2, dtype=np.int64)     # frames taken, frames answered
        self.clock = np.zeros(2, dtype=np.int64)      # timespec scratch for the kernel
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
            self.link.stats.received += int(self.counts[0])
            self.link.stats.sent += int(self.counts[1])
        self.counts[:] = 0


def serve_compiled(link, dsp, idle_timeout_s: float | None = None) -> int:
    """:func:`dsp_sim.process.serve` on a serial link, with the compiled period path. Same
    exit codes: 0 after STOP, 4 on the idle time-out (link loss raises LinkError)."""
    log = logging.getLogger("dsp_sim.process")
    loop = CompiledDspLoop(dsp, link)
    pending = link.take_buffered()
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

