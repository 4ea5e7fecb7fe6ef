"""The table of transports: link specs, how to open each, how to reach a DUT process.

    serial:/dev/ttyUSB0[@BAUD]    serial:loop://   serial:socket://127.0.0.1:5000
    can:virtual:CHANNEL           can:udp_multicast:239.74.163.2
    can:socketcan:vcan0[@BITRATE]   can:udp_multicast:239.74.163.2,base_id=0x200

The same strings are used by the bench file, ``hil dsp-sim --link`` and the CLI. A
bench file's ``[link]`` becomes a typed :class:`LinkSpec` directly (never a string to
parse again). A new transport is one :class:`Transport` entry in :data:`TRANSPORTS`:
how its spec reads, how the bench opens it, and how it links the bench to a DUT
process the bench starts itself. Backends are imported only when used.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Callable

from plant_rt.errors import ConfigError

from drivers.link import Link
from drivers.protocol import DEFAULT_BASE_ID, MAX_BASE_ID

#: what ``{link}`` becomes for a DUT program the bench starts: the one sentence the
#: README, docs/protocol.md section 3, ``hil run --help``, ``hil conformance --help`` and
#: ``pytest --help`` all say (tests/test_conformance.py checks they do)
DUT_LINK_SPECS = ("a DUT program the bench starts gets {link} = serial:/dev/pts/N "
                  "(--link serial, the default for a program of yours), socket:fd:N "
                  "(--link socket, the default for the reference DUTs) or "
                  "can:udp_multicast:GROUP[,base_id=N] (--link can)")


@dataclass(frozen=True)
class LinkSpec:
    kind: str                  # a key of TRANSPORTS
    target: str                # serial URL, or CAN channel
    interface: str = ""        # CAN interface name
    rate: int | None = None    # baud rate / bit rate
    #: CAN: identifier = base_id + message id; None: the default 0x100 (the spec then
    #: leaves it out, as every DUT program of the first v2 expects)
    base_id: int | None = None

    def __str__(self) -> str:
        rate = f"@{self.rate}" if self.rate else ""
        base = f",base_id=0x{self.base_id:x}" if self.base_id not in (None, DEFAULT_BASE_ID) \
            else ""
        if self.interface:
            return f"{self.kind}:{self.interface}:{self.target}{rate}{base}"
        return f"{self.kind}:{self.target}{rate}"


@dataclass
class ChildLink:
    """The bench's end of a link to a DUT process it starts, and the spec for the DUT."""

    link: Link
    dut_spec: str
    #: the pty pair of a serial child (``close_slave`` once the DUT has opened it)
    pty: object = None
    #: a descriptor the DUT process inherits (socket: its end of the pair); ours is
    #: closed once the process has started
    child_fd: int | None = None

    @property
    def pass_fds(self) -> tuple:
        return () if self.child_fd is None else (self.child_fd,)

    def dut_has_opened(self) -> None:
        """From now on a read error means the DUT is gone (drop our copy of its end)."""
        if self.pty is not None:
            self.pty.close_slave()
        self._close_child_fd()

    def _close_child_fd(self) -> None:
        if self.child_fd is not None:
            try:
                os.close(self.child_fd)
            except OSError:
                pass
            self.child_fd = None

    def close(self) -> None:
        if self.pty is not None:
            self.pty.close()
        self._close_child_fd()


@dataclass(frozen=True)
class Transport:
    kind: str
    syntax: str                                        # for error messages
    example: str
    parse: Callable[[str, str, int | None], LinkSpec]  # (whole text, rest, rate)
    open: Callable[[LinkSpec, str], Link]              # (spec, role)
    #: a link to a DUT process started on this machine: (interface, channel, base_id) →
    #: ChildLink; CAN on udp_multicast: "auto" (or the old default group) is the session's
    #: own group
    child: Callable[[str, str, int | None], ChildLink]
    #: a bench file's [link] table (url, baudrate, interface, channel, bitrate) → spec
    from_table: Callable[[dict], LinkSpec]


def _parse_serial(text: str, rest: str, rate: int | None) -> LinkSpec:
    return LinkSpec("serial", rest, rate=rate)


def _open_serial(spec: LinkSpec, role: str) -> Link:
    from drivers.serial_link import SerialLink
    return SerialLink(spec.target, baudrate=spec.rate or 3_000_000, role=role)


def _serial_child(interface: str, channel: str, base_id: int | None = None) -> ChildLink:
    from drivers.serial_link import PtyPair
    pair = PtyPair()
    return ChildLink(pair.master_link("bench"), f"serial:{pair.slave_path}", pair)


def _parse_can(text: str, rest: str, rate: int | None) -> LinkSpec:
    interface, sep, channel = rest.partition(":")
    if not sep or not interface or not channel:
        raise ConfigError(f"link {text!r}: a CAN link needs an interface and a channel, "
                          "e.g. can:udp_multicast:239.74.163.2 or can:socketcan:vcan0")
    return LinkSpec("can", channel, interface=interface, rate=rate)


def check_base_id(value, where: str) -> int:
    """A CAN base identifier: every message id (0x01 … 0x7F) on top of it must stay an
    11-bit identifier."""
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_BASE_ID:
        raise ConfigError(f"{where} = {value!r}: a CAN base identifier must be an integer "
                          f"0 … 0x{MAX_BASE_ID:x} (identifier = base_id + message id, 11 bit)")
    return value


def _split_base_id(text: str, rest: str) -> tuple[str, int | None]:
    """``…,base_id=0x200`` at the end of a CAN spec → (the rest, 0x200)."""
    rest, sep, option = rest.partition(",")
    if not sep:
        return rest, None
    key, _, value = option.partition("=")
    try:
        number = int(value, 0)
    except ValueError:
        number = None
    if key != "base_id" or number is None:
        raise ConfigError(f"link {text!r}: after the CAN channel only ,base_id=N is allowed "
                          "(e.g. can:udp_multicast:239.74.163.2,base_id=0x200)")
    return rest, check_base_id(number, f"link {text!r}: base_id")


