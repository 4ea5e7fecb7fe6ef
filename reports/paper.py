"""The paper's values beside ours: which of our numbers answers each paper row.

The rows themselves come from the logs (``meta["paper"]``: metric, proposed,
conventional, unit, note); which controllers stand for "proposed" and "conventional"
comes from the logs' ``controller_spec`` roles (:mod:`reports.hints`). A run whose log
gives no role answers neither column, rather than being guessed into one.

A row's metric is a result metric (``itae_pos``), a qualified one (``itae_pos[+]``: the
runs of case or point ``+``), an aggregate (``…_mean``, ``_max``, ``_min``,
``_variation_pct`` over the runs), a loop time, ``stable`` or ``trend``; a measurement
of exactly that name, when one was taken, wins over all of them.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from reports import model
from reports.hints import CONVENTIONAL, PROPOSED, ROLES, Hints

_QUAL = re.compile(r"^(?P<base>[^\[]+)\[(?P<qual>.*)\]$")


def split_metric(name: str) -> tuple[str, str | None]:
    """``itae_pos[+]`` → (``itae_pos``, ``+``); an unqualified name → (name, None)."""
    m = _QUAL.match(name)
    return (m["base"], m["qual"]) if m else (name, None)


def _pick_role(runs: list, role: str, hints: Hints) -> list:
    """Runs of the first controller (in rank order) that the logs give ``role``."""
    for ctrl in hints.with_role(role):
        sel = [r for r in runs if model.controller(r) == ctrl]
        if sel:
            return sel
    return []


def _trend(runs: list, hints: Hints) -> str | None:
    """Whether each of the experiment's sweep metrics falls along a numeric sweep."""
    xs = model.numeric_sweep_x(runs)
    if not xs or len(xs) < 2:
        return None
    words = []
    for metric in hints.sweep_metrics(model.exp_id(runs[0]), runs):
        pts = sorted((xs[model.point(r)], model.metric_value(r, metric)) for r in runs
                     if model.metric_value(r, metric) is not None)
        if len(pts) < 2:
            continue
        ys = [y for _, y in pts]
        falls = all(b <= a for a, b in zip(ys, ys[1:]))
        words.append(f"{metric} {'falls' if falls else 'does not fall monotonically'}")
    return "; ".join(words) or None


def _aggregate(sel: list, base: str, who: str):
    """``<metric>_mean|_max|_min|_variation_pct`` over the selected runs."""
    for suffix in ("_variation_pct", "_mean", "_max", "_min"):
        if base.endswith(suffix):
            inner = base[: -len(suffix)]
            vals = [v for r in sel if (v := model.metric_value(r, inner)) is not None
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


def resolve_paper_value(name: str, role: str, runs: list, measurements: list,
                        hints: Hints):
    """Our value for one paper row: (number or text or None, where it came from)."""
    base, qual = split_metric(name)
    wanted = set(hints.with_role(role))
    for m in measurements:                       # a measurement of that name wins
        if m.get("name") == name and (m.get("controller") in wanted
                                      or (qual and m.get("controller") in ("", None))):
            return model.as_number(m.get("value")), f"measurement ({m.get('controller') or '—'})"
    sel = runs
    if qual is not None:
        sel = [r for r in runs if qual in (model.case(r), model.point(r))]
        if not sel:
            return None, ""
    sel = _pick_role(sel, role, hints)
    if not sel:
        return None, ""
    who = model.controller(sel[0])
    if base == "stable":
        ok = sum(1 for r in sel if r.complete and not model.result(r).get("trip"))
        return f"{ok}/{len(sel)} runs complete without trip", who
    if base == "trend":
        return _trend(sel, hints), who
    if base in ("loop_time_f2812_max_us", "loop_time_f2812_mean_us"):
        kind = "max" if "_max_" in base else "mean"
        vals = [model.loop_time(r, kind) for r in sel]
        nums = [v for v, _ in vals if v is not None]
        if not nums:
            return None, ""
        v = max(nums) if kind == "max" else float(np.mean(nums))
        return v, f"{who}, {vals[0][1]}"
    direct = [v for r in sel if (v := model.metric_value(r, base)) is not None]
    if direct:
        note = who if len(direct) == 1 else f"{who}, mean of {len(direct)} runs"
        return float(np.mean(direct)), note
    return _aggregate(sel, base, who)


@dataclass(frozen=True)
class PaperCell:
    """One role's pair of columns: the paper's number and ours (with its source)."""

    paper: float | None
    ours: float | str | None
    source: str

    @property
    def deviation_pct(self) -> float | None:
        """Ours against the paper's, in % (None where either is missing or zero)."""
        if (self.paper and isinstance(self.ours, float) and math.isfinite(self.ours)):
            return (self.ours - self.paper) / abs(self.paper) * 100
        return None


@dataclass(frozen=True)
class PaperRow:
    metric: str
    unit: str
    proposed: PaperCell
    conventional: PaperCell
    note: str


def paper_rows_of(runs: list) -> list[dict]:
    """The paper rows the logs carry (first of each metric), in log order."""
    rows, seen = [], set()
    for r in runs:
        p = model.meta(r, "paper")
        if isinstance(p, list):
            for row in p:
                if isinstance(row, dict) and row.get("metric") not in seen:
                    seen.add(row.get("metric"))
                    rows.append(row)
    return rows


def paper_table(runs: list, hints: Hints) -> list[PaperRow]:
    """Every paper row of the runs with our value for each role."""
    meas = [m for r in runs for m in model.measurements(r)]
    out = []
    for row in paper_rows_of(runs):
        name = str(row.get("metric", "?"))
        resolved = {role: resolve_paper_value(name, role, runs, meas, hints)
                    for role in ROLES}
        if resolved[PROPOSED] == resolved[CONVENTIONAL] and resolved[PROPOSED][0] \
                is not None:                 # one pinned run: show it where the paper has it
            blank = CONVENTIONAL if row.get(CONVENTIONAL) is None else (
                PROPOSED if row.get(PROPOSED) is None else None)
            if blank and (row.get(PROPOSED) is not None
                          or row.get(CONVENTIONAL) is not None):
                resolved[blank] = (None, "")
        cells = {role: PaperCell(model.as_number(row.get(role)), *resolved[role])
                 for role in ROLES}
        out.append(PaperRow(name, str(row.get("unit") or ""), cells[PROPOSED],
                            cells[CONVENTIONAL], str(row.get("note") or "")))
    return out


__all__ = ["resolve_paper_value", "paper_table", "paper_rows_of", "split_metric",
           "PaperRow", "PaperCell"]
