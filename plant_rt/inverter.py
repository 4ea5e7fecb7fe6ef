"""Two-level three-phase inverter: 8 switching states → stator voltage in αβ.

State numbering (the wire protocol uses it too): the index of the classic
vector table V0 … V7, with (Sa, Sb, Sc) = 1 when the upper switch of that leg
conducts. V1…V6 are the active vectors 60° apart, V0 and V7 the zero vectors.
"""

import math

import numpy as np
from numba import njit

SWITCH_TABLE = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1], [1, 1, 1]],
    dtype=np.float64,
)
N_STATES = 8
SQRT3 = math.sqrt(3.0)


@njit(inline="always", cache=True)
def switching_voltage_ab(state, vdc_v):
    """αβ voltage of switching state ``state`` (0–7) on a bus of ``vdc_v`` volts.

    v_a0 = Sa·Vdc etc.; the common mode cancels in the amplitude-invariant Clarke
    transform, so v_α = Vdc·(2Sa − Sb − Sc)/3 and v_β = Vdc·(Sb − Sc)/√3.
    """
    sa = SWITCH_TABLE[state, 0]
    sb = SWITCH_TABLE[state, 1]
    sc = SWITCH_TABLE[state, 2]
    return vdc_v * (2.0 * sa - sb - sc) / 3.0, vdc_v * (sb - sc) / SQRT3


def vector_table_ab(vdc_v: float) -> np.ndarray:
    """All 8 vectors as an (8, 2) array, for tests and plots (plain NumPy)."""
    s = SWITCH_TABLE
    return np.stack([vdc_v * (2 * s[:, 0] - s[:, 1] - s[:, 2]) / 3,
                     vdc_v * (s[:, 1] - s[:, 2]) / SQRT3], axis=1)
