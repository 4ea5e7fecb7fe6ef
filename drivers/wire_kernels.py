"""The serial frame format of :mod:`drivers.framing`, compiled: bytes in preallocated
buffers, no Python objects per frame.

Why a second implementation: at 10 kHz the readable codec (one ``Message`` object,
``struct``, COBS in Python and one ``write`` per frame) cost most of the 100 µs period
on both ends of the link. These kernels write a whole period's frames into one buffer
for one ``write``, and split and check received bytes without leaving numba.

:mod:`drivers.framing` stays the reference: tests/test_wire_kernels.py checks that both
give the same bytes for every message and the same verdict (good frame, bad CRC, bad
COBS) for every packet. Anything but a good 13-byte frame is left to the reference
path, so every error is still counted and worded in one place (:class:`drivers.link.Link`).

A frame on the wire: COBS(id | 8-byte payload | CRC-16 little-endian) + 0x00 — 11 raw
bytes, 12 after COBS (no run reaches 254 bytes), 13 with the delimiter.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from drivers.framing import RAW_BYTES, WIRE_BYTES

PACKET_BYTES = WIRE_BYTES - 1           # a good packet between delimiters: 12 bytes
assert RAW_BYTES == 11 and PACKET_BYTES == 12


def _crc_table() -> np.ndarray:
    """CRC-16/CCITT-FALSE (poly 0x1021, MSB first) lookup table, as binascii.crc_hqx."""
    table = np.zeros(256, dtype=np.uint16)
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table[byte] = crc & 0xFFFF
    return table


_CRC_TABLE = _crc_table()


@njit(cache=True, nogil=True)
def crc16(raw, n):
    """CRC-16/CCITT-FALSE of raw[0:n] (initial value 0xFFFF, no final XOR)."""
    crc = 0xFFFF
    for i in range(n):
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ raw[i]) & 0xFF]
    return crc


@njit(cache=True, nogil=True)
def put_frame(buf, pos, raw):
    """Append the frame of raw[0:9] (id + payload) at buf[pos]; return the new end.

    Fills raw[9:11] with the CRC first, then COBS-encodes the 11 bytes and adds the
    delimiter (13 bytes written).
    """
    crc = crc16(raw, RAW_BYTES - 2)
    raw[RAW_BYTES - 2] = crc & 0xFF
    raw[RAW_BYTES - 1] = crc >> 8
    code_at = pos
    pos += 1
    code = 1
    for i in range(RAW_BYTES):
        b = raw[i]
        if b == 0:
            buf[code_at] = code
            code_at = pos
            pos += 1
            code = 1
        else:
            buf[pos] = b
            pos += 1
            code += 1
    buf[code_at] = code
    buf[pos] = 0
    return pos + 1


@njit(cache=True, nogil=True)
def put_u(raw, at, value, nbytes):
    """Little-endian unsigned (or two's-complement signed) integer into raw[at:at+n]."""
    v = np.int64(value)
    for i in range(nbytes):
        raw[at + i] = (v >> (8 * i)) & 0xFF


@njit(cache=True, nogil=True)
def put_f64(raw, at, value, scratch):
    """float64 little-endian into raw[at:at+8]; ``scratch`` is a float64[1] array."""
    scratch[0] = value
    b = scratch.view(np.uint8)
    for i in range(8):
        raw[at + i] = b[i]


@njit(cache=True, nogil=True)
def get_u(raw, at, nbytes):
    v = np.int64(0)
    for i in range(nbytes):
        v |= np.int64(raw[at + i]) << (8 * i)
    return v


@njit(cache=True, nogil=True)
def get_i32(raw, at):
    v = get_u(raw, at, 4)
    return v - (np.int64(1) << 32) if v >= (np.int64(1) << 31) else v


@njit(cache=True, nogil=True)
def get_f64(raw, at, scratch):
    b = scratch.view(np.uint8)
    for i in range(8):
        b[i] = raw[at + i]
    return scratch[0]


#: unframe verdicts
FRAME_OK, FRAME_OTHER = 0, 1


@njit(cache=True, nogil=True)
def unframe(src, start, end, raw):
    """COBS-decode the packet src[start:end] (delimiter excluded) into raw[0:11].

    FRAME_OK when it is a good frame (12 bytes, valid COBS, CRC matches); FRAME_OTHER
    for anything else — which the caller hands to the reference decoder
    (:func:`drivers.framing.decode_frame`) so that the error is counted and worded there.
    """
    if end - start != PACKET_BYTES:
        return FRAME_OTHER
    i = start
    n = 0
    while i < end:
        code = src[i]
        if code == 0 or i + code > end:
            return FRAME_OTHER
        for j in range(i + 1, i + code):
            b = src[j]
            if b == 0 or n >= RAW_BYTES:
                return FRAME_OTHER
            raw[n] = b
            n += 1
        i += code
        if code < 255 and i < end:
            if n >= RAW_BYTES:
                return FRAME_OTHER
            raw[n] = 0
            n += 1
    if n != RAW_BYTES:
        return FRAME_OTHER
    crc = crc16(raw, RAW_BYTES - 2)
    if raw[RAW_BYTES - 2] != (crc & 0xFF) or raw[RAW_BYTES - 1] != (crc >> 8):
        return FRAME_OTHER
    return FRAME_OK


@njit(cache=True, nogil=True)
def find_delimiter(src, start, end):
    """Index of the first 0x00 in src[start:end], or -1."""
    for i in range(start, end):
        if src[i] == 0:
            return i
    return -1


class ByteQueue:
    """Received bytes not yet split into packets, in one preallocated numpy buffer.

    Same rule as :class:`drivers.framing.Deframer`: a run of more than MAX_PACKET bytes
    without a delimiter is dropped (``overruns``).
    """

    def __init__(self, capacity: int = 1 << 16):
        self.buf = np.zeros(capacity, dtype=np.uint8)
        self.start = 0
        self.end = 0
        self.overruns = 0

    def push(self, data: bytes) -> None:
        n = len(data)
        if self.start == self.end:
            self.start = self.end = 0
        if self.end + n > self.buf.size:
            pending = self.end - self.start
            if pending + n > self.buf.size:     # a huge burst: grow (never drop bytes)
                bigger = np.zeros(max(2 * self.buf.size, pending + n), dtype=np.uint8)
                bigger[:pending] = self.buf[self.start:self.end]
                self.buf = bigger
            else:
                self.buf[:pending] = self.buf[self.start:self.end]
            self.start, self.end = 0, pending
        self.buf[self.end:self.end + n] = np.frombuffer(data, dtype=np.uint8)
        self.end += n

    def trim(self, max_packet: int) -> None:
        """After the kernel took what it could: drop an over-long undelimited run."""
        if self.end - self.start > max_packet and \
                find_delimiter(self.buf, self.start, self.end) < 0:
            self.overruns += 1
            self.start = self.end = 0
