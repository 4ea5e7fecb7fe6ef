"""The bench's per-period work on a serial link, compiled: a run of lockstep periods in
one kernel call, a real-time period's turn in one, or the pieces one by one.

``begin_period`` records the start of period k (the plant's true state and the sample's
decoded view, :mod:`hil.run.recorder`), takes the sample and frames it — REFERENCE,
TRUTH_* (ideal sensing), SENSOR_POS, SENSOR_CUR — into one buffer for one ``write``.
``take_answer`` reads the DUT's answer off the link's descriptor and checks it, without
leaving numba, when it is the one expected frame (anything else goes to the reference
path: see its docstring). ``end_period`` steps the plant with the DUT's answer and
records it. ``lockstep_periods`` chains the three, write and read included, for as many
lockstep periods as go the simple way (one good answer each), so that Python is entered
once per live-log block rather than four times a period; ``end_and_begin`` does a
real-time period's turn (step, then the next sample out) in one. Same kernels, same
arithmetic as the readable path of :mod:`hil.targets.emulated` (``_Sender`` + the
recorder called from Python), which stays the reference: tests/test_wire_kernels.py
checks that both write the same bytes and record the same numbers.

A sample field that does not fit its wire field (a NaN count, an ADC code past 16 bits)
makes ``begin_period`` return −1: the caller then sends through the reference path,
which raises the error with its wording.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from drivers import fd_kernels as FD
from drivers.framing import MAX_PACKET, WIRE_BYTES
from drivers.protocol import ACT_FAULT, MsgId
from drivers.wire_kernels import (FRAME_OK, find_delimiter, get_u, put_f64, put_frame, put_u,
                                  unframe)
from plant_rt import layout as PL
from plant_rt.kernel import plant_sample, plant_step

from hil.run.recorder import (R_LOOP_TIME_DUT, R_RESPONSE, record_answer, record_plant,
                              record_sample)

_REFERENCE, _TRUTH0 = int(MsgId.REFERENCE), int(MsgId.TRUTH_THETA)
_POS, _CUR = int(MsgId.SENSOR_POS), int(MsgId.SENSOR_CUR)
_ACTUATION = int(MsgId.ACTUATION)
# take_answer results
GOT, NOT_SIMPLE, NOTHING, READ_FAILED = 0, 1, 2, 3
#: an answer's fields as take_answer leaves them: seq, state, flags, horizon, loop time
A_SEQ, A_STATE, A_FLAGS, A_HORIZON, A_LOOP = range(5)
_TRUTH_SLOTS = (PL.M_THETA_E, PL.M_OMEGA_E, PL.M_ID, PL.M_IQ)
# lockstep_periods: why it came back (with the period it stopped at)
ALL_DONE, TRIPPED, NOT_FRAMED, WRITE_SHORT, ANSWER_ASIDE = range(5)
#: what lockstep_periods (and end_and_begin) leave in ``out``: when period k's frames
#: went (ns, the perf_counter clock), bytes framed and written, take_answer's result and
#: rx end, the trip code
O_SENT_NS, O_FRAMED, O_WRITTEN, O_RESULT, O_RX_END, O_TRIP = range(6)
#: bytes of one period's frames, at most (7 frames)
PERIOD_TX_BYTES = 7 * WIRE_BYTES


@njit(cache=True, nogil=True)
def _fits_u16(x):
    return np.isfinite(x) and 0 <= int(x) <= 0xFFFF


@njit(cache=True, nogil=True)
def frame_sample(tx, k, theta_ref_k, meas, truth, status, raw, f64):
    """The frames of period k's sample into tx[0:]; their byte count, or −1 when a
    value does not fit its field (the reference path then says which)."""
    count = meas[PL.M_ENC_COUNT]
    vdc_dv = np.rint(meas[PL.M_VDC] * 10.0) if np.isfinite(meas[PL.M_VDC]) else -1.0
    if not (np.isfinite(count) and _fits_u16(meas[PL.M_ADC_A]) and
            _fits_u16(meas[PL.M_ADC_B]) and 0.0 <= vdc_dv <= 65535.0):
        return -1
    seq = k % 65536
    raw[0] = _REFERENCE
    put_f64(raw, 1, theta_ref_k, f64)
    pos = put_frame(tx, 0, raw)
    if truth:
        for i in range(4):
            raw[0] = _TRUTH0 + i
            put_f64(raw, 1, meas[_TRUTH_SLOTS[i]], f64)
            pos = put_frame(tx, pos, raw)
    raw[0] = _POS
    put_u(raw, 1, seq, 2)
    put_u(raw, 3, np.int64(count) % (np.int64(1) << 32), 4)    # the 32-bit counter
    put_u(raw, 7, status, 1)
    put_u(raw, 8, 0, 1)
    pos = put_frame(tx, pos, raw)
    raw[0] = _CUR
    put_u(raw, 1, seq, 2)
    put_u(raw, 3, int(meas[PL.M_ADC_A]), 2)
    put_u(raw, 5, int(meas[PL.M_ADC_B]), 2)
    put_u(raw, 7, int(vdc_dv), 2)
    return put_frame(tx, pos, raw)


@njit(cache=True, nogil=True)
def begin_period(row, state, prm, meas, view, c, theta_ref_k, load_t, load_v, k, truth,
                 tx, raw, f64):
    """Record the start of period k, take its sample, frame it; bytes to write (or −1)."""
    record_plant(row, state, theta_ref_k, load_t, load_v)
    plant_sample(state, prm, meas)
    record_sample(row, view, c, theta_ref_k, meas)
    return frame_sample(tx, k, theta_ref_k, meas, truth, 0, raw, f64)


@njit(cache=True, nogil=True)
def end_period(row, state, prm, chosen, horizon, fault, loop_time_us, load_t, load_v, meas):
    """Step the plant with ``chosen`` (the answer, or the held state), record the answer;
    the plant's trip code (0: none)."""
    row[R_LOOP_TIME_DUT] = loop_time_us
    trip = plant_step(state, prm, chosen, load_t, load_v, meas)
    record_answer(row, chosen, horizon, state[PL.S_APPLIED], fault)
    return trip


