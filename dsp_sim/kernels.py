"""The simulated DSP's per-period work, compiled: sample assembly and the answer.

One state machine, two callers. :class:`dsp_sim.process.SimulatedDsp` calls these kernels
once per typed message (the readable reference path, any link); the compiled loop
(:func:`feed`, used by :mod:`dsp_sim.loop` on a serial link) calls the same kernels on
frames it splits and checks in numba, so a whole period — 3 frames in (E7), 7 with
TRUTH_* (E1), one ACTUATION out — costs a few microseconds instead of tens.

A sample is complete only as REFERENCE (+ 4 TRUTH_* when HELLO asked for them) →
SENSOR_POS → SENSOR_CUR with the same sequence number, all since the last computed
one: REFERENCE and TRUTH carry no sequence number, so order is what tells a fresh value
from a late or reordered one (docs/protocol.md). The state lives in one float64 array
(``A_*`` slots), as a firmware keeps it in a static struct.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from drivers import fd_kernels as FD
from drivers.fd_kernels import monotonic_ns
from drivers.framing import MAX_PACKET, WIRE_BYTES
from drivers.protocol import ACT_FAULT, ACT_OVERRUN, FAULT_BENCH_TRIP, SENSE_TRIPPED, MsgId
from drivers.wire_kernels import (FRAME_OK, find_delimiter, get_f64, get_i32, get_u,
                                  put_frame, put_u, unframe)
from plant_rt import layout as PL

from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import controller_step

# --- assembly state slots ---
A_THETA_REF, A_HAVE_REF, A_TRUTH_EXPECTED, A_TRUTH_SEEN, A_POS_OK, A_POS_SEQ = range(6)
A_HAVE_RAW, A_RAW_COUNT, A_COUNT = 6, 7, 8
A_LAST_SEQ, A_LAST_STATE, A_LAST_FLAGS, A_LAST_HORIZON, A_LAST_LOOP = 9, 10, 11, 12, 13
A_TS_NS, A_PERIODS, A_MISMATCHED, A_CUR_SEQ = 14, 15, 16, 17
#: SENSE_TRIPPED seen: every sample is answered V0 with ACT_FAULT until RESET
A_FAULT = 18
NA = 19
NONE = -1.0                      # "no sequence number yet"
ALL_TRUTH = 0b1111
#: TRUTH_THETA … TRUTH_IQ (ids 0x11 … 0x14) → their slot in the sample
TRUTH_SLOTS = np.array([PL.M_THETA_E, PL.M_OMEGA_E, PL.M_ID, PL.M_IQ], dtype=np.int64)

# on_sensor_cur verdicts
SILENT, ANSWER_AGAIN, COMPUTE = 0, 1, 2
# feed results
NEED_BYTES, FOR_PYTHON, TX_FULL = 0, 1, 2
# serve results (FOR_PYTHON as feed's)
S_IDLE, S_WRITE_STUCK, S_READ_FAILED = 3, 4, 5
#: counts slots: frames taken, frames answered, over-long runs dropped
C_TAKEN, C_ANSWERED, C_OVERRUNS = 0, 1, 2
#: read no more than this into the byte queue at once (room is made for it first)
READ_ROOM = 4096

_REFERENCE, _TRUTH0, _POS, _CUR = (int(MsgId.REFERENCE), int(MsgId.TRUTH_THETA),
                                   int(MsgId.SENSOR_POS), int(MsgId.SENSOR_CUR))
_ACTUATION = int(MsgId.ACTUATION)


def new_state(ts_ns: int) -> np.ndarray:
    asm = np.zeros(NA)
    asm[A_TS_NS] = ts_ns
    reset(asm)
    return asm


@njit(cache=True, nogil=True)
def reset(asm):
    """CONTROL RESET (and every accepted PARAM_SET): forget the sample being assembled,
    the last answer and the encoder history; keep HELLO's settings."""
    asm[A_POS_SEQ] = NONE
    asm[A_PERIODS] = 0.0
    asm[A_LAST_SEQ] = NONE
    asm[A_HAVE_RAW] = 0.0
    asm[A_HAVE_REF] = 0.0
    asm[A_TRUTH_SEEN] = 0.0
    asm[A_POS_OK] = 0.0
    asm[A_FAULT] = 0.0


@njit(cache=True, nogil=True)
def on_reference(asm, theta_ref):
    asm[A_THETA_REF] = theta_ref
    asm[A_HAVE_REF] = 1.0


@njit(cache=True, nogil=True)
def on_truth(asm, meas, which, value):
    """TRUTH_* number ``which`` (0 = θ, 1 = ω, 2 = i_d, 3 = i_q)."""
    meas[TRUTH_SLOTS[which]] = value
    asm[A_TRUTH_SEEN] = float(int(asm[A_TRUTH_SEEN]) | (1 << which))


