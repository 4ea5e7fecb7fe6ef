"""The numba side of injected plant faults: triggers, and what an active fault changes.

A fault is one row of the parameter vector (``layout.P_FAULT_ROWS``, written by
:mod:`plant_rt.faults`) and a few state slots (``layout.S_FAULTS``). The kernels of
:mod:`plant_rt.kernel` call these functions at three points of a period, so that every
target (the in-process model, the emulated DSP, the C firmware's SIL and PIL builds, a
board fed by the bench) sees the same fault in the same period, bit for bit:

1. ``faults_update`` at the start of period k, before its sample is taken: triggers are
   evaluated on the true state at that instant, the onset and end periods are latched,
   and the mask of the faults active in period k is set. A fault is active in periods
   onset ≤ k < end.
2. ``faults_on_reading`` / ``faults_on_codes`` / ``faults_vdc`` while the sample of
   period k is taken: sensor faults change what the controller will read of period k.
3. ``faults_on_switching`` (and the mechanics in ``plant_advance``) while period k is
   integrated: inverter and mechanical faults change what the motor gets.

A run without faults (``P_NFAULTS = 0``) never enters these functions beyond one test,
so its numbers are those of a plant without this module.
"""

import math

import numpy as np
from numba import njit

from plant_rt import layout as L
from plant_rt.inverter import SWITCH_TABLE
from plant_rt.sensors import gaussian_noise

# --- fault kinds (row slot F_KIND) ---
ENC_STUCK, ENC_LOST, ENC_OFFSET, ENC_NOISE, ENC_FLIP = 1, 2, 3, 4, 5
CUR_OFFSET, CUR_GAIN, CUR_STUCK, CUR_SATURATION, CUR_LOST = 10, 11, 12, 13, 14
SWITCH_OPEN, VDC_SAG, VDC_RIPPLE = 20, 21, 22
LOAD_IMPULSE, JAM, FRICTION_STEP = 30, 31, 32
LATE_SAMPLE = 40

# --- triggers (F_TRIG) and the signals a level trigger watches (F_T_SIGNAL) ---
TRIG_PERIOD, TRIG_SIGNAL, TRIG_AFTER = 0, 1, 2
SIG_OMEGA_M, SIG_THETA_M, SIG_I_ABS, SIG_I_Q, SIG_TIME = 0, 1, 2, 3, 4
EDGE_RISING, EDGE_EITHER, EDGE_FALLING = 1, 0, -1
#: the end period of a fault that lasts until the end of the run
UNTIL_END = 1e300
#: noise channels of the encoder noise burst: 8 + the fault's index (0, 1: the ADC's)
NOISE_CHANNEL0 = 8
#: (Sa, Sb, Sc) as 4·Sa + 2·Sb + Sc → the switching state of that leg pattern
STATE_OF_BITS = np.array([0, 5, 3, 4, 1, 6, 2, 7], dtype=np.int64)


@njit(inline="always", cache=True)
def _row(i):
    return L.P_FAULT_ROWS + i * L.FW


@njit(inline="always", cache=True)
def _slots(i):
    return L.S_FAULTS + i * L.FSW


@njit(cache=True)
def faults_reset(state):
    """No fault has fired: onsets and ends −1, triggers unarmed, nothing active."""
    for i in range(L.MAX_FAULTS):
        s = _slots(i)
        state[s + L.SF_ONSET] = -1.0
        state[s + L.SF_END] = -1.0
        state[s + L.SF_ARMED] = 0.0
    state[L.S_FAULT_MASK] = 0.0
    state[L.S_FAULT_LOAD] = 0.0


@njit(cache=True)
def signal_value(state, prm, signal):
    """The true value a level trigger watches, at the start of the period (SI units)."""
    if signal == SIG_OMEGA_M:
        return state[L.S_OMEGA_E] / prm[L.P_POLES]
    if signal == SIG_THETA_M:
        return state[L.S_THETA_E] / prm[L.P_POLES]
    if signal == SIG_I_ABS:
        return math.sqrt(state[L.S_ID] ** 2 + state[L.S_IQ] ** 2)
    if signal == SIG_I_Q:
        return state[L.S_IQ]
    return state[L.S_TIME]


