"""Turn a run into its MCAP log: metadata of the run, its arrays, events, result.

Kept apart from :mod:`runrecord` (the file format) so that the format knows nothing
of experiments, and apart from the targets so that they stay free of I/O. The run
metadata is self-describing for the report: sensing text, the controller's role and
colour, the experiment's plot kind and sweep metrics, metric units — so ``reports``
never needs to import ``hil`` or copy its knowledge.
"""

from __future__ import annotations

import datetime as _dt
import platform
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np

from runrecord import RunLog, git_revision, package_versions

from dsp_sim.controllers.loop_time import f2812_loop_time_us
from dsp_sim.controllers.wire_parameters import planned_settings
from dsp_sim.controllers.registry import presentation
from hil.plan.experiments import EXPERIMENTS, SENSING_REGIMES, Experiment
from hil.run.fault_metrics import fault_name, fault_windows
from hil.run.run_metrics import METRIC_UNITS
from hil.plan.sensing_chain import describe_chain
from hil.plan.run_plan import RunPlan
from hil.run.run_result import RunResult

_GIT = None


def _git() -> str:
    global _GIT
    if _GIT is None:
        _GIT = git_revision()
    return _GIT


def log_name(r, prefix: str = "") -> str:
    """File name of a run's log (``r``: a RunPlan or RunResult)."""
    exp_id = r.experiment.id if isinstance(r, RunPlan) else r.experiment
    case = r.case.label if isinstance(r, RunPlan) else r.case
    point = r.point.label if isinstance(r, RunPlan) else r.point
    raw = f"{prefix}{exp_id}_{case}_{point}_{r.controller}"
    safe = re.sub(r"[^A-Za-z0-9_.=-]+", "_", raw.replace("+", "plus").replace("-", "minus")
                  if case in "+-" else raw)
    return safe[:180] + ".mcap"


def run_meta(exp: Experiment, *, case: str, point: str, controller: str, target: str,
             timing: str, link: str | None, dut: str | None, plant, control,
             extra: dict | None = None) -> dict:
    """The ``run`` metadata record: what ran, where, with what, and how to show it."""
    pt = next((p for p in exp.points(True) + exp.points(False) if p.label == point), None)
    meta = {
        "experiment": exp.id, "title": exp.title, "figure": exp.figure, "summary": exp.summary,
        "case": case, "point": point,
        "point_settings": dict(pt.settings) if pt else {},
        "point_mismatch": dict(pt.mismatch) if pt else {},
        "point_chain": dict(pt.chain) if pt else {},
        "sensing_chain": describe_chain(plant, control),
        "controller": controller, "sensing": exp.sensing,
        "sensing_text": SENSING_REGIMES[exp.sensing], "target": target,
        "timing": timing, "link": link, "dut": dut, "git_revision": _git(),
        "plant": asdict(plant), "control": asdict(control),
        # the injected plant faults as planned (asdict above drops their kinds' names)
        "faults": [{"index": i, "name": f.name, "family": f.FAMILY,
                    "description": f.describe()} for i, f in enumerate(plant.faults)],
        # the settings the bench writes to a DUT, by wire name (the report sets the
        # DUT's readback, ``dut_settings``, beside them)
        "planned_settings": planned_settings(control),
        "paper": [asdict(p) for p in exp.paper], "package_versions": package_versions(),
        "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "duration_s": exp.duration_s, "steady_after_s": exp.steady_after_s,
        "host": platform.node(),
        "controller_spec": presentation(controller),
        "report": {"plot": exp.report_plot, "metrics": list(exp.report_metrics),
                   "rank": list(EXPERIMENTS).index(exp.id) if exp.id in EXPERIMENTS
                   else len(EXPERIMENTS),
                   **({"heatmap": dict(exp.report_heatmap)} if exp.report_heatmap else {})},
        "metric_units": dict(METRIC_UNITS),
        # the experiments this bench knows: an offline re-judgement (reports/judge.py)
        # refuses limits of any other id as a typo
        "known_experiments": list(EXPERIMENTS),
    }
    meta.update(extra or {})
    return meta


