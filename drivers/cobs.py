"""Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999) for serial framing.

COBS removes every 0x00 from a packet at a cost of at most one byte per 254,
so 0x00 can delimit frames: after any corruption the receiver resynchronises
at the next delimiter.
"""

from __future__ import annotations


class CobsDecodeError(ValueError):
    """The bytes between two delimiters are not a valid COBS encoding."""


def cobs_encode(data: bytes) -> bytes:
    """Encode ``data``; the result contains no 0x00 (add the delimiter yourself)."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS packet (without its delimiter)."""
    out = bytearray()
    i, n = 0, len(data)
    if n == 0:
        raise CobsDecodeError("empty COBS packet")
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsDecodeError(f"0x00 inside a COBS packet at byte {i}")
        end = i + code
        if end > n:
            raise CobsDecodeError(f"COBS block at byte {i} runs past the packet end "
                                  f"({code - 1} bytes announced, {n - i - 1} left)")
        block = data[i + 1:end]
        if 0 in block:
            raise CobsDecodeError(f"0x00 inside a COBS packet near byte {i}")
        out += block
        i = end
        if code < 255 and i < n:
            out.append(0)
    return bytes(out)
