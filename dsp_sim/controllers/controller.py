"""The reference controller: P position loop + finite-control-set NMPSC with a
self-tuning horizon (the algorithm a simulated DSP build runs each period).

Per period (``controller_step``):
  1. decode the sample (ideal: true state; codes: encoder/ADC as firmware does);
  2. position loop, ω* = Kp·(θ* − θ) (θ, ω electrical, docs/conventions.md);
  3. for each of the 8 switching states, v_dq at the measured θ_e held over the
     horizon, predict P Heun steps (eq. 9) with the *model* parameters and
     accumulate G = Σ 1/(1+j)·[λω(ω − ω*)² + λi·i_d²] (eqs 10–14);
  4. apply the argmin (first index on ties, so V0 wins over V7);
  5. update P for the next period with the horizon law.

The search stops a candidate as soon as its partial cost reaches the best
full cost so far: every term is ≥ 0, so this never changes the argmin, and it
keeps E1 with N2 = 100 well under a second.
"""


import numpy as np
from numba import njit

from plant_rt.inverter import N_STATES, switching_voltage_ab
from plant_rt.layout import M_ADC_A, M_ADC_B, M_ENC_COUNT, M_ID, M_IQ, M_OMEGA_E, M_THETA_E, M_VDC
from plant_rt.motor import derivs_dq
from plant_rt.transforms import park

from dsp_sim.controllers import layout as L
from dsp_sim.controllers.decode import (count_difference_speed, counts_to_theta_e,
                                        lowpass_speed, observer_gains, observer_update,
                                        phase_codes_to_dq, window_speed)
from dsp_sim.controllers.horizon import next_horizon, next_horizon_rising
from dsp_sim.controllers.protection import protection_check


@njit(inline="always", cache=True)
def heun_step(i_d, i_q, w, v_d, v_q, ts, rs, ls, j, b, p, psi):
    """Eq. 9: two-step Euler (Heun) of the unloaded model with v_dq held over Ts."""
    a1, a2, a3, _ = derivs_dq(i_d, i_q, w, v_d, v_q, 0.0, rs, ls, j, b, p, psi, False)
    pd = i_d + ts * a1
    pq = i_q + ts * a2
    pw = w + ts * a3
    b1, b2, b3, _ = derivs_dq(pd, pq, pw, v_d, v_q, 0.0, rs, ls, j, b, p, psi, False)
    h = 0.5 * ts
    return i_d + h * (a1 + b1), i_q + h * (a2 + b2), w + h * (a3 + b3)


@njit(cache=True)
def predicted_cost(c, i_d, i_q, w, v_d, v_q, omega_ref, horizon, bound):
    """Eq. 14 for one candidate vector; stops early once the sum reaches ``bound``."""
    ts = c[L.C_TS]
    rs, ls, j, b = c[L.C_RS], c[L.C_LS], c[L.C_J], c[L.C_B]
    p, psi = c[L.C_POLES], c[L.C_PSI]
    lw, li = c[L.C_LAMBDA_OMEGA], c[L.C_LAMBDA_I]
    g = 0.0
    for step in range(1, horizon + 1):
        i_d, i_q, w = heun_step(i_d, i_q, w, v_d, v_q, ts, rs, ls, j, b, p, psi)
        dw = w - omega_ref
        g += (lw * dw * dw + li * i_d * i_d) / (1.0 + step)
        if g >= bound:
            return g
    return g


@njit(cache=True)
def controller_reset(c, x):
    """Power-on state: P = initial horizon, no previous encoder count, estimators at 0."""
    x[:] = 0.0
    x[L.X_HORIZON] = c[L.C_P_INIT]
    x[L.X_PREV_ABS_ERR] = 0.0


