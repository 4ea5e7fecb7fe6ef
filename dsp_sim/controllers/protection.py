"""Drive protection of the reference firmware: the checks a servo drive makes on every
sample before it computes, and the fault state they latch (docs/protocol.md, "Drive
protection").

Why on raw codes: every DUT port — this numba build, the C firmware in float and in Q24,
a lab's own board — must trip in the same period as the others for the same sample, or a
fault-reaction test would give a different detection period on every rung. So the checks
compare integers the DUT receives (ADC codes, the encoder count, the DC link in 0.1 V)
against levels turned into those units once, with one documented formula each:

* over-current: max(|c_a|, |c_b|, |c_a + c_b|) > ⌊I_oc · 2^(bits−1) / full_scale⌋, with
  c = code − 2^(bits−1) (phase c from a + b + c = 0);
* DC link: vdc_dv < ⌈10 · V_min⌉ (under-voltage), vdc_dv > ⌊10 · V_max⌋ (over-voltage);
* no motion (encoder lost or rotor locked): the over-current quantity above
  ⌊I_still · 2^(bits−1) / full_scale⌋ while the count equals the previous sample's, for
  N consecutive samples.

A level of 0 turns its check off; all are off by default, so the paper's experiments run
as published (their finite-control-set current peaks reach 90–120 A on a 3.65 A motor).
Checked in that order; the first that trips gives the code. Once tripped the DUT answers
V0 with ``ACT_FAULT`` and the code in ``horizon`` for every sample until CONTROL RESET,
without running the controller.
"""

import math

import numpy as np
from numba import njit

from drivers.protocol import (FAULT_NO_MOTION, FAULT_NONE, FAULT_OVERCURRENT,
                              FAULT_OVERVOLTAGE, FAULT_UNDERVOLTAGE)
from plant_rt.layout import M_ADC_A, M_ADC_B, M_ENC_COUNT, M_VDC

from dsp_sim.controllers import layout as L


@njit(inline="always", cache=True)
def current_codes_level(level_a, bits, full_scale_a):
    """A current level in ADC code steps from 0 A, ⌊I · 2^(bits−1) / full_scale⌋."""
    return math.floor(level_a * 2.0 ** (bits - 1) / full_scale_a)


@njit(cache=True)
def protection_check(c, x, meas):
    """The fault code this sample trips (FAULT_NONE: none); updates the no-motion memory.

    Called only while no fault is latched (``x[X_FAULT] == 0``).
    """
    bits = c[L.C_ADC_BITS]
    fs = c[L.C_ADC_FS]
    half = 2.0 ** (bits - 1)
    ca = meas[M_ADC_A] - half
    cb = meas[M_ADC_B] - half
    i_codes = max(abs(ca), abs(cb), abs(ca + cb))
    oc = c[L.C_PROT_OC_A]
    if oc > 0.0 and i_codes > current_codes_level(oc, bits, fs):
        return FAULT_OVERCURRENT
    vdc_dv = np.rint(meas[M_VDC] * 10.0)     # as the bench puts it on the wire
    v_min = c[L.C_PROT_VDC_MIN_V]
    if v_min > 0.0 and vdc_dv < math.ceil(v_min * 10.0):
        return FAULT_UNDERVOLTAGE
    v_max = c[L.C_PROT_VDC_MAX_V]
    if v_max > 0.0 and vdc_dv > math.floor(v_max * 10.0):
        return FAULT_OVERVOLTAGE
    count = meas[M_ENC_COUNT]
    still_a = c[L.C_PROT_STILL_A]
    if still_a > 0.0:
        if (x[L.X_PROT_HAVE] != 0.0 and count == x[L.X_PROT_COUNT]
                and i_codes > current_codes_level(still_a, bits, fs)):
            x[L.X_PROT_STILL] += 1.0
        else:
            x[L.X_PROT_STILL] = 0.0
    x[L.X_PROT_COUNT] = count
    x[L.X_PROT_HAVE] = 1.0
    if still_a > 0.0 and x[L.X_PROT_STILL] >= c[L.C_PROT_STILL_N]:
        return FAULT_NO_MOTION
    return FAULT_NONE
