"""What the controller board measures: encoder count and phase-current ADC codes.

The plant produces raw codes exactly as the CPLD/ADC would hand them to the DSP;
turning them back into radians and amperes is the firmware's job
(:mod:`hil.dsp.decode`), so quantisation errors end up where they do on the bench.
"""

import math

import numpy as np
from numba import njit

from .transforms import inverse_clarke_ab, inverse_park

TWO_PI = 2.0 * math.pi


@njit(inline="always", cache=True)
def encoder_count(theta_e, pole_pairs, counts_per_rev):
    """Signed incremental count of the mechanical angle θ_e/p, truncated toward −∞.

    floor() keeps the error in [0, 1) count for either direction of rotation, like
    a quadrature counter that started at zero.
    """
    return math.floor(theta_e / pole_pairs * counts_per_rev / TWO_PI)


@njit(inline="always", cache=True)
def adc_code(current_a, bits, full_scale_a, noise_std_a, offset_a):
    """Bipolar ADC: −full_scale → 0, 0 A → 2**(bits−1), clipped at the rails."""
    half = 2.0 ** (bits - 1)
    x = current_a + offset_a
    if noise_std_a > 0.0:
        x += noise_std_a * np.random.standard_normal()
    code = math.floor(x / full_scale_a * half + 0.5) + half
    top = 2.0 * half - 1.0
    if code < 0.0:
        code = 0.0
    elif code > top:
        code = top
    return code


@njit(inline="always", cache=True)
def phase_currents_ab(i_d, i_q, theta_e):
    """Phase currents a and b of a star-connected winding from i_dq at angle θ_e."""
    alpha, beta = inverse_park(i_d, i_q, theta_e)
    return inverse_clarke_ab(alpha, beta)
