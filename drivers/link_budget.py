"""Can this link carry one control period's frames in one period? (docs/architecture.md)

Serial (8N1): 10 bits per byte, full duplex: each direction on its own.
Classic CAN: one shared half-duplex bus. A data frame with an 11-bit identifier
and 8 bytes is 108 bits from SOF to EOF plus 3 bits of interframe space; bit
stuffing applies to the 98 bits from SOF to the end of the CRC, worst case
⌊(98 − 1)/4⌋ = 24 stuff bits, so 135 bits per frame in the worst case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivers.framing import WIRE_BYTES

CAN_FRAME_BITS_NOMINAL = 111
CAN_STUFFABLE_BITS = 98
CAN_FRAME_BITS_WORST = CAN_FRAME_BITS_NOMINAL + (CAN_STUFFABLE_BITS - 1) // 4
SERIAL_BITS_PER_BYTE = 10
MAX_UTILISATION = 0.8
MESSAGES_DOWN = {"codes": 3, "ideal": 7}     # REFERENCE (+4 TRUTH) + SENSOR_POS + SENSOR_CUR
MESSAGES_UP = 1                              # ACTUATION


@dataclass(frozen=True)
class LinkBudget:
    kind: str
    rate_bps: int
    fs_hz: float
    bits_down: int
    bits_up: int
    utilisation: float          # of the busiest direction (CAN: of the shared bus)
    max_fs_hz: float            # highest control rate this link carries at MAX_UTILISATION
    required_rate_bps: int      # rate needed for fs at MAX_UTILISATION

    @property
    def feasible(self) -> bool:
        return self.utilisation <= MAX_UTILISATION

    def explain(self) -> str:
        period_us = 1e6 / self.fs_hz
        head = (f"{self.kind} at {self.rate_bps:,} bit/s, fs = {self.fs_hz:g} Hz "
                f"({period_us:g} µs): {self.bits_down} bits down + {self.bits_up} bits up per "
                f"period, {self.utilisation:.0%} of the link (limit {MAX_UTILISATION:.0%})")
        if self.feasible:
            return head
        fix = (f"needs ≥ {self.required_rate_bps:,} bit/s, or fs ≤ {self.max_fs_hz:,.0f} Hz at "
               f"this rate")
        if self.kind == "can":
            fix += ("; classic CAN tops out at 1 Mbit/s, and protocol v1 sends one message "
                    "per frame, so even CAN FD does not carry 10 kHz — use a serial link at "
                    "≥ 12 Mbaud or a lower fs")
        else:
            fix += "; USB-serial adapters such as FT232H reach 12 Mbaud"
        return f"{head} — not feasible in real time: {fix}"


def link_budget(kind: str, rate_bps: int, fs_hz: float, sensing: str = "codes") -> LinkBudget:
    """Budget of one period's traffic; ``sensing`` 'ideal' adds the four TRUTH frames."""
    down, up = MESSAGES_DOWN[sensing], MESSAGES_UP
    if kind == "serial":
        bits_down = down * WIRE_BYTES * SERIAL_BITS_PER_BYTE
        bits_up = up * WIRE_BYTES * SERIAL_BITS_PER_BYTE
        busiest = max(bits_down, bits_up)
    elif kind == "can":
        bits_down = down * CAN_FRAME_BITS_WORST
        bits_up = up * CAN_FRAME_BITS_WORST
        busiest = bits_down + bits_up
    else:
        raise ValueError(f"unknown link kind {kind!r}")
    utilisation = busiest * fs_hz / rate_bps
    return LinkBudget(kind, int(rate_bps), float(fs_hz), bits_down, bits_up, utilisation,
                      max_fs_hz=MAX_UTILISATION * rate_bps / busiest,
                      required_rate_bps=int(math.ceil(busiest * fs_hz / MAX_UTILISATION)))
