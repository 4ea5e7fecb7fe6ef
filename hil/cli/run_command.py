"""``hil run``: one experiment as a bench session (:class:`hil.session.Session`).

The session leaves ``runs/<session>/`` with one MCAP log per run, ``session.mcap`` and
``report.html`` and points ``runs/latest`` there, as ``pytest testcases`` does. Each
run's metrics are judged against the thresholds entries that name exactly that run;
one outcome per run is booked in the session log. The exit statuses are
:mod:`hil.cli`'s.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

from plant_rt.errors import ConfigError
from runrecord.measurements import FAIL
from runrecord.provenance import file_sha256

from hil.cli.options import (CHECKOUT, EXIT_FAILED, EXIT_INCOMPLETE, EXIT_INCONCLUSIVE,
                             EXIT_OK, EXIT_REFUSED, RUNS_DIR_ENV, controller_overrides)
from hil.plan.experiments import get_experiment


def _fmt(v, spec=".4g"):
    if v is None or isinstance(v, float) and math.isnan(v):
        return "—"
    return format(v, spec) if isinstance(v, (int, float)) else str(v)


#: the table's columns; a run with injected faults shows what the drive did instead
TRACKING_COLUMNS = ("itae_pos", "itae_speed", "max_static_error_rad", "max_delay_s",
                    "mean_horizon", "horizon_convergence_s")
FAULT_COLUMNS = ("onset_period", "detection_period", "detection_periods", "dut_fault_code",
                 "peak_current_after_fault_a")


def _print_table(results, exp, out) -> None:
    faulted = any("onset_period" in r.metrics for r in results)
    cols = FAULT_COLUMNS if faulted else TRACKING_COLUMNS
    header = ["case", "point", "controller", *cols, "loop_time_f2812_max_us", "status"]
    rows = []
    for r in results:
        m = r.metrics
        rows.append([r.case, r.point, r.controller, *(_fmt(m.get(c, float("nan"))) for c in cols),
                     _fmt(m.get("loop_time_f2812_max_us", float("nan"))),
                     r.status])
        if "servo_stiffness" in m:
            rows[-1][-1] += f"  K={m['servo_stiffness']:.4g} N·m/rad"
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    print(f"{exp.id} — {exp.title} ({exp.figure}); sensing: {exp.sensing}", file=out)
    for row in (header, *rows):
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths)), file=out)
    if exp.paper:
        print("paper values (proposed / conventional):", file=out)
        for p in exp.paper:
            print(f"  {p.metric}: {_fmt(p.proposed)} / {_fmt(p.conventional)} {p.unit}"
                  f"  ({p.note})", file=out)


def session_settings(args):
    """``hil run``'s options as a session's settings, every check done (ConfigError)."""
    from hil.session.settings import (SessionSettings, check_runs_dir, new_session_dir,
                                      resolve_thresholds)
    from hil.targets.factory import TargetRequest, check_request
    request = check_request(TargetRequest(kind=args.target, default_kind="model",
                                          bench=args.bench, link=args.link,
                                          timing=args.timing, dut_cmd=args.dut_cmd,
                                          sil_numeric=args.sil_numeric))
    given_runs = args.runs_dir or os.environ.get(RUNS_DIR_ENV)
    runs_dir = Path(given_runs or "runs")
    check_runs_dir(runs_dir, "--runs-dir" if args.runs_dir else
                   RUNS_DIR_ENV if given_runs else "the default runs folder")
    session_dir = new_session_dir(runs_dir)
    default = Path("testcases") / "thresholds.toml"
    if not default.exists():
        default = CHECKOUT / "testcases" / "thresholds.toml"
    thresholds = resolve_thresholds(Path(args.thresholds) if args.thresholds else default,
                                    args.thresholds, "--thresholds")
    bench = getattr(request, "bench", None)
    return SessionSettings(
        target=request.kind, request=request, link=args.link, timing=args.timing,
        bench=args.bench, runs_dir=runs_dir, session_dir=session_dir,
        report=Path(args.report) if args.report else session_dir / "report.html",
        report_given=bool(args.report), full=args.full,
        thresholds=thresholds[0] if thresholds else None,
        thresholds_data=thresholds[1] if thresholds else None,
        bench_sha256=file_sha256(args.bench),
        sil_numeric=args.sil_numeric, operator=args.operator or getattr(bench, "operator", None),
        station=args.station or getattr(bench, "station", None), front_end="hil run",
        campaign_runs=args.campaign, scheduler=args.scheduler,
        campaign_workers=args.campaign_workers)


def cmd_run(args) -> int:
    from hil.session.session import Session
    exp = get_experiment(args.experiment)
    overrides = controller_overrides(args)
    if (args.scheduler or args.campaign_workers is not None) and not args.campaign:
        raise ConfigError(f"{'--scheduler' if args.scheduler else '--campaign-workers'} "
                          "applies to a campaign: add --campaign N")
    settings = session_settings(args)

    def progress(line):
        print(line, file=sys.stderr, flush=True)

    session = Session(settings, progress)
    reader = session.current_test = f"hil run {exp.id}"
    results = None
    try:
        # (a controller named twice runs once)
        results = session.run(exp, tuple(dict.fromkeys(args.controller))
                              if args.controller else None, overrides, full=args.full)
        # the thresholds were written for the experiment's own settings: a run with
        # --n2 / --kp is not judged against them
        judged = session.judge_metrics(results, reader) if not overrides else []
        _book(session, results, reader, judged)
    finally:
        session.close()
        page = finish_session(session, results)
    target = session.target.name
    if args.json:
        json.dump({"experiment": exp.id, "target": target,
                   "runs": [r.summary() for r in results],
                   "refused": [r.summary() for r in results.refused],
                   **where_it_went(settings, page)}, sys.stdout, indent=2, allow_nan=True)
        print()
    else:
        _print_table(results, exp, sys.stdout)
        _print_judged(judged, results.refused, settings.thresholds, sys.stdout,
                      session.unjudged_entries(results) if not overrides else [])
    if any(r.inconclusive for r in results):
        return EXIT_INCONCLUSIVE
    if not all(r.complete for r in results):
        return EXIT_INCOMPLETE
    if results.refused:
        return EXIT_REFUSED
    return EXIT_FAILED if any(m.outcome == FAIL for m in judged) else EXIT_OK


def _print_judged(judged, refused, thresholds, out, unjudged=()) -> None:
    """What the report will say of these runs: each judged limit, each entry of the
    thresholds file left unjudged and why, each refused run."""
    if judged:
        print(f"judged against {thresholds} (the limits only: known deviations are the "
              "test cases'):", file=out)
        for m in judged:
            print(f"  {m.describe()}", file=out)
    if unjudged:
        print(f"not judged here, of {thresholds}:", file=out)
        for line in unjudged:
            print(f"  {line}", file=out)
    for x in refused:
        print(f"REFUSED {x.case} {x.point} {x.controller}: {x.reason}", file=out)


def _book(session, results, reader: str, judged) -> None:
    """One outcome per run in the session log, as pytest books one per test: passed,
    failed (incomplete, or a judged measurement failed), inconclusive, or skipped with
    the DUT's reason (refused)."""
    for r in list.__iter__(results):
        mine = [m for m in judged if m.controller == r.controller]   # all limited
        failed = [m for m in mine if m.outcome == FAIL]
        if r.inconclusive:
            category, reason = "inconclusive", "; ".join(r.inconclusive)
        elif not r.complete:
            category, reason = "failed", r.error or f"tripped: {r.trip}"
        elif failed:
            category, reason = "failed", "; ".join(m.describe() for m in failed)
        else:
            category, reason = "passed", ""
        measured = [f"{m.experiment}.{m.name}.{m.controller}" for m in mine]
        session.book.add(f"{reader}::{r.case}/{r.point}/{r.controller}", "call", category,
                         reason, r.host_wall_s, r.experiment, hil=True, measured=measured)
    for x in results.refused:
        session.book.add(f"{reader}::{x.case}/{x.point}/{x.controller}", "setup", "skipped",
                         f"refused by the DUT: {x.reason}", 0.0, x.experiment, hil=True)


