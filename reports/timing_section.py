"""The real-time timing table of an experiment section: how well the bench held fs.

A real-time run is only as good as its timing: every late period held the previous
switching state. So a report of real-time runs shows, per run, what the bench measured
of itself and of the link — late periods against the bench's limit, the longest streak
of them, the bench loop's own lateness past its deadlines, the DUT's response time and
loop time — next to the metrics those periods produced. Lockstep runs have no clock to
keep: the table is left out for them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reports import model
from reports.formatting import fmt_num


@dataclass
class TimingRow:
    run: str
    periods: int
    late: int
    late_pct: float | None
    limit_pct: float | None
    over_limit: bool
    longest_late: int
    lateness: tuple          # bench lateness p50, p99, max [µs]
    response: tuple          # response time of on-time periods p50, p99, max [µs]
    dut_loop: tuple          # DUT loop time p50, max [µs]


HEADERS = ("run", "periods", "late", "late %", "limit %", "longest late streak",
           "bench lateness p50 / p99 / max [µs]", "response p50 / p99 / max [µs]",
           "DUT loop time p50 / max [µs]")


def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a[np.isfinite(a)]


def _stats(a, qs) -> tuple:
    a = _finite(a)
    if not a.size:
        return tuple(None for _ in qs)
    return tuple(float(a.max()) if q == "max" else float(np.percentile(a, q)) for q in qs)


def longest_streak(flags) -> int:
    """The most consecutive True values."""
    f = np.asarray(flags, dtype=np.int8)
    if not f.any():
        return 0
    edges = np.diff(np.concatenate(([0], f, [0])))
    return int(np.max(np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]))


def timing_rows(runs: list) -> list[TimingRow]:
    """One row per real-time run of the section (none for lockstep or model runs)."""
    rows = []
    for r in runs:
        if model.meta(r, "timing") != "realtime":
            continue
        late = np.asarray(r.data.get("late", np.zeros(0)), dtype=bool)
        n = int(late.size)
        res = model.result(r)
        limit = model.as_number(res.get("late_fraction_max"))
        frac = float(late.mean()) if n else None
        resp = r.data.get("response_us")
        on_time = np.asarray(resp, dtype=float)[~late] if resp is not None and n else []
        rows.append(TimingRow(
            run=f"{model.run_label(r)} {model.case(r)}".strip(), periods=n,
            late=int(late.sum()), late_pct=None if frac is None else 100 * frac,
            limit_pct=None if limit is None else 100 * limit,
            over_limit=frac is not None and limit is not None and frac > limit,
            longest_late=longest_streak(late),
            lateness=_stats(r.data.get("bench_lateness_us", []), (50, 99, "max")),
            response=_stats(on_time, (50, 99, "max")),
            dut_loop=_stats(r.data.get("loop_time_dut_us", []), (50, "max"))))
    return rows


def triple(values: tuple) -> str:
    """``"a / b / c"`` with the report's number format (— where missing)."""
    return " / ".join(fmt_num(v) for v in values)
