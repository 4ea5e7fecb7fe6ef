"""Matching two sets of run logs, A and B: which runs are the same run, and what changed.

Runs are matched by their run key (experiment, case, point, controller); when one side
holds several logs of the same key (two sessions, a rerun) the latest (``started_utc``,
then the path) is compared and the others are kept for listing, never silently dropped.
Measurements are paired by run key, name, controller and their order in the log.
This module decides; :mod:`reports.compare` shows.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from reports import model
from reports.hints import Hints
from reports.loading import collect_mcap, load_runs
from reports.verdict import FAIL, PASS, is_expected_fail, outcome

#: relative change below which two values count as the same (|B − A| ≤ SAME_REL·max(|A|,|B|))
SAME_REL = 1e-3
LOWER, NEUTRAL, HIGHER = -1, 0, 1
#: (metric, shown as, which way is better); "dut:*" are taken from the DUT loop times,
#: whose unit is the channel's (µs); the others' units come from the logs
COMPARE_METRICS = (
    ("itae_pos", "itae_pos", LOWER),
    ("itae_speed", "itae_speed", LOWER),
    ("max_static_error_rad", "max static error", LOWER),
    ("max_delay_s", "max delay", LOWER),
    ("mean_horizon", "mean horizon P", NEUTRAL),
    ("loop_time_f2812_mean_us", "loop time (F2812 model) mean", LOWER),
    ("loop_time_f2812_max_us", "loop time (F2812 model) max", LOWER),
    ("dut:mean", "loop time (DUT) mean", LOWER),
    ("dut:max", "loop time (DUT) max", LOWER),
    ("servo_stiffness", "servo stiffness", HIGHER),
)
#: units of the metrics that are loop times: the unit their log field names (``_us``)
LOOP_TIME_UNIT = "µs"


def metric_unit(metric: str, hints: Hints) -> str:
    if metric.startswith(("dut:", "loop_time_")):
        return LOOP_TIME_UNIT
    return hints.unit(metric)


def finite(v) -> bool:
    return v is not None and math.isfinite(v)


def delta(a: float | None, b: float | None) -> tuple[float | None, float | None]:
    """(B − A, (B − A)/|A| in %); None where a side has no finite value (or A = 0 for %)."""
    if not (finite(a) and finite(b)):
        return None, None
    d = b - a
    return d, (d / abs(a) * 100.0 if a != 0 else None)


def classify(a: float | None, b: float | None, direction: int) -> str:
    """``better`` / ``worse`` / ``same`` / ``neutral`` (no preferred direction) / ``na``."""
    if not (finite(a) and finite(b)):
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
        d = model.dut_loop_time(rec)
        if d is None:
            return None
        return float(d.mean()) if metric == "dut:mean" else float(d.max())
    return model.metric_value(rec, metric)


# ------------------------------------------------------------------ sides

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
    return (model.started(rec), os.path.abspath(rec.path))


def load_side(paths, name: str, label: str | None = None) -> Side:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    side = Side(name=name, label=label or name, paths=[str(p) for p in paths])
    side.files = sorted(collect_mcap(paths), key=lambda f: os.path.abspath(f))
    side.runs, bad = load_runs(side.files)
    side.bad = sorted(bad, key=lambda b: (os.path.abspath(b.path), b.reason))
    by_key: dict = {}
    for r in side.runs:
        by_key.setdefault(model.run_key(r), []).append(r)
    for k, rs in by_key.items():
        rs = sorted(rs, key=_latest_first, reverse=True)
        side.chosen[k] = rs[0]
        if len(rs) > 1:
            side.others[k] = rs[1:]
    return side


def key_sort(hints: Hints):
    """Sort key of run keys: experiment, case, controller, point (as the report)."""
    def key(k: tuple) -> tuple:
        exp, case, point, ctrl = k
        return (hints.experiment_key(exp), case, hints.controller_key(ctrl),
                model.natural_key(point))
    return key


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
        return outcome(self.a) if self.a is not None else "—"

    @property
    def outcome_b(self) -> str:
        return outcome(self.b) if self.b is not None else "—"

    @property
    def change(self) -> str:
        """``regression`` (PASS → FAIL), ``new failure`` (INFO/absent → FAIL), ``fixed``
        (FAIL → PASS), ``only A`` / ``only B``, ``changed``, ``same``."""
        a, b = self.outcome_a, self.outcome_b
        if self.a is None:
            return "new failure" if b == FAIL else "only B"
        if self.b is None:
            return "only A"
        if a == PASS and b == FAIL:
            return "regression"
        if b == FAIL and a != FAIL:
            return "new failure"
        if a == FAIL and b == PASS:
            return "fixed"
        return "same" if a == b else "changed"

    @property
    def regressed(self) -> bool:
        return self.change in ("regression", "new failure")

    @property
    def expected(self) -> bool:
        return any(m is not None and is_expected_fail(m) for m in (self.a, self.b))

    @property
    def values(self) -> tuple[float | None, float | None]:
        return (model.as_number((self.a or {}).get("value")),
                model.as_number((self.b or {}).get("value")))


def _measurements_of(side: Side) -> dict:
    out = {}
    for k, r in side.chosen.items():
        seen: dict = {}
        for m in model.measurements(r):
            base = (k, str(m.get("name", "?")), str(m.get("controller") or ""))
            seen[base] = seen.get(base, 0) + 1
            out[base + (seen[base],)] = m
    return out


def pair_measurements(a: Side, b: Side, hints: Hints) -> list[MeasurementPair]:
    ma, mb = _measurements_of(a), _measurements_of(b)
    ks = key_sort(hints)
    keys = sorted(set(ma) | set(mb), key=lambda t: (ks(t[0]), t[1], t[2], t[3]))
    return [MeasurementPair(t[0], t[1], t[2], ma.get(t), mb.get(t)) for t in keys]


__all__ = ["Side", "load_side", "MeasurementPair", "pair_measurements", "delta",
           "classify", "metric_of", "metric_unit", "finite", "key_sort", "COMPARE_METRICS",
           "SAME_REL", "LOWER", "NEUTRAL", "HIGHER"]
