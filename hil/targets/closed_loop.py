"""Whole-run closed loop of the ``model`` target: plant and controller in one numba loop.

It calls exactly the per-period functions that the bench uses across a link
(``plant_sample`` / ``plant_advance``, ``controller_step``, and the recorder's
``record_*``), so a lockstep run over a real transport can be compared with it bit
for bit.
"""

import numpy as np
from numba import njit

from plant_rt import layout as PL
from plant_rt.kernel import plant_advance, plant_reset, plant_sample

from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import controller_reset, controller_step
from hil.run.recorder import VIEW_SIZE, record_answer, record_plant, record_sample


@njit(cache=True, nogil=True)
def run_closed_loop(prm, c, x0, theta_ref, load_t, load_v, record):
    """Run len(theta_ref) periods; fill ``record`` (n, NR); return (periods done, trip code).

    The record row k holds the true state at the start of period k, the choice
    made from the sample of period k, and the state applied during period k.
    """
    state = np.zeros(PL.NS)
    meas = np.zeros(PL.NM)
    x = np.zeros(CL.NX)
    view = np.zeros(VIEW_SIZE)
    out = np.zeros(CL.NO)
    plant_reset(state, prm, x0[0], x0[1], x0[2], x0[3])
    controller_reset(c, x)
    n = theta_ref.shape[0]
    for k in range(n):
        row = record[k]
        record_plant(row, state, theta_ref[k], load_t, load_v)
        plant_sample(state, prm, meas)
        record_sample(row, view, c, theta_ref[k], meas)
        chosen = controller_step(c, x, theta_ref[k], meas, out)
        trip = plant_advance(state, prm, chosen, load_t, load_v)
        record_answer(row, chosen, out[CL.O_HORIZON], state[PL.S_APPLIED], out[CL.O_FAULT])
        if trip != PL.TRIP_NONE:
            return k + 1, trip
    return n, PL.TRIP_NONE
