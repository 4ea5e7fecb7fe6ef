"""Open a link from a spec string — the table of backends, imported lazily.

    serial:/dev/ttyUSB0[@BAUD]    serial:loop://   serial:socket://127.0.0.1:5000
    can:virtual:CHANNEL           can:udp_multicast:239.74.163.2
    can:socketcan:vcan0[@BITRATE]

The same strings are used by the bench file, ``hil dsp-sim --link`` and the CLI.
"""

from __future__ import annotations

from dataclasses import dataclass

from plant_rt.errors import ConfigError

from .link import Link

KINDS = ("serial", "can")


@dataclass(frozen=True)
class LinkSpec:
    kind: str                  # "serial" | "can"
    target: str                # serial URL, or CAN channel
    interface: str = ""        # CAN interface name
    rate: int | None = None    # baud rate / bit rate

    def __str__(self) -> str:
        rate = f"@{self.rate}" if self.rate else ""
        if self.kind == "serial":
            return f"serial:{self.target}{rate}"
        return f"can:{self.interface}:{self.target}{rate}"


def parse_link_spec(text: str) -> LinkSpec:
    """Parse ``serial:URL[@BAUD]`` or ``can:INTERFACE:CHANNEL[@BITRATE]``."""
    kind, sep, rest = str(text).partition(":")
    if not sep or kind not in KINDS or not rest:
        raise ConfigError(f"link {text!r} is not a link spec: use 'serial:URL[@BAUD]' "
                          "(e.g. serial:/dev/ttyUSB0@3000000) or 'can:INTERFACE:CHANNEL"
                          "[@BITRATE]' (e.g. can:udp_multicast:239.74.163.2)")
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
    if kind == "serial":
        return LinkSpec("serial", rest, rate=rate)
    interface, sep, channel = rest.partition(":")
    if not sep or not interface or not channel:
        raise ConfigError(f"link {text!r}: a CAN link needs an interface and a channel, "
                          "e.g. can:udp_multicast:239.74.163.2 or can:socketcan:vcan0")
    return LinkSpec("can", channel, interface=interface, rate=rate)


def open_link(spec: LinkSpec | str, role: str = "bench") -> Link:
    """Open the link a spec names (backends imported only when used)."""
    if isinstance(spec, str):
        spec = parse_link_spec(spec)
    if spec.kind == "serial":
        from .serial_link import SerialLink
        return SerialLink(spec.target, baudrate=spec.rate or 3_000_000, role=role)
    from .can_link import CanLink
    return CanLink(spec.interface, spec.target, bitrate=spec.rate, role=role)