@njit(cache=True, nogil=True)
def take_answer(fd, rx, end, raw, fields, pfd, clock, seq, spin_ns, wait_ms):
    """Read from ``fd`` into rx[end:] until a whole packet is in; GOT when rx holds
    exactly one good ACTUATION frame for ``seq`` (its fields in ``fields``, the buffer
    then empty), else NOT_SIMPLE (another frame, a bad one, more than one, or more than
    MAX_PACKET bytes without a delimiter, checked after every read as the reference
    deframer checks: the caller hands rx[:end] to the reference path, which judges and
    counts each), NOTHING (``wait_ms`` passed, over all reads of the call; a partial
    packet may be in rx[:end]) or READ_FAILED (an error, an end of file or a signal: the
    reference path reads again and says which). Returns (result, end)."""
    t_end = FD.monotonic_ns(clock) + wait_ms * 1_000_000
    while True:
        d = find_delimiter(rx, 0, end)
        if d >= 0:
            if d + 1 != end or unframe(rx, 0, d, raw) != FRAME_OK or raw[0] != _ACTUATION \
                    or get_u(raw, 1, 2) != seq or raw[3] > 7:
                return NOT_SIMPLE, end
            fields[A_SEQ] = seq
            fields[A_STATE] = raw[3]
            fields[A_FLAGS] = raw[4]
            fields[A_HORIZON] = get_u(raw, 5, 2)
            fields[A_LOOP] = get_u(raw, 7, 2)
            return GOT, 0
        if end > MAX_PACKET:        # the reference deframer drops such a run: let it
            return NOT_SIMPLE, end
        left_ms = max(0, (t_end - FD.monotonic_ns(clock)) // 1_000_000) if end else wait_ms
        n = FD.read_some(fd, rx, end, pfd, clock, spin_ns, left_ms)
        if n > 0:
            end += n
        elif n == FD.TIMED_OUT:
            return NOTHING, end
        else:
            return READ_FAILED, end


@njit(cache=True, nogil=True)
def lockstep_periods(k0, k1, rec, state, prm, meas, view, c, theta_ref, load_t, load_v,
                     truth, tx, raw, f64, fd, rx, fields, pfd, clock, spin_ns, wait_ms, out):
    """Lockstep periods k0 … k1−1, each recorded, framed, written, answered and stepped
    here, while each goes the simple way. Returns (k, why): ALL_DONE with k = k1, or
    the period k where it stopped — TRIPPED (k stepped; the plant tripped, its code in
    ``out``), NOT_FRAMED (k recorded, a field does not fit: nothing written), WRITE_SHORT
    (k's frames written only in part: Python writes the rest and says why) or
    ANSWER_ASIDE (k's frames out; take_answer gave what ``out`` says — the caller goes
    on as after :func:`take_answer`). The answer's response time is measured from just
    before the write, as the Python loop measures it."""
    for k in range(k0, k1):
        row = rec[k]
        n = begin_period(row, state, prm, meas, view, c, theta_ref[k], load_t, load_v, k,
                         truth, tx, raw, f64)
        if n < 0:
            return k, NOT_FRAMED
        sent_ns = FD.monotonic_ns(clock)
        out[O_SENT_NS] = sent_ns
        out[O_FRAMED] = n
        w = FD.write_all(fd, tx, n, pfd, wait_ms)
        out[O_WRITTEN] = w
        if w < n:
            return k, WRITE_SHORT
        result, end = take_answer(fd, rx, 0, raw, fields, pfd, clock, k % 65536, spin_ns,
                                  wait_ms)
        out[O_RESULT] = result
        out[O_RX_END] = end
        if result != GOT:
            return k, ANSWER_ASIDE
        row[R_RESPONSE] = (FD.monotonic_ns(clock) - sent_ns) / 1e3
        if fields[A_FLAGS] & ACT_FAULT:         # (horizon holds the fault code)
            horizon, fault = np.nan, float(fields[A_HORIZON])
        else:
            horizon, fault = float(fields[A_HORIZON]), 0.0
        trip = end_period(row, state, prm, fields[A_STATE], horizon, fault,
                          fields[A_LOOP] / 10.0, load_t, load_v, meas)
        if trip:
            out[O_TRIP] = trip
            return k, TRIPPED
    return k1, ALL_DONE


@njit(cache=True, nogil=True)
def end_and_begin(rec, k, more, state, prm, chosen, horizon, fault, loop_time_us, meas,
                  view, c, theta_ref, load_t, load_v, truth, tx, raw, f64, fd, pfd, clock,
                  wait_ms, out):
    """A real-time period's turn: step the plant with period k's ``chosen`` state and
    record it (:func:`end_period`), then, when ``more``, record and frame period k+1
    (:func:`begin_period`) and write its frames. Returns the plant's trip code (0: none;
    nothing of k+1 done then); ``out`` holds k+1's framed byte count (−1: a field does
    not fit, nothing written), the bytes written (fewer: Python writes the rest and says
    why) and when the write began (O_SENT_NS)."""
    out[O_FRAMED] = 0
    out[O_WRITTEN] = 0
    trip = end_period(rec[k], state, prm, chosen, horizon, fault, loop_time_us, load_t,
                      load_v, meas)
    if trip or not more:
        return trip
    n = begin_period(rec[k + 1], state, prm, meas, view, c, theta_ref[k + 1], load_t,
                     load_v, k + 1, truth, tx, raw, f64)
    out[O_FRAMED] = n
    if n < 0:
        return 0
    out[O_SENT_NS] = FD.monotonic_ns(clock)
    out[O_WRITTEN] = FD.write_all(fd, tx, n, pfd, wait_ms)
    return 0
