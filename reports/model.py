"""The report's data model: what one run record says, read the same way everywhere.

A :class:`runrecord.RunRecord` is a log as written; a page needs its experiment,
controller, case, point, metrics, where it came from and its per-period arrays, with a
default wherever an older or a truncated log lacks something. These accessors are
the only code that looks inside ``rec.meta`` / ``rec.result`` / ``rec.data`` for that,
so the report page and the comparison page cannot read a run two ways. How runs are
*shown* (order, colours, plot kind) is :mod:`reports.hints`; this module knows nothing
of the paper.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from reports.formatting import fmt_num

NOMINAL = "nominal"


def meta(rec, key, default=None):
    """``rec.meta[key]``, ``default`` when absent or null (a log never has to be complete)."""
    v = rec.meta.get(key, default) if isinstance(rec.meta, dict) else default
    return default if v is None else v


def result(rec) -> dict:
    """The result record, ``{}`` for a run that never wrote one (killed)."""
    return rec.result if isinstance(rec.result, dict) else {}


def exp_id(rec) -> str:
    return str(meta(rec, "experiment", "?"))


def controller(rec) -> str:
    return str(meta(rec, "controller", "?"))


def point(rec) -> str:
    return str(meta(rec, "point", NOMINAL))


def case(rec) -> str:
    return str(meta(rec, "case", ""))


def session(rec) -> str:
    return str(meta(rec, "session", ""))


def worker(rec) -> str:
    return str(meta(rec, "worker", ""))


def started(rec) -> str:
    return str(meta(rec, "started_utc", ""))


def origin(rec) -> str:
    """``session / worker`` of a run (what tells two logs of one run key apart)."""
    parts = [p for p in (session(rec), worker(rec)) if p]
    return " / ".join(parts) or "—"


def _host(rec) -> str:
    for key in ("host", "hostname", "machine", "node"):
        v = meta(rec, key)
        if v:
            return str(v)
    return ""


def machine(rec) -> str:
    """The machine a run was made on, as far as its log says (host name, Python)."""
    pv = meta(rec, "package_versions")
    py = pv.get("python") if isinstance(pv, dict) else None
    parts = [p for p in (_host(rec), f"python {py}" if py else "") if p]
    return ", ".join(parts)


def run_label(rec) -> str:
    """How a plot legend names a run: the controller, and the point unless nominal."""
    ctrl, pt = controller(rec), point(rec)
    if pt == NOMINAL or not pt:
        return ctrl
    return pt if pt.startswith(ctrl) else f"{ctrl} · {pt}"


def measurements(rec) -> list[dict]:
    """The run's measurement dicts (a malformed entry is skipped, never fatal)."""
    return [m for m in rec.measurements if isinstance(m, dict)]


# ------------------------------------------------------------------ numbers

def as_number(v) -> float | None:
    """A logged value as a float, or None where it is not a number (bools are not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return None
    return float(v)


def metrics(rec) -> dict:
    m = result(rec).get("metrics")
    return m if isinstance(m, dict) else {}


def metric_value(rec, name: str) -> float | None:
    """One metric of the result record; dotted names reach into nested dicts
    (``bench_lateness_us.p99``)."""
    cur = metrics(rec)
    for part in name.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return None
        cur = cur[part]
    return as_number(cur)


def series(rec, name: str):
    """``(time_s, values)`` of one per-period array, None where it has no finite value."""
    d = rec.data.get(name)
    t = rec.data.get("time_s")
    if d is None or t is None or not np.isfinite(np.asarray(d, dtype=float)).any():
        return None
    return np.asarray(t, dtype=float), np.asarray(d, dtype=float)


def position_error(rec):
    """``(time_s, θ* − θ)``, None where either array is missing."""
    ref, pos = series(rec, "theta_ref_rad"), series(rec, "theta_rad")
    if ref is None or pos is None:
        return None
    return ref[0], ref[1] - pos[1]


def has_periods(rec) -> bool:
    t = rec.data.get("time_s")
    return t is not None and len(t) > 0


def dut_loop_time(rec):
    """The DUT's own loop-time measurements (finite ones), None on the model target."""
    d = rec.data.get("loop_time_dut_us")
    if d is None:
        return None
    d = np.asarray(d, dtype=float)
    d = d[np.isfinite(d)]
    return d if d.size else None


