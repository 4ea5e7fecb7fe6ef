"""Running a campaign inside a session: plans, cache, executor, logs, the campaign record.

Every run's log is written and finished in the session folder the moment its result
arrives (so a SIGKILL loses at most the runs in flight), then copied into the result
cache. Runs found in the cache are taken first, before anything runs. At the end the
campaign record — ``campaign_<E>.mcap``: the rules, every run's draw, digest and
metrics, the distributions, the gains and the campaign's measurements — goes beside the
run logs; the report reads it like any other log.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from runrecord import RunLog

from hil.errors import BenchSetupError
from hil.plan.experiments import Experiment
from hil.run.log_run import log_name
from hil.session.campaign import (CampaignResult, CampaignRun, RunCache, cacheable,
                                  campaign_plans, code_version, plan_key, request_identity,
                                  take_from_cache)
from hil.session.campaign_exec import open_executor
from hil.session.campaign_verdicts import judge, gains, perturbation_text, statistics
from hil.session.sweep import headline
from hil.session.results import RefusedRun

#: the result cache's folder when not RUNS_DIR/cache (several runs folders sharing one)
CACHE_ENV = "HIL_RUN_CACHE"
#: the name of a campaign record (a log that is not a run: reports.model.is_campaign)
CAMPAIGN_KIND = "campaign"


def campaign_log_name(plan, key: str, worker: str = "") -> str:
    """``E1_sine_nominal_aave__d0007-1a2b3c4d.mcap``: the labels, the draw and the start
    of the plan key — two plans of one session (an override the labels do not show)
    never share a file; an xdist worker's start ``gwN_`` (the workers share one session
    folder, as for every run log)."""
    return log_name(plan, f"{worker}_" if worker else "").removesuffix(".mcap") + \
        f"__d{plan.draw.index:04d}-{key[:8]}.mcap"


def run_campaign(session, exp: Experiment, runs: int, controllers=None, overrides=None, *,
                 full: bool = False, rules=None, test: str = "",
                 scheduler: str | None = None, workers: int = 0) -> CampaignResult:
    """``runs`` draws of every case × point × controller of ``exp``; see the module."""
    s = session.settings
    rules = rules or session.campaign_rules
    t0 = time.monotonic()
    plans = campaign_plans(exp, runs, rules, controllers, full=full, overrides=overrides)
    request_text = request_identity(s.request)
    keyed = [(plan_key(p, request_text), p) for p in plans]
    result = CampaignResult(experiment=exp, runs=runs, rules=rules)
    cache = RunCache(Path(os.environ.get(CACHE_ENV) or s.runs_dir / "cache"))
    extra = session._run_meta(exp, test)
    done: dict[str, CampaignRun] = {}
    if not s.worker:
        session.book.open()
    s.session_dir.mkdir(parents=True, exist_ok=True)
    for key, plan in keyed:                           # what an earlier campaign left
        hit = cache.get(key)
        if hit is not None:
            dst = s.session_dir / campaign_log_name(plan, key, s.worker)
            take_from_cache(hit[0], dst)
            done[key] = CampaignRun.from_json(hit[1], dst.name, cached=True)
    missing = [(k, p) for k, p in keyed if k not in done]
    session.progress(f"{exp.id} campaign: {runs} draw(s) × {len(plans) // max(runs, 1)} "
                     f"run(s) = {len(plans)}; {len(done)} from the result cache, "
                     f"{len(missing)} to run")
    refused = []
    if missing:
        executor = open_executor(lambda: session.target, s.request, scheduler=scheduler,
                                 workers=workers)
        try:
            session.progress(f"{exp.id} campaign: running {executor.describe()}")
            jobs = [(key, plan, s.session_dir / campaign_log_name(plan, key, s.worker), {
                **extra, "campaign": {"key": key, "draw": plan.draw.describe(),
                                      "runs": runs, "code_version": code_version(),
                                      "perturbations": rules.perturbations.describe()}})
                    for key, plan in missing]
            for key, plan, item, timing, refusal in executor.run(jobs):
                if item is None:
                    refused.append(RefusedRun.of(plan, refusal))
                    session.progress(f"{exp.id} draw {plan.draw.index} {plan.controller}: "
                                     f"REFUSED by the DUT: {refusal}")
                    continue
                done[key] = item
                if result.first_result_s is None:
                    result.first_result_s = time.monotonic() - t0
                if cacheable(item, timing):
                    cache.put(key, s.session_dir / item.log, item)
                result.ran += 1
                session.progress(
                    f"{exp.id} campaign [{len(done)}/{len(plans)}] draw={plan.draw.index} "
                    f"case={item.case} point={item.point} controller={item.controller}: "
                    f"{headline(item.metrics)} {item.status}")
        except BenchSetupError:
            if not done:
                session.book.discard()
            raise
        finally:
            executor.close()
    result.items = [done[k] for k, _ in keyed if k in done]
    result.cached = sum(1 for x in result.items if x.cached)
    result.refused = refused
    result.elapsed_s = time.monotonic() - t0
    first = (f"; first result after {result.first_result_s:.1f} s"
             if result.first_result_s is not None else "")
    session.progress(f"{exp.id} campaign done in {result.elapsed_s:.1f} s "
                     f"({result.ran} run, {result.cached} from the cache{first})")
    return result


def write_campaign_record(session, result: CampaignResult, test: str):
    """The campaign's statistics as ``campaign_<E>.mcap``; returns (its open log, the
    campaign's measurements). A measurement goes into the log when a reader takes it
    (``hil run`` all of them, a test the ones it asserts on), so that the report counts
    what was judged, as pytest does; the log is finished with the run logs of the
    reader's group (Session.finish_logs_of, Session.close)."""
    exp = result.experiment
    result.gains = gains(result)
    measurements, used, unjudged = judge(result, session.thresholds, result.gains)
    result.unjudged = unjudged
    session.thresholds_used.setdefault(test, set()).update(used)
    metrics = list(dict.fromkeys([*exp.report_metrics, *(
        m for (e, m, _c) in session.thresholds if e == exp.id)]))
    result.statistics = statistics(result, metrics)
    meta = {**session._run_meta(exp, test), "kind": CAMPAIGN_KIND, "experiment": exp.id,
            "title": exp.title, "figure": exp.figure, "controller": "",
            "campaign": {"runs": result.runs, "rules": result.rules.describe(),
                         "perturbation_text": perturbation_text(result.rules),
                         "code_version": code_version(), "ran": result.ran,
                         "cached": result.cached,
                         "items": [x.to_json() for x in result.items],
                         "statistics": result.statistics,
                         "unjudged": unjudged,
                         "gains": result.gains}}
    worker = session.settings.worker
    stem = f"{worker}_campaign_{exp.id}" if worker else f"campaign_{exp.id}"
    path = Path(session.settings.session_dir) / f"{stem}.mcap"
    n = 1
    while path.exists():
        n += 1
        path = path.with_name(f"{stem}__{n}.mcap")
    log = RunLog(path, meta)
    # whole: every run there, none ended on an error (a trip is a data point of the
    # pass rates, not a broken campaign)
    every = len(result.items) == result.runs * max(1, len(
        {(x.case, x.point, x.controller) for x in result.items}))
    errors = [x for x in result.items if x.error]
    complete = every and not errors
    log.write_result({"complete": complete, "periods": 0, "periods_planned": 0,
                      "metrics": {}, "campaign": True,
                      "error": None if complete else
                      f"{len(errors)} run(s) of the campaign ended on an error (see them)"
                      if errors else "not every run of the campaign is there"})
    session.keep_log(result, log, test)
    return log, measurements
