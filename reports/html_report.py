"""The acceptance report: one self-contained HTML page built from MCAP run logs alone.

    from reports import build_report
    build_report(["runs/"], "report.html")

Every ``*.mcap`` file (directories are searched recursively) is read with
:func:`runrecord.read_run`. A file that is not one of our run logs is listed under
"Unreadable logs" with the reason; a truncated run is shown, marked INCOMPLETE,
with whatever data it has. The page has inline CSS and inline SVG plots only: it
names no URL, so it opens anywhere without a network (ARCHITECTURE.md "Logs and
reports").

Sections: header (files, bench/DUT metadata), summary of the measurements with
PASS/FAIL/INFO and an overall verdict, then one section per experiment E1…E8 with
its sensing regime, runs, the paper's values beside ours, plots (time series for
single-point experiments, sweep figures for sweeps), events and link statistics.
"""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import numpy as np

from . import svg

DEFAULT_TITLE = "PMSM HIL acceptance report"
EXPERIMENT_ORDER = ("E1", "E2", "E3", "E4", "E5", "E6", "E7", "E8")
#: experiments plotted as time series (one point each; E8's points pin the controller)
TIME_SERIES_EXPERIMENTS = {"E1", "E2", "E7", "E8"}
#: metrics of the sweep figures (result.metrics keys); itae_pos for the others
SWEEP_METRICS = {"E3": ("itae_pos",), "E4": ("itae_pos", "max_delay_s"),
                 "E5": ("itae_pos", "max_static_error_rad"),
                 "E6": ("servo_stiffness", "itae_pos")}
METRIC_UNITS = {"itae_pos": "rad·s²", "itae_speed": "rad/s·s²", "max_static_error_rad": "rad",
                "max_delay_s": "s", "xcorr_delay_s": "s", "mean_horizon": "",
                "servo_stiffness": "N·m/rad", "max_speed_rpm": "rpm"}
CONTROLLER_COLORS = {"aave": "#1f77b4", "aave-rising": "#9467bd", "nmpsc": "#d62728",
                     "mpsc": "#2ca02c"}
PROPOSED = ("aave", "aave-rising")
CONVENTIONAL = ("nmpsc", "mpsc")
CONTROLLER_ORDER = ("aave", "aave-rising", "nmpsc", "mpsc")
SENSING_TEXT = {
    "ideal": "true state, no delays (the paper's simulation)",
    "realistic": "encoder counts + speed from count differences + 12-bit ADC codes, "
                 "one-period computation delay (what the DSP sees)",
}
MAX_EVENTS = 50
EXPECTED_FAIL_WORDS = ("xfail", "known deviation")


def esc(value) -> str:
    return html.escape(str(value), quote=True)


def fmt_num(v) -> str:
    """How the report prints a number (tests use this to find values in the page)."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        return f"{float(v):.6g}"
    return str(v)


def _fmt_any(v) -> str:
    if isinstance(v, (dict, list)):
        return json.dumps(v, ensure_ascii=False, sort_keys=isinstance(v, dict), default=str)
    return fmt_num(v)


def _num(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


# ------------------------------------------------------------------ loading

@dataclass
class Unreadable:
    path: str
    reason: str


def collect_mcap(paths) -> list[Path]:
    """Files to report on: directories expand recursively to their ``*.mcap`` files
    (sorted); a file named explicitly is taken whatever its name (a missing one too,
    so that it is reported as unreadable). Duplicates are dropped, order kept."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    out, seen = [], set()
    for p in paths:
        p = Path(p)
        found = sorted(q for q in p.rglob("*.mcap") if q.is_file()) if p.is_dir() else [p]
        for q in found:
            key = os.path.abspath(q)
            if key not in seen:
                seen.add(key)
                out.append(q)
    return out


def load_runs(files) -> tuple[list, list[Unreadable]]:
    """Read every file; never raises: what cannot be read goes to the second list."""
    from runrecord import RunLogError, read_run
    runs, bad = [], []
    for f in files:
        try:
            runs.append(read_run(f))
        except RunLogError as err:
            bad.append(Unreadable(str(f), str(err)))
        except Exception as err:  # noqa: BLE001 — a report never aborts on one file
            bad.append(Unreadable(str(f), f"{type(err).__name__}: {err}"))
    return runs, bad


# ------------------------------------------------------------------ run helpers

def _meta(rec, key, default=None):
    v = rec.meta.get(key, default) if isinstance(rec.meta, dict) else default
    return default if v is None else v


def _exp_id(rec) -> str:
    return str(_meta(rec, "experiment", "?"))


def _controller(rec) -> str:
    return str(_meta(rec, "controller", "?"))


def _point(rec) -> str:
    return str(_meta(rec, "point", "nominal"))


def _case(rec) -> str:
    return str(_meta(rec, "case", ""))


def _metrics(rec) -> dict:
    m = rec.result.get("metrics") if isinstance(rec.result, dict) else None
    return m if isinstance(m, dict) else {}


def _run_label(rec) -> str:
    ctrl, point = _controller(rec), _point(rec)
    if point == "nominal" or not point:
        return ctrl
    return point if point.startswith(ctrl) else f"{ctrl} · {point}"


def _ctrl_rank(ctrl: str) -> int:
    return CONTROLLER_ORDER.index(ctrl) if ctrl in CONTROLLER_ORDER else len(CONTROLLER_ORDER)


def _exp_rank(exp: str) -> tuple:
    return (EXPERIMENT_ORDER.index(exp), "") if exp in EXPERIMENT_ORDER else (99, exp)


_NUM_PART = re.compile(r"(\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)")


def _natural(text: str) -> tuple:
    """Sort key that orders ``kp=25`` before ``kp=150`` (numbers compared as numbers)."""
    out = []
    for i, part in enumerate(_NUM_PART.split(str(text))):
        if i % 2:
            try:
                out.append((0, float(part), part))
                continue
            except ValueError:
                pass
        out.append((1, 0.0, part))
    return tuple(out)


def run_key(rec) -> tuple[str, str, str, str]:
    """What identifies a run across sessions and machines: (experiment, case, point,
    controller). Two logs with the same key are the same run made twice (two machines,
    two workers, a rerun): the report shows both, the comparison matches them."""
    return (_exp_id(rec), _case(rec), _point(rec), _controller(rec))


def _session(rec) -> str:
    return str(_meta(rec, "session", ""))


def _worker(rec) -> str:
    return str(_meta(rec, "worker", ""))


