"""The one recorder: what every target writes down for period k, from one definition.

Every target — the in-process ``model`` loop, the emulated DSP over a pty or CAN, the C
firmware's SIL build, a board — fills the same columns with the same kernels, so the
metrics computed from them are the same numbers wherever the controller ran:

* the **true plant state** at the start of period k (θ, ω, i_d, i_q, load torque with
  an injected load impulse), and the bit mask of the injected faults active in period k
  (``plant_faults``: bit i = the plant config's fault i, plant_rt/faults.py);
* the **bench's view of the sample it sent**: θ_meas, ω_meas decoded from the sample
  exactly as docs/protocol.md tells a firmware to decode it, and the speed reference
  ω* = Kp·(θ* − θ_meas) with the run's Kp. The DUT does not report its own ω*; the
  bench computes it from what the DUT was sent and configured with, on every target
  alike (the model target used to take it from the controller, the emulated target
  from the true θ: the two disagreed in E7's itae_speed, 336.84 vs 336.81);
* the **DUT's answer**: chosen switching state and horizon P, and the state the plant
  applied (which differs from the chosen one after a sensing delay or a late answer);
  the DUT's fault code (``dut_fault``, 0 while it runs; with a fault the horizon is NaN:
  the ACTUATION's horizon field then carries the code, docs/protocol.md);
* **link telemetry** (DUT loop time, response time, late flag, bench lateness): NaN
  and false where there is no link (model target).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from plant_rt import layout as PL
from plant_rt.load import load_torque_at

from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import decode_sample

# columns of the per-period record (sampled at the start of period k)
R_TIME, R_THETA_REF, R_THETA, R_OMEGA, R_ID, R_IQ = 0, 1, 2, 3, 4, 5
R_APPLIED, R_CHOSEN, R_HORIZON, R_OMEGA_REF, R_LOAD = 6, 7, 8, 9, 10
R_THETA_MEAS, R_OMEGA_MEAS, R_DUT_FAULT, R_PLANT_FAULTS = 11, 12, 13, 14
R_LOOP_TIME_DUT, R_LATE, R_RESPONSE, R_BENCH_LATENESS = 15, 16, 17, 18
NR = 19
RECORD_COLUMNS = ("time_s", "theta_ref_rad", "theta_rad", "omega_rad_s", "i_d_a", "i_q_a",
                  "applied_state", "chosen_state", "horizon", "omega_ref_rad_s", "load_nm",
                  "theta_meas_rad", "omega_meas_rad_s", "dut_fault", "plant_faults",
                  "loop_time_dut_us", "late", "response_us", "bench_lateness_us")
#: columns only a target with a link fills (NaN / false elsewhere)
LINK_COLUMNS = RECORD_COLUMNS[R_LOOP_TIME_DUT:]
#: the decoder's own memory (previous encoder count), sized like the controller's
VIEW_SIZE = CL.NX


@njit(cache=True, nogil=True)
def record_plant(row, state, theta_ref_k, load_t, load_v):
    """The true state at the start of the period and the reference of its sample."""
    t = state[PL.S_TIME]
    row[R_TIME] = t
    row[R_THETA_REF] = theta_ref_k
    row[R_THETA] = state[PL.S_THETA_E]
    row[R_OMEGA] = state[PL.S_OMEGA_E]
    row[R_ID] = state[PL.S_ID]
    row[R_IQ] = state[PL.S_IQ]
    row[R_LOAD] = load_torque_at(t, load_t, load_v) + state[PL.S_FAULT_LOAD]
    row[R_PLANT_FAULTS] = state[PL.S_FAULT_MASK]


@njit(cache=True, nogil=True)
def record_sample(row, view, c, theta_ref_k, meas):
    """The sample as the protocol's reference decoding reads it, and ω* from it.

    ``view`` is the decoder's memory (previous count), kept apart from any controller's
    state: the bench decodes for the record, the DUT decodes for itself.
    """
    theta, omega, _, _ = decode_sample(c, view, meas)
    row[R_THETA_MEAS] = theta
    row[R_OMEGA_MEAS] = omega
    row[R_OMEGA_REF] = c[CL.C_KP] * (theta_ref_k - theta)


@njit(cache=True, nogil=True)
def record_answer(row, chosen, horizon, applied, fault):
    row[R_CHOSEN] = chosen
    row[R_HORIZON] = horizon
    row[R_APPLIED] = applied
    row[R_DUT_FAULT] = fault


def new_record(periods: int) -> np.ndarray:
    """An (n, NR) record: NaN until written, link flags false."""
    rec = np.full((periods, NR), np.nan)
    rec[:, R_LATE] = 0.0
    return rec


def new_view() -> np.ndarray:
    return np.zeros(VIEW_SIZE)


def record_columns(record: np.ndarray, periods: int,
                   copy: bool = True) -> dict[str, np.ndarray]:
    """The first ``periods`` rows as named columns (``late`` as bool).

    ``copy=False`` gives views, for a live log flush that reads them at once: copying
    the whole prefix at every flush would make a long run's logging quadratic.
    """
    data = {name: record[:periods, i] for i, name in enumerate(RECORD_COLUMNS)}
    if copy:
        data = {name: values.copy() for name, values in data.items()}
    data["late"] = data["late"].astype(bool)
    return data
