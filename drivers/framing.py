"""Serial framing: COBS-stuffed [id | 8-byte payload | CRC-16] followed by 0x00.

CRC: CRC-16/CCITT-FALSE — polynomial 0x1021, initial value 0xFFFF, no reflection,
no final XOR (check value 0x29B1 for b"123456789"), transmitted little-endian,
computed over the id byte and the payload. ``binascii.crc_hqx`` computes it in C.
"""

from __future__ import annotations

import binascii
import struct

from drivers.cobs import CobsDecodeError, cobs_decode, cobs_encode
from drivers.errors import FrameError
from drivers.protocol import PAYLOAD_BYTES, Message, decode

DELIMITER = b"\x00"
RAW_BYTES = 1 + PAYLOAD_BYTES + 2           # id + payload + CRC
WIRE_BYTES = RAW_BYTES + 1 + 1              # + COBS overhead + delimiter (for ≤ 254 bytes)
MAX_PACKET = 64                             # longer runs without a delimiter are garbage


class CrcError(FrameError):
    """The frame decoded but its CRC does not match (corrupted bytes)."""


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def encode_frame(msg: Message) -> bytes:
    body = bytes((msg.ID,)) + msg.pack()
    return cobs_encode(body + struct.pack("<H", crc16(body))) + DELIMITER


def decode_frame(packet: bytes) -> Message:
    """One packet (delimiter removed) → message; CrcError / FrameError when bad."""
    try:
        raw = cobs_decode(packet)
    except CobsDecodeError as err:
        raise FrameError(f"framing error: {err}") from err
    if len(raw) != RAW_BYTES:
        raise FrameError(f"framing error: frame of {len(raw)} bytes, expected {RAW_BYTES}")
    body, (crc,) = raw[:-2], struct.unpack("<H", raw[-2:])
    if crc16(body) != crc:
        raise CrcError(f"CRC mismatch: received 0x{crc:04x}, computed 0x{crc16(body):04x}")
    return decode(body[0], body[1:])


def decode_packet(packet: bytes) -> Message:
    """What arrived between two delimiters → message (an empty one is a framing error)."""
    if not packet:
        raise FrameError("framing error: empty frame (two delimiters in a row)")
    return decode_frame(packet)


class Deframer:
    """Incremental splitter: feed arbitrary byte chunks, get complete packets back.

    Bytes before the first delimiter after start-up (a partial frame) come out as
    one packet, which then fails to decode and is counted as a framing error.
    A run of more than MAX_PACKET bytes without a delimiter is discarded
    (``overruns``).
    """

    def __init__(self):
        self._buf = bytearray()
        self.overruns = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        packets = []
        while True:
            i = self._buf.find(0)
            if i < 0:
                if len(self._buf) > MAX_PACKET:
                    self.overruns += 1
                    del self._buf[:]
                return packets
            packets.append(bytes(self._buf[:i]))
            del self._buf[: i + 1]

    @property
    def pending_bytes(self) -> int:
        """Bytes of an unfinished packet held."""
        return len(self._buf)

    def take(self) -> bytes:
        """The bytes of an unfinished packet, removed from the buffer."""
        data = bytes(self._buf)
        del self._buf[:]
        return data
