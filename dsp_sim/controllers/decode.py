"""Firmware-side decoding of the raw sensor codes: counts → rad, ADC codes → A.

Kept apart from the controller maths because a DSP build does exactly this on
the received sensor frame, and the wire protocol carries only codes.
"""

import math

from numba import njit

from plant_rt.transforms import clarke_ab, park

TWO_PI = 2.0 * math.pi


@njit(inline="always", cache=True)
def counts_to_theta_e(count, pole_pairs, counts_per_rev):
    """Electrical angle of an encoder count: p·2π·count/CPR."""
    return pole_pairs * TWO_PI * count / counts_per_rev


@njit(inline="always", cache=True)
def count_difference_speed(count, prev_count, pole_pairs, counts_per_rev, ts_s):
    """Electrical speed from the count difference over one period (M-method)."""
    return pole_pairs * TWO_PI * (count - prev_count) / (counts_per_rev * ts_s)


@njit(inline="always", cache=True)
def adc_to_amps(code, bits, full_scale_a):
    """Inverse of the bipolar ADC map: code 2**(bits−1) is 0 A."""
    half = 2.0 ** (bits - 1)
    return (code - half) * full_scale_a / half


@njit(inline="always", cache=True)
def phase_codes_to_dq(code_a, code_b, bits, full_scale_a, theta_e):
    """Two phase-current codes → i_d, i_q at the measured electrical angle."""
    i_a = adc_to_amps(code_a, bits, full_scale_a)
    i_b = adc_to_amps(code_b, bits, full_scale_a)
    alpha, beta = clarke_ab(i_a, i_b)
    return park(alpha, beta, theta_e)


@njit(inline="always", cache=True)
def window_speed(count, old_count, periods, pole_pairs, counts_per_rev, ts_s):
    """Electrical speed from the count difference over ``periods`` periods."""
    return pole_pairs * TWO_PI * (count - old_count) / (counts_per_rev * (periods * ts_s))


@njit(inline="always", cache=True)
def lowpass_speed(raw, prev, ts_s, tau_s):
    """First-order low-pass (backward Euler) of the one-period difference speed:
    ω_k = ω_k−1 + a·(raw − ω_k−1), a = Ts / (τ + Ts)."""
    a = ts_s / (tau_s + ts_s)
    return prev + a * (raw - prev)


@njit(inline="always", cache=True)
def observer_gains(bw_rad_s, ts_s):
    """Gains of the tracking observer with both poles at z = exp(−bw·Ts):
    l1 = 1 − z², l2 = (1 − z)² / Ts."""
    z = math.exp(-bw_rad_s * ts_s)
    return 1.0 - z * z, (1.0 - z) * (1.0 - z) / ts_s


@njit(inline="always", cache=True)
def observer_update(theta, theta_est, w_est, ts_s, l1, l2):
    """One predict/correct step of the type-2 angle observer (PLL):
    θ⁻ = θ̂ + Ts·ω̂, e = θ − θ⁻, θ̂ ← θ⁻ + l1·e, ω̂ ← ω̂ + l2·e."""
    pred = theta_est + ts_s * w_est
    e = theta - pred
    return pred + l1 * e, w_est + l2 * e
