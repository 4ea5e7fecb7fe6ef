"""Side-by-side comparison of two sets of run logs: A (say firmware v1) against B (v2).

    from reports.compare import build_comparison
    build_comparison(["runs/v1"], ["runs/v2"], "cmp.html")

Each side is a set of MCAP files or folders, read like the report does
(:func:`reports.html_report.collect_mcap`, :func:`~reports.html_report.load_runs`). Runs
are matched by their run key (experiment, case, point, controller); when one side holds
several logs of the same key (two sessions, a rerun) the latest (``started_utc``, then
the path) is compared and the others are listed, never silently dropped.

The page (self-contained like the report: inline CSS and SVG, no URL):

* header: A and B side by side (files, sessions, workers, machines, DUT ident, git
  revision, target);
* summary: the measurements that went PASS → FAIL (regressions) first, then the
  counts (matched runs, runs on one side only, metrics better / worse);
* runs present on one side only;
* per experiment: metric deltas of every matched run (A, B, Δ = B − A, Δ %, coloured:
  lower is better for errors, ITAE, delays and loop times, higher for the servo
  stiffness; the mean horizon is neutral), measurement outcomes A vs B, and plots —
  θ error, speed and horizon of A (solid) and B (dashed) overlaid for the single-point
  experiments, the sweep figures with both sides for the sweeps.

Changes within ``SAME_REL`` (relative) count as "same".
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from . import svg
from .html_report import (CONTROLLER_COLORS, CSS, METRIC_UNITS, TIME_SERIES_EXPERIMENTS,
                          _case, _controller, _ctrl_rank, _dut_loop_time, _exp_rank, _figure,
                          _file_link, _is_expected_fail, _kv, _limit_text, _list_html,
                          _machine, _meta, _metric_value, _natural, _num, _outcome, _rel,
                          _series_data, _table, _td, collect_mcap, esc,
                          fmt_num, load_runs, run_key, sort_runs, sweep_groups, sweep_metrics,
                          sweep_values)

DEFAULT_COMPARE_TITLE = "PMSM HIL comparison"
#: relative change below which two values count as the same (|B − A| ≤ SAME_REL·max(|A|,|B|))
SAME_REL = 1e-3
LOWER, NEUTRAL, HIGHER = -1, 0, 1
#: (metric, shown as, unit, which way is better); "dut:*" are taken from the DUT loop times
COMPARE_METRICS = (
    ("itae_pos", "itae_pos", METRIC_UNITS["itae_pos"], LOWER),
    ("itae_speed", "itae_speed", METRIC_UNITS["itae_speed"], LOWER),
    ("max_static_error_rad", "max static error", "rad", LOWER),
    ("max_delay_s", "max delay", "s", LOWER),
    ("mean_horizon", "mean horizon P", "", NEUTRAL),
    ("loop_time_us.f2812_model_mean", "loop time (F2812 model) mean", "µs", LOWER),
    ("loop_time_us.f2812_model_max", "loop time (F2812 model) max", "µs", LOWER),
    ("dut:mean", "loop time (DUT) mean", "µs", LOWER),
    ("dut:max", "loop time (DUT) max", "µs", LOWER),
    ("servo_stiffness", "servo stiffness", METRIC_UNITS["servo_stiffness"], HIGHER),
)
SIDE_STYLE = {"A": ("#1f77b4", None), "B": ("#d62728", "6 3")}

EXTRA_CSS = """
td.better { background: #d8f3dc !important; color: #0f5132; font-weight: 600; }
td.worse { background: #fde2e1 !important; color: #8b1a1a; font-weight: 600; }
td.same { color: #667; } td.neutral { color: #333; }
tr.regression td:not(.outcome) { background: #fde2e1 !important; }
tr.fixed td:not(.outcome) { background: #e7f6ea !important; }
span.regression { color: #fff; background: var(--fail); padding: 1px 7px; border-radius: 4px;
                  font-weight: 700; display: inline-block; }
span.fixed { color: #fff; background: var(--pass); padding: 1px 7px; border-radius: 4px;
             font-weight: 700; display: inline-block; }
span.side-a, span.side-b { font-weight: 700; padding: 0 6px; border-radius: 4px; }
span.side-a { color: #fff; background: #1f77b4; } span.side-b { color: #fff; background: #d62728; }
table.sides th:first-child { min-width: 10em; }
table.sides td { min-width: 22em; max-width: 36em; overflow-wrap: anywhere; }
table.delta td.key { background: #f7f8fa !important; font-weight: 600; }
"""


def fmt_delta(v) -> str:
    """How the comparison prints Δ = B − A (with a sign; tests look for it)."""
    if v is None:
        return "—"
    return ("+" if v > 0 else "") + fmt_num(float(v))


def fmt_pct(v) -> str:
    if v is None:
        return "—"
    return f"{v:+.2f} %"


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def delta(a: float | None, b: float | None) -> tuple[float | None, float | None]:
    """(B − A, (B − A)/|A| in %); None where a side has no finite value (or A = 0 for %)."""
    if not (_finite(a) and _finite(b)):
        return None, None
    d = b - a
    return d, (d / abs(a) * 100.0 if a != 0 else None)


def classify(a: float | None, b: float | None, direction: int) -> str:
    """``better`` / ``worse`` / ``same`` / ``neutral`` (no preferred direction) / ``na``."""
    if not (_finite(a) and _finite(b)):
        return "na"
    scale = max(abs(a), abs(b))
    if scale == 0 or abs(b - a) <= SAME_REL * scale:
        return "same"
    if direction == NEUTRAL:
        return "neutral"
    return "better" if (b < a) == (direction == LOWER) else "worse"


def metric_of(rec, metric: str) -> float | None:
    """One comparison metric of a run (None if the run has none)."""
    if rec is None:
        return None
    if metric.startswith("dut:"):
        d = _dut_loop_time(rec)
        if d is None:
            return None
        return float(d.mean()) if metric == "dut:mean" else float(d.max())
    return _metric_value(rec, metric)


# ------------------------------------------------------------------ loading

@dataclass
class Side:
    """One side of the comparison: its logs, and one run per run key."""

    name: str                                   # "A" or "B" (CSS, plot style)
    label: str                                  # what the page calls it
    paths: list
    files: list = field(default_factory=list)
    runs: list = field(default_factory=list)
    bad: list = field(default_factory=list)
    chosen: dict = field(default_factory=dict)  # run key → the run compared
    others: dict = field(default_factory=dict)  # run key → further logs of that key


def _latest_first(rec) -> tuple:
    return (str(_meta(rec, "started_utc", "")), os.path.abspath(rec.path))


def load_side(paths, name: str, label: str | None = None) -> Side:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    side = Side(name=name, label=label or name, paths=[str(p) for p in paths])
    side.files = sorted(collect_mcap(paths), key=lambda f: os.path.abspath(f))
    runs, bad = load_runs(side.files)
    side.runs = sort_runs(runs)
    side.bad = sorted(bad, key=lambda b: (os.path.abspath(b.path), b.reason))
    by_key: dict = {}
    for r in side.runs:
        by_key.setdefault(run_key(r), []).append(r)
    for k, rs in by_key.items():
        rs = sorted(rs, key=_latest_first, reverse=True)
        side.chosen[k] = rs[0]
        if len(rs) > 1:
            side.others[k] = rs[1:]
    return side


def _key_sort(k: tuple) -> tuple:
    exp, case, point, ctrl = k
    return (_exp_rank(exp), case, _ctrl_rank(ctrl), ctrl, _natural(point))


# ------------------------------------------------------------------ measurements

@dataclass
class MeasurementPair:
    key: tuple                  # (experiment, case, point, run controller)
    name: str
    controller: str
    a: dict | None
    b: dict | None

    @property
    def outcome_a(self) -> str:
        return _outcome(self.a) if self.a is not None else "—"

    @property
    def outcome_b(self) -> str:
        return _outcome(self.b) if self.b is not None else "—"

    @property
    def change(self) -> str:
        """``regression`` (PASS → FAIL), ``new failure`` (INFO/absent → FAIL), ``fixed``
        (FAIL → PASS), ``only A`` / ``only B``, ``changed``, ``same``."""
        a, b = self.outcome_a, self.outcome_b
        if self.a is None:
            return "new failure" if b == "FAIL" else "only B"
        if self.b is None:
            return "only A"
        if a == "PASS" and b == "FAIL":
            return "regression"
        if b == "FAIL" and a != "FAIL":
            return "new failure"
        if a == "FAIL" and b == "PASS":
            return "fixed"
        return "same" if a == b else "changed"

    @property
    def expected(self) -> bool:
        return any(m is not None and _is_expected_fail(m) for m in (self.a, self.b))


def _measurements_of(side: Side) -> dict:
    out = {}
    for k, r in side.chosen.items():
        seen: dict = {}
        for m in r.measurements:
            if not isinstance(m, dict):
                continue
            base = (k, str(m.get("name", "?")), str(m.get("controller") or ""))
            seen[base] = seen.get(base, 0) + 1
            out[base + (seen[base],)] = m
    return out


def pair_measurements(a: Side, b: Side) -> list[MeasurementPair]:
    ma, mb = _measurements_of(a), _measurements_of(b)
    keys = sorted(set(ma) | set(mb), key=lambda t: (_key_sort(t[0]), t[1], t[2], t[3]))
    return [MeasurementPair(t[0], t[1], t[2], ma.get(t), mb.get(t)) for t in keys]


# ------------------------------------------------------------------ HTML pieces

def _side_tag(side: Side) -> str:
    return f'<span class="side-{side.name.lower()}">{esc(side.label)}</span>'


def _side_rows(a: Side, b: Side, base: Path) -> list[str]:
    def row(label, value):
        return f"<tr><th>{esc(label)}</th><td>{value(a)}</td><td>{value(b)}</td></tr>"

    def meta_list(key, none="—"):
        return lambda s: _list_html([_meta(r, key) for r in s.runs], none=none)

    started = {}
    for s in (a, b):
        st = sorted(str(_meta(r, "started_utc")) for r in s.runs if _meta(r, "started_utc"))
        started[s.name] = esc(st[0] if len(st) == 1 else f"{st[0]} … {st[-1]}") if st else "—"
    rows = [
        row("paths", lambda s: "<br>".join(esc(_rel(p, base)) for p in s.paths)),
        row("MCAP files", lambda s: esc(f"{len(s.files)} ({len(s.runs)} run logs, "
                                        f"{len(s.bad)} unreadable)")),
        row("run keys", lambda s: esc(f"{len(s.chosen)}"
                                      + (f" ({sum(len(v) for v in s.others.values())} further "
                                         "log(s) of the same keys)" if s.others else ""))),
        row("DUT firmware", meta_list("dut", "none (model)")),
        row("git revision", meta_list("git_revision")),
        row("session(s)", meta_list("session")),
        row("worker(s)", meta_list("worker")),
        row("machine(s)", lambda s: _list_html([_machine(r) for r in s.runs])),
        row("target", meta_list("target")),
        row("timing", meta_list("timing")),
        row("link", meta_list("link")),
        row("runs started", lambda s: started[s.name]),
    ]
    return rows


def _header(title: str, a: Side, b: Side, base: Path) -> str:
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    th = (f"<thead><tr><th></th><th>{_side_tag(a)} (A: solid)</th>"
          f"<th>{_side_tag(b)} (B: dashed)</th></tr></thead>")
    table = (f'<div class="scroll"><table class="sides">{th}<tbody>'
             f"{''.join(_side_rows(a, b, base))}</tbody></table></div>")
    items = [("generated", esc(now)),
             ("compared", esc(f"{a.label} (A) → {b.label} (B); Δ = B − A"))]
    return f"<header><h1>{esc(title)}</h1>{_kv(items)}{table}</header>"


def _key_cells(k: tuple) -> str:
    exp, case, point, ctrl = k
    return (_td(f'<a href="#{esc(exp)}">{esc(exp)}</a>', raw=True) + _td(case)
            + _td(point, "wrap") + _td(ctrl))


def _run_cell(k: tuple) -> str:
    """The run key in one cell: experiment (linked), case, point, controller."""
    exp, case, point, ctrl = k
    rest = " ".join(x for x in (case, "" if point == "nominal" else point, ctrl) if x)
    return _td(f'<a href="#{esc(exp)}">{esc(exp)}</a> {esc(rest)}', "wrap", raw=True)


def _meas_value(m: dict | None) -> str:
    if m is None:
        return "—"
    v = m.get("value")
    return f"{fmt_num(_num(v)) if v is not None else '—'} {m.get('unit') or ''}".strip()


def _outcome_td(o: str) -> str:
    cls = o.lower() if o in ("PASS", "FAIL", "INFO") else ""
    return f'<td class="outcome {cls}">{esc(o)}</td>'


def _change_html(p: MeasurementPair) -> str:
    ch = p.change
    cls = {"regression": "regression", "new failure": "regression", "fixed": "fixed"}.get(ch)
    txt = {"regression": "REGRESSION PASS → FAIL", "new failure": "NEW FAILURE",
           "fixed": "FIXED FAIL → PASS"}.get(ch, ch)
    out = f'<span class="{cls}">{esc(txt)}</span>' if cls else esc(txt)
    if p.expected and ch in ("regression", "new failure", "same", "changed"):
        out += ' <span class="expected">expected (xfail / known deviation)</span>'
    return out


def _meas_rows(pairs: list[MeasurementPair], with_key: bool = True) -> list[str]:
    rows = []
    for p in pairs:
        m = p.b if p.b is not None else p.a
        cls = {"regression": "regression", "new failure": "regression",
               "fixed": "fixed"}.get(p.change, "")
        a_v, b_v = _num((p.a or {}).get("value")), _num((p.b or {}).get("value"))
        d, pct = delta(a_v, b_v)
        cells = (_run_cell(p.key) if with_key else "") + _td(p.name) + _td(p.controller or "—")
        cells += (_td(_meas_value(p.a), "num") + _outcome_td(p.outcome_a)
                  + _td(_meas_value(p.b), "num") + _outcome_td(p.outcome_b)
                  + _td(fmt_delta(d), "num") + _td(fmt_pct(pct), "num")
                  + _td(_limit_text(m), "nowrap") + _td(_change_html(p), raw=True))
        rows.append(f'<tr class="{cls}">{cells}</tr>' if cls else f"<tr>{cells}</tr>")
    return rows


def _meas_head(a: Side, b: Side, with_key: bool = True) -> list[str]:
    key = ["run"] if with_key else []
    return key + ["metric", "controller", f"{a.label} value", f"{a.label} outcome",
                  f"{b.label} value", f"{b.label} outcome", "Δ", "Δ %",
                  f"limit ({b.label})", "change"]


def _summary(a: Side, b: Side, pairs: list, matched: list, only_a: list, only_b: list) -> str:
    regress = [p for p in pairs if p.change in ("regression", "new failure")]
    real = [p for p in regress if not p.expected]
    fixed = [p for p in pairs if p.change == "fixed"]
    better = worse = 0
    for k in matched:
        for metric, _, _, direction in COMPARE_METRICS:
            c = classify(metric_of(a.chosen[k], metric), metric_of(b.chosen[k], metric),
                         direction)
            better += c == "better"
            worse += c == "worse"
    if real:
        verdict, cls = (f"{len(real)} measurement regression(s) in {b.label} "
                        f"(PASS → FAIL or new FAIL)"), "fail"
    elif regress:
        verdict, cls = (f"{len(regress)} expected failure(s) only "
                        "(xfail / known deviation)"), "info"
    else:
        verdict, cls = f"no measurement regressions in {b.label}", "pass"
    counts = [("matched runs", len(matched)), (f"only in {a.label}", len(only_a)),
              (f"only in {b.label}", len(only_b)), ("regressions", len(regress)),
              ("fixed", len(fixed)), ("metric values better", better),
              ("metric values worse", worse)]
    boxes = "".join(f"<div>{esc(k)}: <b>{v}</b></div>" for k, v in counts)
    parts = ['<section id="summary"><h2>Summary</h2>',
             f'<div class="verdict {cls}">{esc(verdict)}</div>',
             f'<div class="counts">{boxes}</div>',
             '<h3 id="regressions">Regressions (PASS → FAIL)</h3>']
    if regress:
        parts.append(_table(_meas_head(a, b), _meas_rows(regress), "regressions"))
    else:
        parts.append('<p class="muted">No measurement went from PASS to FAIL.</p>')
    if fixed:
        parts.append("<h3>Fixed (FAIL → PASS)</h3>")
        parts.append(_table(_meas_head(a, b), _meas_rows(fixed), "fixed"))
    parts.append("</section>")
    return "".join(parts)


def _unmatched(a: Side, b: Side, only_a: list, only_b: list, base: Path) -> str:
    parts = ['<section id="unmatched"><h2>Runs on one side only</h2>']
    rows = []
    for side, keys in ((a, only_a), (b, only_b)):
        for k in keys:
            r = side.chosen[k]
            rows.append(f"<tr>{_key_cells(k)}<td>only in {_side_tag(side)}</td>"
                        f"{_td(_file_link(r.path, base, short=True), 'file', raw=True)}</tr>")
    if rows:
        parts.append(_table(["experiment", "case", "point", "controller", "present", "file"],
                            rows, "unmatched"))
    else:
        parts.append('<p class="muted">Every run key is on both sides.</p>')
    dups = []
    for side in (a, b):
        for k in sorted(side.others, key=_key_sort):
            kept = side.chosen[k]
            for r in side.others[k]:
                dups.append(f"<tr>{_key_cells(k)}<td>{_side_tag(side)}</td>"
                            f"{_td(_file_link(kept.path, base, short=True), 'file', raw=True)}"
                            f"{_td(_file_link(r.path, base, short=True), 'file', raw=True)}</tr>")
    if dups:
        parts.append("<h3>Run keys logged more than once on one side</h3>"
                     "<p>The latest log (started_utc, then path) is compared; the others "
                     "are listed here and left out of the deltas.</p>")
        parts.append(_table(["experiment", "case", "point", "controller", "side", "compared",
                             "not compared"], dups, "dups"))
    parts.append("</section>")
    return "".join(parts)


def _status(rec) -> str:
    return "" if rec.complete else ' <span class="incomplete">INCOMPLETE</span>'


def _delta_table(a: Side, b: Side, keys: list) -> str:
    rows = []
    for k in keys:
        ra, rb = a.chosen[k], b.chosen[k]
        lines = []
        for metric, label, unit, direction in COMPARE_METRICS:
            va, vb = metric_of(ra, metric), metric_of(rb, metric)
            if not (_finite(va) or _finite(vb)):      # neither side has it (or NaN on both)
                continue
            d, pct = delta(va, vb)
            c = classify(va, vb, direction)
            cls = f"num {c}" if c in ("better", "worse", "same", "neutral") else "num"
            arrow = {"better": " ▲ better", "worse": " ▼ worse"}.get(c, "")
            lines.append(_td(label + (f" [{unit}]" if unit else "")) + _td(fmt_num(va), "num")
                         + _td(fmt_num(vb), "num") + _td(fmt_delta(d), cls)
                         + _td(fmt_pct(pct) + arrow, cls))
        if not lines:
            lines = [_td("no metrics") + _td("—") * 4]
        exp, case, point, ctrl = k
        key = (f'<td class="key" rowspan="{len(lines)}">{esc(case)}</td>'
               f'<td class="key wrap" rowspan="{len(lines)}">{esc(point)}</td>'
               f'<td class="key" rowspan="{len(lines)}">{esc(ctrl)}{_status(ra)}{_status(rb)}'
               f"</td>")
        rows.append(f"<tr>{key}{lines[0]}</tr>")
        rows += [f"<tr>{ln}</tr>" for ln in lines[1:]]
    return _table(["case", "point", "controller", "metric", f"{a.label} (A)", f"{b.label} (B)",
                   "Δ = B − A", "Δ %"], rows, "delta")


def _side_series(side: Side, rec, name: str, what: str, *, step: bool = False,
                 err: bool = False):
    color, dash = SIDE_STYLE[side.name]
    if err:
        ra, rb = _series_data(rec, "theta_ref_rad"), _series_data(rec, "theta_rad")
        if ra is None or rb is None:
            return None
        x, y = ra[0], ra[1] - rb[1]
    else:
        sd = _series_data(rec, name)
        if sd is None:
            return None
        x, y = sd
    return svg.Series(f"{side.label}{what}", x, y, color, step=step, dash=dash,
                      width=1.5 if side.name == "B" else 1.2)


def _overlay_plot(a: Side, b: Side, k: tuple, max_points: int = 1200) -> str:
    exp, case, point, ctrl = k
    ra, rb = a.chosen[k], b.chosen[k]
    panels = []
    for name, ylabel, unit, step, err, height in (
            ("theta_err", "θ* − θ", "rad", False, True, 150),
            ("omega_rad_s", "ω", "rad/s", False, False, 150),
            ("horizon", "P", "", True, False, 110)):
        ser = [s for s in (_side_series(a, ra, name, "", step=step, err=err),
                           _side_series(b, rb, name, "", step=step, err=err)) if s is not None]
        if ser:
            panels.append(svg.Panel(ser, ylabel, unit, height=height))
    if not panels:
        return '<p class="muted">No per-period data logged.</p>'
    label = ctrl if point in ("nominal", "") else f"{ctrl} · {point}"
    cap = (f"{exp} {case} {label}: θ error, speed ω, horizon P — {a.label} solid, "
           f"{b.label} dashed")
    return _figure(cap, svg.line_plot(panels, title=f"{exp} {case} {label} {a.label} vs "
                                                    f"{b.label}", max_points=max_points))


def _sweep_compare(exp: str, a: Side, b: Side, keys: list) -> str:
    ra = [a.chosen[k] for k in keys if k in a.chosen]
    rb = [b.chosen[k] for k in keys if k in b.chosen]
    metrics = sweep_metrics(exp, ra + rb)
    if not metrics:
        return '<p class="muted">No metrics to plot (runs incomplete?).</p>'
    figs = []
    for case in sorted({_case(r) for r in ra + rb}):
        ca = [r for r in ra if _case(r) == case]
        cb = [r for r in rb if _case(r) == case]
        ctrls = sorted({_controller(r) for r in ca + cb}, key=lambda c: (_ctrl_rank(c), c))
        for axis, pts, xs in sweep_groups(sort_runs(ca + cb)):
            numeric = not isinstance(xs[0], str)
            logx = bool(numeric and min(xs) > 0 and max(xs) / min(xs) > 20)
            for metric in metrics:
                ser = []
                for c in ctrls:
                    for side, runs in ((a, ca), (b, cb)):
                        ys = sweep_values(runs, c, pts, metric)
                        if any(math.isfinite(y) for y in ys):
                            ser.append(svg.Series(f"{c} {side.label}", xs, ys,
                                                  CONTROLLER_COLORS.get(c),
                                                  dash=SIDE_STYLE[side.name][1]))
                if not ser:
                    continue
                cap = (f"{exp} {case}: {metric} vs {axis} — {a.label} solid, "
                       f"{b.label} dashed")
                figs.append(_figure(cap, svg.sweep_plot(
                    xs, ser, title=cap, xlabel=axis, ylabel=metric,
                    yunit=METRIC_UNITS.get(metric, ""), logx=logx)))
    return f'<div class="plot-grid">{"".join(figs)}</div>'


def _experiment_section(exp: str, a: Side, b: Side, keys: list, pairs: list,
                        base: Path) -> str:
    matched = [k for k in keys if k in a.chosen and k in b.chosen]
    only_a = [k for k in keys if k not in b.chosen]
    only_b = [k for k in keys if k not in a.chosen]
    any_rec = (a.chosen.get(keys[0]) or b.chosen.get(keys[0]))
    title, figure = _meta(any_rec, "title", ""), _meta(any_rec, "figure", "")
    parts = [f'<section id="{esc(exp)}"><h2>{esc(exp)} — {esc(title)} '
             f'<span class="muted">({esc(figure)})</span></h2>',
             _kv([("matched runs", esc(len(matched))),
                  (f"only in {a.label}", esc(", ".join(" ".join(x for x in k[1:] if x)
                                                       for k in only_a) or "—")),
                  (f"only in {b.label}", esc(", ".join(" ".join(x for x in k[1:] if x)
                                                       for k in only_b) or "—"))])]
    exp_pairs = [p for p in pairs if p.key[0] == exp]
    if exp_pairs:
        parts.append("<h3>Measurements</h3>")
        parts.append(_table(_meas_head(a, b), _meas_rows(exp_pairs), "measurements"))
    parts.append("<h3>Metric deltas</h3>")
    if matched:
        parts.append(_delta_table(a, b, matched))
    else:
        parts.append('<p class="muted">No run of this experiment is on both sides.</p>')
    parts.append("<h3>Plots</h3>")
    time_series = exp in TIME_SERIES_EXPERIMENTS or all(k[2] == "nominal" for k in keys)
    if time_series:
        if matched:
            figs = [_overlay_plot(a, b, k) for k in matched]
            parts.append(f'<div class="plot-grid">{"".join(figs)}</div>')
        else:
            parts.append('<p class="muted">Nothing to overlay.</p>')
    else:
        parts.append(_sweep_compare(exp, a, b, keys))
    parts.append("</section>")
    return "".join(parts)


def _unreadable(a: Side, b: Side, base: Path) -> str:
    rows = [f"<tr><td>{_side_tag(s)}</td>{_td(_rel(u.path, base))}{_td(u.reason, 'reason')}"
            "</tr>" for s in (a, b) for u in s.bad]
    if not rows:
        return ""
    return (f'<section id="unreadable" class="unreadable"><h2>Unreadable logs</h2>'
            f'{_table(["side", "file", "reason"], rows)}</section>')


def render_comparison(a: Side, b: Side, title: str = DEFAULT_COMPARE_TITLE,
                      base: str | Path = ".") -> str:
    """The comparison page as a string (``base``: the folder links start from)."""
    base = Path(base)
    svg.reset_ids()
    keys = sorted(set(a.chosen) | set(b.chosen), key=_key_sort)
    matched = [k for k in keys if k in a.chosen and k in b.chosen]
    only_a = [k for k in keys if k not in b.chosen]
    only_b = [k for k in keys if k not in a.chosen]
    pairs = pair_measurements(a, b)
    exps = sorted({k[0] for k in keys}, key=_exp_rank)
    nav = ['<a href="#summary">Summary</a>', '<a href="#regressions">Regressions</a>',
           '<a href="#unmatched">One side only</a>'] + [
        f'<a href="#{esc(e)}">{esc(e)}</a>' for e in exps]
    body = [_header(title, a, b, base), f"<nav>{' '.join(nav)}</nav>",
            _summary(a, b, pairs, matched, only_a, only_b),
            _unmatched(a, b, only_a, only_b, base)]
    for e in exps:
        try:
            body.append(_experiment_section(e, a, b, [k for k in keys if k[0] == e], pairs,
                                            base))
        except Exception as err:  # noqa: BLE001 — one odd log must not lose the page
            body.append(f'<section id="{esc(e)}"><h2>{esc(e)}</h2><p class="error">this '
                        f'section could not be drawn: {esc(type(err).__name__)}: '
                        f'{esc(err)}</p></section>')
    body.append(_unreadable(a, b, base))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{esc(title)}</title><style>{CSS}{EXTRA_CSS}</style></head>"
            f"<body><main>{''.join(body)}</main></body></html>\n")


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


__all__ = ["build_comparison", "render_comparison", "load_side", "Side", "delta", "classify",
           "fmt_delta", "fmt_pct", "COMPARE_METRICS", "SAME_REL"]
