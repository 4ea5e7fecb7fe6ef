"""Fault injection: a link wrapper that drops, corrupts, delays, duplicates and reorders.

Wraps any :class:`~drivers.link.Link` (the decorator keeps the wrapped transport
real). Faults are drawn from a seeded generator, and every injected fault is
counted in :attr:`FaultyLink.injected`, so a test can check that what the bench
detected equals what was injected.

* transmit side (``tx``): *drop* (never sent), *corrupt* (sent with one bit flipped:
  on serial real corrupted bytes that fail the CRC; on CAN a frame with an
  identifier the protocol does not define, as a bus error would leave), *duplicate*
  (sent twice), *delay* (held back and sent after the next message), *reorder*
  (swapped with the next message);
* receive side (``rx``): *drop*, *duplicate*, *delay* (delivered after the next
  message) — the same faults seen from the other end of the wire.
"""

from __future__ import annotations

import random
import time
from collections import Counter, deque
from dataclasses import dataclass

from drivers.link import Link
from drivers.protocol import Message

FAULTS = ("drop", "corrupt", "duplicate", "delay", "reorder")


@dataclass(frozen=True)
class FaultSpec:
    """Per-message probabilities of each fault (0 … 1, at most one fault per message)."""

    drop: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    delay: float = 0.0
    reorder: float = 0.0

    def __post_init__(self):
        total = 0.0
        for name in FAULTS:
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"FaultSpec.{name} = {p} must be a probability 0 … 1")
            total += p
        if total > 1.0:
            raise ValueError(f"FaultSpec probabilities add up to {total} > 1")

    def draw(self, rng: random.Random) -> str | None:
        x = rng.random()
        for name in FAULTS:
            p = getattr(self, name)
            if x < p:
                return name
            x -= p
        return None


class FaultyLink(Link):
    """``FaultyLink(inner, tx=FaultSpec(drop=0.01), rx=FaultSpec(), seed=1)``."""

    def __init__(self, inner: Link, tx: FaultSpec | None = None, rx: FaultSpec | None = None,
                 seed: int = 0, only: frozenset | None = None):
        super().__init__(inner.role)
        self.inner = inner
        self.name = f"faulty({inner.name})"
        self.tx = tx or FaultSpec()
        self.rx = rx or FaultSpec()
        self.only = only                     # message ids subject to faults (None: all)
        self._rng = random.Random(seed)
        self.injected: Counter = Counter()
        self._tx_held: deque = deque()       # (message, fault) to send after the next one
        self._rx_held: deque = deque()
        self._rx_ready: deque = deque()
        self.stats = inner.stats             # one set of counters: the bench's
        self.events = inner.events
        self.event_counts = inner.event_counts

    def _subject(self, msg: Message) -> bool:
        return self.only is None or msg.ID in self.only

    # --- transmit
    def _send(self, msg: Message) -> None:
        fault = self.tx.draw(self._rng) if self._subject(msg) else None
        if fault:
            self.injected[f"tx_{fault}"] += 1
        if fault == "drop":
            return
        if fault in ("delay", "reorder"):
            self._tx_held.append(msg)
            return
        if fault == "corrupt":
            self._send_corrupted(msg)
        else:
            self.inner._send(msg)
            if fault == "duplicate":
                self.inner._send(msg)
        while self._tx_held:
            self.inner._send(self._tx_held.popleft())

    def _send_batch(self, msgs) -> None:
        for m in msgs:
            self._send(m)

    def _send_corrupted(self, msg: Message) -> None:
        from drivers.framing import encode_frame
        if hasattr(self.inner, "write_raw"):
            frame = bytearray(encode_frame(msg))
            i = self._rng.randrange(1, len(frame) - 1)   # never the delimiter
            frame[i] ^= 1 << self._rng.randrange(8)
            if frame[i] == 0:                            # keep the frame boundary intact
                frame[i] = 0xFF
            self.inner.write_raw(bytes(frame))
        elif hasattr(self.inner, "send_raw"):
            self.inner.send_raw(0x7FF, msg.pack())
        else:
            self.injected["tx_corrupt"] -= 1
            self.injected["tx_drop"] += 1

    # --- receive
    def _recv_internal(self, timeout_s):
        deadline = None if timeout_s is None else time.perf_counter() + timeout_s
        while True:
            if self._rx_ready:
                return self._rx_ready.popleft()
            remaining = None if deadline is None else max(0.0, deadline - time.perf_counter())
            msg = self.inner._recv_internal(remaining)
            if msg is None:
                return None
            fault = self.rx.draw(self._rng) if self._subject(msg) else None
            if fault in ("corrupt", "reorder"):   # after decoding these act as a delay
                fault = "delay"
            if fault:
                self.injected[f"rx_{fault}"] += 1
            if fault == "drop":
                continue
            if fault == "delay":
                self._rx_held.append(msg)
                continue
            if fault == "duplicate":
                self._rx_ready.append(msg)
            while self._rx_held:
                self._rx_ready.append(self._rx_held.popleft())
            return msg

    def _shutdown(self) -> None:
        self.inner.shutdown()

    def write_raw(self, data: bytes) -> None:
        self.inner.write_raw(data)
