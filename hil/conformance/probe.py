"""The kit's hands on the wire: single messages, whole periods and broken frames.

A :class:`Probe` drives an open, handshaken :class:`~hil.dut.dut_process.DutSession`
frame by frame, as no normal run does: it re-sends a period, leaves a frame out,
corrupts a CRC, truncates a frame, and waits a fixed time for an answer that must not
come. Everything goes over the session's real link (a pty, a socket, a CAN bus).
"""

from __future__ import annotations

import struct
import time

from drivers.cobs import cobs_encode
from drivers.framing import DELIMITER, crc16, encode_frame
from drivers.protocol import (FLAG_LOCKSTEP, Actuation, Command, Committed, Control, Hello,
                              Ident, IdentBuild, IdentCaps, MsgId, Nack, ParamValue)

#: how long the probe waits for an answer that should come, and for one that should not
ANSWER_TIMEOUT_S = 1.0
SILENCE_S = 0.3


class Probe:
    def __init__(self, dut):
        self.dut = dut
        self.link = dut.link
        #: serial frames can be written raw (bad CRC, truncated); CAN frames sent raw
        self.serial = hasattr(self.link, "write_raw")

    # --- messages
    def drain(self, quiet_s: float = 0.05) -> list:
        """Whatever the DUT still sends, until it is quiet for ``quiet_s``."""
        got = []
        while (msg := self.link.recv(quiet_s)) is not None:
            got.append(msg)
        return got

    def hello(self, flags: int = FLAG_LOCKSTEP, ts_ns: int = 100_000):
        """HELLO once; (IDENT, IDENT_CAPS, IDENT_BUILD), None for each that did not come."""
        self.drain()
        self.link.send(Hello(ts_ns=ts_ns, flags=flags))
        ident = caps = build = None
        deadline = time.monotonic() + 3 * ANSWER_TIMEOUT_S
        while time.monotonic() < deadline:
            msg = self.link.recv(0.05)
            if isinstance(msg, Ident) and ident is None:
                ident = msg
                if msg.version < 2:
                    deadline = min(deadline, time.monotonic() + SILENCE_S)
            elif isinstance(msg, IdentCaps):
                caps = msg
            elif isinstance(msg, IdentBuild):
                build = msg
            if ident is not None and caps is not None and build is not None:
                break
        return ident, caps, build

    def request(self, msg, timeout_s: float = ANSWER_TIMEOUT_S):
        """A PARAM_SET / PARAM_GET; its PARAM_VALUE or NACK for that parameter, or None."""
        self.link.send(msg)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            answer = self.link.recv(left)
            if isinstance(answer, ParamValue) and answer.pid == msg.pid:
                return answer
            if isinstance(answer, Nack) and answer.msg_id == msg.ID:
                return answer
        return None

    def commit(self, timeout_s: float = ANSWER_TIMEOUT_S):
        """CONTROL COMMIT; COMMITTED, the NACK of CONTROL, or None."""
        self.link.send(Control(command=Command.COMMIT))
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            answer = self.link.recv(left)
            if isinstance(answer, Committed) or (isinstance(answer, Nack)
                                                 and answer.msg_id == MsgId.CONTROL):
                return answer
        return None

    def reset(self) -> None:
        self.drain(0.01)
        self.link.send(Control(command=Command.RESET))

    # --- periods
    def period(self, msgs, timeout_s: float = ANSWER_TIMEOUT_S) -> Actuation | None:
        """Send one period's group; the ACTUATION with its seq, or None within the time."""
        self.link.send_batch(msgs)
        return self.answer(msgs[-1].seq, timeout_s)

    def answer(self, seq: int, timeout_s: float) -> Actuation | None:
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.link.recv(left)
            if isinstance(msg, Actuation) and msg.seq == seq:
                return msg
        return None

    # --- broken frames
    def send_bad_crc(self, msg, flip_byte: int = 1) -> bool:
        """``msg`` with one payload byte changed and the CRC of the original (serial
        only: on CAN the controller drops a bad CRC in hardware). False: not possible."""
        if not self.serial:
            return False
        body = bytes([int(msg.ID)]) + msg.pack()
        bad = bytearray(body)
        bad[flip_byte] ^= 0x5A
        self.link.write_raw(cobs_encode(bytes(bad) + struct.pack("<H", crc16(body)))
                            + DELIMITER)
        return True

    def send_truncated(self, msg, keep: int = 6) -> None:
        """``msg`` cut short: a serial packet of ``keep`` bytes with its delimiter, or a
        CAN frame whose data length is ``keep``."""
        if self.serial:
            self.link.write_raw(encode_frame(msg)[:keep] + DELIMITER)
        else:
            self.link.send_raw(self.link.base_id + int(msg.ID), msg.pack()[:keep])
