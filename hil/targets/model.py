"""The ``model`` target: plant and reference controller in-process, one numba loop a run.

The fastest rung of the target ladder: no link, no process. The closed-loop kernel
releases the GIL, so the sweep may run several plans on threads (``thread_safe``).
"""

from __future__ import annotations

import time

import numpy as np

from plant_rt import layout as PL

from hil.run.recorder import new_record, record_columns
from hil.plan.run_plan import RunPlan, plan_run
from hil.run.run_result import RunResult
from hil.targets.base import result_of
from hil.targets.closed_loop import run_closed_loop


class ModelTarget:
    name = "model"
    timing = "simulated"
    link = None
    thread_safe = True
    logs_live = False

    def run(self, plan: RunPlan, log=None) -> RunResult:
        n = plan.periods
        theta_ref = plan.theta_ref()
        load_t, load_v = plan.load.arrays()
        prm, c = plan.plant.as_array(), plan.control.as_array()
        record = new_record(n)
        run_closed_loop(prm, c, np.zeros(4), theta_ref[:1], load_t, load_v,
                        record[:1].copy())                  # compile outside the timing
        t0 = time.perf_counter()
        done, trip = run_closed_loop(prm, c, np.zeros(4), theta_ref, load_t, load_v, record)
        wall = time.perf_counter() - t0
        return result_of(plan, record_columns(record, int(done)), periods=int(done),
                         trip=PL.TRIP_REASONS[trip] if trip else None, host_wall_s=wall,
                         target=self.name, timing=self.timing)

    def describe(self) -> str:
        return "target model (in-process)"

    def close(self) -> None:
        pass


def run_once(exp, case, point, controller: str, overrides: dict | None = None,
             plant=None) -> RunResult:
    """One (case, point, controller) of ``exp`` on the model target (scripts and tests)."""
    return ModelTarget().run(plan_run(exp, case, point, controller, overrides, plant))