@njit(cache=True, nogil=True)
def on_sensor_pos(asm, meas, seq, encoder_count, status):
    if status & SENSE_TRIPPED:
        asm[A_FAULT] = 1.0          # the drive tripped: stop switching until RESET
    if asm[A_POS_OK] != 0.0 and seq == asm[A_POS_SEQ]:
        # the same period again (a duplicate, or a re-send after a lost SENSOR_CUR):
        # keep the sample, but what preceded it belongs to it
        asm[A_HAVE_REF] = 0.0
        asm[A_TRUTH_SEEN] = 0.0
        return
    asm[A_POS_SEQ] = seq
    asm[A_POS_OK] = 1.0 if (asm[A_HAVE_REF] != 0.0 and (
        asm[A_TRUTH_EXPECTED] == 0.0 or int(asm[A_TRUTH_SEEN]) == ALL_TRUTH)) else 0.0
    # REFERENCE/TRUTH are consumed by the SENSOR_POS that follows them: a stray late
    # frame can then never pass for the next period's
    asm[A_HAVE_REF] = 0.0
    asm[A_TRUTH_SEEN] = 0.0
    if asm[A_HAVE_RAW] == 0.0:
        count = np.int64(encoder_count)
    else:   # difference modulo 2**32: the 32-bit counter may wrap
        d = (np.int64(encoder_count) - np.int64(asm[A_RAW_COUNT]) + (1 << 31)) % (1 << 32)
        count = np.int64(asm[A_COUNT]) + d - (1 << 31)
    asm[A_COUNT] = count
    asm[A_RAW_COUNT] = encoder_count
    asm[A_HAVE_RAW] = 1.0
    meas[PL.M_ENC_COUNT] = count


@njit(cache=True, nogil=True)
def on_sensor_cur(asm, meas, seq, adc_a, adc_b, vdc_dv):
    """SILENT (a frame of this period lost or out of order: the bench re-sends it or
    counts it late), ANSWER_AGAIN (a re-sent period: the stored answer, the controller
    not run twice) or COMPUTE (a complete sample: run the controller, then answer).
    In the fault state every sample gets V0 with ACT_FAULT (stored, as ANSWER_AGAIN)."""
    if asm[A_FAULT] != 0.0:
        asm[A_POS_OK] = 0.0
        asm[A_LAST_SEQ] = seq
        asm[A_LAST_STATE] = 0.0
        asm[A_LAST_FLAGS] = ACT_FAULT
        asm[A_LAST_LOOP] = 0.0
        asm[A_LAST_HORIZON] = FAULT_BENCH_TRIP      # with ACT_FAULT: the fault code
        return ANSWER_AGAIN
    if asm[A_LAST_SEQ] != NONE and seq == asm[A_LAST_SEQ]:
        asm[A_POS_OK] = 0.0
        return ANSWER_AGAIN
    if seq != asm[A_POS_SEQ] or asm[A_POS_OK] == 0.0:
        asm[A_MISMATCHED] += 1.0
        asm[A_POS_OK] = 0.0
        return SILENT
    asm[A_POS_OK] = 0.0
    meas[PL.M_ADC_A] = adc_a
    meas[PL.M_ADC_B] = adc_b
    meas[PL.M_VDC] = vdc_dv / 10.0
    asm[A_CUR_SEQ] = seq
    return COMPUTE


