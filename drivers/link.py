"""One abstract link, many transports — modelled on python-can's ``BusABC``.

The public :meth:`Link.recv` (timeout loop, direction filter, error counting)
is written once here over a small backend hook, :meth:`Link._recv_internal`;
backends implement only ``_send``, ``_recv_internal`` and ``_shutdown``.
A bad frame never raises out of ``recv``: it is counted in :class:`LinkStats`,
kept as an event, and ``recv`` keeps waiting for a good one until the timeout.
"""

from __future__ import annotations

import logging
import os
import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import asdict, dataclass

from drivers.errors import FrameError, UnknownIdError
from drivers.framing import CrcError
from drivers.protocol import PARAM_SET_IDS, PARAM_VALUE_IDS, Message, MsgId


def give_way() -> None:
    """Between two polls of a link, hand the CPU to any other runnable task on it
    (``sched_yield``). When the other end of the link, or any other work, shares this
    CPU, a poll spinning through its time slice only delays the answer it waits for
    (measured: lockstep E5 with one other core busy took 110 s, 67 s with this, 27 s
    with the machine idle); on an otherwise idle CPU it returns at once."""
    _sched_yield()


_sched_yield = getattr(os, "sched_yield", lambda: None)

log = logging.getLogger(__name__)

#: which messages each side of the link accepts (the rest is echo or a protocol violation)
TO_DUT = frozenset({MsgId.HELLO, MsgId.CONTROL, MsgId.PARAM_GET, MsgId.REFERENCE,
                    MsgId.TRUTH_THETA, MsgId.TRUTH_OMEGA, MsgId.TRUTH_ID, MsgId.TRUTH_IQ,
                    MsgId.SENSOR_POS, MsgId.SENSOR_CUR}) | PARAM_SET_IDS
TO_BENCH = frozenset({MsgId.IDENT, MsgId.IDENT_CAPS, MsgId.IDENT_BUILD, MsgId.NACK,
                      MsgId.COMMITTED, MsgId.ACTUATION}) | PARAM_VALUE_IDS
ROLES = {"bench": TO_BENCH, "dut": TO_DUT}


@dataclass
class LinkStats:
    """Counters a report shows per run; ``late`` and ``stale`` are set by the bench loop."""

    sent: int = 0
    received: int = 0
    crc_errors: int = 0
    framing_errors: int = 0
    unknown_ids: int = 0
    wrong_direction: int = 0
    timeouts: int = 0
    late: int = 0
    stale: int = 0
    #: frames of another session on a shared bus (CAN): never used as the DUT's answer
    #: (an ACTUATION with a seq this run never sent, a second, different answer for a
    #: period, an IDENT beyond the HELLOs sent); each is also an event "foreign_frame"
    foreign_frames: int = 0
    #: own frames heard back (udp_multicast loops a sender's frames to it): dropped, not
    #: an error
    echoes: int = 0
    #: events the event list had to drop (it keeps the latest ``max_events``);
    #: ``Link.event_counts`` has every event by kind, kept or not
    events_dropped: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LinkEvent:
    time_s: float
    kind: str
    detail: str