def where_it_went(settings, page) -> dict:
    """The end of ``hil run --json``: the session folder, the report and its verdict."""
    return {"session": str(settings.session_dir),
            "report": str(settings.report) if page else None,
            "verdict": page.verdict if page else None}


def finish_session(session, results):
    """The session log's summary and the report (when a run left a log); None without.

    The summary's exit status reads as pytest's would (the report knows those): 0 every
    booked outcome passed or was skipped, 1 some failed, 2 interrupted (Ctrl-C), 3 the
    session ended on an error: not every run ran."""
    counts = session.book.counts()
    error = sys.exc_info()[1]
    status = (2 if isinstance(error, KeyboardInterrupt) else 3) if error is not None or \
        results is None else 1 if {"failed", "inconclusive"} & set(counts) else 0
    session.book.finish({"exitstatus": status,
                         "thresholds_file": str(session.settings.thresholds)
                         if session.settings.thresholds else None})
    if not session.has_run_logs():
        return None
    page = session.write_report()
    print(f"hil: run logs (MCAP): {session.settings.session_dir}", file=sys.stderr)
    print(f"hil: HTML report: {session.settings.report} (verdict {page.verdict}; "
          f"{', '.join(f'{n} {c}' for c, n in counts.items()) or 'no run booked'})",
          file=sys.stderr)
    return page