@njit(cache=True, nogil=True)
def answered(asm, state, out, loop_ns):
    """Store the answer of the sample just computed (the one a re-send gets again); in
    the drive's fault state (``out[O_FAULT]``) ACT_FAULT with the code as the horizon."""
    asm[A_LAST_SEQ] = asm[A_CUR_SEQ]
    asm[A_LAST_STATE] = state
    asm[A_LAST_FLAGS] = ACT_OVERRUN if loop_ns > asm[A_TS_NS] else 0
    fault = out[CL.O_FAULT]
    if fault != 0.0:
        asm[A_LAST_FLAGS] += ACT_FAULT
        asm[A_LAST_HORIZON] = fault
    else:
        asm[A_LAST_HORIZON] = out[CL.O_HORIZON]
    asm[A_LAST_LOOP] = min(loop_ns // 100, 0xFFFF)
    asm[A_PERIODS] += 1.0


@njit(cache=True, nogil=True)
def put_answer(asm, tx, pos, raw):
    """The stored ACTUATION as a frame at tx[pos]; returns the new end."""
    raw[0] = _ACTUATION
    put_u(raw, 1, int(asm[A_LAST_SEQ]), 2)
    put_u(raw, 3, int(asm[A_LAST_STATE]), 1)
    put_u(raw, 4, int(asm[A_LAST_FLAGS]), 1)
    put_u(raw, 5, int(asm[A_LAST_HORIZON]), 2)
    put_u(raw, 7, int(asm[A_LAST_LOOP]), 2)
    return put_frame(tx, pos, raw)


@njit(cache=True, nogil=True)
def feed(rx, start, end, asm, meas, raw, f64, tx, tx_n, counts, c, x, out, clock):
    """Take the frames in rx[start:end]: assemble samples, run the controller on each
    complete one (timed around the step, as the reference path times it) and frame
    its ACTUATION into tx — until a packet needs Python or no whole packet is left.

    Returns (result, start, packet_end, tx_n): FOR_PYTHON (the packet
    rx[start:packet_end] is not a good period frame: decode, count and handle it with
    the reference code, then go on after its delimiter), TX_FULL (take tx[:tx_n] and
    call again with tx_n = 0) or NEED_BYTES. ``counts[0]`` +=
    frames taken, ``counts[1]`` += frames put into tx.
    """
    while True:
        if tx_n + WIRE_BYTES > tx.size:         # (numba checks no bounds: stop in time)
            return TX_FULL, start, start, tx_n
        d = find_delimiter(rx, start, end)
        if d < 0:
            return NEED_BYTES, start, start, tx_n
        if unframe(rx, start, d, raw) != FRAME_OK:
            return FOR_PYTHON, start, d, tx_n
        mid = raw[0]
        if mid == _REFERENCE:
            on_reference(asm, get_f64(raw, 1, f64))
        elif _TRUTH0 <= mid < _TRUTH0 + 4:
            on_truth(asm, meas, mid - _TRUTH0, get_f64(raw, 1, f64))
        elif mid == _POS:
            on_sensor_pos(asm, meas, get_u(raw, 1, 2), get_i32(raw, 3), get_u(raw, 7, 1))
        elif mid == _CUR:
            verdict = on_sensor_cur(asm, meas, get_u(raw, 1, 2), get_u(raw, 3, 2),
                                    get_u(raw, 5, 2), get_u(raw, 7, 2))
            counts[0] += 1
            start = d + 1
            if verdict == COMPUTE:
                t0 = monotonic_ns(clock)
                state = controller_step(c, x, asm[A_THETA_REF], meas, out)
                answered(asm, state, out, monotonic_ns(clock) - t0)
            if verdict != SILENT:
                tx_n = put_answer(asm, tx, tx_n, raw)
                counts[1] += 1
            continue
        else:
            return FOR_PYTHON, start, d, tx_n
        counts[0] += 1
        start = d + 1


@njit(cache=True, nogil=True)
def serve(fd, rx, start, end, asm, meas, raw, f64, tx, counts, c, x, out, clock, pfd,
          spin_ns, wait_ms):
    """:func:`feed` on the descriptor ``fd`` itself: read, answer every period and write
    the answers without leaving numba, until something needs Python.

    Returns (result, start, end, a, b) with the byte queue's new ``start``/``end``:
    FOR_PYTHON (the packet rx[start:a] is not a period frame: the reference path takes
    it, then the queue goes on after its delimiter), S_IDLE (``wait_ms`` without a byte;
    ``a`` = bytes read before it in this call), S_WRITE_STUCK (tx[a:b] could not be
    written within ``wait_ms``) or S_READ_FAILED (an error, an end of file or a signal:
    Python reads again and raises or goes on). ``counts`` as :func:`feed`'s, plus
    ``counts[C_OVERRUNS]``; the answers of a read are written before anything is
    returned, so the order on the wire is the order of the samples."""
    got = 0
    while True:
        result, start, pend, tx_n = feed(rx, start, end, asm, meas, raw, f64, tx, 0,
                                         counts, c, x, out, clock)
        if tx_n:
            sent = FD.write_all(fd, tx, tx_n, pfd, wait_ms)
            if sent < tx_n:
                return S_WRITE_STUCK, start, end, sent, tx_n
        if result == FOR_PYTHON:
            return FOR_PYTHON, start, end, pend, 0
        if result == TX_FULL:
            continue
        # NEED_BYTES: what is left has no delimiter (ByteQueue.trim's rule)
        if end - start > MAX_PACKET:
            counts[C_OVERRUNS] += 1
            start = end
        if start == end:
            start = end = 0
        elif rx.size - end < READ_ROOM:
            rx[:end - start] = rx[start:end]
            end -= start
            start = 0
        n = FD.read_some(fd, rx[:end + READ_ROOM], end, pfd, clock, spin_ns, wait_ms)
        if n > 0:
            end += n
            got += n
        elif n == FD.TIMED_OUT:
            return S_IDLE, start, end, got, 0
        else:
            return S_READ_FAILED, start, end, got, 0