@njit(inline="always", cache=True)
def crossing_step(v, level, hyst, edge, armed):
    """One sample of the level-crossing rule every trigger uses (a plant fault's, a
    capture's): (fires, armed after it). ``armed`` +1: the value was below
    level − hysteresis since the last crossing; −1: above level + hysteresis; 0: neither
    yet. A rising edge fires on an armed +1 value reaching the level, a falling one on
    an armed −1 value reaching it, ``either`` on both."""
    fire = (armed > 0.0 and edge >= 0.0 and v >= level) or \
           (armed < 0.0 and edge <= 0.0 and v <= level)
    if v < level - hyst:
        armed = 1.0
    elif v > level + hyst:
        armed = -1.0
    return fire, armed


@njit(cache=True)
def first_crossing(values, level, hyst, edge):
    """The first index at which ``values`` fires :func:`crossing_step` (−1: none); NaN
    values neither fire nor arm."""
    armed = 0.0
    for k in range(values.shape[0]):
        v = values[k]
        if v != v:
            continue
        fire, armed = crossing_step(v, level, hyst, edge, armed)
        if fire:
            return k
    return -1


@njit(cache=True)
def _fires(state, prm, r, s, k):
    """Whether fault row r's trigger fires in period k (it has not fired before)."""
    trig = int(prm[r + L.F_TRIG])
    if trig == TRIG_PERIOD:
        return k >= prm[r + L.F_T_PERIOD]
    if trig == TRIG_AFTER:
        onset = state[_slots(int(prm[r + L.F_T_AFTER])) + L.SF_ONSET]
        return onset >= 0.0 and k >= onset + prm[r + L.F_T_DELAY]
    v = signal_value(state, prm, int(prm[r + L.F_T_SIGNAL]))
    fire, state[s + L.SF_ARMED] = crossing_step(v, prm[r + L.F_T_LEVEL], prm[r + L.F_T_HYST],
                                                prm[r + L.F_T_EDGE], state[s + L.SF_ARMED])
    return fire


@njit(cache=True)
def faults_update(state, prm, k):
    """Fire the triggers of period k; set the active mask and the extra load torque."""
    n = int(prm[L.P_NFAULTS])
    if n == 0:
        return
    mask = 0
    extra_nm = 0.0
    for i in range(n):
        r = _row(i)
        s = _slots(i)
        if state[s + L.SF_ONSET] < 0.0 and _fires(state, prm, r, s, k):
            state[s + L.SF_ONSET] = k
            d = prm[r + L.F_DURATION]
            state[s + L.SF_END] = k + d if d > 0.0 else UNTIL_END
        onset = state[s + L.SF_ONSET]
        if onset >= 0.0 and onset <= k < state[s + L.SF_END]:
            mask |= 1 << i
            if int(prm[r + L.F_KIND]) == LOAD_IMPULSE:
                extra_nm += prm[r + L.F_A]
    state[L.S_FAULT_MASK] = mask
    state[L.S_FAULT_LOAD] = extra_nm


@njit(inline="always", cache=True)
def _active(state, i):
    return (int(state[L.S_FAULT_MASK]) >> i) & 1


@njit(inline="always", cache=True)
def _on_phase(prm, r, phase):
    """Whether a current-sensor fault row acts on phase 0 (a) or 1 (b): F_A is a mask."""
    return (int(prm[r + L.F_A]) >> phase) & 1


@njit(cache=True)
def faults_on_reading(state, prm, k, count, i_a, i_b):
    """The encoder count and the phase currents (A, before the ADC) the sensors read."""
    for i in range(int(prm[L.P_NFAULTS])):
        if not _active(state, i):
            continue
        r = _row(i)
        s = _slots(i)
        kind = int(prm[r + L.F_KIND])
        first = state[s + L.SF_ONSET] == k
        if kind == ENC_STUCK or kind == ENC_FLIP:
            if first:
                state[s + L.SF_HELD_A] = count
            held = state[s + L.SF_HELD_A]
            count = held if kind == ENC_STUCK else 2.0 * held - count
        elif kind == ENC_LOST:
            count = 0.0
        elif kind == ENC_OFFSET:
            count += prm[r + L.F_A]
        elif kind == ENC_NOISE:
            count += np.rint(prm[r + L.F_A] *
                             gaussian_noise(int(prm[L.P_SEED]), k, NOISE_CHANNEL0 + i))
        elif kind == CUR_OFFSET or kind == CUR_GAIN or kind == CUR_SATURATION:
            b = prm[r + L.F_B]
            if _on_phase(prm, r, 0):
                i_a = _current_fault(kind, i_a, b)
            if _on_phase(prm, r, 1):
                i_b = _current_fault(kind, i_b, b)
    return count, i_a, i_b


