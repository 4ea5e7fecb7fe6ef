"""``hil run EX --campaign N``: one experiment as a campaign, judged with its confidence.

The session is the same as a plain ``hil run``'s (logs, ``session.mcap``, report,
``runs/latest``); the runs are N draws of the declared perturbations
(hil/session/campaign_run.py) and the outcomes booked are the campaign's measurements
— each limit as a pass rate (or a quantile bound), each claim as HOLDS / FAILS /
INCONCLUSIVE — not the single runs, whose spread is what is being measured.
"""

from __future__ import annotations

import json
import math
import sys

from runrecord.measurements import FAIL, INCONCLUSIVE, PASS

from hil.cli.options import (EXIT_FAILED, EXIT_INCOMPLETE, EXIT_INCONCLUSIVE, EXIT_OK,
                             EXIT_REFUSED)


def _fmt(v) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
        else f"{v:.4g}"


def report_statistics(result) -> list[dict]:
    """The distributions of the experiment's report metrics (the record keeps those of
    every thresholds metric too), from the ones computed with the record."""
    exp = result.experiment
    if not exp.report_metrics:
        from hil.session.campaign_verdicts import statistics
        return statistics(result, ("itae_pos",))
    return [s for s in result.statistics if s["metric"] in exp.report_metrics]


def print_campaign(result, measurements, out) -> None:
    """Each metric as a distribution, then each verdict with its confidence."""
    from hil.session.campaign_verdicts import perturbation_text
    exp = result.experiment
    rules = result.rules
    print(f"{exp.id} — {exp.title}: campaign of {result.runs} draw(s) "
          f"({result.ran} run now, {result.cached} from the result cache)", file=out)
    print(f"perturbations: {perturbation_text(rules)}", file=out)
    stats = report_statistics(result)
    header = ["case", "point", "controller", "metric", "median",
              f"{rules.confidence:.0%} CI of the median", "min … max", "runs"]
    rows = [[s["case"], s["point"], s["controller"], s["metric"], _fmt(s["median"]),
             f"{_fmt(s['low'])} … {_fmt(s['high'])}", f"{_fmt(s['min'])} … {_fmt(s['max'])}",
             str(s["n"])] for s in stats]
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    for row in (header, *rows):
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths)), file=out)
    tripped = [x for x in result.items if not x.complete]
    if tripped:
        print(f"{len(tripped)} run(s) did not complete (counted as outside every limit): "
              + "; ".join(f"draw {x.draw} {x.controller}: {x.status}" for x in tripped[:5])
              + (" …" if len(tripped) > 5 else ""), file=out)
    if measurements:
        print("verdicts:", file=out)
        for m in measurements:
            print(f"  {m.describe()}", file=out)
            print(f"      {m.note}", file=out)
    elif not result.gains:
        print("no limit of the thresholds file names a single cell of this experiment, "
              "and it has no comparative claim: nothing judged (distributions only)",
              file=out)
    if result.unjudged:
        print("not judged by this campaign (its verdict says nothing of them):", file=out)
        for line in result.unjudged:
            print(f"  {line}", file=out)
    for x in result.refused:
        print(f"REFUSED {x.case} {x.point} {x.controller}: {x.reason}", file=out)


def _book(session, result, measurements, reader: str) -> None:
    """One outcome per campaign measurement (the report's tests section and the
    exit status agree with it), one skip per refused run."""
    category = {PASS: "passed", FAIL: "failed", INCONCLUSIVE: "inconclusive"}
    for m in measurements:
        session.book.add(f"{reader}::{m.name}/{m.controller}", "call",
                         category.get(m.outcome, "failed"),
                         "" if m.outcome == PASS else m.describe(), 0.0, m.experiment,
                         hil=True)
    for x in result.refused:
        session.book.add(f"{reader}::{x.case}/{x.point}/{x.controller}", "setup", "skipped",
                         f"refused by the DUT: {x.reason}", 0.0, x.experiment, hil=True)


def cmd_campaign(args) -> int:
    from hil.cli.options import controller_overrides
    from hil.cli.run_command import finish_session, session_settings, where_it_went
    from hil.plan.experiments import get_experiment
    from hil.session.session import Session
    exp = get_experiment(args.experiment)
    overrides = controller_overrides(args)
    settings = session_settings(args)

    def progress(line):
        print(line, file=sys.stderr, flush=True)

    session = Session(settings, progress)
    reader = session.current_test = f"hil run {exp.id} --campaign {args.campaign}"
    result = measurements = None
    try:
        result, measurements = session.run_campaign(
            exp, args.campaign, tuple(args.controller) if args.controller else None,
            overrides, full=args.full)
        if overrides:       # limits were written for the experiment's own settings
            measurements = []
        for m in measurements:      # hil run judges every one
            session.record_campaign_measurement(result, m)
        _book(session, result, measurements, reader)
    finally:
        session.close()
        page = finish_session(session, result)
    if args.json:
        json.dump({"experiment": exp.id, "target": settings.target,
                   "campaign": {**result.rules.describe(), "runs": result.runs,
                                "ran": result.ran, "cached": result.cached,
                                "elapsed_s": result.elapsed_s,
                                "first_result_s": result.first_result_s},
                   "runs": [x.summary() for x in result.items],
                   "refused": [x.summary() for x in result.refused],
                   "statistics": report_statistics(result),
                   "gains": result.gains,
                   "measurements": [m.to_dict() for m in measurements],
                   "unjudged": result.unjudged,
                   **where_it_went(settings, page)}, sys.stdout, indent=2, allow_nan=True)
        print()
    else:
        print_campaign(result, measurements, sys.stdout)
    if any(x.inconclusive for x in result.items) or any(
            m.outcome == INCONCLUSIVE for m in measurements):
        return EXIT_INCONCLUSIVE
    if any(x.error for x in result.items):
        return EXIT_INCOMPLETE
    if result.refused:
        return EXIT_REFUSED
    return EXIT_FAILED if any(m.outcome == FAIL for m in measurements) else EXIT_OK
