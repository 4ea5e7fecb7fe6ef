"""A campaign's verdicts: each limit and each comparative claim judged across its runs.

The measurements made here are ordinary :class:`~runrecord.measurements.Measurement`
objects with a declared limit, so the report, the session log and pytest count them as
they count any other; what is new is what their value is:

* a thresholds entry ``[E.metric.controller]`` of a campaign is judged by the
  ``[campaign]`` rule: ``pass_rate`` — the value is the one-sided Clopper–Pearson lower
  bound of the share of runs within the entry's limit, its limit ``≥ pass_rate``;
  ``quantile`` — the value is the confidence bound of the q-quantile (upper for a
  ``max``, lower of the 1−q quantile for a ``min``), its limit the entry's own;
* a comparative claim is judged on the paired gain: the value is the mean gain, its
  limit ``> min_gain_pct``, and it is INCONCLUSIVE — within noise, with the interval in
  the reason — unless the whole interval lies on one side.

A metric no entry names gets no measurement, only its distribution in the campaign
record (the report draws it).
"""

from __future__ import annotations

import math

from runrecord.measurements import Limit, Measurement

from reports.campaign_stats import (CAMPAIGN_SUFFIX, FAILS, WITHIN_NOISE, distribution,
                                    paired_gain, pass_rate, quantile_bound, runs_needed)

from hil.plan.experiments import paper_value
from hil.session.campaign import CampaignResult


def perturbation_text(rules) -> str:
    """The modelling choices a campaign's numbers rest on, in one line."""
    p = rules.perturbations
    tol = ", ".join(f"{k} ±{v:g} %" for k, v in p.tolerance_pct.items() if v)
    parts = [f"plant tolerances {tol} ({p.distribution})" if tol else "no plant tolerances",
             f"ADC noise {p.noise_std_a:g} A" if p.noise_std_a else "no ADC noise",
             f"load steps ±{p.load_jitter_s * 1e3:g} ms" if p.load_jitter_s else
             "load steps fixed",
             f"RK4 sub-steps {'|'.join(map(str, p.substeps))}" if p.substeps else
             "sub-steps fixed",
             f"encoder zero offset 0 … {p.encoder_offset_counts:g} count"
             if p.encoder_offset_counts else "encoder zero offset fixed"]
    return "; ".join(parts) + f"; seed {rules.seed}"


def statistics(result: CampaignResult, metrics) -> list[dict]:
    """Per cell × controller × metric: the values by draw and their distribution (the
    campaign record keeps them; the report draws them)."""
    conf = result.rules.confidence
    out = []
    for case, point in result.cells():
        for ctrl in result.controllers():
            for metric in metrics:
                values = result.values(metric, ctrl, case, point)
                if all(v is None for v in values):
                    continue
                d = distribution(values, conf)
                out.append({"case": case, "point": point, "controller": ctrl,
                            "metric": metric, "values": values, "n": d.n,
                            "median": d.median, "low": d.low, "high": d.high,
                            "min": d.minimum, "max": d.maximum, "confidence": conf,
                            "text": d.text()})
    return out


def gains(result: CampaignResult) -> list[dict]:
    """Per claim and cell where both of its controllers ran: the paired gain and its
    verdict."""
    out = []
    for claim in result.rules.claims_for(result.experiment):
        for case, point in result.cells():
            ran = {x.controller for x in result.items if x.case == case and x.point == point}
            if not {claim.proposed, claim.baseline} <= ran:
                continue
            g = paired_gain(result.values(claim.metric, claim.proposed, case, point),
                            result.values(claim.metric, claim.baseline, case, point),
                            result.rules.confidence, claim.min_gain_pct)
            out.append({"case": case, "point": point, "metric": claim.metric,
                        "proposed": claim.proposed, "baseline": claim.baseline,
                        "n": g.n, "mean_pct": g.mean_pct, "low_pct": g.low_pct,
                        "high_pct": g.high_pct, "claim_pct": g.claim_pct,
                        "confidence": g.confidence, "gains_pct": list(g.gains_pct),
                        "only_baseline": g.only_baseline, "only_proposed": g.only_proposed,
                        "neither": g.neither, "verdict": g.verdict, "text": g.text()})
    return out


