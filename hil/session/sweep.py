"""Run an experiment on a target: every case × sweep point × controller, in order.

Targets whose runs are independent of each other in-process (``thread_safe``: the
model target's kernel releases the GIL and every run is deterministic) may run on
several threads; the results are identical to a serial run, in the same order.
Targets with a link parallelise across pytest-xdist workers instead (-n).
"""

from __future__ import annotations

from typing import Callable

from plant_rt.errors import ConfigError
from plant_rt.params import PlantConfig

from hil.errors import BenchSetupError, DutCannotConfigure
from hil.plan.experiments import Experiment
from hil.plan.run_plan import RunPlan, plan_experiment
from hil.run.run_result import RunResult
from hil.targets.base import Target


def run_plans(target: Target, plans: list[RunPlan], *,
              progress: Callable[[str], None] | None = None, workers: int = 1,
              open_log: Callable[[RunPlan], object] | None = None,
              on_result: Callable[[RunPlan, object, RunResult], None] | None = None,
              on_refused: Callable[[RunPlan, DutCannotConfigure], None] | None = None
              ) -> list[tuple[RunPlan, object, RunResult]]:
    """Run ``plans`` on ``target``; return (plan, live log or None, result) per plan.

    ``open_log(plan)`` gives a run its live log (targets that log live); ``on_result``
    is called as soon as each run has ended, in plan order, before the next serial run
    starts — so a run's log can be completed while the others are still to come.
    A run the DUT refuses (:class:`~hil.errors.DutCannotConfigure`) leaves no log; with
    ``on_refused`` it is handed there and the other plans still run, without it the
    error ends the sweep.
    """
    if workers > 1 and not target.thread_safe:
        raise ConfigError(f"workers > 1 parallelises the model target only; the {target.name} "
                          "target parallelises across pytest-xdist workers (-n)")

    def one(plan):
        log = open_log(plan) if open_log is not None and target.logs_live else None
        try:
            return plan, log, target.run(plan, log=log)
        except BenchSetupError:              # the DUT was never reached: no run happened,
            if log is not None:              # so no log says one did
                log.discard()
            raise
        except DutCannotConfigure as err:   # never run: no log labelled with unconfirmed
            if log is not None:             # settings
                log.discard()
            if on_refused is None:
                raise
            on_refused(plan, err)
            return None
        except BaseException as err:   # the log says why the run never happened
            if log is not None:
                log.finish({"complete": False, "error": f"{type(err).__name__}: {err}"})
            raise

    if workers > 1 and len(plans) > 1:
        from concurrent.futures import ThreadPoolExecutor
        first = one(plans[0])                     # compiles before the threads start
        with ThreadPoolExecutor(max_workers=workers) as pool:
            outcomes = [first, *pool.map(one, plans[1:])]
    else:
        outcomes = (one(p) for p in plans)
    results = []
    for i, outcome in enumerate(outcomes, 1):
        if outcome is None:                      # refused: on_refused has it
            continue
        plan, log, r = outcome
        results.append((plan, log, r))
        if on_result is not None:
            on_result(plan, log, r)
        if progress:
            status = r.status
            progress(f"{plan.experiment.id} [{i}/{len(plans)}] case={r.case} point={r.point} "
                     f"controller={r.controller}: {headline(r.metrics)} "
                     f"{status} ({r.host_wall_s:.2f} s)")
    return results


def headline(metrics: dict) -> str:
    """The progress line's figure: the position ITAE, and with injected faults the
    onset and what the DUT reported when."""
    text = f"itae_pos={metrics.get('itae_pos', float('nan')):.4f}"
    if "onset_period" in metrics:
        from hil.run.fault_metrics import fault_name
        det = metrics.get("detection_periods", float("nan"))
        text += (f", fault onset {metrics['onset_period']:g}, DUT: "
                 + (f"{fault_name(metrics['dut_fault_code'])} after {det:g} periods"
                    if det == det else "no fault"))
    return text


def run_experiment(exp: Experiment, target: Target | None = None,
                   controllers: tuple | None = None, *, full: bool = False,
                   overrides: dict | None = None, plant: PlantConfig | None = None,
                   progress: Callable[[str], None] | None = None,
                   workers: int = 1) -> list[RunResult]:
    """Every case × sweep point × controller of ``exp`` on ``target`` (default: model)."""
    if target is None:
        from hil.targets.model import ModelTarget
        target = ModelTarget()
    plans = plan_experiment(exp, controllers, full=full, overrides=overrides, plant=plant)
    return [r for _, _, r in run_plans(target, plans, progress=progress, workers=workers)]
