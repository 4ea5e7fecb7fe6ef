"""A deliberately plain Python/NumPy copy of the plant maths of :mod:`plant_rt.kernel`.

No numba here: ordinary Python functions on floats, written from the equations
rather than imported, so that it serves two purposes in ``benchmarks/plant.py``:

* a speed baseline (what the RK4 sub-step costs without the JIT), and
* an independent cross-check of the kernel's arithmetic.

It mirrors, term for term and in the same order of operations,
``plant_rt.kernel.plant_advance`` as driven by ``simulate_switching``:

* the two-level inverter table V0 … V7 → v_αβ (amplitude-invariant Clarke),
* the SPMSM dq derivatives with the stator-frame v_αβ re-Parked at the angle of
  every RK4 stage (the inverter holds v_αβ while the rotor turns),
* the piecewise-linear load table, interpolated at t, t + h/2 and t + h,
* RK4 with ``substeps`` steps per control period, the compute delay, and the
  protection trips (non-finite, over-current, over-speed).

Sensor sampling (encoder, ADC, rings) is left out: it does not feed back into
the motor state. Parameters come as the flat ``PlantConfig.as_array()`` vector;
the indices are written out below so this file depends on nothing in the package.
"""

from __future__ import annotations

import math

import numpy as np

# indices of PlantConfig.as_array() (plant_rt.layout), spelled out on purpose
_P_RS, _P_LS, _P_J, _P_B, _P_POLES, _P_PSI = 0, 1, 2, 3, 4, 5
_P_VDC, _P_TS, _P_SUBSTEPS = 6, 7, 8
_P_MAX_CURRENT, _P_MAX_SPEED_E, _P_LOCK_SPEED = 14, 15, 16
_P_COMPUTE_DELAY = 18

TRIP_NONE, TRIP_OVERCURRENT, TRIP_OVERSPEED, TRIP_NONFINITE = 0, 1, 2, 3

#: (Sa, Sb, Sc) of V0 … V7; 1 = upper switch of that leg conducts
SWITCH_TABLE = (
    (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (0.0, 1.0, 0.0),
    (0.0, 1.0, 1.0), (0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 1.0, 1.0),
)
SQRT3 = math.sqrt(3.0)


def inverter_voltage_ab(state, vdc):
    """v_α, v_β of switching state 0 … 7 on a ``vdc`` bus."""
    sa, sb, sc = SWITCH_TABLE[state]
    return vdc * (2.0 * sa - sb - sc) / 3.0, vdc * (sb - sc) / SQRT3


def load_torque(t, times, torques):
    """Piecewise-linear table, held outside; a repeated time is a step."""
    n = len(times)
    if t < times[0]:
        return torques[0]
    if t >= times[n - 1]:
        return torques[n - 1]
    i = 0
    while i + 1 < n and times[i + 1] <= t:
        i += 1
    t0 = times[i]
    t1 = times[i + 1]
    if t1 <= t0:
        return torques[i + 1]
    return torques[i] + (torques[i + 1] - torques[i]) * (t - t0) / (t1 - t0)


def load_torque_before(t, times, torques):
    """Left limit of the table at ``t`` (a step exactly at ``t`` has not happened yet)."""
    n = len(times)
    if t <= times[0]:
        return torques[0]
    if t > times[n - 1]:
        return torques[n - 1]
    i = 0
    while i + 1 < n and times[i + 1] < t:
        i += 1
    t0 = times[i]
    t1 = times[i + 1]
    if t1 <= t0:
        return torques[i + 1]
    return torques[i] + (torques[i + 1] - torques[i]) * (t - t0) / (t1 - t0)


def derivatives(i_d, i_q, w, c, s, v_al, v_be, load, rs, ls, j, b, p, psi, lock):
    """(di_d, di_q, dω_e, dθ_e) with v_αβ Parked at the angle whose cos/sin are c, s."""
    v_d = v_al * c + v_be * s
    v_q = -v_al * s + v_be * c
    inv_ls = 1.0 / ls
    did = (-rs * i_d + v_d) * inv_ls + w * i_q
    diq = (-rs * i_q - psi * w + v_q) * inv_ls - w * i_d
    if lock:
        dw = 0.0
    else:
        te = 1.5 * p * psi * i_q
        dw = (p / j) * (te - load) - (b / j) * w
    return did, diq, dw, w


SMALL_ANGLE = 0.05


def rotated(c0, s0, th, delta):
    """(cos, sin) of th + delta by a small-angle series (as plant_rt.kernel._rotated)."""
    if abs(delta) > SMALL_ANGLE:
        return math.cos(th + delta), math.sin(th + delta)
    d2 = delta * delta
    sd = delta * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0)))
    return c0 * cd - s0 * sd, s0 * cd + c0 * sd