def judge(result: CampaignResult, thresholds: dict, claim_gains: list
          ) -> tuple[list[Measurement], set, list]:
    """The campaign's measurements, the thresholds keys they applied, and the entries of
    this experiment it did not judge, with why (a campaign judges an entry only where
    it names one cell: a sweep's or a multi-case entry is its test case's)."""
    rules, exp = result.rules, result.experiment
    conf = rules.confidence
    where = perturbation_text(rules)
    used, out = set(), []
    cells_of: dict[str, list] = {}
    for case, point in result.cells():
        for ctrl in result.controllers():
            if any(x.controller == ctrl and x.case == case and x.point == point
                   for x in result.items):
                cells_of.setdefault(ctrl, []).append((case, point))
    unjudged = []
    for (e, metric, ctrl), thr in sorted(thresholds.items()):
        if e != exp.id:
            continue
        cells = cells_of.get(ctrl, [])
        if len(cells) != 1:                     # a sweep's entries are its test's to judge
            unjudged.append(f"[{e}.\"{metric}\".{ctrl}]: " + (
                f"{len(cells)} cells of {ctrl} (a sweep's or several cases' entry: the "
                "test case judges it)" if cells else f"no run of {ctrl}"))
            continue
        values = result.values(metric, ctrl, *cells[0])
        if all(v is None for v in values) and not any(
                metric in x.metrics for x in result.items if x.controller == ctrl):
            unjudged.append(f"[{e}.\"{metric}\".{ctrl}]: no run has the metric "
                            "(a test case's own measurement)")
            continue
        used.add(f"{e}.{metric}.{ctrl}")
        n = len(values)
        within = sum(1 for v in values if v is not None and thr.limit.check(v))
        d = distribution(values, conf)
        if rules.rule == "pass_rate":
            pr = pass_rate(within, n, conf)
            short = "" if within < n or pr.lower_bound >= rules.pass_rate else \
                f"; all passed, but {n} runs cannot show {rules.pass_rate:.0%} at " \
                f"{conf:.0%} confidence: {runs_needed(rules.pass_rate, conf)} can"
            out.append(Measurement(
                name=f"{metric} pass rate {CAMPAIGN_SUFFIX}", value=pr.lower_bound, unit="",
                limit=Limit(low=rules.pass_rate), experiment=e, controller=ctrl,
                why=f"≥ {rules.pass_rate:.0%} of runs within {thr.limit.text(thr.unit)} "
                    f"({thr.why}), at {conf:.0%} confidence (Clopper–Pearson lower bound)",
                note=f"{within} of {n} runs within the limit{short}; {metric} "
                     f"{d.text(thr.unit)}; perturbations: {where}"))
        else:
            q = rules.quantile
            for bound, high in (("high", True), ("low", False)):
                lim = thr.limit.high if high else thr.limit.low
                if lim is None:
                    continue
                p = q if high else 1 - q
                b = quantile_bound(values, p, conf, upper=high)
                out.append(Measurement(
                    name=f"{metric} p{p * 100:g} {'upper' if high else 'lower'} bound "
                         f"{CAMPAIGN_SUFFIX}",
                    value=b, unit=thr.unit,
                    limit=Limit(high=lim) if high else Limit(low=lim), experiment=e,
                    controller=ctrl, paper=paper_value(e, metric, ctrl),
                    why=f"the {p:.0%} quantile of {metric} within the limit at {conf:.0%} "
                        f"confidence ({thr.why})",
                    note=f"{d.text(thr.unit)}; NaN: too few runs for this bound; "
                         f"perturbations: {where}"))
    for g in claim_gains:                       # gains(result), computed once
        label = f"{g['case']}/{g['point']}" if len(result.cells()) > 1 else ""
        name = f"{g['metric']} gain over {g['baseline']} %"
        # the value is the mean gain; where the verdict is FAILS although the mean meets
        # the limit's ≥ (every draw exactly at the claim), it is no value: never a PASS
        value = g["mean_pct"] if g["verdict"] != FAILS or not g["mean_pct"] >= g["claim_pct"] \
            else math.nan
        out.append(Measurement(
            name=name + (f"[{label}]" if label else "") + f" {CAMPAIGN_SUFFIX}",
            value=value, unit="%", limit=Limit(low=g["claim_pct"]),
            experiment=exp.id, controller=g["proposed"],
            why=f"claim: {g['proposed']} beats {g['baseline']} on {g['metric']} by more "
                f"than {g['claim_pct']:g} %, judged on the {conf:.0%} t interval of the paired "
                "gain ([campaign.claims] of the thresholds file, or the experiment's "
                "controllers by default)",
            note=f"{g['text']}; perturbations: {where}",
            inconclusive=g["text"] if g["verdict"] == WITHIN_NOISE else ""))
        used.add(f"campaign.claims.{exp.id}")
    return out, used, unjudged
