"""CAN transport over python-can: any interface/channel/bitrate python-can accepts
(``virtual``, ``udp_multicast``, ``socketcan``, vendor adapters).

Each protocol message is one classic CAN frame with the 11-bit identifier
``base_id + message id`` and its 8-byte payload (docs/protocol.md, drivers/pmsm_hil.dbc).
python-can's ``Message`` defaults to extended identifiers: we always set
``is_extended_id=False``.

``udp_multicast`` needs two things of this link (docs/protocol.md, "Session isolation
on CAN"): its socket hears only the group it joined (``IP_MULTICAST_ALL`` off: Linux
otherwise delivers every group joined by any socket on the host on the same port), and
it drops its own frames, which a sender on ``udp_multicast`` always receives back:
each one is matched against what this link sent and counted in ``stats.echoes``, never
as an error. A bench that receives more IDENTs than it sent HELLOs counts the surplus
as ``foreign_frames`` (another session's DUT) and drops it.
"""

from __future__ import annotations

import logging
import socket
import time
from collections import Counter

from drivers.errors import FrameError, LinkError, UnknownIdError, require
from drivers.link import Link, give_way
from drivers.protocol import DEFAULT_BASE_ID, MESSAGE_TYPES, Message, MsgId, decode

log = logging.getLogger(__name__)

#: Linux ``IP_MULTICAST_ALL`` (include/uapi/linux/in.h); the socket module lacks it
IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)
#: distinct own frames awaiting their echo, at most (a bench answers every period: a few
#: are pending at a time; past this something swallowed the echoes and the book restarts)
MAX_PENDING_ECHOES = 4096


def _can():
    return require("can", "python-can", "CAN link")


class CanLink(Link):
    """Protocol messages as classic CAN frames on a python-can bus."""

    #: a bus other sessions may share: frames of theirs are told apart (foreign_frames)
    shared_bus = True
    #: poll the bus this long for a frame before blocking in python-can's recv (as
    #: :attr:`SerialLink.spin_s`)
    spin_s = 0.0

    def __init__(self, interface: str, channel: str, bitrate: int | None = None,
                 base_id: int = DEFAULT_BASE_ID, role: str = "bench", fd: bool = False):
        super().__init__(role)
        self.name = f"can:{interface}:{channel}"
        self.base_id = base_id
        self.fd = fd
        #: own frames sent, not yet heard back: (id, extended, data) → count (only on
        #: udp_multicast, the interface that loops a sender's frames back to it)
        self._pending_echoes: Counter | None = Counter() if interface == "udp_multicast" \
            else None
        self._hellos_sent = 0
        self._idents_received = 0
        can = _can()
        kwargs = {"interface": interface, "channel": channel}
        if bitrate:
            kwargs["bitrate"] = bitrate
        if fd:
            kwargs["fd"] = True
        try:
            self._bus = can.Bus(**kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as err:
            self._closed = True
            hint = ""
            if interface == "udp_multicast":
                hint = (" — udp_multicast needs a multicast route on the interface it uses, "
                        "e.g. `ip route add 239.0.0.0/8 dev lo`, and the python-can[multicast] "
                        "extra (msgpack)")
            elif interface == "socketcan":
                hint = " — is the interface up? (`ip link set CHANNEL up`; vcan needs the vcan module)"
            raise LinkError(f"cannot open CAN bus {interface}:{channel}: {err}{hint}") from err
        if interface == "udp_multicast":
            self._hear_own_group_only()

    def _hear_own_group_only(self) -> None:
        """Turn ``IP_MULTICAST_ALL`` off: receive the joined group only (Linux)."""
        sock = getattr(getattr(self._bus, "_multicast", None), "_socket", None)
        if sock is None or sock.family != socket.AF_INET:
            return
        try:
            sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)
        except OSError as err:      # not Linux: a socket hears only its groups there
            log.debug("%s: IP_MULTICAST_ALL not set: %s", self.name, err)

    def _expect_echo(self, frame) -> None:
        pending = self._pending_echoes
        if pending is None:
            return
        if len(pending) >= MAX_PENDING_ECHOES:
            log.warning("%s: %d own frames never came back; forgetting them", self.name,
                        sum(pending.values()))
            pending.clear()
        pending[(frame.arbitration_id, frame.is_extended_id, bytes(frame.data))] += 1

    def _is_own_echo(self, frame) -> bool:
        pending = self._pending_echoes
        if not pending:
            return False
        key = (frame.arbitration_id, frame.is_extended_id, bytes(frame.data))
        n = pending.get(key)
        if not n:
            return False
        if n == 1:
            del pending[key]
        else:
            pending[key] = n - 1
        return True

    def _send(self, msg: Message) -> None:
        can = _can()
        frame = can.Message(arbitration_id=self.base_id + int(msg.ID), data=msg.pack(),
                            is_extended_id=False, is_fd=self.fd, bitrate_switch=self.fd)
        self._expect_echo(frame)
        try:
            self._bus.send(frame, timeout=1.0)
        except can.CanError as err:
            raise LinkError(f"{self.name}: send failed: {err}") from err
        if msg.ID == MsgId.HELLO:
            self._hellos_sent += 1

    def _recv_internal(self, timeout_s):
        deadline = None if timeout_s is None else time.perf_counter() + timeout_s
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.perf_counter())
            frame = self._recv_frame(remaining)
            if frame is None:
                return None
            if self._is_own_echo(frame):
                self.stats.echoes += 1
                continue
            msg = self._decode(frame)
            if msg.ID == MsgId.IDENT and self.role == "bench":
                self._idents_received += 1
                if self._idents_received > self._hellos_sent:
                    self.foreign_frame(f"IDENT {msg.firmware!r} beyond the "
                                       f"{self._hellos_sent} HELLO(s) this bench sent: "
                                       f"another session's DUT on {self.name}")
                    continue
            return msg

    def _recv_frame(self, timeout_s):
        can = _can()
        try:
            if self.spin_s > 0 and timeout_s != 0:
                t_end = time.perf_counter() + (self.spin_s if timeout_s is None
                                               else min(self.spin_s, timeout_s))
                while True:
                    frame = self._bus.recv(timeout=0.0)
                    if frame is not None:
                        return frame
                    if time.perf_counter() >= t_end:
                        break
                    give_way()
                if timeout_s is not None:
                    timeout_s = max(0.0, timeout_s - self.spin_s)
            return self._bus.recv(timeout=timeout_s)
        except (can.CanError, OSError) as err:
            raise LinkError(f"{self.name}: receive failed: {err}") from err

    def _decode(self, frame) -> Message:
        if frame.is_error_frame or frame.is_remote_frame:
            raise FrameError(f"framing error: {'error' if frame.is_error_frame else 'remote'} "
                             f"frame on id 0x{frame.arbitration_id:x}")
        msg_id = frame.arbitration_id - self.base_id
        if frame.is_extended_id or msg_id not in MESSAGE_TYPES:
            raise UnknownIdError(f"unknown CAN identifier 0x{frame.arbitration_id:x}"
                                 f"{' (extended)' if frame.is_extended_id else ''}")
        return decode(msg_id, bytes(frame.data))

    def send_raw(self, arbitration_id: int, data: bytes, is_extended_id: bool = False) -> None:
        """Put an arbitrary frame on the bus (fault-injection tests)."""
        can = _can()
        frame = can.Message(arbitration_id=arbitration_id, data=data,
                            is_extended_id=is_extended_id)
        self._expect_echo(frame)
        self._bus.send(frame)

    def _shutdown(self) -> None:
        try:
            self._bus.shutdown()
        except Exception:  # noqa: BLE001
            pass