def _origin(rec) -> str:
    """``session / worker`` of a run (what tells two logs of one run key apart)."""
    parts = [p for p in (_session(rec), _worker(rec)) if p]
    return " / ".join(parts) or "—"


def _host(rec) -> str:
    for key in ("host", "hostname", "machine", "node"):
        v = _meta(rec, key)
        if v:
            return str(v)
    return ""


def _machine(rec) -> str:
    """The machine a run was made on, as far as its log says (host name, Python)."""
    pv = _meta(rec, "package_versions")
    py = pv.get("python") if isinstance(pv, dict) else None
    parts = [p for p in (_host(rec), f"python {py}" if py else "") if p]
    return ", ".join(parts)


def run_sort_key(rec) -> tuple:
    """A total order on runs that depends on their content only (never on the order the
    files were found or given in): experiment, case, controller, point, then where the
    run came from (session, worker, start time) and finally the file path."""
    return (_exp_rank(_exp_id(rec)), _case(rec), _ctrl_rank(_controller(rec)),
            _controller(rec), _natural(_point(rec)), _session(rec), _worker(rec),
            str(_meta(rec, "started_utc", "")), os.path.abspath(rec.path))


def sort_runs(runs: list) -> list:
    return sorted(runs, key=run_sort_key)


def duplicate_keys(runs: list) -> set:
    """Run keys that occur more than once among ``runs``."""
    seen, dup = set(), set()
    for r in runs:
        k = run_key(r)
        (dup if k in seen else seen).add(k)
    return dup


def _show_origin(runs: list) -> bool:
    """Label runs by session / worker: when one run key occurs more than once, or the
    runs come from more than one session (a merged report)."""
    return bool(duplicate_keys(runs)) or len({_session(r) for r in runs}) > 1


def _series_data(rec, name):
    d = rec.data.get(name)
    t = rec.data.get("time_s")
    if d is None or t is None or not np.isfinite(np.asarray(d, dtype=float)).any():
        return None
    return np.asarray(t, dtype=float), np.asarray(d, dtype=float)


def _dut_loop_time(rec):
    d = rec.data.get("loop_time_dut_us")
    if d is None:
        return None
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    return d if d.size else None


def _rel(path: str, base: Path) -> str:
    try:
        return os.path.relpath(os.path.abspath(path), os.path.abspath(base))
    except ValueError:          # another drive on Windows
        return str(path)


def _file_link(path: str, base: Path, short: bool = False) -> str:
    rel = _rel(path, base)
    text = Path(path).name if short else rel
    return (f'<a href="{esc(quote(rel.replace(os.sep, "/")))}" title="{esc(rel)}">'
            f'{esc(text)}</a>')


def _is_expected_fail(m: dict) -> bool:
    text = f"{m.get('note', '')} {m.get('why', '')}".lower()
    return any(w in text for w in EXPECTED_FAIL_WORDS)


def _outcome(m: dict) -> str:
    o = str(m.get("outcome", "INFO")).upper()
    return o if o in ("PASS", "FAIL", "INFO") else "INFO"


def _limit_text(m: dict) -> str:
    if m.get("limit_text"):
        return str(m["limit_text"])
    lim = m.get("limit")
    if isinstance(lim, dict):
        lo, hi, u = lim.get("low"), lim.get("high"), m.get("unit", "")
        u = f" {u}" if u else ""
        if lo is not None and hi is not None:
            return f"{fmt_num(lo)} … {fmt_num(hi)}{u}"
        if hi is not None:
            return f"≤ {fmt_num(hi)}{u}"
        if lo is not None:
            return f"≥ {fmt_num(lo)}{u}"
    return "—"


# ------------------------------------------------------------------ paper values

_QUAL = re.compile(r"^(?P<base>[^\[]+)\[(?P<qual>.*)\]$")


def _split_metric(name: str) -> tuple[str, str | None]:
    m = _QUAL.match(name)
    return (m["base"], m["qual"]) if m else (name, None)


def _metric_value(rec, name: str) -> float | None:
    cur = _metrics(rec)
    for part in name.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return None
        cur = cur[part]
    return _num(cur)


def _loop_time(rec, kind: str) -> tuple[float | None, str]:
    """Mean or max loop time of one run: the DUT's measurement if logged, else the model."""
    dut = _dut_loop_time(rec)
    if dut is not None:
        return (float(dut.mean()) if kind == "mean" else float(dut.max())), "DUT"
    key = "loop_time_us.f2812_model_mean" if kind == "mean" else "loop_time_us.f2812_model_max"
    return _metric_value(rec, key), "F2812 model"


def _pick_role(runs: list, role: str) -> list:
    """Runs of the proposed (or conventional) controller, preferring the literal ones."""
    pref = PROPOSED if role == "proposed" else CONVENTIONAL
    for ctrl in pref:
        sel = [r for r in runs if _controller(r) == ctrl]
        if sel:
            return sel
    return []


def _sweep_numeric_x(runs: list) -> dict | None:
    """point → number when every point has one numeric parameter (the same for all)."""
    xs = {}
    for r in runs:
        params = _point_params(r)
        if len(params) != 1:
            return None
        (k, v), = params.items()
        if not isinstance(v, (int, float)):
            return None
        xs[_point(r)] = (k, float(v))
    if len({k for k, _ in xs.values()}) != 1:
        return None
    return {p: v for p, (_, v) in xs.items()}


def _trend(runs: list) -> str | None:
    xs = _sweep_numeric_x(runs)
    if not xs or len(xs) < 2:
        return None
    words = []
    for metric in ("itae_pos", "max_delay_s"):
        pts = sorted((xs[_point(r)], _metric_value(r, metric)) for r in runs
                     if _metric_value(r, metric) is not None)
        if len(pts) < 2:
            continue
        ys = [y for _, y in pts]
        falls = all(b <= a for a, b in zip(ys, ys[1:]))
        words.append(f"{metric} {'falls' if falls else 'does not fall monotonically'}")
    return "; ".join(words) or None


