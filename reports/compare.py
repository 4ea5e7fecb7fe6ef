"""Side-by-side comparison of two sets of run logs: A (say firmware v1) against B (v2).

    from reports.compare import build_comparison
    build_comparison(["runs/v1"], ["runs/v2"], "cmp.html")

Each side is a set of MCAP files or folders, read like the report does; runs are
matched by run key (:mod:`reports.matching`). The page (self-contained like the
report: inline CSS and SVG, no URL):

* header: A and B side by side (files, sessions, workers, machines, DUT ident, git
  revision, target);
* summary: the measurements that went PASS → FAIL (regressions) first, then the
  counts (matched runs, runs on one side only, metrics better / worse);
* runs present on one side only;
* per experiment: metric deltas of every matched run (A, B, Δ = B − A, Δ %, coloured:
  lower is better for errors, ITAE, delays and loop times, higher for the servo
  stiffness; the mean horizon is neutral), measurement outcomes A vs B, and plots —
  θ error, speed and horizon of A (solid) and B (dashed) overlaid for the time-series
  experiments, the sweep figures with both sides for the sweeps.

Changes within ``SAME_REL`` (relative) count as "same". This module gathers what the
page shows; ``compare.html.j2`` and ``compare_section.html.j2`` lay it out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from reports import figures, model, svg
from reports.formatting import fmt_delta, fmt_pct, list_text
from reports.hints import TIME_SERIES, Hints
from reports.matching import (COMPARE_METRICS, SAME_REL, MeasurementPair, Side, classify,
    delta, finite, key_sort, load_side, metric_of, metric_unit, pair_measurements)
from reports.render import (badge, file_link, fragment, generated_now, relpath, render,
    section_error, stylesheet)
from reports.report_page import started_text
from reports.verdict import limit_text

DEFAULT_COMPARE_TITLE = "PMSM HIL comparison"
SIDE_STYLE = {"A": ("#1f77b4", None), "B": ("#d62728", "6 3")}
#: the header rows naming where each side's runs come from: (meta key, label)
SIDE_META = (("dut", "DUT firmware"), ("git_revision", "git revision"),
             ("session", "session(s)"), ("worker", "worker(s)"))
SIDE_TARGET = (("target", "target"), ("timing", "timing"), ("link", "link"))
CHANGE_TEXT = {"regression": "REGRESSION PASS → FAIL", "new failure": "NEW FAILURE",
               "fixed": "FIXED FAIL → PASS"}
CHANGE_CLASS = {"regression": "regression", "new failure": "regression", "fixed": "fixed"}


def side_tag(side: Side) -> dict:
    """The coloured name of a side."""
    return badge(f"side-{side.name.lower()}", side.label)


def _meta_text(side: Side, key: str, none: str = "—") -> str:
    return list_text([model.meta(r, key) for r in side.runs], none=none)


def side_rows(a: Side, b: Side, base: Path) -> list[tuple]:
    """(label, A's value, B's value) of the header table."""
    def row(label, value):
        return (label, value(a), value(b))

    def further(s: Side) -> str:
        n = sum(len(v) for v in s.others.values())
        return f" ({n} further log(s) of the same keys)" if s.others else ""

    return ([row("paths", lambda s: [relpath(p, base) for p in s.paths]),
             row("MCAP files", lambda s: f"{len(s.files)} ({len(s.runs)} run logs, "
                                         f"{len(s.bad)} unreadable)"),
             row("run keys", lambda s: f"{len(s.chosen)}{further(s)}")]
            + [row(label, lambda s, k=key: _meta_text(s, k, "none (model)" if k == "dut"
                                                       else "—"))
               for key, label in SIDE_META]
            + [row("machine(s)", lambda s: list_text([model.machine(r) for r in s.runs]))]
            + [row(label, lambda s, k=key: _meta_text(s, k)) for key, label in SIDE_TARGET]
            + [row("runs started", lambda s: started_text(s.runs, distinct=False) or "—")])


# ------------------------------------------------------------------ measurements

@dataclass(frozen=True)
class PairRow:
    """One measurement A vs B as the tables show it."""

    key: tuple
    name: str
    controller: str
    a: tuple | None             # (value, unit) of A's measurement, None: A has none
    b: tuple | None
    outcome_a: str
    outcome_b: str
    delta: float | None
    pct: float | None
    limit: str
    change: str
    text: str                   # the change as the page words it
    cls: str                    # regression / fixed / ''
    expected: bool              # mark it as an expected failure

    @classmethod
    def of(cls, p: MeasurementPair) -> "PairRow":
        va, vb = p.values
        d, pct = delta(va, vb)
        ch = p.change
        return cls(p.key, p.name, p.controller or "—",
                   None if p.a is None else (va, str(p.a.get("unit") or "")),
                   None if p.b is None else (vb, str(p.b.get("unit") or "")),
                   p.outcome_a, p.outcome_b,
                   d, pct, limit_text(p.b if p.b is not None else p.a), ch,
                   CHANGE_TEXT.get(ch, ch), CHANGE_CLASS.get(ch, ""),
                   p.expected and ch in ("regression", "new failure", "same", "changed"))


def summary(a: Side, b: Side, pairs: list, matched: list, only_a: list,
            only_b: list) -> dict:
    regress = [p for p in pairs if p.regressed]
    real = [p for p in regress if not p.expected]
    fixed = [p for p in pairs if p.change == "fixed"]
    better = worse = 0
    for k in matched:
        for metric, _, direction in COMPARE_METRICS:
            c = classify(metric_of(a.chosen[k], metric), metric_of(b.chosen[k], metric),
                         direction)
            better += c == "better"
            worse += c == "worse"
    if real:
        text, cls = (f"{len(real)} measurement regression(s) in {b.label} "
                     f"(PASS → FAIL or new FAIL)"), "fail"
    elif regress:
        text, cls = (f"{len(regress)} expected failure(s) only "
                     "(xfail / known deviation)"), "info"
    else:
        text, cls = f"no measurement regressions in {b.label}", "pass"
    counts = [("matched runs", len(matched)), (f"only in {a.label}", len(only_a)),
              (f"only in {b.label}", len(only_b)), ("regressions", len(regress)),
              ("fixed", len(fixed)), ("metric values better", better),
              ("metric values worse", worse)]
    return {"text": text, "cls": cls, "counts": counts,
            "regressions": [PairRow.of(p) for p in regress],
            "fixed": [PairRow.of(p) for p in fixed]}


# ------------------------------------------------------------------ runs on one side

def unmatched(a: Side, b: Side, only_a: list, only_b: list, base: Path,
              hints: Hints) -> dict:
    rows = [(k, side_tag(side), file_link(side.chosen[k].path, base, short=True))
            for side, keys in ((a, only_a), (b, only_b)) for k in keys]
    dups = [(k, side_tag(side), file_link(side.chosen[k].path, base, short=True),
             file_link(r.path, base, short=True))
            for side in (a, b) for k in sorted(side.others, key=key_sort(hints))
            for r in side.others[k]]
    return {"rows": rows, "dups": dups}


# ------------------------------------------------------------------ experiment sections

@dataclass(frozen=True)
class DeltaLine:
    label: str
    a: float | None
    b: float | None
    delta: float | None
    pct: float | None
    cls: str
    arrow: str


@dataclass(frozen=True)
class DeltaBlock:
    """The metric deltas of one matched run (one row per metric either side has)."""

    key: tuple
    incomplete_a: bool
    incomplete_b: bool
    lines: list


def delta_blocks(a: Side, b: Side, keys: list, hints: Hints) -> list[DeltaBlock]:
    out = []
    for k in keys:
        ra, rb = a.chosen[k], b.chosen[k]
        lines = []
        for metric, label, direction in COMPARE_METRICS:
            va, vb = metric_of(ra, metric), metric_of(rb, metric)
            if not (finite(va) or finite(vb)):      # neither side has it (or NaN on both)
                continue
            d, pct = delta(va, vb)
            c = classify(va, vb, direction)
            unit = metric_unit(metric, hints)
            lines.append(DeltaLine(label + (f" [{unit}]" if unit else ""), va, vb, d, pct,
                                   f"num {c}" if c != "na" else "num",
                                   {"better": " ▲ better", "worse": " ▼ worse"}.get(c, "")))
        out.append(DeltaBlock(k, not ra.complete, not rb.complete, lines))
    return out


def _only_text(keys: list) -> str:
    return ", ".join(" ".join(x for x in k[1:] if x) for k in keys) or "—"


def _overlay(a: Side, b: Side, k: tuple):
    exp, case, point, ctrl = k
    label = ctrl if point in ("nominal", "") else f"{ctrl} · {point}"
    sides = [figures.Side(s.label, s.chosen[k], *SIDE_STYLE[s.name],
                          1.5 if s.name == "B" else 1.2) for s in (a, b)]
    return figures.overlay(f"{exp} {case} {label} {a.label} vs {b.label}",
                           f"{exp} {case} {label}: θ error, speed ω, horizon P — "
                           f"{a.label} solid, {b.label} dashed", sides)


def _sweep(exp: str, a: Side, b: Side, keys: list, hints: Hints):
    ra = [a.chosen[k] for k in keys if k in a.chosen]
    rb = [b.chosen[k] for k in keys if k in b.chosen]
    in_a = {id(r) for r in ra}

    def by_side(case_runs):
        return [figures.Curves(f" {s.label}", [r for r in case_runs
                                               if (id(r) in in_a) == (s is a)],
                               SIDE_STYLE[s.name][1]) for s in (a, b)]

    return figures.sweep_plots(exp, ra + rb, hints, curves=by_side,
                               caption_suffix=f" — {a.label} solid, {b.label} dashed")


def section(exp: str, a: Side, b: Side, keys: list, pairs: list, hints: Hints) -> dict:
    matched = [k for k in keys if k in a.chosen and k in b.chosen]
    only_a = [k for k in keys if k not in b.chosen]
    only_b = [k for k in keys if k not in a.chosen]
    rec = a.chosen.get(keys[0]) or b.chosen.get(keys[0])
    runs = [s.chosen[k] for s in (a, b) for k in keys if k in s.chosen]
    s = {"exp": exp, "title": str(model.meta(rec, "title", "")),
         "figure": str(model.meta(rec, "figure", "")),
         "items": [("matched runs", str(len(matched))),
                   (f"only in {a.label}", _only_text(only_a)),
                   (f"only in {b.label}", _only_text(only_b))],
         "pairs": [PairRow.of(p) for p in pairs if p.key[0] == exp],
         "deltas": delta_blocks(a, b, matched, hints),
         "time_series": hints.plot_kind(exp, runs) == TIME_SERIES,
         "overlays": None, "sweep": None}
    if s["time_series"]:
        s["overlays"] = [_overlay(a, b, k) for k in matched]
    else:
        s["sweep"] = _sweep(exp, a, b, keys, hints)
    return s


# ------------------------------------------------------------------ page

def render_comparison(a: Side, b: Side, title: str = DEFAULT_COMPARE_TITLE,
                      base: str | Path = ".") -> str:
    """The comparison page as a string (``base``: the folder links start from)."""
    base = Path(base)
    svg.reset_ids()
    hints = Hints(a.runs + b.runs)
    keys = sorted(set(a.chosen) | set(b.chosen), key=key_sort(hints))
    matched = [k for k in keys if k in a.chosen and k in b.chosen]
    only_a = [k for k in keys if k not in b.chosen]
    only_b = [k for k in keys if k not in a.chosen]
    pairs = pair_measurements(a, b, hints)
    exps = sorted({k[0] for k in keys}, key=hints.experiment_key)
    sections = []
    for e in exps:
        try:
            sections.append(fragment("compare_section.html.j2", s=section(
                e, a, b, [k for k in keys if k[0] == e], pairs, hints), a=a, b=b))
        except Exception as err:  # noqa: BLE001 — one odd log must not lose the page
            sections.append(section_error(e, err))
    return render("compare.html.j2", title=title,
                  css=stylesheet("report.css", "compare.css"), a=a, b=b,
                  tags=(side_tag(a), side_tag(b)), generated=generated_now(),
                  sides=side_rows(a, b, base),
                  nav=[("summary", "Summary"), ("regressions", "Regressions"),
                       ("unmatched", "One side only")] + [(e, e) for e in exps],
                  summary=summary(a, b, pairs, matched, only_a, only_b),
                  unmatched=unmatched(a, b, only_a, only_b, base, hints),
                  sections=sections,
                  unreadable=[(side_tag(s), relpath(u.path, base), u.reason)
                              for s in (a, b) for u in s.bad])


def build_comparison(paths_a, paths_b, out, title: str | None = None,
                     labels: tuple[str, str] = ("A", "B")) -> Path:
    """Compare the MCAP logs under ``paths_a`` (A) with those under ``paths_b`` (B) and
    write the page to ``out``; returns its path."""
    out = Path(out)
    a = load_side(paths_a, "A", labels[0])
    b = load_side(paths_b, "B", labels[1])
    title = title or f"{DEFAULT_COMPARE_TITLE}: {a.label} vs {b.label}"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_comparison(a, b, title, base=out.parent), encoding="utf-8")
    return out


__all__ = ["build_comparison", "render_comparison", "load_side", "Side", "delta",
           "classify", "fmt_delta", "fmt_pct", "COMPARE_METRICS", "SAME_REL",
           "DEFAULT_COMPARE_TITLE"]
