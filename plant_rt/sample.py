"""One sensor sample by name, so the kernels' flat array layout stays inside plant_rt.

The numba kernels exchange a sample as a flat float64 array (``layout.M_*``); code
outside the kernels — the bench encoding a sample into frames, a simulated DSP
assembling one from frames — reads and writes it through these names instead.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from plant_rt import layout as L


class Sample(NamedTuple):
    theta_e_rad: float         # true values: sent only in ideal-sensing runs (TRUTH_*)
    omega_e_rad_s: float
    i_d_a: float
    i_q_a: float
    encoder_count: float       # raw codes: what a real drive's DSP sees
    adc_a: float
    adc_b: float
    vdc_v: float

    @classmethod
    def of(cls, meas: np.ndarray) -> "Sample":
        return cls(*(float(meas[slot]) for slot in _SLOTS))


_SLOTS = (L.M_THETA_E, L.M_OMEGA_E, L.M_ID, L.M_IQ, L.M_ENC_COUNT, L.M_ADC_A, L.M_ADC_B,
          L.M_VDC)
_SLOT_OF = dict(zip(Sample._fields, _SLOTS))
TRUTH_FIELDS = Sample._fields[:4]


class SampleBuffer:
    """A sample being assembled from frames, in the array form the controller takes."""

    def __init__(self):
        self.array = np.zeros(L.NM)

    def set(self, field: str, value: float) -> None:
        self.array[_SLOT_OF[field]] = value

    def set_currents(self, adc_a: float, adc_b: float, vdc_v: float) -> None:
        a = self.array
        a[L.M_ADC_A], a[L.M_ADC_B], a[L.M_VDC] = adc_a, adc_b, vdc_v