def loop_time(rec, kind: str) -> tuple[float | None, str]:
    """Mean or max loop time of one run: the DUT's measurement if logged, else the model."""
    dut = dut_loop_time(rec)
    if dut is not None:
        return (float(dut.mean()) if kind == "mean" else float(dut.max())), "DUT"
    return metric_value(rec, f"loop_time_f2812_{kind}_us"), "F2812 model"


# ------------------------------------------------------------------ keys and order

_NUM_PART = re.compile(r"(\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)")


def natural_key(text: str) -> tuple:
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


def draw(rec) -> int | None:
    """A campaign run's draw index (None for an ordinary run)."""
    c = meta(rec, "campaign", {})
    d = c.get("draw") if isinstance(c, dict) else None
    i = d.get("index") if isinstance(d, dict) else None
    return i if isinstance(i, int) and not isinstance(i, bool) else None


def judged_by_campaign(rec) -> bool:
    """A campaign run that ended on the plant's protection: a data point of its
    campaign's pass rate, which counts it as outside every limit (a run that ended on
    an error — the DUT died, the link broke — is not: the bench failed, not the draw)."""
    res = result(rec)
    return draw(rec) is not None and bool(res.get("trip")) and not res.get("error")


def run_key(rec) -> tuple[str, str, str, str]:
    """What identifies a run across sessions and machines: (experiment, case, point,
    controller); a campaign's run adds its draw to the point. Two logs with the same key
    are the same run made twice (two machines, two workers, a rerun): the report shows
    both, the comparison matches them."""
    d = draw(rec)
    return (exp_id(rec), case(rec), point(rec) + (f" draw {d}" if d is not None else ""),
            controller(rec))


def duplicate_keys(runs: list) -> set:
    """Run keys that occur more than once among ``runs``."""
    seen, dup = set(), set()
    for r in runs:
        k = run_key(r)
        (dup if k in seen else seen).add(k)
    return dup


def show_origin(runs: list) -> bool:
    """Label runs by session / worker: when one run key occurs more than once, or the
    runs come from more than one session (a merged report)."""
    return bool(duplicate_keys(runs)) or len({session(r) for r in runs}) > 1


def distinct(runs: list, key: str) -> list:
    """The distinct values of ``meta[key]`` among ``runs``, in run order."""
    vals, seen = [], set()
    for r in runs:
        v = meta(r, key)
        k = json.dumps(v, sort_keys=True, default=str)
        if k not in seen:
            seen.add(k)
            vals.append(v)
    return vals


def abspath(rec) -> str:
    return os.path.abspath(rec.path)


# ------------------------------------------------------------------ sweeps

def point_params(rec) -> dict:
    """The swept parameters of a run's point: its ``point_settings`` (less a pinned
    controller), else parsed from a ``name=value,…`` point label."""
    ps = meta(rec, "point_settings")
    if isinstance(ps, dict):
        ps = {k: v for k, v in ps.items() if k != "controller"}
        if ps:
            return ps
    pt = point(rec)
    out = {}
    if pt == NOMINAL:
        return out
    for part in pt.split(","):
        if "=" not in part:
            return {}
        k, v = part.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def sweep_groups(runs: list) -> list[tuple[str, list, list]]:
    """The x axes of one case's sweep figures: ``(axis name, points, x values)`` — one
    numeric axis per parameter name, else one categorical axis of point labels."""
    groups = []
    params = {}
    for r in runs:
        params.setdefault(point(r), point_params(r))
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


def numeric_sweep_x(runs: list) -> dict | None:
    """point → number when every point has one numeric parameter (the same for all)."""
    xs = {}
    for r in runs:
        params = point_params(r)
        if len(params) != 1:
            return None
        (k, v), = params.items()
        if not isinstance(v, (int, float)):
            return None
        xs[point(r)] = (k, float(v))
    if len({k for k, _ in xs.values()}) != 1:
        return None
    return {p: v for p, (_, v) in xs.items()}


def sweep_values(runs: list, ctrl: str, pts: list, metric: str) -> list[float]:
    """One y per point: the metric of ``ctrl``'s run there (mean if several)."""
    ys = []
    for p in pts:
        vals = [v for r in runs if controller(r) == ctrl and point(r) == p
                and (v := metric_value(r, metric)) is not None]
        ys.append(float(np.mean(vals)) if vals else float("nan"))
    return ys
