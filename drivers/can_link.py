"""CAN transport over python-can: any interface/channel/bitrate python-can accepts
(``virtual``, ``udp_multicast``, ``socketcan``, vendor adapters).

Each protocol message is one classic CAN frame with the 11-bit identifier
``base_id + message id`` and its 8-byte payload (docs/protocol.md, drivers/pmsm_hil.dbc).
python-can's ``Message`` defaults to extended identifiers: we always set
``is_extended_id=False``. On ``udp_multicast`` a sender also receives its own
frames; the role filter of :class:`~drivers.link.Link` drops them.
"""

from __future__ import annotations

from .errors import FrameError, LinkError, UnknownIdError, require
from .link import Link
from .protocol import MESSAGE_TYPES, Message, decode

DEFAULT_BASE_ID = 0x100


def _can():
    return require("can", "python-can", "CAN link")


class CanLink(Link):
    """Protocol messages as classic CAN frames on a python-can bus."""

    def __init__(self, interface: str, channel: str, bitrate: int | None = None,
                 base_id: int = DEFAULT_BASE_ID, role: str = "bench", fd: bool = False):
        super().__init__(role)
        self.name = f"can:{interface}:{channel}"
        self.base_id = base_id
        self.fd = fd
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

    def _send(self, msg: Message) -> None:
        can = _can()
        frame = can.Message(arbitration_id=self.base_id + int(msg.ID), data=msg.pack(),
                            is_extended_id=False, is_fd=self.fd, bitrate_switch=self.fd)
        try:
            self._bus.send(frame, timeout=1.0)
        except can.CanError as err:
            raise LinkError(f"{self.name}: send failed: {err}") from err

    def _recv_internal(self, timeout_s):
        can = _can()
        try:
            frame = self._bus.recv(timeout=timeout_s)
        except (can.CanError, OSError) as err:
            raise LinkError(f"{self.name}: receive failed: {err}") from err
        if frame is None:
            return None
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
        self._bus.send(can.Message(arbitration_id=arbitration_id, data=data,
                                   is_extended_id=is_extended_id))

    def _shutdown(self) -> None:
        try:
            self._bus.shutdown()
        except Exception:  # noqa: BLE001
            pass
