"""The numba kernels of the plant: reset, sample, and advance one control period.

All state lives in one float64 array (layout in :mod:`plant_rt.layout`) so that
the same three functions serve the Python per-period API of the bench
(:class:`plant_rt.emulator.PlantEmulator`), the whole-run closed loop of the
``model`` target, and the open-loop batch simulation below — bit for bit the
same arithmetic in every path.

Per period k:
  1. the sample of period k is taken at its start (already in the ring);
  2. the controller gets the sample of period k − sample_delay (``plant_sample``);
  3. ``plant_advance`` queues the controller's choice, applies the one chosen
     compute_delay periods ago, integrates the motor over Ts with RK4 in
     ``substeps`` steps (the inverter's v_αβ re-Parked at every stage) and takes
     the sample of period k + 1.
"""

import math

import numpy as np
from numba import njit

from plant_rt import layout as L
from plant_rt.fault_kernels import (faults_late_periods, faults_on_codes, faults_on_reading,
                                    faults_on_switching, faults_reset, faults_update,
                                    faults_vdc)
from plant_rt.inverter import switching_voltage_ab
from plant_rt.load import load_torque_at, load_torque_before
from plant_rt.motor import derivs_cs
from plant_rt.sensors import adc_code, encoder_count, gaussian_noise, phase_currents_ab


@njit(cache=True)
def _take_sample(state, prm):
    """Store the sample of the current period in its ring slot (the faults of the period
    decided first: plant_rt/fault_kernels.py)."""
    k = int(state[L.S_PERIOD])
    faults_update(state, prm, k)
    faulty = state[L.S_FAULT_MASK] != 0.0
    base = L.S_SENSE_RING + (k % L.RING) * L.NM
    i_d = state[L.S_ID]
    i_q = state[L.S_IQ]
    th = state[L.S_THETA_E]
    state[base + L.M_THETA_E] = th
    state[base + L.M_OMEGA_E] = state[L.S_OMEGA_E]
    state[base + L.M_ID] = i_d
    state[base + L.M_IQ] = i_q
    count = encoder_count(th, prm[L.P_POLES], prm[L.P_CPR], prm[L.P_ENC_OFFSET])
    i_a, i_b = phase_currents_ab(i_d, i_q, th)
    if faulty:
        count, i_a, i_b = faults_on_reading(state, prm, k, count, i_a, i_b)
    state[base + L.M_ENC_COUNT] = count
    bits = prm[L.P_ADC_BITS]
    fs = prm[L.P_ADC_FS]
    noise_std = prm[L.P_ADC_NOISE]
    n_a = 0.0
    n_b = 0.0
    if noise_std > 0.0:
        seed = int(prm[L.P_SEED])
        n_a = gaussian_noise(seed, k, 0)
        n_b = gaussian_noise(seed, k, 1)
    code_a = adc_code(i_a, bits, fs, noise_std, prm[L.P_ADC_OFFSET], n_a)
    code_b = adc_code(i_b, bits, fs, noise_std, prm[L.P_ADC_OFFSET], n_b)
    if faulty:
        code_a, code_b = faults_on_codes(state, prm, k, code_a, code_b)
    state[base + L.M_ADC_A] = code_a
    state[base + L.M_ADC_B] = code_b
    state[base + L.M_VDC] = faults_vdc(state, prm)


@njit(cache=True)
def plant_reset(state, prm, i_d, i_q, omega_e, theta_e):
    """Start a run at t = 0 from the given state; zero vector queued, ring pre-filled."""
    state[:] = 0.0
    state[L.S_ID] = i_d
    state[L.S_IQ] = i_q
    state[L.S_OMEGA_E] = omega_e
    state[L.S_THETA_E] = theta_e
    faults_reset(state)
    _take_sample(state, prm)
    first = L.S_SENSE_RING
    for slot in range(1, L.RING):
        for m in range(L.NM):
            state[L.S_SENSE_RING + slot * L.NM + m] = state[first + m]


@njit(cache=True)
def plant_sample(state, prm, out):
    """Copy the sample the controller receives this period into ``out`` (length NM)."""
    k = int(state[L.S_PERIOD]) - int(prm[L.P_SAMPLE_DELAY]) - faults_late_periods(state, prm)
    if k < 0:
        k = 0
    base = L.S_SENSE_RING + (k % L.RING) * L.NM
    for m in range(L.NM):
        out[m] = state[base + m]


#: below this angle step the rotation uses a series exact to rounding (|δ|^11/11! < 1e-22)
SMALL_ANGLE = 0.05


@njit(inline="always", cache=True)
def _rotated(c0, s0, th, delta):
    """(cos, sin) of th + delta from (cos th, sin th) — one trig pair per sub-step
    instead of four: the RK4 stage angles differ from th by |ω|·h ≪ 1."""
    if abs(delta) > SMALL_ANGLE:
        return math.cos(th + delta), math.sin(th + delta)
    d2 = delta * delta
    sd = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    return c0 * cd - s0 * sd, s0 * cd + c0 * sd