@njit(inline="always", cache=True)
def estimate_speed(c, x, count, theta):
    """ω_e from the encoder by the configured estimator (docs/controllers.md). 0.0 in the
    first period after RESET for every estimator; the estimator memory is updated here,
    the previous count by the caller."""
    ts = c[L.C_TS]
    est = int(c[L.C_SPEED_EST])
    have = x[L.X_HAVE_PREV] != 0.0
    if est == L.SPEED_DIFFERENCE:
        if have:
            return count_difference_speed(count, x[L.X_PREV_COUNT], c[L.C_POLES], c[L.C_CPR], ts)
        return 0.0
    if est == L.SPEED_WINDOW:
        n = int(c[L.C_SPEED_N])
        fill = int(x[L.X_RING_FILL])
        nxt = int(x[L.X_RING_NEXT])
        omega = 0.0
        if fill > 0:
            # the oldest of the last min(fill, n) counts: n (or fill) periods ago
            old = x[L.X_RING + (nxt - fill) % n]
            omega = window_speed(count, old, fill, c[L.C_POLES], c[L.C_CPR], ts)
        x[L.X_RING + nxt] = count
        x[L.X_RING_NEXT] = (nxt + 1) % n
        if fill < n:
            x[L.X_RING_FILL] = fill + 1
        return omega
    if est == L.SPEED_LOWPASS:
        raw = 0.0
        if have:
            raw = count_difference_speed(count, x[L.X_PREV_COUNT], c[L.C_POLES], c[L.C_CPR], ts)
        omega = lowpass_speed(raw, x[L.X_W_EST], ts, c[L.C_SPEED_TAU])
        x[L.X_W_EST] = omega
        return omega
    # observer
    if not have:
        x[L.X_TH_EST] = theta
        x[L.X_W_EST] = 0.0
        return 0.0
    l1, l2 = observer_gains(c[L.C_SPEED_BW], ts)
    th, w = observer_update(theta, x[L.X_TH_EST], x[L.X_W_EST], ts, l1, l2)
    x[L.X_TH_EST] = th
    x[L.X_W_EST] = w
    return w


@njit(inline="always", cache=True)
def decode_sample(c, x, meas):
    """(θ_e, ω_e, i_d, i_q) as the controller sees them; updates the previous count."""
    if c[L.C_SENSING] == L.SENSING_IDEAL:
        return meas[M_THETA_E], meas[M_OMEGA_E], meas[M_ID], meas[M_IQ]
    p = c[L.C_POLES]
    cpr = c[L.C_CPR]
    count = meas[M_ENC_COUNT]
    theta = counts_to_theta_e(count, p, cpr)
    omega = estimate_speed(c, x, count, theta)
    x[L.X_PREV_COUNT] = count
    x[L.X_HAVE_PREV] = 1.0
    i_d, i_q = phase_codes_to_dq(meas[M_ADC_A], meas[M_ADC_B], c[L.C_ADC_BITS],
                                 c[L.C_ADC_FS], theta)
    return theta, omega, i_d, i_q


@njit(cache=True)
def controller_step(c, x, theta_ref, meas, out):
    """One control period. Returns the chosen switching state; details go to ``out``.

    The drive protection runs first (:mod:`dsp_sim.controllers.protection`): a tripped or
    latched fault answers V0 with the fault code in ``out[O_FAULT]``, the controller not run.
    """
    fault = x[L.X_FAULT]
    if fault == 0.0:
        fault = protection_check(c, x, meas)
        x[L.X_FAULT] = fault
    if fault != 0.0:
        out[:] = np.nan
        out[L.O_STATE] = 0
        out[L.O_FAULT] = fault
        return 0
    theta, omega, i_d, i_q = decode_sample(c, x, meas)
    omega_ref = c[L.C_KP] * (theta_ref - theta)
    horizon = int(x[L.X_HORIZON])
    vdc = meas[M_VDC]
    best = np.inf
    best_state = 0
    for s in range(N_STATES):
        v_al, v_be = switching_voltage_ab(s, vdc)
        v_d, v_q = park(v_al, v_be, theta)
        g = predicted_cost(c, i_d, i_q, omega, v_d, v_q, omega_ref, horizon, best)
        if g < best:
            best = g
            best_state = s

    law = int(c[L.C_LAW])
    n2 = c[L.C_N2]
    err = omega_ref - omega
    if law == L.LAW_AAVE:
        x[L.X_HORIZON] = next_horizon(horizon, omega_ref, omega, c[L.C_K1], c[L.C_K2],
                                      c[L.C_M], n2)
    elif law == L.LAW_AAVE_RISING:
        x[L.X_HORIZON] = next_horizon_rising(horizon, omega_ref, omega, x[L.X_PREV_ABS_ERR],
                                             c[L.C_K1], c[L.C_K2], c[L.C_M], n2)
    x[L.X_PREV_ABS_ERR] = abs(err)
    x[L.X_PERIOD] += 1.0

    out[L.O_STATE] = best_state
    out[L.O_HORIZON] = horizon
    out[L.O_OMEGA_REF] = omega_ref
    out[L.O_THETA] = theta
    out[L.O_OMEGA] = omega
    out[L.O_ID] = i_d
    out[L.O_IQ] = i_q
    out[L.O_COST] = best
    out[L.O_SPEED_ERR] = err
    out[L.O_FAULT] = 0
    return best_state
