"""AAVE prediction-horizon self-tuning, eqs 15–22 of the paper, literally (docs/controllers.md).

Each equation is its own function so it can be unit-tested on its own:

    e_k   = ω_r* − ω_r(k)                      (15)  speed_error
    v     = −1/2 − 1/2·sign(e_k)               (16)  direction_factor
    ω_rv  = K2·ω_r(k) + M·ω_r(k)·v             (17)  virtual_speed
    u     = sign(ω_rv − ω_r(k))                (18)  tuning_sign
    ΔP    = K1·ω_r(k)·u                        (19)  horizon_increment
    P_k+1 = ceil(P_k + ΔP), clamped to 1 … N2  (20–22) next_horizon

ω_r is the *electrical* speed in rad/s (the state of the plant model). Using the
mechanical speed would slow the tuning by the pole-pair count p = 4.
With K2 = 1 the law can only lower P (docs/controllers.md); ``next_horizon_rising``
is the documented variant that raises P by one per period while |e_k| grows.
"""

import math

import numpy as np
from numba import njit


@njit(inline="always", cache=True)
def speed_error(omega_ref, omega):
    """Eq. 15: e_k = ω_r* − ω_r(k)."""
    return omega_ref - omega


@njit(inline="always", cache=True)
def direction_factor(e_k):
    """Eq. 16: v = −1/2 − 1/2·sign(e_k); sign(0) = 0 gives v = −1/2."""
    return -0.5 - 0.5 * np.sign(e_k)


@njit(inline="always", cache=True)
def virtual_speed(k2, m, omega, v):
    """Eq. 17: ω_rv = K2·ω_r + M·ω_r·v."""
    return k2 * omega + m * omega * v


@njit(inline="always", cache=True)
def tuning_sign(omega_rv, omega):
    """Eq. 18: u = sign(ω_rv − ω_r)."""
    return np.sign(omega_rv - omega)


@njit(inline="always", cache=True)
def horizon_increment(k1, omega, u):
    """Eq. 19: ΔP = K1·ω_r·u."""
    return k1 * omega * u


@njit(inline="always", cache=True)
def clamp_horizon(p_raw, n2):
    """Eqs 20–22: ceil, then ceil ≤ 1 → 1 and ceil > N2 → N2."""
    p = math.ceil(p_raw)
    if p <= 1:
        return 1
    if p > n2:
        return int(n2)
    return int(p)


@njit(inline="always", cache=True)
def next_horizon(p_k, omega_ref, omega, k1, k2, m, n2):
    """The literal AAVE law: P_k+1 from P_k and the speed error of period k."""
    e_k = speed_error(omega_ref, omega)
    v = direction_factor(e_k)
    w_rv = virtual_speed(k2, m, omega, v)
    u = tuning_sign(w_rv, omega)
    return clamp_horizon(p_k + horizon_increment(k1, omega, u), n2)


@njit(inline="always", cache=True)
def next_horizon_rising(p_k, omega_ref, omega, prev_abs_error, k1, k2, m, n2):
    """Variant ``aave-rising``: P_k+1 = min(N2, P_k + 1) while |e_k| > |e_k−1|, else literal.

    This is our reading of the paper's text ("P has a positive slope when the error
    increases"), which the literal equations cannot produce with K2 = 1.
    """
    if abs(speed_error(omega_ref, omega)) > prev_abs_error:
        return clamp_horizon(p_k + 1.0, n2)
    return next_horizon(p_k, omega_ref, omega, k1, k2, m, n2)