def rk4_substep(x, t, h, v_al, v_be, times, torques, m):
    """One classic RK4 step of length ``h`` from state ``x`` = (i_d, i_q, ω_e, θ_e)."""
    i_d, i_q, w, th = x
    tl0 = load_torque(t, times, torques)
    tlm = load_torque(t + 0.5 * h, times, torques)
    tl1 = load_torque_before(t + h, times, torques)
    c0 = math.cos(th)
    s0 = math.sin(th)
    a1, a2, a3, a4 = derivatives(i_d, i_q, w, c0, s0, v_al, v_be, tl0, *m)
    c, s = rotated(c0, s0, th, 0.5 * h * a4)
    b1, b2, b3, b4 = derivatives(i_d + 0.5 * h * a1, i_q + 0.5 * h * a2, w + 0.5 * h * a3,
                                 c, s, v_al, v_be, tlm, *m)
    c, s = rotated(c0, s0, th, 0.5 * h * b4)
    c1, c2, c3, c4 = derivatives(i_d + 0.5 * h * b1, i_q + 0.5 * h * b2, w + 0.5 * h * b3,
                                 c, s, v_al, v_be, tlm, *m)
    c, s = rotated(c0, s0, th, h * c4)
    d1, d2, d3, d4 = derivatives(i_d + h * c1, i_q + h * c2, w + h * c3, c, s,
                                 v_al, v_be, tl1, *m)
    k = h / 6.0
    return (i_d + k * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            i_q + k * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
            w + k * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
            th + k * (a4 + 2.0 * b4 + 2.0 * c4 + d4))


def simulate_switching_plain(prm, x0, states, load_t, load_v, record=None):
    """Open-loop run like ``plant_rt.kernel.simulate_switching``.

    Applies ``states[k - compute_delay]`` (zero vector before that) in period k.
    Returns (record, periods completed): ``record`` (n + 1, 4) holds
    [i_d, i_q, ω_e, θ_e] at every period boundary (NaN after a trip).
    """
    prm = [float(v) for v in prm]
    rs, ls, j, b = prm[_P_RS], prm[_P_LS], prm[_P_J], prm[_P_B]
    p, psi = prm[_P_POLES], prm[_P_PSI]
    lock = prm[_P_LOCK_SPEED] != 0.0
    m = (rs, ls, j, b, p, psi, lock)
    vdc, ts = prm[_P_VDC], prm[_P_TS]
    n_sub = int(prm[_P_SUBSTEPS])
    h = ts / n_sub
    delay = int(prm[_P_COMPUTE_DELAY])
    i_max2 = prm[_P_MAX_CURRENT] ** 2
    w_max = prm[_P_MAX_SPEED_E]
    times = [float(v) for v in load_t]
    torques = [float(v) for v in load_v]
    seq = [int(v) for v in states]
    n = len(seq)
    if record is None:
        record = np.full((n + 1, 4), np.nan)
    x = tuple(float(v) for v in x0[:4])
    record[0, :] = x
    t0 = 0.0
    for k in range(n):
        applied = seq[k - delay] if k - delay >= 0 else 0
        v_al, v_be = inverter_voltage_ab(applied, vdc)
        for s in range(n_sub):
            x = rk4_substep(x, t0 + s * h, h, v_al, v_be, times, torques, m)
            i_d, i_q, w, _ = x
            if not (math.isfinite(i_d) and math.isfinite(i_q) and math.isfinite(w)):
                return record, k
            if i_d * i_d + i_q * i_q > i_max2 or abs(w) > w_max:
                return record, k
        t0 = (k + 1) * ts
        record[k + 1, :] = x
    return record, n
