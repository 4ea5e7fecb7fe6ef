"""Whole-run closed loop of the ``model`` target: plant and controller in one numba loop.

It calls exactly the per-period functions that the bench uses across a link
(``plant_sample`` / ``plant_advance`` and ``controller_step``), so a lockstep run
over a real transport can be compared with it bit for bit.
"""

import numpy as np
from numba import njit

from plant_rt import layout as PL
from plant_rt.kernel import plant_advance, plant_reset, plant_sample
from plant_rt.load import load_torque_at

from .controllers import layout as CL
from .controllers.controller import controller_reset, controller_step

# columns of the per-period record (sampled at the start of period k)
R_TIME, R_THETA_REF, R_THETA, R_OMEGA, R_ID, R_IQ = 0, 1, 2, 3, 4, 5
R_APPLIED, R_CHOSEN, R_HORIZON, R_OMEGA_REF, R_LOAD = 6, 7, 8, 9, 10
R_THETA_MEAS, R_OMEGA_MEAS = 11, 12
NR = 13
RECORD_COLUMNS = ("time_s", "theta_ref_rad", "theta_rad", "omega_rad_s", "i_d_a", "i_q_a",
                  "applied_state", "chosen_state", "horizon", "omega_ref_rad_s", "load_nm",
                  "theta_meas_rad", "omega_meas_rad_s")


@njit(cache=True, nogil=True)
def run_closed_loop(prm, c, x0, theta_ref, load_t, load_v, record):
    """Run len(theta_ref) periods; fill ``record`` (n, NR); return (periods done, trip code).

    The record row k holds the true state at the start of period k, the choice
    made from the sample of period k, and the state applied during period k.
    """
    state = np.zeros(PL.NS)
    meas = np.zeros(PL.NM)
    x = np.zeros(CL.NX)
    out = np.zeros(CL.NO)
    plant_reset(state, prm, x0[0], x0[1], x0[2], x0[3])
    controller_reset(c, x)
    n = theta_ref.shape[0]
    for k in range(n):
        t = state[PL.S_TIME]
        record[k, R_TIME] = t
        record[k, R_THETA_REF] = theta_ref[k]
        record[k, R_THETA] = state[PL.S_THETA_E]
        record[k, R_OMEGA] = state[PL.S_OMEGA_E]
        record[k, R_ID] = state[PL.S_ID]
        record[k, R_IQ] = state[PL.S_IQ]
        record[k, R_LOAD] = load_torque_at(t, load_t, load_v)
        plant_sample(state, prm, meas)
        chosen = controller_step(c, x, theta_ref[k], meas, out)
        record[k, R_CHOSEN] = chosen
        record[k, R_HORIZON] = out[CL.O_HORIZON]
        record[k, R_OMEGA_REF] = out[CL.O_OMEGA_REF]
        record[k, R_THETA_MEAS] = out[CL.O_THETA]
        record[k, R_OMEGA_MEAS] = out[CL.O_OMEGA]
        trip = plant_advance(state, prm, chosen, load_t, load_v)
        record[k, R_APPLIED] = state[PL.S_APPLIED]
        if trip != PL.TRIP_NONE:
            return k + 1, trip
    return n, PL.TRIP_NONE