def resolve_paper_value(name: str, role: str, runs: list, measurements: list):
    """Our value for one paper row: (number or text or None, where it came from)."""
    base, qual = _split_metric(name)
    wanted = PROPOSED if role == "proposed" else CONVENTIONAL
    for m in measurements:                       # a measurement of that name wins
        if m.get("name") == name and (m.get("controller") in wanted
                                      or (qual and m.get("controller") in ("", None))):
            return _num(m.get("value")), f"measurement ({m.get('controller') or '—'})"
    sel = runs
    if qual is not None:
        sel = [r for r in runs if qual in (_case(r), _point(r))]
        if not sel:
            return None, ""
    ctrls = {_controller(r) for r in sel}
    if not (qual is not None and len(ctrls) == 1):   # a pinned point (E8) is taken as is
        sel = _pick_role(sel, role)
    if not sel:
        return None, ""
    who = _controller(sel[0])
    if base == "stable":
        ok = sum(1 for r in sel if r.complete and not r.result.get("trip"))
        return f"{ok}/{len(sel)} runs complete without trip", who
    if base == "trend":
        return _trend(sel), who
    if base.startswith("loop_time_us"):
        kind = "max" if base.endswith("_max") else "mean"
        vals = [_loop_time(r, kind) for r in sel]
        nums = [v for v, _ in vals if v is not None]
        if not nums:
            return None, ""
        v = max(nums) if kind == "max" else float(np.mean(nums))
        return v, f"{who}, {vals[0][1]}"
    direct = [v for r in sel if (v := _metric_value(r, base)) is not None]
    if direct:
        note = who if len(direct) == 1 else f"{who}, mean of {len(direct)} runs"
        return float(np.mean(direct)), note
    for suffix in ("_variation_pct", "_mean", "_max", "_min"):
        if base.endswith(suffix):
            inner = base[: -len(suffix)]
            vals = [v for r in sel if (v := _metric_value(r, inner)) is not None
                    and math.isfinite(v)]
            if not vals:
                return None, ""
            if suffix == "_variation_pct":
                lo = min(vals)
                v = (max(vals) - lo) / lo * 100 if lo else float("nan")
            else:
                v = {"_mean": np.mean, "_max": np.max, "_min": np.min}[suffix](vals)
            over = f", {suffix[1:]} over {len(vals)} runs" if len(vals) > 1 else ""
            return float(v), f"{who}{over}"
    return None, ""


# ------------------------------------------------------------------ HTML pieces

CSS = """
:root { --pass:#1a7f37; --fail:#c62828; --info:#4a5a70; --warn:#b26a00; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0;
       color: #1d2330; background: #f5f6f8; font-size: 14px; line-height: 1.4; }
main { max-width: 1240px; margin: 0 auto; padding: 16px 22px 60px; }
h1 { font-size: 24px; margin: 6px 0 4px; }
h2 { font-size: 20px; margin: 28px 0 8px; padding-top: 8px; border-top: 3px solid #c9ced8; }
h3 { font-size: 16px; margin: 18px 0 6px; }
h4 { font-size: 14px; margin: 12px 0 4px; color: #333; }
section { background: #fff; padding: 4px 16px 14px; margin: 14px 0; border-radius: 6px;
          box-shadow: 0 1px 2px rgba(0,0,0,.08); }
table { border-collapse: collapse; margin: 6px 0 10px; font-size: 13px; }
th, td { border: 1px solid #d5d9e0; padding: 3px 7px; text-align: left; vertical-align: top; }
th { background: #eef1f5; font-weight: 600; }
td.nowrap { white-space: nowrap; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
tr:nth-child(even) td { background: #fafbfc; }
.outcome { font-weight: 700; text-align: center; white-space: nowrap; }
td.pass, span.pass { color: #fff; background: var(--pass) !important; }
td.fail, span.fail { color: #fff; background: var(--fail) !important; }
td.info, span.info { color: #fff; background: var(--info) !important; }
tr.row-fail td { border-top: 1px solid #e9a0a0; border-bottom: 1px solid #e9a0a0; }
span.pass, span.fail, span.info, span.badge { padding: 1px 7px; border-radius: 4px;
          font-weight: 700; white-space: nowrap; }
.verdict { font-size: 20px; font-weight: 700; padding: 10px 14px; border-radius: 6px;
           margin: 10px 0; color: #fff; }
.verdict.pass { background: var(--pass); } .verdict.fail { background: var(--fail); }
.verdict.info { background: var(--info); }
.counts { display: flex; flex-wrap: wrap; gap: 8px; margin: 6px 0 10px; }
.counts div { background: #fff; border: 1px solid #d5d9e0; border-radius: 6px;
              padding: 6px 12px; }
.counts b { font-size: 18px; }
.incomplete { color: #fff; background: var(--warn); padding: 1px 6px; border-radius: 4px;
              font-weight: 700; white-space: nowrap; }
.expected { color: var(--warn); font-weight: 600; font-size: 12px; }
.sensing { display: inline-block; font-size: 15px; font-weight: 800; padding: 4px 12px;
           border-radius: 5px; margin: 2px 0 6px; letter-spacing: .03em; }
.sensing.ideal { background: #e3f0ff; color: #0b4f9c; border: 2px solid #0b4f9c; }
.sensing.realistic { background: #fff1de; color: #8a4b00; border: 2px solid #d07a00; }
.sensing.unknown { background: #eee; color: #333; border: 2px solid #999; }
dl.kv { display: grid; grid-template-columns: max-content 1fr; gap: 2px 14px; margin: 6px 0; }
dl.kv dt { font-weight: 600; color: #444; } dl.kv dd { margin: 0; word-break: break-word; }
nav { font-size: 13px; margin: 6px 0; } nav a { margin-right: 10px; }
.plots { display: grid; grid-template-columns: 1fr; gap: 6px; }
.plot-grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(480px, 1fr));
             gap: 6px 14px; }
figure { margin: 6px 0; } figcaption { font-size: 12px; color: #555; margin: 0 0 2px 4px;
                                        font-weight: 600; }
svg.plot { display: block; height: auto; border: 1px solid #eceef2; }
details { margin: 4px 0; } summary { cursor: pointer; font-weight: 600; }
pre { background: #f3f4f6; padding: 6px; overflow-x: auto; font-size: 12px; max-height: 360px; }
.muted { color: #667; font-size: 12px; }
.error { color: var(--fail); font-weight: 600; }
.unreadable td.reason { color: var(--fail); font-family: ui-monospace, monospace;
                        font-size: 12px; }
.scroll { overflow-x: auto; max-width: 100%; }
table.summary td:last-child { min-width: 18em; }
table.runs { font-size: 12.5px; }
table.runs td.file { min-width: 9em; max-width: 18em; overflow-wrap: anywhere; }
table.runs td.wrap { min-width: 10em; max-width: 16em; overflow-wrap: anywhere; }
table.runs th { font-size: 12px; }
span.badge.dup { background: #fff1de; color: #8a4b00; border: 1px solid #d07a00;
                 font-size: 11px; }
.side { display: flex; flex-wrap: wrap; gap: 18px; align-items: flex-start; }
"""


