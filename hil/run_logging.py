"""Turn a run into its MCAP log: metadata of the run, its arrays, events, result.

Kept apart from :mod:`runrecord` (the file format) so that the format knows
nothing of experiments, and apart from the runners so that they stay free of I/O.
"""

from __future__ import annotations

import datetime as _dt
import platform
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .controllers.loop_time import f2812_loop_time_us
from .experiments import Experiment
from .model_target import RunResult
from runrecord import RunLog, git_revision, package_versions

_GIT = None


def _git() -> str:
    global _GIT
    if _GIT is None:
        _GIT = git_revision()
    return _GIT


def log_name(r: RunResult, prefix: str = "") -> str:
    raw = f"{prefix}{r.experiment}_{r.case}_{r.point}_{r.controller}"
    safe = re.sub(r"[^A-Za-z0-9_.=-]+", "_", raw.replace("+", "plus").replace("-", "minus")
                  if r.case in "+-" else raw)
    return safe[:180] + ".mcap"


def run_meta(r: RunResult, exp: Experiment, extra: dict | None = None) -> dict:
    point = next((p for p in exp.points(True) + exp.points(False) if p.label == r.point), None)
    meta = {
        "experiment": exp.id, "title": exp.title, "figure": exp.figure, "summary": exp.summary,
        "case": r.case, "point": r.point,
        "point_settings": dict(point.settings) if point else {},
        "point_mismatch": dict(point.mismatch) if point else {},
        "controller": r.controller, "sensing": r.sensing, "target": r.target,
        "timing": r.timing, "link": r.link, "dut": r.dut, "git_revision": _git(),
        "plant": asdict(r.plant), "control": asdict(r.control),
        "paper": [asdict(p) for p in exp.paper], "package_versions": package_versions(),
        "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "duration_s": exp.duration_s, "steady_after_s": exp.steady_after_s,
        "host": platform.node(),
    }
    meta.update(extra or {})
    return meta


def result_meta(r: RunResult) -> dict:
    return {"complete": r.complete, "trip": r.trip, "error": r.error,
            "periods": r.periods_done, "periods_planned": r.periods_planned,
            "metrics": r.metrics, "link_stats": r.link_stats,
            "switching_digest": r.switching_digest, "host_wall_s": r.host_wall_s}


def with_derived(data: dict) -> dict:
    """The run's arrays plus the F2812 loop-time model per period."""
    out = dict(data)
    if "horizon" in out and len(out["horizon"]):
        out["f2812_model_us"] = f2812_loop_time_us(np.nan_to_num(out["horizon"], nan=0.0))
    return out


def start_run_log(r: RunResult, exp: Experiment, path: str | Path,
                  extra_meta: dict | None = None) -> RunLog:
    """Open the log of a run that is about to start (live logging of long runs)."""
    return RunLog(path, run_meta(r, exp, extra_meta))


def finish_run_log(log: RunLog, r: RunResult) -> RunLog:
    """Write what the live log does not have yet, the events and the result record.

    The log stays open: measurements may follow, then ``log.finish()``.
    """
    if r.dut:
        log.add_meta("dut", {"dut": r.dut})
    log.write_blocks(with_derived(r.data), r.periods_done, r.plant.ts_s)
    for ev in r.events:
        log.event(ev.get("time_s", 0.0), ev.get("kind", ""), ev.get("detail", ""))
    if r.trip:
        log.event(r.periods_done * r.plant.ts_s, "trip", r.trip)
    if r.error:
        log.event(r.periods_done * r.plant.ts_s, "error", r.error)
    if r.link_stats:
        log.link_stats(r.link_stats, r.periods_done * r.plant.ts_s)
    log.write_result(result_meta(r))
    return log


def write_run_log(r: RunResult, exp: Experiment, path: str | Path,
                  extra_meta: dict | None = None) -> RunLog:
    """Log a finished run; returns the open log (measurements may follow; then finish())."""
    return finish_run_log(start_run_log(r, exp, path, extra_meta), r)