def _open_can(spec: LinkSpec, role: str) -> Link:
    from drivers.can_link import CanLink
    return CanLink(spec.interface, spec.target, bitrate=spec.rate, role=role,
                   base_id=DEFAULT_BASE_ID if spec.base_id is None else spec.base_id)


def _can_child(interface: str, channel: str, base_id: int | None = None) -> ChildLink:
    # udp_multicast: the session's own group unless one was given by hand; the DUT
    # process joins it through its spec (drivers/can_channels.py), and learns a base id
    # other than 0x100 from it (",base_id=0x200")
    from drivers.can_channels import child_channel
    spec = LinkSpec("can", child_channel(interface, channel), interface=interface,
                    base_id=base_id)
    return ChildLink(_open_can(spec, "bench"), str(spec))


def _parse_socket(text: str, rest: str, rate: int | None) -> LinkSpec:
    kind, _, number = rest.partition(":")
    if kind != "fd" or not number.isdigit() or rate is not None:
        raise ConfigError(f"link {text!r}: a socket link is socket:fd:N, the descriptor a "
                          "DUT process inherits from the bench that started it")
    return LinkSpec("socket", rest)


def _open_socket(spec: LinkSpec, role: str) -> Link:
    from drivers.serial_link import SerialLink, _FdPort
    fd = int(spec.target.partition(":")[2])
    try:
        os.set_blocking(fd, False)
    except OSError as err:
        raise ConfigError(f"link {spec}: descriptor {fd} is not open here ({err}): a "
                          "socket link is only for a DUT process the bench starts") from None
    return SerialLink(str(spec), role=role, port=_FdPort(fd))


def _socket_child(interface: str, channel: str, base_id: int | None = None) -> ChildLink:
    """A Unix-domain stream socket pair: the same COBS frames as a pty, without the
    pty's line discipline and its kernel work queue (a polled round trip here: 16 µs
    against 80–100 µs over a pty, docs/performance.md). For DUT processes on this
    machine only."""
    import socket
    from drivers.serial_link import SerialLink, _FdPort
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    bench_fd, dut_fd = ours.detach(), theirs.detach()
    os.set_blocking(bench_fd, False)
    os.set_inheritable(dut_fd, True)
    link = SerialLink(f"socket:fd:{bench_fd}", role="bench", port=_FdPort(bench_fd))
    return ChildLink(link, f"socket:fd:{dut_fd}", child_fd=dut_fd)


def _socket_table(table: dict) -> LinkSpec:
    raise ConfigError("[link] type = \"socket\" connects only a DUT process the bench "
                      "starts itself (--link socket); a board is reached over serial or can")


TRANSPORTS: dict[str, Transport] = {t.kind: t for t in (
    Transport("serial", "serial:URL[@BAUD]", "serial:/dev/ttyUSB0@3000000", _parse_serial,
              _open_serial, _serial_child,
              lambda t: LinkSpec("serial", t["url"], rate=t.get("baudrate"))),
    Transport("can", "can:INTERFACE:CHANNEL[@BITRATE][,base_id=N]",
              "can:udp_multicast:239.74.163.2",
              _parse_can, _open_can, _can_child,
              lambda t: LinkSpec("can", t["channel"], interface=t["interface"],
                                 rate=t.get("bitrate"), base_id=t.get("base_id"))),
    Transport("socket", "socket:fd:N", "socket:fd:5", _parse_socket, _open_socket,
              _socket_child, _socket_table),
)}
KINDS = tuple(TRANSPORTS)


def transport(kind: str) -> Transport:
    try:
        return TRANSPORTS[kind]
    except KeyError:
        raise ConfigError(f"link type {kind!r} is not supported: choose one of "
                          f"{', '.join(TRANSPORTS)}") from None


def parse_link_spec(text: str) -> LinkSpec:
    """Parse ``KIND:REST[@RATE]`` with the syntax of that transport."""
    kind, sep, rest = str(text).partition(":")
    if not sep or kind not in TRANSPORTS or not rest:
        forms = " or ".join(f"'{t.syntax}' (e.g. {t.example})" for t in TRANSPORTS.values())
        raise ConfigError(f"link {text!r} is not a link spec: use {forms}")
    base_id = None
    if kind == "can":
        rest, base_id = _split_base_id(text, rest)
    rate = None
    if "@" in rest:
        rest, _, rate_text = rest.rpartition("@")
        try:
            rate = int(rate_text)
        except ValueError:
            raise ConfigError(f"link {text!r}: rate {rate_text!r} after '@' must be an "
                              "integer (baud or bit/s)") from None
        if rate <= 0:
            raise ConfigError(f"link {text!r}: rate must be > 0")
    spec = TRANSPORTS[kind].parse(text, rest, rate)
    return replace(spec, base_id=base_id) if base_id is not None else spec


def open_link(spec: LinkSpec | str, role: str = "bench") -> Link:
    """Open the link a spec names (backends imported only when used)."""
    if isinstance(spec, str):
        spec = parse_link_spec(spec)
    return transport(spec.kind).open(spec, role)


def open_child_link(kind: str, interface: str = "", channel: str = "",
                    base_id: int | None = None) -> ChildLink:
    """A link to a DUT process this bench will start: a fresh pty, or a CAN bus (on
    udp_multicast a group no other live session on this host uses, unless ``channel``
    names one by hand; :mod:`drivers.can_channels`)."""
    return transport(kind).child(interface, channel, base_id)
