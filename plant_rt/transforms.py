"""Clarke and Park transforms (amplitude-invariant), as small inlined numba helpers.

Amplitude-invariant means a phase-current peak of 1 A is |i_dq| = 1 A, which is
why the inverter's active vectors have magnitude 2/3·Vdc and the electrical
power is 3/2·(v_d·i_d + v_q·i_q).
"""

import math

from numba import njit

SQRT3 = math.sqrt(3.0)


@njit(inline="always", cache=True)
def park(alpha, beta, theta_e):
    """αβ → dq at electrical angle ``theta_e``."""
    c = math.cos(theta_e)
    s = math.sin(theta_e)
    return alpha * c + beta * s, -alpha * s + beta * c


@njit(inline="always", cache=True)
def inverse_park(d, q, theta_e):
    """dq → αβ at electrical angle ``theta_e``."""
    c = math.cos(theta_e)
    s = math.sin(theta_e)
    return d * c - q * s, d * s + q * c


@njit(inline="always", cache=True)
def clarke_ab(a, b):
    """Phase a, b → αβ, assuming a + b + c = 0 (two current sensors, as on the board)."""
    return a, (a + 2.0 * b) / SQRT3


@njit(inline="always", cache=True)
def inverse_clarke_ab(alpha, beta):
    """αβ → phases a, b (c = −a − b)."""
    return alpha, -0.5 * alpha + 0.5 * SQRT3 * beta
