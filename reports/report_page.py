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
from dataclasses import dataclass, field
from pathlib import Path

from . import model, svg
from .figures import sweep_plots, time_plots
from .formatting import fmt_any, fmt_num, list_text, sorted_values
from .hints import TIME_SERIES, Hints
from .loading import collect_mcap, load_runs
from .paper import paper_table
from .render import (badge, file_link, fragment, generated_now, relpath, render,
                     section_error, stylesheet)
from .verdict import MeasurementRow, verdict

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


def provenance_items(runs: list, with_started: bool = True) -> list[tuple]:
    """Header lines saying where the runs come from: every value found, sorted."""
    items = [(label, list_text([model.meta(r, key) for r in runs],
                               none="none (model)" if key == "dut" else "—"))
             for key, label in PROVENANCE]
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


def header(runs: list, bad: list, files: list, base: Path) -> dict:
    items = [("generated", generated_now()),
             ("MCAP files", f"{len(files)} ({len(runs)} run logs, {len(bad)} unreadable)")]
    items += provenance_items(runs)
    dup = model.duplicate_keys(runs)
    if dup:
        items.append(("merged", f"{len(dup)} run key(s) (experiment, case, point, "
                                "controller) logged more than once: each log is its "
                                "own row, labelled by session / worker"))
    tests = [v for v in model.distinct(runs, "test") if v]
    if tests:
        items.append(("tests", f"{len(tests)} pytest node(s)"))
    status = {os.path.abspath(r.path): ("ok" if r.complete else "INCOMPLETE", r)
              for r in runs}
    status.update({os.path.abspath(b.path): ("unreadable", None) for b in bad})
    entries = []
    for f in files:
        st, r = status.get(os.path.abspath(f), ("?", None))
        what = f"{model.exp_id(r)} {model.run_label(r)} {model.case(r)}" if r else ""
        entries.append(FileEntry(file_link(str(f), base), what, st))
    return {"lines": items, "files": entries}


def all_measurements(runs: list, hints: Hints) -> list[tuple[dict, object]]:
    out = [(m, r) for r in runs for m in model.measurements(r)]
    out.sort(key=lambda mr: hints.experiment_key(str(mr[0].get("experiment")
                                                      or model.exp_id(mr[1]))))
    return out


def summary(runs: list, bad: list, base: Path, hints: Hints) -> dict:
    meas = all_measurements(runs, hints)
    incomplete = [r for r in runs if not r.complete]
    return {"verdict": verdict([m for m, _ in meas], runs, bad),
            "incomplete": [{"exp": model.exp_id(r), "what": f"{model.run_label(r)} "
                            f"{model.case(r)}", "reason": r.incomplete_reason or "",
                            "link": file_link(r.path, base)} for r in incomplete],
            "rows": [MeasurementRow.of(m, r) for m, r in meas],
            "origin": model.show_origin(runs)}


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
    events: list = field(default_factory=list)


def section(exp: str, runs: list, base: Path, hints: Hints) -> Section:
    runs = hints.sort_runs(runs)
    first = runs[0]
    n_inc = sum(1 for r in runs if not r.complete)
    items = [("target", distinct_text(runs, "target")),
             ("timing", distinct_text(runs, "timing")),
             ("link", distinct_text(runs, "link")),
             ("DUT firmware", distinct_text(runs, "dut", none="none (model)")),
             ("controllers", ", ".join(hints.sort_controllers(model.controller(r)
                                                               for r in runs))),
             ("runs", f"{len(runs)} ({n_inc} incomplete)")]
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
        time_series=hints.plot_kind(exp, runs) == TIME_SERIES, events=events_of(runs))
    cases = list(dict.fromkeys(model.case(r) for r in runs))
    if s.time_series:
        for case in cases:
            heading = (case or "—") if len(cases) > 1 or case else None
            s.plots.append((heading, time_plots([r for r in runs if model.case(r) == case],
                                                case, hints)))
    else:
        s.sweep = sweep_plots(exp, runs, hints)
        pt, case = model.point(first), model.case(first)
        rep = [r for r in runs if model.point(r) == pt and model.case(r) == case]
        s.representative = (pt, case, time_plots(rep, case, hints, max_points=800,
                                                 compact=True))
    return s


# ------------------------------------------------------------------ page

def render_report(runs: list, bad: list, files: list, title: str = DEFAULT_TITLE,
                  base: str | Path = ".") -> str:
    """The page as a string; ``base`` is the folder the links to MCAP files start from."""
    base = Path(base)
    svg.reset_ids()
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
            sections.append(fragment("report_section.html.j2",
                                     s=section(e, by_exp[e], base, hints)))
        except Exception as err:  # noqa: BLE001 — one odd log must not lose the page
            sections.append(section_error(e, err))
    return render("report.html.j2", title=title, css=stylesheet("report.css"),
                  header=header(runs, bad, files, base),
                  nav=[("summary", "Summary")] + [(e, e) for e in order]
                  + ([("unreadable", "Unreadable logs")] if bad else []),
                  summary=summary(runs, bad, base, hints), sections=sections,
                  unreadable=[(relpath(b.path, base), b.reason) for b in bad])


def build_report(paths, out, title: str = DEFAULT_TITLE) -> Path:
    """Read the MCAP files under ``paths`` and write the report to ``out``; returns its path."""
    out = Path(out)
    files = collect_mcap(paths)
    runs, bad = load_runs(files)
    out.parent.mkdir(parents=True, exist_ok=True)
    page = render_report(runs, bad, files, title, base=out.parent)
    out.write_text(page, encoding="utf-8")
    return out


__all__ = ["build_report", "render_report", "DEFAULT_TITLE", "provenance_items",
           "started_text"]