def _result_meta_args(r: RunResult) -> dict:
    return {"case": r.case, "point": r.point, "controller": r.controller, "target": r.target,
            "timing": r.timing, "link": r.link, "dut": r.dut, "plant": r.plant,
            "control": r.control}


def result_meta(r: RunResult) -> dict:
    return {"complete": r.complete, "trip": r.trip, "error": r.error,
            "periods": r.periods_done, "periods_planned": r.periods_planned,
            "metrics": r.metrics, "link_stats": r.link_stats,
            "switching_digest": r.switching_digest, "host_wall_s": r.host_wall_s,
            "inconclusive": list(r.inconclusive), "late_fraction_max": r.late_fraction_max,
            "dut_build": r.dut_build, "dut_settings": r.dut_settings}


def dut_record(dut: str, build: str | None, settings: dict | None) -> dict:
    """The run log's ``dut`` metadata: the DUT's firmware, (protocol v2) its build id and
    the settings it confirmed by readback."""
    return {"dut": dut, "dut_build": build, "dut_settings": settings}


def with_derived(data: dict) -> dict:
    """The run's arrays plus the F2812 loop-time model per period."""
    out = dict(data)
    if "horizon" in out and len(out["horizon"]):
        out["f2812_model_us"] = f2812_loop_time_us(np.nan_to_num(out["horizon"], nan=0.0))
    return out


def start_run_log(plan: RunPlan, target, path: str | Path,
                  extra_meta: dict | None = None) -> RunLog:
    """Open the log of a run that is about to start on ``target`` (live logging)."""
    return RunLog(path, run_meta(plan.experiment, case=plan.case.label,
                                 point=plan.point.label, controller=plan.controller,
                                 target=target.name, timing=target.timing, link=target.link,
                                 dut=None, plant=plan.plant, control=plan.control,
                                 extra=extra_meta))


def finish_run_log(log: RunLog, r: RunResult) -> RunLog:
    """Write what the live log does not have yet, the events and the result record.

    The log stays open: measurements may follow, then ``log.finish()``.
    """
    if r.dut and not log.has_meta("dut"):   # (the emulated target writes it at once)
        log.add_meta("dut", dut_record(r.dut, r.dut_build, r.dut_settings))
    log.write_blocks(with_derived(r.data), r.periods_done, r.plant.ts_s)
    for ev in r.events:
        log.event(ev.get("time_s", 0.0), ev.get("kind", ""), ev.get("detail", ""))
    for window in fault_windows(r.data, r.plant):
        log.fault(window)
    dut_fault = r.metrics.get("detection_period")
    if dut_fault is not None and dut_fault == dut_fault:          # (not NaN)
        log.event(dut_fault * r.plant.ts_s, "dut_fault",
                  f"the DUT reported {fault_name(r.metrics['dut_fault_code'])} at period "
                  f"{dut_fault:g}")
    if r.trip:
        log.event(r.periods_done * r.plant.ts_s, "trip", r.trip)
    if r.error:
        log.event(r.periods_done * r.plant.ts_s, "error", r.error)
    for reason in r.inconclusive:
        log.event(r.periods_done * r.plant.ts_s, "inconclusive", reason)
    if r.link_stats:
        log.link_stats(r.link_stats, r.periods_done * r.plant.ts_s)
    log.write_result(result_meta(r))
    return log


def write_run_log(r: RunResult, exp: Experiment, path: str | Path,
                  extra_meta: dict | None = None) -> RunLog:
    """Log a finished run; returns the open log (measurements may follow; then finish())."""
    log = RunLog(path, run_meta(exp, **_result_meta_args(r), extra=extra_meta))
    return finish_run_log(log, r)