def _table(head: list[str], rows: list[str], cls: str = "") -> str:
    c = f' class="{esc(cls)}"' if cls else ""
    th = "".join(f"<th>{esc(h)}</th>" for h in head)
    return (f'<div class="scroll"><table{c}><thead><tr>{th}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table></div>")


def _td(value, cls: str = "", raw: bool = False) -> str:
    c = f' class="{esc(cls)}"' if cls else ""
    return f"<td{c}>{value if raw else esc(value)}</td>"


def _outcome_cell(outcome: str) -> str:
    return f'<td class="outcome {outcome.lower()}">{esc(outcome)}</td>'


def _kv(items: list[tuple[str, str]]) -> str:
    """Definition list; values are already HTML."""
    body = "".join(f"<dt>{esc(k)}</dt><dd>{v}</dd>" for k, v in items)
    return f'<dl class="kv">{body}</dl>'


def _sensing_badge(sensing: str) -> str:
    cls = sensing if sensing in SENSING_TEXT else "unknown"
    text = SENSING_TEXT.get(sensing, "")
    return (f'<span class="sensing {esc(cls)}">{esc(str(sensing).upper())} sensing</span> '
            f'<span class="muted">{esc(text)}</span>')


def _distinct(runs: list, key: str) -> list:
    vals, seen = [], set()
    for r in runs:
        v = _meta(r, key)
        k = json.dumps(v, sort_keys=True, default=str)
        if k not in seen:
            seen.add(k)
            vals.append(v)
    return vals


def _sorted_values(values) -> list:
    """Distinct values in a fixed order (sorted by their JSON text)."""
    out = {}
    for v in values:
        out.setdefault(json.dumps(v, sort_keys=True, default=str), v)
    return [out[k] for k in sorted(out)]


def _list_html(values, none: str = "—") -> str:
    vals = [v for v in _sorted_values(values) if v not in (None, "")]
    if not vals:
        return esc(none)
    return ", ".join(esc(_fmt_any(v)) for v in vals)


def _distinct_html(runs: list, key: str, none: str = "—") -> str:
    vals = _distinct(runs, key)
    if not vals or vals == [None]:
        return esc(none)
    return ", ".join(esc(_fmt_any(v) if v is not None else none) for v in vals)


# ------------------------------------------------------------------ header / summary

def _header(title: str, runs: list, bad: list, files: list, base: Path) -> str:
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    items = [("generated", esc(now)),
             ("MCAP files", esc(f"{len(files)} ({len(runs)} run logs, {len(bad)} unreadable)"))]
    items += _provenance_items(runs)
    dup = duplicate_keys(runs)
    if dup:
        items.append(("merged", esc(f"{len(dup)} run key(s) (experiment, case, point, "
                                    "controller) logged more than once: each log is its "
                                    "own row, labelled by session / worker")))
    tests = [v for v in _distinct(runs, "test") if v]
    if tests:
        items.append(("tests", esc(f"{len(tests)} pytest node(s)")))
    status = {}
    for r in runs:
        status[os.path.abspath(r.path)] = ("ok" if r.complete else "INCOMPLETE", r)
    for b in bad:
        status[os.path.abspath(b.path)] = ("unreadable", None)
    lis = []
    for f in files:
        st, r = status.get(os.path.abspath(f), ("?", None))
        tag = {"ok": "", "INCOMPLETE": ' <span class="incomplete">INCOMPLETE</span>',
               "unreadable": ' <span class="fail">unreadable</span>'}.get(st, "")
        what = f" — {esc(_exp_id(r))} {esc(_run_label(r))} {esc(_case(r))}" if r else ""
        lis.append(f"<li>{_file_link(str(f), base)}{what}{tag}</li>")
    opened = " open" if len(files) <= 12 else ""
    file_list = (f"<details{opened}><summary>{len(files)} MCAP file(s)</summary>"
                 f"<ol>{''.join(lis)}</ol></details>")
    return (f"<header><h1>{esc(title)}</h1>{_kv(items)}{file_list}</header>")


def _provenance_items(runs: list) -> list[tuple[str, str]]:
    """Header lines saying where the runs come from: every value found, sorted."""
    items = []
    for key, label in (("target", "target"), ("timing", "timing"), ("link", "link"),
                       ("dut", "DUT firmware"), ("bench_file", "bench file"),
                       ("git_revision", "git revision"), ("session", "session(s)"),
                       ("worker", "worker(s)")):
        vals = [_meta(r, key) for r in runs]
        items.append((label, _list_html(vals, none="none (model)" if key == "dut" else "—")))
    items.append(("machine(s)", _list_html([_machine(r) for r in runs])))
    started = sorted(str(v) for v in _distinct(runs, "started_utc") if v)
    if started:
        items.append(("runs started", esc(started[0] if len(started) == 1
                                          else f"{started[0]} … {started[-1]}")))
    pv = [v for v in _sorted_values(_meta(r, "package_versions") for r in runs)
          if isinstance(v, dict)]
    if pv:
        items.append(("package versions", "<br>".join(
            esc(", ".join(f"{k} {v}" for k, v in d.items())) for d in pv)))
    return items


def _all_measurements(runs: list) -> list[tuple[dict, object]]:
    out = []
    for r in runs:
        for m in r.measurements:
            if isinstance(m, dict):
                out.append((m, r))
    out.sort(key=lambda mr: _exp_rank(str(mr[0].get("experiment") or _exp_id(mr[1]))))
    return out


def _measurement_rows(meas: list[tuple[dict, object]], base: Path, with_exp: bool = True,
                      origin: bool = False):
    rows = []
    for m, r in meas:
        out = _outcome(m)
        exp = str(m.get("experiment") or _exp_id(r))
        tag = (' <span class="expected">expected (xfail / known deviation)</span>'
               if out != "PASS" and _is_expected_fail(m) else "")
        unit = m.get("unit") or ""
        note = " ".join(x for x in (str(m.get("why") or ""), str(m.get("note") or "")) if x)
        cells = []
        if with_exp:
            cells.append(_td(f'<a href="#{esc(exp)}">{esc(exp)}</a>', raw=True))
        cells += [_td(m.get("name", "?")), _td(m.get("controller") or "—")]
        if origin:
            cells.append(_td(_origin(r), "nowrap"))
        cells += [_td(f"{fmt_num(_num(m.get('value')) if m.get('value') is not None else None)}"
                      f" {unit}".strip(), "num"),
                  _td(_limit_text(m), "nowrap"),
                  _td(fmt_num(_num(m.get("paper"))) if m.get("paper") is not None else "—",
                      "num"),
                  _outcome_cell(out), _td(esc(note) + tag, raw=True)]
        rows.append(f'<tr class="row-{out.lower()}">{"".join(cells)}</tr>')
    return rows


def _summary(runs: list, bad: list, base: Path) -> str:
    meas = _all_measurements(runs)
    n = {"PASS": 0, "FAIL": 0, "INFO": 0}
    expected = 0
    for m, _ in meas:
        o = _outcome(m)
        n[o] += 1
        if o == "FAIL" and _is_expected_fail(m):
            expected += 1
    incomplete = [r for r in runs if not r.complete]
    unexpected = n["FAIL"] - expected
    if unexpected or incomplete:
        verdict, cls = "FAIL", "fail"
    elif n["PASS"]:
        verdict, cls = "PASS", "pass"
    else:
        verdict, cls = "NO VERDICT (no limits checked)", "info"
    why = []
    if unexpected:
        why.append(f"{unexpected} failed measurement(s)")
    if incomplete:
        why.append(f"{len(incomplete)} incomplete run(s)")
    if expected:
        why.append(f"{expected} expected failure(s) (xfail / known deviation) shown, "
                   "not counted against the verdict")
    if bad:
        why.append(f"{len(bad)} unreadable log(s)")
    counts = [("measurements", len(meas)), ("PASS", n["PASS"]), ("FAIL", n["FAIL"]),
              ("of them expected", expected), ("INFO", n["INFO"]), ("runs", len(runs)),
              ("incomplete runs", len(incomplete)), ("unreadable logs", len(bad))]
    boxes = "".join(f"<div>{esc(k)}: <b>{v}</b></div>" for k, v in counts)
    parts = [f'<section id="summary"><h2>Summary</h2>',
             f'<div class="verdict {cls}">Overall: {esc(verdict)}</div>',
             f'<p>{esc("; ".join(why) or "all checked measurements within their limits")}</p>',
             f'<div class="counts">{boxes}</div>']
    if incomplete:
        lis = "".join(f'<li><span class="incomplete">INCOMPLETE</span> '
                      f'<a href="#{esc(_exp_id(r))}">{esc(_exp_id(r))}</a> '
                      f'{esc(_run_label(r))} {esc(_case(r))}: '
                      f'{esc(r.incomplete_reason or "")} — {_file_link(r.path, base)}</li>'
                      for r in incomplete)
        parts.append(f"<h3>Incomplete runs</h3><ul>{lis}</ul>")
    if meas:
        origin = _show_origin(runs)
        parts.append(_table(["experiment", "metric", "controller"]
                            + (["session / worker"] if origin else [])
                            + ["measured", "limit", "paper", "outcome", "why / note"],
                            _measurement_rows(meas, base, origin=origin), "summary"))
    else:
        parts.append('<p class="muted">No measurements in these logs.</p>')
    parts.append("</section>")
    return "".join(parts)


def _unreadable(bad: list, base: Path) -> str:
    if not bad:
        return ""
    rows = [f"<tr>{_td(_rel(b.path, base))}{_td(b.reason, 'reason')}</tr>" for b in bad]
    return (f'<section id="unreadable" class="unreadable"><h2>Unreadable logs</h2>'
            f'<p>{len(bad)} file(s) could not be read as run logs of this bench; '
            f'they are left out of everything above.</p>'
            f'{_table(["file", "reason"], rows)}</section>')


# ------------------------------------------------------------------ experiment sections

def _point_params(rec) -> dict:
    ps = _meta(rec, "point_settings")
    if isinstance(ps, dict):
        ps = {k: v for k, v in ps.items() if k != "controller"}
        if ps:
            return ps
    point = _point(rec)
    out = {}
    if point == "nominal":
        return out
    for part in point.split(","):
        if "=" not in part:
            return {}
        k, v = part.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def _runs_table(runs: list, base: Path) -> str:
    rows = []
    dut_any = any(_dut_loop_time(r) is not None for r in runs)
    origin = _show_origin(runs)
    dup = duplicate_keys(runs)
    counts: dict = {}
    for r in runs:
        counts[run_key(r)] = counts.get(run_key(r), 0) + 1
    for r in runs:
        m = _metrics(r)
        lt = m.get("loop_time_us") if isinstance(m.get("loop_time_us"), dict) else {}
        res = r.result if isinstance(r.result, dict) else {}
        if r.complete:
            status = _td("yes")
        else:
            status = _td(f'<span class="incomplete">INCOMPLETE</span> '
                         f'{esc(r.incomplete_reason or "")}', raw=True)
        periods = f"{fmt_num(res.get('periods'))} / {fmt_num(res.get('periods_planned'))}" \
            if res else f"{len(r.data.get('time_s', []))} logged"
        ps = _meta(r, "point_settings")
        extra = {k: v for k, v in ps.items() if k != "controller"
                 and k.lower() not in _point(r).lower()} if isinstance(ps, dict) else {}
        point = _point(r) + (f" {_fmt_any(extra)}" if extra else "")
        cells = [_td(_case(r)), _td(point.replace(",", ", "), "wrap"), _td(_controller(r))]
        if origin:
            twice = (f' <span class="badge dup" title="this run key (experiment, case, '
                     f'point, controller) was logged {counts[run_key(r)]} times">logged '
                     f'{counts[run_key(r)]}×</span>' if run_key(r) in dup else "")
            cells.append(_td(esc(_origin(r)) + twice, "nowrap", raw=True))
        cells += [status, _td(periods, "num")]
        for key in ("itae_pos", "max_static_error_rad", "max_delay_s", "mean_horizon"):
            cells.append(_td(fmt_num(_num(m.get(key))) if key in m else "—", "num"))
        cells.append(_td(f"{fmt_num(_num(lt.get('f2812_model_mean')))} / "
                         f"{fmt_num(_num(lt.get('f2812_model_max')))}" if lt else "—", "num"))
        if dut_any:
            d = _dut_loop_time(r)
            cells.append(_td(f"{d.mean():.4g} / {d.max():.4g}" if d is not None else "—", "num"))
        cells.append(_td(res.get("trip") or "—"))
        cells.append(_td(_file_link(r.path, base, short=True), "file", raw=True))
        cls = "" if r.complete else ' class="row-incomplete"'
        rows.append(f"<tr{cls}>{''.join(cells)}</tr>")
    head = ["case", "point", "controller"] + (["session / worker"] if origin else []) + [
            "complete", "periods", "itae_pos [rad·s²]",
            "max static error [rad]", "max delay [s]", "mean horizon P",
            "loop time (F2812 model) mean / max [µs]"]
    if dut_any:
        head.append("loop time (DUT) mean / max [µs]")
    head += ["trip", "file"]
    return _table(head, rows, "runs")


def _paper_table(exp: str, runs: list) -> str:
    paper, seen = [], set()
    for r in runs:
        p = _meta(r, "paper")
        if isinstance(p, list):
            for row in p:
                if isinstance(row, dict) and row.get("metric") not in seen:
                    seen.add(row.get("metric"))
                    paper.append(row)
    if not paper:
        return '<p class="muted">No paper values in the logs.</p>'
    meas = [m for r in runs for m in r.measurements if isinstance(m, dict)]
    rows = []
    for row in paper:
        name = str(row.get("metric", "?"))
        cells = [_td(name), _td(row.get("unit") or "")]
        resolved = {role: resolve_paper_value(name, role, runs, meas)
                    for role in ("proposed", "conventional")}
        if resolved["proposed"] == resolved["conventional"] and resolved["proposed"][0] \
                is not None:                 # one pinned run: show it where the paper has it
            blank = "conventional" if row.get("conventional") is None else (
                "proposed" if row.get("proposed") is None else None)
            if blank and (row.get("proposed") is not None or row.get("conventional") is not None):
                resolved[blank] = (None, "")
        for role in ("proposed", "conventional"):
            pv = _num(row.get(role))
            ours, src = resolved[role]
            cells.append(_td(fmt_num(pv) if pv is not None else "—", "num"))
            if isinstance(ours, str):
                cells.append(_td(f"{esc(ours)} <span class='muted'>({esc(src)})</span>",
                                 raw=True))
            elif ours is None:
                cells.append(_td("—", "num"))
            else:
                dev = ""
                if pv and math.isfinite(ours):
                    dev = f" ({(ours - pv) / abs(pv) * 100:+.1f} %)"
                cells.append(_td(f"{esc(fmt_num(ours))}<span class='muted'>{esc(dev)}<br>"
                                 f"{esc(src)}</span>", "num", raw=True))
        cells.append(_td(row.get("note") or ""))
        rows.append(f"<tr>{''.join(cells)}</tr>")
    return _table(["metric", "unit", "paper: proposed", "ours: proposed",
                   "paper: conventional", "ours: conventional", "note"], rows, "paper")


def _colors_for(runs: list) -> dict:
    """Run label → colour: the controller's colour, others from the palette."""
    out, used = {}, set()
    spare = [c for c in svg.PALETTE if c not in CONTROLLER_COLORS.values()]
    for r in runs:
        c = CONTROLLER_COLORS.get(_controller(r))
        if c is None or c in used:
            c = spare.pop(0) if spare else svg.PALETTE[len(out) % len(svg.PALETTE)]
        used.add(c)
        out[id(r)] = c
    return out


def _labels_for(runs: list) -> dict:
    out, seen = {}, {}
    dup = duplicate_keys(runs)
    for r in runs:
        lab = _run_label(r)
        if run_key(r) in dup:
            lab = f"{lab} [{_origin(r)}]"
        seen[lab] = seen.get(lab, 0) + 1
        if seen[lab] > 1:
            lab = f"{lab} #{seen[lab]}"
        if not r.complete:
            lab += " (INCOMPLETE)"
        out[id(r)] = lab
    return out


def _figure(caption: str, svg_text: str) -> str:
    return f"<figure><figcaption>{esc(caption)}</figcaption>{svg_text}</figure>"


def _time_plots(runs: list, case: str, max_points: int = 1500, compact: bool = False) -> str:
    """θ*/θ/error, ω (+ load), i_q/i_d, horizon P, loop time and its histogram."""
    runs = [r for r in runs if r.data.get("time_s") is not None and len(r.data["time_s"])]
    if not runs:
        return '<p class="muted">No per-period data logged.</p>'
    col, lab = _colors_for(runs), _labels_for(runs)
    longest = max(runs, key=lambda r: len(r.data["time_s"]))
    figs = []

    def series(name, dash=None, width=1.2, step=False):
        out = []
        for r in runs:
            sd = _series_data(r, name)
            if sd is not None:
                out.append(svg.Series(lab[id(r)], sd[0], sd[1], col[id(r)], step=step,
                                      dash=dash, width=width))
        return out

    pos = []
    ref = _series_data(longest, "theta_ref_rad")
    if ref is not None:
        pos.append(svg.Series("θ* (reference)", ref[0], ref[1], "#000000", dash="5 3",
                              width=1.6))
    pos += series("theta_rad")
    err = []
    for r in runs:
        a, b = _series_data(r, "theta_ref_rad"), _series_data(r, "theta_rad")
        if a is not None and b is not None:
            err.append(svg.Series(lab[id(r)], a[0], a[1] - b[1], col[id(r)]))
    figs.append(_figure(f"{case}: position θ*, θ and error θ* − θ (electrical)", svg.line_plot(
        [svg.Panel(pos, "θ", "rad"), svg.Panel(err, "θ* − θ", "rad", height=150)],
        title=f"position {case}", max_points=max_points)))
    if compact:
        return f'<div class="plots">{"".join(figs)}</div>'
    speed = series("omega_rad_s")
    panels = [svg.Panel(speed, "ω", "rad/s")]
    load = _series_data(longest, "load_nm")
    if load is not None and np.nanmax(np.abs(load[1])) > 0:
        panels.append(svg.Panel([svg.Series("load T_L", load[0], load[1], "#555555",
                                            step=True)], "T_L", "N·m", height=90))
    figs.append(_figure(f"{case}: speed ω (electrical)"
                        + (" and load torque" if len(panels) > 1 else ""),
                        svg.line_plot(panels, title=f"speed {case}", max_points=max_points)))
    iq, idd = series("i_q_a", width=1.0), series("i_d_a", width=1.0)
    if iq or idd:
        figs.append(_figure(f"{case}: currents i_q (top) and i_d (bottom)", svg.line_plot(
            [svg.Panel(iq, "i_q", "A"), svg.Panel(idd, "i_d", "A", height=150)],
            title=f"currents {case}", max_points=max_points)))
    hor = series("horizon", step=True, width=1.6)
    if hor:
        figs.append(_figure(f"{case}: prediction horizon P", svg.step_plot(
            hor, ylabel="P", yunit="", title=f"horizon {case}", max_points=max_points)))
    lt = series("f2812_model_us", step=True, width=1.4)
    dut = []
    for r in runs:
        sd = _series_data(r, "loop_time_dut_us")
        if sd is not None:
            dut.append(svg.Series(lab[id(r)] + " DUT", sd[0], sd[1], col[id(r)], dash="2 2",
                                  width=0.9))
    if lt or dut:
        for s in lt:
            s.name += " F2812 model"
        figs.append(_figure(f"{case}: loop time per period (Ts = 100 µs)", svg.line_plot(
            svg.Panel(lt + dut, "loop time", "µs"), title=f"loop time {case}",
            max_points=max_points)))
        hist = [(s.name, s.y) for s in lt + dut]
        figs.append(_figure(f"{case}: loop-time histogram", svg.histogram(
            hist, title=f"loop time histogram {case}", xlabel="loop time", xunit="µs",
            colors={s.name: s.color for s in lt + dut}, bins=50)))
    resp = series("response_us", width=0.9)
    if resp:
        figs.append(_figure(f"{case}: link response time", svg.line_plot(
            svg.Panel(resp, "response", "µs"), title=f"link response {case}",
            max_points=max_points)))
    return f'<div class="plot-grid">{"".join(figs)}</div>'


def sweep_groups(runs: list) -> list[tuple[str, list, list]]:
    """The x axes of one case's sweep figures: ``(axis name, points, x values)`` — one
    numeric axis per parameter name, else one categorical axis of point labels."""
    groups = []
    params = {}
    for r in runs:
        params.setdefault(_point(r), _point_params(r))
    single = all(len(p) == 1 and isinstance(next(iter(p.values())), (int, float))
                 for p in params.values()) and params
    if single:
        keys = list(dict.fromkeys(next(iter(p)) for p in params.values()))
        for k in keys:
            pts = sorted((p for p, pp in params.items() if k in pp),
                         key=lambda p: params[p][k])
            groups.append((k, pts, [float(params[p][k]) for p in pts]))
    else:
        pts = list(params)
        keys = [tuple(params[p]) for p in pts]
        if keys and all(k == keys[0] and k for k in keys):   # a grid: short labels
            labels = [", ".join(fmt_num(v) if isinstance(v, float) else str(v)
                                for v in params[p].values()) for p in pts]
            groups.append((", ".join(keys[0]), pts, labels))
        else:
            groups.append(("sweep point", pts, pts))
    return groups


def sweep_metrics(exp: str, runs: list) -> list[str]:
    return [m for m in SWEEP_METRICS.get(exp, ("itae_pos",))
            if any(_metric_value(r, m) is not None for r in runs)]


def sweep_values(runs: list, controller: str, pts: list, metric: str) -> list[float]:
    """One y per point: the metric of ``controller``'s run there (mean if several)."""
    ys = []
    for p in pts:
        vals = [v for r in runs if _controller(r) == controller and _point(r) == p
                and (v := _metric_value(r, metric)) is not None]
        ys.append(float(np.mean(vals)) if vals else float("nan"))
    return ys


ORIGIN_DASHES = (None, "6 3", "2 2", "8 3 2 3", "4 4")


def _sweep_plots(exp: str, runs: list) -> str:
    metrics = sweep_metrics(exp, runs)
    if not metrics:
        return '<p class="muted">No metrics to plot (runs incomplete?).</p>'
    figs = []
    cases = list(dict.fromkeys(_case(r) for r in runs))
    for case in cases:
        cr = [r for r in runs if _case(r) == case]
        ctrls = sorted({_controller(r) for r in cr}, key=lambda c: (_ctrl_rank(c), c))
        # the same run key logged by several sessions / workers: one curve per origin
        origins = sorted({_origin(r) for r in cr}) if duplicate_keys(cr) else [None]
        for key, pts, xs in sweep_groups(cr):
            numeric = not isinstance(xs[0], str)
            logx = bool(numeric and min(xs) > 0 and max(xs) / min(xs) > 20)
            for metric in metrics:
                ser = []
                for c in ctrls:
                    for i, o in enumerate(origins):
                        sel = cr if o is None else [r for r in cr if _origin(r) == o]
                        ys = sweep_values(sel, c, pts, metric)
                        if any(math.isfinite(y) for y in ys):
                            ser.append(svg.Series(c if o is None else f"{c} [{o}]", xs, ys,
                                                  CONTROLLER_COLORS.get(c),
                                                  dash=ORIGIN_DASHES[i % len(ORIGIN_DASHES)]))
                if not ser:
                    continue
                cap = f"{exp} {case}: {metric} vs {key}"
                figs.append(_figure(cap, svg.sweep_plot(
                    xs, ser, title=cap, xlabel=key, ylabel=metric,
                    yunit=METRIC_UNITS.get(metric, ""), logx=logx)))
    return f'<div class="plot-grid">{"".join(figs)}</div>'


def _events_and_links(runs: list) -> str:
    out = []
    origin = _show_origin(runs)
    for r in runs:
        lab = f"{_run_label(r)} {_case(r)}".strip()
        if origin:
            lab += f" [{_origin(r)}]"
        ev = [e for e in r.events if isinstance(e, dict)]
        stats = r.result.get("link_stats") if isinstance(r.result, dict) else None
        stats = stats or r.link_stats or None
        digest = r.result.get("switching_digest") if isinstance(r.result, dict) else None
        wall = r.result.get("host_wall_s") if isinstance(r.result, dict) else None
        opened = " open" if (not r.complete and ev) else ""
        head = (f"{lab}: {len(ev)} event(s)"
                + (f", showing the first {MAX_EVENTS}" if len(ev) > MAX_EVENTS else "")
                + ("; link statistics" if stats else "; no link (model target)"))
        body = []
        info = []
        if digest:
            info.append(("switching digest", esc(digest)))
        if wall is not None:
            info.append(("host wall time", esc(f"{fmt_num(_num(wall))} s")))
        if r.result.get("error") if isinstance(r.result, dict) else None:
            info.append(("error", f'<span class="error">{esc(r.result["error"])}</span>'))
        if not r.complete:
            info.append(("status", f'<span class="incomplete">INCOMPLETE</span> '
                                   f'{esc(r.incomplete_reason or "")}'))
        if info:
            body.append(_kv(info))
        if ev:
            rows = [f"<tr>{_td(fmt_num(_num(e.get('time_s'))), 'num')}{_td(e.get('kind', ''))}"
                    f"{_td(e.get('detail', ''))}</tr>" for e in ev[:MAX_EVENTS]]
            body.append(_table(["time [s]", "kind", "detail"], rows, "events"))
        if isinstance(stats, dict) and stats:
            rows = [f"<tr>{_td(k)}{_td(_fmt_any(v), 'num')}</tr>" for k, v in stats.items()]
            body.append(f"<h4>link statistics</h4>{_table(['statistic', 'value'], rows)}")
        out.append(f"<details{opened}><summary>{esc(head)}</summary>{''.join(body)}</details>")
    return "".join(out)


def _params_details(runs: list) -> str:
    r = runs[0]
    parts = []
    for key in ("plant", "control"):
        v = _meta(r, key)
        if isinstance(v, dict) and v:
            parts.append(f"<h4>{esc(key)}</h4><pre>"
                         f"{esc(json.dumps(v, indent=1, sort_keys=True, default=str))}</pre>")
    if not parts:
        return ""
    return (f"<details><summary>plant / controller parameters (of {esc(_run_label(r))}, "
            f"{esc(Path(r.path).name)})</summary>{''.join(parts)}</details>")


def _experiment_section(exp: str, runs: list, base: Path) -> str:
    runs = sort_runs(runs)
    first = runs[0]
    title = _meta(first, "title", "")
    figure = _meta(first, "figure", "")
    sensings = _distinct(runs, "sensing")
    badges = " ".join(_sensing_badge(str(s)) for s in sensings) if sensings else ""
    n_inc = sum(1 for r in runs if not r.complete)
    inc = (f' <span class="incomplete">{n_inc} INCOMPLETE</span>' if n_inc else "")
    head = (f'<section id="{esc(exp)}"><h2>{esc(exp)} — {esc(title)} '
            f'<span class="muted">({esc(figure)})</span>{inc}</h2>'
            f'<div>{badges}</div>')
    items = [("target", _distinct_html(runs, "target")), ("timing", _distinct_html(runs, "timing")),
             ("link", _distinct_html(runs, "link")),
             ("DUT firmware", _distinct_html(runs, "dut", none="none (model)")),
             ("controllers", esc(", ".join(sorted({_controller(r) for r in runs},
                                                   key=lambda c: (_ctrl_rank(c), c))))),
             ("runs", esc(f"{len(runs)} ({n_inc} incomplete)"))]
    tests = [t for t in _distinct(runs, "test") if t]
    if tests:
        items.append(("test(s)", "<br>".join(esc(t) for t in tests[:6])
                      + (esc(f" … and {len(tests) - 6} more") if len(tests) > 6 else "")))
    parts = [head, _kv(items), _params_details(runs)]
    meas = [(m, r) for r in runs for m in r.measurements if isinstance(m, dict)]
    if meas:
        parts.append("<h3>Measurements</h3>")
        origin = _show_origin(runs)
        parts.append(_table(["metric", "controller"]
                            + (["session / worker"] if origin else [])
                            + ["measured", "limit", "paper", "outcome", "why / note"],
                            _measurement_rows(meas, base, with_exp=False, origin=origin)))
    parts.append("<h3>Runs</h3>")
    parts.append(_runs_table(runs, base))
    parts.append("<h3>Paper values beside ours</h3>")
    parts.append(_paper_table(exp, runs))
    time_series = exp in TIME_SERIES_EXPERIMENTS or all(_point(r) == "nominal" for r in runs)
    parts.append("<h3>Plots</h3>")
    if time_series:
        for case in dict.fromkeys(_case(r) for r in runs):
            cr = [r for r in runs if _case(r) == case]
            if len(dict.fromkeys(_case(r) for r in runs)) > 1 or case:
                parts.append(f"<h4>case {esc(case or '—')}</h4>")
            parts.append(_time_plots(cr, case))
    else:
        parts.append(_sweep_plots(exp, runs))
        rep_point = _point(runs[0])
        rep = [r for r in runs if _point(r) == rep_point and _case(r) == _case(runs[0])]
        parts.append(f"<h4>representative run: point {esc(rep_point)}, case "
                     f"{esc(_case(runs[0]))}</h4>")
        parts.append(_time_plots(rep, _case(runs[0]), max_points=800, compact=True))
    parts.append("<h3>Events and link statistics</h3>")
    parts.append(_events_and_links(runs))
    parts.append("</section>")
    return "".join(parts)


# ------------------------------------------------------------------ page

def render_report(runs: list, bad: list, files: list, title: str = DEFAULT_TITLE,
                  base: str | Path = ".") -> str:
    """The page as a string; ``base`` is the folder the links to MCAP files start from."""
    base = Path(base)
    svg.reset_ids()
    runs = sort_runs(runs)                  # the page never depends on the order of files
    bad = sorted(bad, key=lambda b: (os.path.abspath(b.path), b.reason))
    files = sorted(files, key=lambda f: os.path.abspath(f))
    by_exp: dict[str, list] = {}
    for r in runs:
        by_exp.setdefault(_exp_id(r), []).append(r)
    order = sorted(by_exp, key=_exp_rank)
    nav = ['<a href="#summary">Summary</a>'] + [f'<a href="#{esc(e)}">{esc(e)}</a>'
                                                 for e in order]
    if bad:
        nav.append('<a href="#unreadable">Unreadable logs</a>')
    body = [_header(title, runs, bad, files, base), f"<nav>{' '.join(nav)}</nav>",
            _summary(runs, bad, base)]
    for e in order:
        try:
            body.append(_experiment_section(e, by_exp[e], base))
        except Exception as err:  # noqa: BLE001 — one odd log must not lose the page
            body.append(f'<section id="{esc(e)}"><h2>{esc(e)}</h2><p class="error">this '
                        f'section could not be drawn: {esc(type(err).__name__)}: '
                        f'{esc(err)}</p></section>')
    body.append(_unreadable(bad, base))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{esc(title)}</title><style>{CSS}</style></head>"
            f"<body><main>{''.join(body)}</main></body></html>\n")


def build_report(paths, out, title: str = DEFAULT_TITLE) -> Path:
    """Read the MCAP files under ``paths`` and write the report to ``out``; returns its path."""
    out = Path(out)
    files = collect_mcap(paths)
    runs, bad = load_runs(files)
    out.parent.mkdir(parents=True, exist_ok=True)
    page = render_report(runs, bad, files, title, base=out.parent)
    out.write_text(page, encoding="utf-8")
    return out


__all__ = ["build_report", "collect_mcap", "load_runs", "render_report", "fmt_num",
           "resolve_paper_value", "run_key", "sort_runs", "Unreadable"]
