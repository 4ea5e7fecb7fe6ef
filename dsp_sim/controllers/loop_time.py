"""Loop-time model of the TMS320F2812 running the controller (docs/controllers.md).

The paper's measurements fit t = 5 µs + 20 µs·P exactly (P = 1 → 25 µs,
P = 3 → 65 µs, P = 4 → 85 µs): 2.5 µs per predicted step per vector for the
8 vectors, plus 5 µs of fixed work. At 150 MHz that is 750 + 3000·P cycles.
"""

import numpy as np

F2812_CLOCK_HZ = 150e6
FIXED_CYCLES = 750
CYCLES_PER_HORIZON_STEP = 3000   # 8 vectors × 375 cycles per Heun step + cost


def f2812_cycles(horizon):
    """Cycles per control period for horizon(s) P."""
    return FIXED_CYCLES + CYCLES_PER_HORIZON_STEP * np.asarray(horizon, dtype=np.float64)


def f2812_loop_time_us(horizon):
    """Modelled loop time in µs for horizon(s) P."""
    return f2812_cycles(horizon) / F2812_CLOCK_HZ * 1e6