class Link(ABC):
    """A bidirectional message link. Use as a context manager; ``shutdown`` is idempotent."""

    #: human-readable description, e.g. "serial:/dev/pts/4"
    name: str = "link"
    #: True for a medium other sessions may share (CAN); a point-to-point link (a pty, a
    #: UART) cannot carry another session's frames
    shared_bus: bool = False

    def __init__(self, role: str = "bench", max_events: int = 1000):
        if role not in ROLES:
            raise ValueError(f"role must be one of {tuple(ROLES)}, got {role!r}")
        self.role = role
        self._accepts = ROLES[role]
        self.stats = LinkStats()
        self.events: deque[LinkEvent] = deque(maxlen=max_events)
        self.event_counts: dict[str, int] = {}
        self._closed = False

    # --- backend hooks ---
    @abstractmethod
    def _send(self, msg: Message) -> None:
        """Transmit one message (raise :class:`~hil.errors.LinkError` on failure)."""

    @abstractmethod
    def _recv_internal(self, timeout_s: float | None) -> Message | None:
        """One message, None on timeout; raise FrameError subclasses for bad input."""

    @abstractmethod
    def _shutdown(self) -> None:
        """Release the transport."""

    # --- public API ---
    def send(self, msg: Message) -> None:
        self._send(msg)
        self.stats.sent += 1

    def send_batch(self, msgs) -> None:
        """Send several messages at once (one write on serial: fewer syscalls per period)."""
        msgs = list(msgs)
        self._send_batch(msgs)
        self.stats.sent += len(msgs)

    def _send_batch(self, msgs) -> None:
        for m in msgs:
            self._send(m)

    def recv(self, timeout_s: float | None = 0.0) -> Message | None:
        """Next accepted message, or None once ``timeout_s`` has passed (None: wait forever)."""
        deadline = None if timeout_s is None else time.perf_counter() + timeout_s
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.perf_counter())
            try:
                msg = self._recv_internal(remaining)
            except CrcError as err:
                self._count("crc_errors", "crc", str(err))
                msg = None
                if deadline is not None and time.perf_counter() >= deadline:
                    break
                continue
            except FrameError as err:
                kind = "unknown_ids" if isinstance(err, UnknownIdError) else "framing_errors"
                self._count(kind, kind.rstrip("s"), str(err))
                if deadline is not None and time.perf_counter() >= deadline:
                    break
                continue
            if msg is None:
                break
            if self._admitted(msg):
                return msg
        if timeout_s:
            self.stats.timeouts += 1
        return None

    def _admitted(self, msg: Message) -> bool:
        """Is ``msg`` addressed to this side? Counted as received, or as wrong_direction."""
        if msg.ID not in self._accepts:     # (own echoes never get here: see CanLink)
            self._count("wrong_direction", "wrong_direction",
                        f"{type(msg).__name__} is not addressed to the {self.role}")
            return False
        self.stats.received += 1
        return True

    def judge(self, decode, packet) -> Message | None:
        """One received packet through ``decode`` (the reference decoder), counted as
        :meth:`recv` counts: the message if it is good and addressed to this side, else
        None with the error or misdirection counted and kept as an event. For compiled
        loops that take the good frames themselves and hand over only the rest."""
        try:
            msg = decode(packet)
        except CrcError as err:
            self._count("crc_errors", "crc", str(err))
            return None
        except FrameError as err:
            kind = "unknown_ids" if isinstance(err, UnknownIdError) else "framing_errors"
            self._count(kind, kind.rstrip("s"), str(err))
            return None
        return msg if self._admitted(msg) else None

    def event(self, kind: str, detail: str) -> None:
        """Record an event; past ``max_events`` the oldest is dropped — and counted."""
        self.event_counts[kind] = self.event_counts.get(kind, 0) + 1
        if len(self.events) == self.events.maxlen:
            self.stats.events_dropped += 1
        self.events.append(LinkEvent(time.time(), kind, detail))

    def foreign_frame(self, detail: str) -> None:
        """Count a frame of another session (and keep it as a "foreign_frame" event)."""
        self._count("foreign_frames", "foreign_frame", detail)

    def _count(self, counter: str, kind: str, detail: str) -> None:
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        self.event(kind, detail)
        log.debug("%s: %s: %s", self.name, kind, detail)

    def shutdown(self) -> None:
        if not self._closed:
            self._closed = True
            self._shutdown()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()

    def __del__(self):
        if not getattr(self, "_closed", True):
            log.warning("%s was garbage-collected while open; call shutdown()", self.name)
            try:
                self.shutdown()
            except Exception:  # noqa: BLE001 — never raise from __del__
                pass

    def __repr__(self):
        return f"<{type(self).__name__} {self.name} role={self.role}>"