@njit(inline="always", cache=True)
def _current_fault(kind, i, b):
    if kind == CUR_OFFSET:
        return i + b
    if kind == CUR_GAIN:
        return i * b
    return min(max(i, -b), b)          # saturation at ±b


@njit(cache=True)
def faults_on_codes(state, prm, k, code_a, code_b):
    """The ADC codes after a stuck or lost current sensor (lost: reads 0 A, mid code)."""
    for i in range(int(prm[L.P_NFAULTS])):
        if not _active(state, i):
            continue
        r = _row(i)
        s = _slots(i)
        kind = int(prm[r + L.F_KIND])
        if kind == CUR_STUCK:
            if state[s + L.SF_ONSET] == k:
                state[s + L.SF_HELD_A] = code_a
                state[s + L.SF_HELD_B] = code_b
            if _on_phase(prm, r, 0):
                code_a = state[s + L.SF_HELD_A]
            if _on_phase(prm, r, 1):
                code_b = state[s + L.SF_HELD_B]
        elif kind == CUR_LOST:
            mid = 2.0 ** (prm[L.P_ADC_BITS] - 1)
            if _on_phase(prm, r, 0):
                code_a = mid
            if _on_phase(prm, r, 1):
                code_b = mid
    return code_a, code_b


@njit(cache=True)
def faults_vdc(state, prm):
    """The DC-link voltage of the current period (V): sag and ripple at its start."""
    vdc = prm[L.P_VDC]
    if state[L.S_FAULT_MASK] == 0.0:
        return vdc
    for i in range(int(prm[L.P_NFAULTS])):
        if not _active(state, i):
            continue
        r = _row(i)
        kind = int(prm[r + L.F_KIND])
        if kind == VDC_SAG:
            vdc *= 1.0 - prm[r + L.F_A]
        elif kind == VDC_RIPPLE:
            vdc *= 1.0 + prm[r + L.F_A] * math.sin(2.0 * math.pi * prm[r + L.F_B]
                                                    * state[L.S_TIME])
    return vdc


@njit(cache=True)
def faults_late_periods(state, prm):
    """Extra periods of sample delay from the active late-sample faults."""
    late = 0
    if state[L.S_FAULT_MASK] == 0.0:
        return late
    for i in range(int(prm[L.P_NFAULTS])):
        if _active(state, i) and int(prm[_row(i) + L.F_KIND]) == LATE_SAMPLE:
            late += int(prm[_row(i) + L.F_A])
    return late


@njit(cache=True)
def faults_on_switching(state, prm, applied, i_a, i_b):
    """The leg pattern an open switch leaves of the applied state, and the mechanics:
    (effective state, extra friction N·m·s, rotor locked).

    An open switch cannot pull its leg to its rail: the phase then goes where the
    current's freewheeling diode takes it (upper open, leg commanded high, current out
    of the leg: low; lower open, commanded low, current into the leg: high), judged
    with the phase current at the start of the period.
    """
    extra_b = 0.0
    jam = False
    i_c = -i_a - i_b
    for i in range(int(prm[L.P_NFAULTS])):
        if not _active(state, i):
            continue
        r = _row(i)
        kind = int(prm[r + L.F_KIND])
        if kind == SWITCH_OPEN:
            leg = int(prm[r + L.F_A])
            upper = prm[r + L.F_B] != 0.0
            i_x = i_a if leg == 0 else (i_b if leg == 1 else i_c)
            bits = [SWITCH_TABLE[applied, 0], SWITCH_TABLE[applied, 1],
                    SWITCH_TABLE[applied, 2]]
            if upper and bits[leg] == 1.0 and i_x > 0.0:
                bits[leg] = 0.0
            elif not upper and bits[leg] == 0.0 and i_x < 0.0:
                bits[leg] = 1.0
            applied = STATE_OF_BITS[int(4 * bits[0] + 2 * bits[1] + bits[2])]
        elif kind == FRICTION_STEP:
            extra_b += prm[r + L.F_A]
        elif kind == JAM:
            jam = True
    return applied, extra_b, jam
