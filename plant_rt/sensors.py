"""What the controller board measures: encoder count and phase-current ADC codes.

The plant produces raw codes exactly as the CPLD/ADC would hand them to the DSP;
turning them back into radians and amperes is the firmware's job
(:mod:`dsp_sim.controllers.decode`), so quantisation errors end up where they do on the bench.
"""

import math

import numpy as np
from numba import njit

from plant_rt.transforms import inverse_clarke_ab, inverse_park

TWO_PI = 2.0 * math.pi


@njit(inline="always", cache=True)
def encoder_count(theta_e, pole_pairs, counts_per_rev, zero_offset_counts=0.0):
    """Signed incremental count of the mechanical angle θ_e/p, truncated toward −∞.

    floor() keeps the error in [0, 1) count for either direction of rotation, like
    a quadrature counter that started at zero. ``zero_offset_counts`` (0 ≤ it < 1) is
    how far past an edge the rotor stood when the counter started: the count is still 0
    at θ = 0, but the next edge comes that much earlier (adding 0.0 changes nothing).
    """
    return math.floor(theta_e / pole_pairs * counts_per_rev / TWO_PI + zero_offset_counts)


@njit(inline="always", cache=True)
def _splitmix64(x):
    """SplitMix64 finaliser: a well-mixed 64-bit hash of a 64-bit counter."""
    x = (x + np.uint64(0x9E3779B97F4A7C15))
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@njit(cache=True)
def gaussian_noise(seed, period, channel):
    """Standard normal sample for (seed, period, channel), by Box–Muller on two hashes.

    Counter-based, not a shared generator: each emulator's noise depends only on its
    own seed and the period, so two emulators in one process never disturb each other
    and a run is reproducible whatever else runs beside it.
    """
    key = (np.uint64(seed) << np.uint64(32)) ^ (np.uint64(period) << np.uint64(3)) \
        ^ np.uint64(channel)
    a = _splitmix64(key << np.uint64(1))
    b = _splitmix64((key << np.uint64(1)) | np.uint64(1))
    u1 = ((a >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740993.0)   # (0, 1]
    u2 = (b >> np.uint64(11)) * (1.0 / 9007199254740992.0)                    # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(inline="always", cache=True)
def adc_code(current_a, bits, full_scale_a, noise_std_a, offset_a, noise=0.0):
    """Bipolar ADC: −full_scale → 0, 0 A → 2**(bits−1), clipped at the rails.

    ``noise`` is a standard-normal sample scaled by ``noise_std_a``.
    """
    half = 2.0 ** (bits - 1)
    x = current_a + offset_a
    if noise_std_a > 0.0:
        x += noise_std_a * noise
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