@njit(inline="always", cache=True)
def _rk4_substep(i_d, i_q, w, th, t, h, v_al, v_be, load_t, load_v, extra_nm,
                 rs, ls, j, b, p, psi, lock):
    """Classic RK4 over [t, t + h] with v_αβ held and re-Parked at every stage angle;
    ``extra_nm`` is an injected load impulse (added only when non-zero)."""
    tl0 = load_torque_at(t, load_t, load_v)
    tlm = load_torque_at(t + 0.5 * h, load_t, load_v)
    tl1 = load_torque_before(t + h, load_t, load_v)
    if extra_nm != 0.0:
        tl0 += extra_nm
        tlm += extra_nm
        tl1 += extra_nm
    c0 = math.cos(th)
    s0 = math.sin(th)
    a1, a2, a3, a4 = derivs_cs(i_d, i_q, w, c0, s0, v_al, v_be, tl0, rs, ls, j, b, p, psi, lock)
    c, s = _rotated(c0, s0, th, 0.5 * h * a4)
    b1, b2, b3, b4 = derivs_cs(i_d + 0.5 * h * a1, i_q + 0.5 * h * a2, w + 0.5 * h * a3,
                               c, s, v_al, v_be, tlm, rs, ls, j, b, p, psi, lock)
    c, s = _rotated(c0, s0, th, 0.5 * h * b4)
    c1, c2, c3, c4 = derivs_cs(i_d + 0.5 * h * b1, i_q + 0.5 * h * b2, w + 0.5 * h * b3,
                               c, s, v_al, v_be, tlm, rs, ls, j, b, p, psi, lock)
    c, s = _rotated(c0, s0, th, h * c4)
    d1, d2, d3, d4 = derivs_cs(i_d + h * c1, i_q + h * c2, w + h * c3, c, s,
                               v_al, v_be, tl1, rs, ls, j, b, p, psi, lock)
    k = h / 6.0
    return (i_d + k * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            i_q + k * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
            w + k * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
            th + k * (a4 + 2.0 * b4 + 2.0 * c4 + d4))


@njit(cache=True)
def plant_advance(state, prm, chosen_state, load_t, load_v):
    """Queue ``chosen_state``, integrate one period with the applied state, sample.

    Returns the trip code (``layout.TRIP_*``); on a trip the state stays at the
    sub-step where the limit was crossed and the period counter does not advance.
    """
    if state[L.S_TRIP] != 0.0:
        return int(state[L.S_TRIP])
    k = int(state[L.S_PERIOD])
    state[L.S_ACT_RING + (k % L.RING)] = chosen_state
    kd = k - int(prm[L.P_COMPUTE_DELAY])
    applied = 0
    if kd >= 0:
        applied = int(state[L.S_ACT_RING + (kd % L.RING)])
    state[L.S_APPLIED] = applied

    rs = prm[L.P_RS]
    ls = prm[L.P_LS]
    j = prm[L.P_J]
    b = prm[L.P_B]
    p = prm[L.P_POLES]
    psi = prm[L.P_PSI]
    lock = prm[L.P_LOCK_SPEED] != 0.0
    n = int(prm[L.P_SUBSTEPS])
    h = prm[L.P_TS] / n
    i_max2 = prm[L.P_MAX_CURRENT] ** 2
    w_max = prm[L.P_MAX_SPEED_E]
    t0 = state[L.S_TIME]
    i_d = state[L.S_ID]
    i_q = state[L.S_IQ]
    w = state[L.S_OMEGA_E]
    th = state[L.S_THETA_E]
    vdc = prm[L.P_VDC]
    extra_nm = 0.0
    if state[L.S_FAULT_MASK] != 0.0:      # the faults of this period (fault_kernels.py)
        vdc = faults_vdc(state, prm)
        extra_nm = state[L.S_FAULT_LOAD]
        i_a, i_b = phase_currents_ab(i_d, i_q, th)
        applied, extra_b, jam = faults_on_switching(state, prm, applied, i_a, i_b)
        b += extra_b
        if jam:                           # the rotor held where it stands
            w = 0.0
            lock = True
    v_al, v_be = switching_voltage_ab(applied, vdc)
    trip = L.TRIP_NONE
    for s in range(n):
        i_d, i_q, w, th = _rk4_substep(i_d, i_q, w, th, t0 + s * h, h, v_al, v_be,
                                       load_t, load_v, extra_nm, rs, ls, j, b, p, psi, lock)
        if not (math.isfinite(i_d) and math.isfinite(i_q) and math.isfinite(w)):
            trip = L.TRIP_NONFINITE
        elif i_d * i_d + i_q * i_q > i_max2:
            trip = L.TRIP_OVERCURRENT
        elif abs(w) > w_max:
            trip = L.TRIP_OVERSPEED
        if trip != L.TRIP_NONE:
            state[L.S_TIME] = t0 + (s + 1) * h
            break
    state[L.S_ID] = i_d
    state[L.S_IQ] = i_q
    state[L.S_OMEGA_E] = w
    state[L.S_THETA_E] = th
    if trip != L.TRIP_NONE:
        state[L.S_TRIP] = trip
        return trip
    state[L.S_TIME] = (k + 1) * prm[L.P_TS]
    state[L.S_PERIOD] = k + 1
    _take_sample(state, prm)
    return L.TRIP_NONE


@njit(cache=True)
def plant_step(state, prm, chosen_state, load_t, load_v, out):
    """Bench hot path in one call: advance with ``chosen_state`` and deliver the next sample."""
    trip = plant_advance(state, prm, chosen_state, load_t, load_v)
    plant_sample(state, prm, out)
    return trip


@njit(cache=True)
def simulate_switching(prm, x0, states, load_t, load_v, record):
    """Open-loop batch run: apply ``states[k]`` in period k (no controller).

    ``record`` (n + 1, 4) receives [i_d, i_q, ω_e, θ_e] at every period boundary.
    Returns the number of periods completed (< n on a trip).
    """
    state = np.zeros(L.NS)
    plant_reset(state, prm, x0[0], x0[1], x0[2], x0[3])
    for m in range(4):
        record[0, m] = state[m]
    n = states.shape[0]
    for k in range(n):
        if plant_advance(state, prm, states[k], load_t, load_v) != L.TRIP_NONE:
            return k
        for m in range(4):
            record[k + 1, m] = state[m]
    return n
