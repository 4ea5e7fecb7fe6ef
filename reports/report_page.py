"""The acceptance report: one self-contained HTML page built from MCAP run logs alone.

    from reports import build_report
    build_report(["runs/"], "report.html")

Every ``*.mcap`` file (directories are searched recursively) is read with
:func:`runrecord.read_run`. A file that is not one of our run logs is listed under
"Unreadable logs" with the reason; a truncated run is shown, marked INCOMPLETE,
with whatever data it has. The page has inline CSS and inline SVG plots only: it
names no URL, so it opens anywhere without a network.

Sections: header (files, bench/DUT metadata), summary of the measurements with
PASS/FAIL/INFO and an overall verdict, then one section per experiment with its
sensing regime, runs, the paper's values beside ours, plots (time series or sweep
figures, as the logs say), events and link statistics.

This module gathers what each part of the page shows (plain data); the templates
``report.html.j2`` and ``report_section.html.j2`` lay it out.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from reports import model, svg
from reports.attachments import failed_checks
from reports.campaign_stats import is_campaign_measurement
from reports.campaign_section import (adopted_logs, block as campaign_block, campaign,
                                      curves_wanted, is_campaign)
from reports.figures import sweep_plots, time_plots
from reports.heatmap import heatmap_plots
from reports.formatting import fmt_any, fmt_num, list_text, sorted_values
from reports.hints import TIME_SERIES, Hints
from reports.loading import collect_mcap, collect_sessions, load_runs, load_sessions
from reports.paper import paper_table
from reports.render import (badge, file_link, fragment, generated_now, relpath, render,
    section_error, stylesheet)
from reports.tests_section import tests_section
from reports.timing_section import timing_rows
from reports.dut_settings_section import settings_rows
from reports.verdict import MeasurementRow, Verdict, inconclusive_reasons, verdict

DEFAULT_TITLE = "PMSM HIL acceptance report"
MAX_EVENTS = 50
#: the metrics of the runs table: (result.metrics key, column label)
RUN_COLUMNS = (("itae_pos", "itae_pos"), ("max_static_error_rad", "max static error"),
               ("max_delay_s", "max delay"), ("mean_horizon", "mean horizon P"))
#: the header lines naming where runs come from: (meta key, label)
PROVENANCE = (("target", "target"), ("timing", "timing"), ("link", "link"),
              ("dut", "DUT firmware"), ("bench_file", "bench file"),
              ("git_revision", "git revision"), ("session", "session(s)"),
              ("worker", "worker(s)"))


def distinct_text(runs: list, key: str, none: str = "—") -> str:
    """The distinct values of ``meta[key]`` in run order, as one line."""
    vals = model.distinct(runs, key)
    if not vals or vals == [None]:
        return none
    return ", ".join(fmt_any(v) if v is not None else none for v in vals)


def provenance_items(runs: list, with_started: bool = True,
                     skip: tuple = ()) -> list[tuple]:
    """Header lines saying where the runs come from: every value found, sorted; the
    meta keys in ``skip`` are left out (the report's sign-off block names them)."""
    items = [(label, list_text([model.meta(r, key) for r in runs],
                               none="none (model)" if key == "dut" else "—"))
             for key, label in PROVENANCE if key not in skip]
    items.append(("machine(s)", list_text([model.machine(r) for r in runs])))
    started = started_text(runs)
    if started and with_started:
        items.append(("runs started", started))
    pv = [v for v in sorted_values(model.meta(r, "package_versions") for r in runs)
          if isinstance(v, dict)]
    if pv:
        items.append(("package versions",
                      [", ".join(f"{k} {v}" for k, v in d.items()) for d in pv]))
    return items


def started_text(runs: list, distinct: bool = True) -> str:
    """``first … last`` start time of the runs ('' when no log says); the comparison
    header counts every run (``distinct=False``: two runs started within the same
    second still read as a span), the report header distinct times."""
    vals = model.distinct(runs, "started_utc") if distinct else \
        [model.meta(r, "started_utc") for r in runs]
    st = sorted(str(v) for v in vals if v)
    if not st:
        return ""
    return st[0] if len(st) == 1 else f"{st[0]} … {st[-1]}"


# ------------------------------------------------------------------ header / summary

@dataclass
class FileEntry:
    link: object
    what: str
    status: str                 # ok / INCOMPLETE / unreadable / ?


#: what the station lines say when no run log names an operator / station
NOT_GIVEN = "—, not given (bench file [station] or --operator/--station)"
#: the empty lines a printed page is signed on by hand: (role, label)
SIGNATURES = (("tested by", "Signed (name, date)"), ("accepted by", "Signed (name, date)"))
#: the meta keys the sign-off block names (the provenance lines below it leave them out)
SIGNOFF_KEYS = ("dut", "dut_build", "bench_file", "bench_sha256", "thresholds_file",
                "thresholds_sha256", "operator", "station")
_HEX = re.compile(r"^[0-9a-fA-F]+$")


@dataclass(frozen=True)
class Digest:
    """A hash as the sign-off block shows it: the first :attr:`SHORT` hex digits, the
    whole value in the element's title (and, printed, in full: paper has no hover)."""

    full: str
    SHORT = 12

    @property
    def short(self) -> str:
        return self.full[:self.SHORT] if _HEX.match(self.full) else self.full

    @property
    def rest(self) -> str:
        return self.full[len(self.short):]


@dataclass(frozen=True)
class SignoffLine:
    """One line of the sign-off block: every distinct value the runs give, each a tuple
    of parts (text or :class:`Digest`); ``missing``: no run gives one."""

    label: str
    values: list
    missing: bool = False


def _distinct_parts(parts_of_runs) -> list[tuple]:
    """Distinct part tuples in a fixed order (the page never depends on file order)."""
    out = {}
    for parts in parts_of_runs:
        out.setdefault(tuple(p.full if isinstance(p, Digest) else p for p in parts), parts)
    return [out[k] for k in sorted(out)]


def _file_parts(r, file_key: str, sha_key: str, none: str) -> tuple:
    """``name — SHA-256 abc…`` of a bench / thresholds file of one run."""
    f, sha = model.meta(r, file_key), model.meta(r, sha_key)
    if not f:
        return (none,) if not sha else ("(file not named), SHA-256 ", Digest(str(sha)))
    if not sha:
        return (str(f), ", SHA-256 not logged")
    return (str(f), ", SHA-256 ", Digest(str(sha)))


def no_dut_reason(r) -> str:
    """Why a run's log names no DUT, from what the log says of itself: an in-process run
    has no link; a run with one was cut before its DUT answered."""
    target = model.meta(r, "target") or "unknown"
    if model.meta(r, "link") is None:
        return f"in-process: target {target}"
    return f"target {target}: the log ends before its DUT answered"


def no_dut_text(r) -> str:
    return ("none" if model.meta(r, "link") is None else "not recorded") + \
        f" ({no_dut_reason(r)})"


def _build_parts(r, several_duts: bool) -> tuple:
    """The DUT's build hash of one run, or why there is none."""
    dut, build = model.meta(r, "dut"), model.meta(r, "dut_build")
    if not dut and not build:
        return (f"— ({no_dut_reason(r)})",)
    who = (f"{dut}: ",) if several_duts and dut else ()
    if not build:
        return who + ("not reported by the DUT",)
    return who + (Digest(str(build)),)


def _thresholds_line(runs: list, judged_with=None) -> SignoffLine:
    """The limits the page's verdict comes from: the session's file, or (a re-judgement)
    the new one, with the session's named after it as what the tests were run against."""
    logged = _distinct_parts(_file_parts(r, "thresholds_file", "thresholds_sha256",
                                         "none (no thresholds file: every measurement "
                                         "INFO)") for r in runs) or [("—",)]
    if judged_with is None:
        return SignoffLine("thresholds file", logged)
    path, sha = judged_with
    return SignoffLine("thresholds file", [
        (f"{path}", ", SHA-256 ", Digest(str(sha)), " — re-judged against this file")]
        + [("the session ran against: ", *part) for part in logged])


def _station_line(runs: list, key: str, label: str) -> SignoffLine:
    vals = [model.meta(r, key) for r in runs]
    given = sorted({str(v) for v in vals if v not in (None, "")})
    parts = [(v,) for v in given]
    lacking = sum(v in (None, "") for v in vals)
    if lacking or not vals:
        parts.append((NOT_GIVEN,) if not given else (f"{NOT_GIVEN} in {lacking} run log(s)",))
    return SignoffLine(label, parts, missing=not given)


def signoff(runs: list, judged_with=None) -> dict:
    """The sign-off block: what a signature on this page vouches for (beside the
    summary's verdict, which the template puts at its top) — the DUT firmware and
    build, the bench and thresholds files with their SHA-256, who ran it where — and
    the empty lines to sign on. Where merged runs disagree, every distinct value is
    listed."""
    duts = sorted({str(d) for r in runs if (d := model.meta(r, "dut"))})
    none = sorted({no_dut_text(r) for r in runs if not model.meta(r, "dut")})
    fw = [(d,) for d in duts] + [(x,) for x in none] + ([("—",)] if not runs else [])
    lines = [SignoffLine("DUT firmware", fw),
             SignoffLine("DUT build", _distinct_parts(_build_parts(r, len(duts) > 1)
                                                      for r in runs) or [("—",)]),
             SignoffLine("bench file", _distinct_parts(
                 _file_parts(r, "bench_file", "bench_sha256", "none (no bench file given)")
                 for r in runs) or [("—",)]),
             _thresholds_line(runs, judged_with),
             _station_line(runs, "operator", "operator"),
             _station_line(runs, "station", "station")]
    return {"lines": lines, "signatures": SIGNATURES}


def header(runs: list, bad: list, files: list, base: Path, judged_with=None,
           campaigns=()) -> dict:
    items = [("generated", generated_now()),
             ("MCAP files", f"{len(files)} ({len(runs)} run logs, "
                            + (f"{len(campaigns)} campaign record(s), " if campaigns else "")
                            + f"{len(bad)} unreadable)")]
    items += provenance_items(runs, skip=SIGNOFF_KEYS)
    dup = model.duplicate_keys(runs)
    if dup:
        items.append(("merged", f"{len(dup)} run key(s) (experiment, case, point, "
                                "controller) logged more than once: each log is its "
                                "own row, labelled by session / worker"))
    tests = [v for v in model.distinct(runs, "test") if v]
    if tests:
        commands = [v for v in tests if str(v).startswith("hil run ")]
        items.append(("runs started by", f"{len(tests) - len(commands)} pytest node(s)"
                      + (f", {len(commands)} hil run command(s)" if commands else "")
                      if len(commands) < len(tests) else f"{len(commands)} hil run "
                                                         "command(s)"))
    status = {os.path.abspath(r.path): ("ok" if r.complete else "INCOMPLETE", r)
              for r in runs}
    status.update({os.path.abspath(c.path): ("campaign record" if c.complete
                                             else "INCOMPLETE campaign", c)
                   for c in campaigns})
    status.update({os.path.abspath(b.path): ("unreadable", None) for b in bad})
    entries = []
    for f in files:
        st, r = status.get(os.path.abspath(f), ("?", None))
        what = f"{model.exp_id(r)} {model.run_label(r)} {model.case(r)}" if r else ""
        entries.append(FileEntry(file_link(str(f), base), what, st))
    return {"signoff": signoff(runs, judged_with), "lines": items, "files": entries}


def all_measurements(runs: list, hints: Hints) -> list[tuple[dict, object]]:
    out = [(m, r) for r in runs for m in model.measurements(r)]
    out.sort(key=lambda mr: hints.experiment_key(str(mr[0].get("experiment")
                                                      or model.exp_id(mr[1]))))
    return out


def summary(runs: list, bad: list, base: Path, hints: Hints, sessions=(),
            rejudged: bool = False) -> dict:
    """``rejudged``: the measurements were re-evaluated against other limits, so the
    verdict is theirs alone; pytest's outcomes (decided against the old limits) are
    shown but do not count."""
    meas = all_measurements(runs, hints)
    incomplete = [r for r in runs if not r.complete]
    rows = [MeasurementRow.of(m, r) for m, r in meas]
    logged = frozenset((str(model.meta(r, "session")),
                        f"{m.get('experiment') or model.exp_id(r)}.{m.get('name')}."
                        f"{m.get('controller') or ''}") for m, r in meas)
    tests = tests_section(list(sessions), rows, logged)
    tests.rejudged = rejudged
    known = {str(s.meta.get("session")) for s in sessions}
    adopted = adopted_logs([r for r in runs if is_campaign(r)
                            and str(model.meta(r, "session")) in known])
    missing = sorted({str(model.meta(r, "session")) for r in runs
                      if model.meta(r, "session") and str(model.meta(r, "session")) not in known
                      and (str(Path(r.path).resolve().parent), Path(r.path).name)
                      not in adopted})
    # a re-judgement changes measurements; it cannot pass a test that failed or errored,
    # so pytest's outcomes count in its verdict too
    judged = [m for m, _ in meas if m.get("limit")]
    campaign_rows = sum(1 for m in judged if is_campaign_measurement(m.get("name")))
    return {"verdict": verdict([m for m, _ in meas], runs, bad, tests, missing),
            "noise_floor": noise_floor_text(len(judged) - campaign_rows, campaign_rows),
            "incomplete": [{"exp": model.exp_id(r), "what": f"{model.run_label(r)} "
                            f"{model.case(r)}", "reason": r.incomplete_reason or "",
                            "link": file_link(r.path, base)} for r in incomplete],
            "inconclusive": [{"exp": model.exp_id(r), "what": f"{model.run_label(r)} "
                              f"{model.case(r)}", "reason": "; ".join(inconclusive_reasons(r)),
                              "link": file_link(r.path, base)}
                             for r in runs if inconclusive_reasons(r)],
            "rows": rows, "tests": tests,
            "origin": model.show_origin(runs),
            "checks": failed_checks(runs)}


def noise_floor_text(single: int, campaign: int) -> str:
    """What the judged measurements rest on: single runs (no noise floor) or campaigns."""
    if not single and not campaign:
        return ""
    parts = []
    if single:
        parts.append(f"{single} judged measurement(s) rest on a single run per "
                     "configuration: no noise floor (a campaign, --campaign N, gives one)")
    if campaign:
        parts.append(f"{campaign} on campaigns ([campaign] in the name), each judged with "
                     "its confidence over its draws")
    return "Noise floor: " + "; ".join(parts) + "."


# ------------------------------------------------------------------ experiment sections

@dataclass
class RunRow:
    """One row of an experiment's runs table."""

    case: str
    point: str
    controller: str
    origin: str
    logged: int                 # how often its run key was logged (> 1: a badge)
    complete: bool
    reason: str
    periods: str
    metrics: list               # numbers (or None) of RUN_COLUMNS
    model_loop_time: str
    dut_loop_time: str
    trip: str
    link: object


def _periods(rec) -> str:
    res = model.result(rec)
    if res:
        return f"{fmt_num(res.get('periods'))} / {fmt_num(res.get('periods_planned'))}"
    return f"{len(rec.data.get('time_s', []))} logged"


def _point_text(rec) -> str:
    """The point label, plus the point settings its label does not already say."""
    ps = model.meta(rec, "point_settings")
    pt = model.point(rec)
    extra = {k: v for k, v in ps.items() if k != "controller"
             and k.lower() not in pt.lower()} if isinstance(ps, dict) else {}
    return (pt + (f" {fmt_any(extra)}" if extra else "")).replace(",", ", ")


def runs_table(runs: list, base: Path, hints: Hints) -> dict:
    dut_any = any(model.dut_loop_time(r) is not None for r in runs)
    counts: dict = {}
    for r in runs:
        counts[model.run_key(r)] = counts.get(model.run_key(r), 0) + 1
    rows = []
    for r in runs:
        m = model.metrics(r)
        d = model.dut_loop_time(r)
        rows.append(RunRow(
            case=model.case(r), point=_point_text(r), controller=model.controller(r),
            origin=model.origin(r), logged=counts[model.run_key(r)], complete=r.complete,
            reason=r.incomplete_reason or "", periods=_periods(r),
            metrics=[model.as_number(m.get(key)) for key, _ in RUN_COLUMNS],
            model_loop_time=(f"{fmt_num(model.metric_value(r, 'loop_time_f2812_mean_us'))} / "
                             f"{fmt_num(model.metric_value(r, 'loop_time_f2812_max_us'))}"
                             if "loop_time_f2812_max_us" in m else "—"),
            dut_loop_time=f"{d.mean():.4g} / {d.max():.4g}" if d is not None else "—",
            trip=str(model.result(r).get("trip") or "—"),
            link=file_link(r.path, base, short=True)))
    return {"rows": rows, "dut": dut_any, "origin": model.show_origin(runs),
            "columns": [hints.with_unit(label, key) for key, label in RUN_COLUMNS]}


@dataclass
class RunEvents:
    """The events, link statistics and result details of one run (a details block)."""

    head: str
    opened: bool
    info: list
    events: list
    stats: dict


def events_of(runs: list) -> list[RunEvents]:
    out = []
    show = model.show_origin(runs)
    for r in runs:
        lab = f"{model.run_label(r)} {model.case(r)}".strip()
        if show:
            lab += f" [{model.origin(r)}]"
        ev = [e for e in r.events if isinstance(e, dict)]
        res = model.result(r)
        stats = res.get("link_stats") or r.link_stats or None
        head = (f"{lab}: {len(ev)} event(s)"
                + (f", showing the first {MAX_EVENTS}" if len(ev) > MAX_EVENTS else "")
                + ("; link statistics" if stats else "; no link (model target)"))
        info = []
        if res.get("switching_digest"):
            info.append(("switching digest", str(res["switching_digest"])))
        if res.get("host_wall_s") is not None:
            info.append(("host wall time",
                         f"{fmt_num(model.as_number(res['host_wall_s']))} s"))
        if res.get("error"):
            info.append(("error", badge("error", str(res["error"]))))
        if not r.complete:
            info.append(("status", badge("incomplete", "INCOMPLETE",
                                         r.incomplete_reason or "")))
        out.append(RunEvents(head, not r.complete and bool(ev), info,
                             [(model.as_number(e.get("time_s")), e.get("kind", ""),
                               e.get("detail", "")) for e in ev[:MAX_EVENTS]],
                             stats if isinstance(stats, dict) else {}))
    return out


def parameters(runs: list) -> dict | None:
    """The plant and controller parameters of the section's first run (as JSON)."""
    r = runs[0]
    parts = [(key, json.dumps(v, indent=1, sort_keys=True, default=str))
             for key in ("plant", "control")
             if isinstance(v := model.meta(r, key), dict) and v]
    if not parts:
        return None
    return {"of": model.run_label(r), "file": Path(r.path).name, "parts": parts}


def _tests_lines(runs: list) -> list[str]:
    tests = [str(t) for t in model.distinct(runs, "test") if t]
    lines = tests[:6]
    if len(tests) > 6:
        lines[-1] += f" … and {len(tests) - 6} more"
    return lines


@dataclass
class Section:
    """Everything one experiment's section shows."""

    exp: str
    title: str
    figure: str
    incomplete: int
    sensing: list               # (regime, its text, CSS class)
    items: list
    parameters: dict | None
    measurements: list
    origin: bool
    runs: dict
    paper: list
    time_series: bool
    plots: list = field(default_factory=list)   # (case heading or None, Plots or None)
    sweep: object = None
    representative: tuple | None = None         # (point, case, Plots or None)
    heatmap: object = None                      # reports/heatmap.py Plots, or None
    events: list = field(default_factory=list)
    checks: list = field(default_factory=list)  # attachments.CheckPlot of failed checks
    timing: list = field(default_factory=list)  # timing_section.TimingRow (real time)
    #: dut_settings_section.SettingsRow per run with a DUT: confirmed beside planned
    dut_settings: list = field(default_factory=list)
    #: campaign_section.CampaignBlock per campaign of this experiment
    campaigns: list = field(default_factory=list)


def section(exp: str, runs: list, base: Path, hints: Hints, campaigns=()) -> Section:
    """``campaigns``: the experiment's campaign records. Of a campaign's runs only the
    first draw is drawn as curves (N runs of one key are a distribution, which the
    campaign's block shows); every run stays in the runs table."""
    runs = hints.sort_runs(runs)
    first = runs[0]
    n_inc = sum(1 for r in runs if not r.complete)
    drawn = [r for r in runs if model.draw(r) in (None, 0)] or runs
    items = [("target", distinct_text(runs, "target")),
             ("timing", distinct_text(runs, "timing")),
             ("link", distinct_text(runs, "link")),
             ("DUT firmware", ", ".join(dict.fromkeys(
                 str(model.meta(r, "dut") or no_dut_text(r)) for r in runs))),
             ("controllers", ", ".join(hints.sort_controllers(model.controller(r)
                                                               for r in runs))),
             ("runs", f"{len(runs)} ({n_inc} incomplete)")]
    chains = [c for c in model.distinct(runs, "sensing_chain") if c]
    if chains:      # the sensing chain the bench states for the runs (one line each)
        items.append(("sensing chain", chains[0] if len(chains) == 1 else
                      f"{len(chains)} chains, one per sweep point (see the point labels)"))
    tests = _tests_lines(runs)
    if tests:
        items.append(("test(s)", tests))
    sens = [str(s) for s in model.distinct(runs, "sensing")]
    s = Section(
        exp=exp, title=str(model.meta(first, "title", "")),
        figure=str(model.meta(first, "figure", "")), incomplete=n_inc,
        sensing=[(x, hints.sensing_text(x), x if hints.sensing_text(x) else "unknown")
                 for x in sens],
        items=items, parameters=parameters(runs),
        measurements=[MeasurementRow.of(m, r) for r in runs for m in model.measurements(r)],
        origin=model.show_origin(runs), runs=runs_table(runs, base, hints),
        paper=paper_table(runs, hints),
        time_series=hints.plot_kind(exp, runs) == TIME_SERIES, events=events_of(runs),
        checks=failed_checks(runs), timing=timing_rows(runs),
        dut_settings=settings_rows(runs))
    s.campaigns = [campaign_block(c, base, hints) for c in campaigns]
    if len(drawn) < len(runs):
        items.append(("curves", f"of draw 0 of each campaign ({len(drawn)} of {len(runs)} "
                                "runs); every run is a point of the campaign's plots"))
    cases = list(dict.fromkeys(model.case(r) for r in drawn))
    if s.time_series:
        for case in cases:
            heading = (case or "—") if len(cases) > 1 or case else None
            s.plots.append((heading, time_plots([r for r in drawn if model.case(r) == case],
                                                case, hints)))
    else:
        s.heatmap = heatmap_plots(exp, drawn, [g for c in campaigns
                                               for g in campaign(c).get("gains", ())
                                               if isinstance(g, dict)])
        s.sweep = sweep_plots(exp, drawn, hints)
        pt, case = model.point(drawn[0]), model.case(drawn[0])
        rep = [r for r in drawn if model.point(r) == pt and model.case(r) == case]
        s.representative = (pt, case, time_plots(rep, case, hints, max_points=800,
                                                 compact=True))
    return s


# ------------------------------------------------------------------ page

def render_report(runs: list, bad: list, files: list, title: str = DEFAULT_TITLE,
                  base: str | Path = ".", sessions=(), banner=()) -> str:
    """The page as a string; ``base`` is the folder the links to MCAP files start from."""
    return _page(runs, bad, files, title, base, sessions, banner)[0]


def _page(runs, bad, files, title, base, sessions, banner,
          rejudged: bool = False, judged_with=None) -> tuple[str, Verdict]:
    """The page and its verdict. ``sessions``: session logs (pytest's outcomes);
    ``banner``: (label, text) lines shown above everything (a re-judgement says so);
    ``judged_with``: (file, SHA-256) of the thresholds a re-judgement applied."""
    base = Path(base)
    svg.reset_ids()
    campaigns = [r for r in runs if is_campaign(r)]
    records = runs                          # every log read: measurements, verdict
    runs = [r for r in runs if not is_campaign(r)]
    hints = Hints(runs)
    runs = hints.sort_runs(runs)            # the page never depends on the order of files
    bad = sorted(bad, key=lambda b: (os.path.abspath(b.path), b.reason))
    files = sorted(files, key=lambda f: os.path.abspath(f))
    by_exp: dict[str, list] = {}
    for r in runs:
        by_exp.setdefault(model.exp_id(r), []).append(r)
    order = sorted(by_exp, key=hints.experiment_key)
    sections = []
    for e in order:
        try:
            sections.append(fragment("report_section.html.j2", s=section(
                e, by_exp[e], base, hints,
                sorted((c for c in campaigns if model.exp_id(c) == e),
                       key=lambda c: c.path))))
        except Exception as err:  # noqa: BLE001 — one odd log must not lose the page
            sections.append(section_error(e, err))
    summ = summary(hints.sort_runs(records), bad, base, hints, sessions, rejudged)
    page = render("report.html.j2", title=title, css=stylesheet("report.css"),
                  header=header(runs, bad, files, base, judged_with, campaigns),
                  banner=list(banner),
                  nav=[("summary", "Summary")]
                  + ([("tests", "Tests")] if summ["tests"].sessions else [])
                  + [(e, e) for e in order]
                  + ([("unreadable", "Unreadable logs")] if bad else []),
                  summary=summ, sections=sections,
                  unreadable=[(relpath(b.path, base), b.reason) for b in bad])
    return page, summ["verdict"]


@dataclass(frozen=True)
class WrittenReport:
    """A report on disk and the verdict it states."""

    path: Path
    verdict: str                # one of verdict.VERDICTS
    runs: int
    sessions: int


def write_report(paths, out, title: str = DEFAULT_TITLE, *, rejudge=None,
                 banner=(), judged_with=None) -> WrittenReport:
    """Read the run logs and session logs under ``paths``, write the page to ``out``.

    ``rejudge`` (measurement dict → measurement dict) re-evaluates every measurement
    before anything is shown (``hil judge``); ``banner`` says so at the top and
    ``judged_with`` (file, SHA-256) is the thresholds file the sign-off then names: the
    one the page's verdict comes from.
    """
    out = Path(out)
    files = collect_mcap(paths)
    runs, bad = load_runs(files, keep_data=curves_wanted)
    # a run log named on its own brings its session's outcomes along (same folder)
    from runrecord.session_log import SESSION_LOG_NAME
    siblings = [Path(f).parent / SESSION_LOG_NAME for f in files]
    sessions, bad_sessions = load_sessions(collect_sessions(
        list(paths if not isinstance(paths, (str, os.PathLike)) else [paths])
        + [p for p in siblings if p.is_file()]))
    bad = bad + bad_sessions
    if rejudge is not None:
        for r in runs:
            r.measurements = [rejudge(m) for m in r.measurements]
    out.parent.mkdir(parents=True, exist_ok=True)
    page, v = _page(runs, bad, files, title, out.parent, sessions, banner,
                    rejudged=rejudge is not None, judged_with=judged_with)
    out.write_text(page, encoding="utf-8")
    return WrittenReport(out, v.key, len(runs), len(sessions))


def build_report(paths, out, title: str = DEFAULT_TITLE) -> Path:
    """Read the MCAP files under ``paths`` and write the report to ``out``; returns its path."""
    return write_report(paths, out, title).path


__all__ = ["WrittenReport", "build_report", "render_report", "write_report",
           "DEFAULT_TITLE", "provenance_items", "started_text"]
