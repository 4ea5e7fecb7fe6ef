"""The plots of failed signal checks, from the measurements' attachments.

A measurement may carry an ``attachment``: plain JSON plot data the bench logged with
it (``hil.run.signals`` writes them; this module reads only the log). Two kinds:

* ``{"kind": "band", "time_s", "signal", "low", "high"[, "reference"], "label", "unit",
  "params"}`` — a signal and the tolerance band it was judged against;
* ``{"kind": "step", "time_s", "signal", "low", "high" (the settling band), "initial",
  "final", "t_step_s", "settling_time_s", "overshoot_pct", …}`` — a step response.

A measurement whose logged outcome is FAIL (an expected failure too: the reader of a
known deviation wants to see it) and that has an attachment gets its figure; a PASS,
INFO or INCONCLUSIVE one does not. An attachment the page cannot draw (malformed,
from another bench version) gives a line saying why instead: one odd log must not lose
the page. The markup is the template ``attachments.html.j2``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from reports import model, svg
from reports.figures import Figure, figure
from reports.verdict import FAIL, is_expected_fail, outcome

KINDS = ("band", "step")
SIGNAL_COLOUR = "#1f77b4"
OUT_COLOUR = "#d62728"
BAND_COLOUR = "#2ca02c"
MAX_POINTS = 600


@dataclass(frozen=True)
class CheckPlot:
    """One failed check as the page shows it: its figure, or why there is none."""

    anchor: str                 # the figure's id (the summary links to it)
    experiment: str
    name: str
    controller: str
    caption: str
    expected: bool              # an expected failure (known deviation)
    figure: Figure | None
    problem: str = ""


class BadAttachment(ValueError):
    """An attachment this page cannot draw (the reason is shown instead)."""


def _array(att: dict, key: str, n: int | None = None) -> np.ndarray:
    v = att.get(key)
    if not isinstance(v, list) or not v:
        raise BadAttachment(f"attachment has no list {key!r}")
    try:
        a = np.array([np.nan if x is None else float(x) for x in v], dtype=float)
    except (TypeError, ValueError):
        raise BadAttachment(f"attachment {key!r} holds something other than numbers") \
            from None
    if n is not None and a.size != n:
        raise BadAttachment(f"attachment {key!r} has {a.size} values, time_s {n}")
    return a


def _number(att: dict, key: str) -> float | None:
    v = att.get(key)
    return model.as_number(v)


def _fmt(v) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) \
        else f"{v:.4g}"


def _title(m: dict) -> str:
    return f"{m.get('experiment', '?')} {m.get('name', '?')} [{m.get('controller') or '—'}]"


def band_figure(att: dict, title: str, caption: str) -> Figure:
    """The signal over its band; its samples outside the band redrawn in red."""
    t = _array(att, "time_s")
    y, lo, hi = (_array(att, k, t.size) for k in ("signal", "low", "high"))
    label = str(att.get("label") or "signal")
    unit = str(att.get("unit") or "")
    outside = (y < lo) | (y > hi)
    ref = _array(att, "reference", t.size) if isinstance(att.get("reference"), list) \
        else None

    def panel(sig, low, high, ylabel, height=svg.PANEL_HEIGHT):
        series = [svg.Series(label, t, sig, SIGNAL_COLOUR, width=1.4),
                  svg.Series(f"{label} out of band", t, np.where(outside, sig, np.nan),
                             OUT_COLOUR, width=2.4)]
        return svg.Panel(series, ylabel, unit, height=height,
                         bands=[svg.Band("tolerance band", t, low, high, BAND_COLOUR)])

    panels = [panel(y, lo, hi, label)]
    if ref is not None:
        panels[0].series.insert(0, svg.Series("reference", t, ref, "#000000", dash="5 3",
                                              width=1.0))
        # a ramp or a sine hides a small deviation: the same band around the reference
        panels.append(panel(y - ref, lo - ref, hi - ref, f"{label} − reference", 150))
    return figure(caption, svg.line_plot(panels, title=title, max_points=MAX_POINTS))


def step_figure(att: dict, title: str, caption: str) -> Figure:
    """The response, its settling band around the final value, the initial and final
    values and the settling instant."""
    t = _array(att, "time_s")
    y, lo, hi = (_array(att, k, t.size) for k in ("signal", "low", "high"))
    label = str(att.get("label") or "response")
    unit = str(att.get("unit") or "")
    series = []
    for key, name, dash in (("final", "final value", "5 3"), ("initial", "initial value",
                                                              "2 2")):
        v = _number(att, key)
        if v is not None:
            series.append(svg.Series(name, [t[0], t[-1]], [v, v], "#000000", dash=dash,
                                     width=1.0))
    series.append(svg.Series(label, t, y, SIGNAL_COLOUR, width=1.4))
    t_step, settle = _number(att, "t_step_s"), _number(att, "settling_time_s")
    if t_step is not None and settle is not None and math.isfinite(settle):
        ys = np.concatenate([y[np.isfinite(y)], lo[np.isfinite(lo)], hi[np.isfinite(hi)]])
        if ys.size:
            series.append(svg.Series("settled", [t_step + settle] * 2,
                                     [float(ys.min()), float(ys.max())], "#7f7f7f",
                                     dash="3 3", width=1.0))
    panel = svg.Panel(series, label, unit,
                      bands=[svg.Band("settling band", t, lo, hi, BAND_COLOUR)])
    return figure(caption, svg.line_plot(panel, title=title, max_points=MAX_POINTS))


def _caption(m: dict, att: dict, rec) -> str:
    value = model.as_number(m.get("value"))
    if value is None or not math.isfinite(value):
        # NaN: the signal never got there (a step response that never settles)
        measured = "never settled" if att.get("kind") == "step" else "no value (never met)"
    else:
        measured = f"{_fmt(value)} {m.get('unit') or ''}".strip()
    lim = str(m.get("limit_text") or "")
    where = " ".join(x for x in (model.case(rec), model.point(rec)
                                 if model.point(rec) != model.NOMINAL else "") if x)
    params = att.get("params")
    ptxt = ", ".join(f"{k} = {_fmt(v) if isinstance(v, (int, float)) else v}"
                     for k, v in params.items() if v is not None) \
        if isinstance(params, dict) else ""
    kind = "step response" if att.get("kind") == "step" else "band check"
    return (f"{_title(m)}{f' ({where})' if where else ''}: {kind}, measured {measured}"
            + (f", limit {lim}" if lim else "") + (f"; {ptxt}" if ptxt else ""))


def _slug(*parts) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", "-".join(str(p) for p in parts)).strip("-")


def failed_checks(runs: list) -> list[CheckPlot]:
    """The plots of the failed measurements with an attachment of ``runs``, in run and
    logging order; anchors unique within the list (``check-EXP-…``)."""
    out, seen = [], {}
    for r in runs:
        for m in model.measurements(r):
            att = m.get("attachment")
            if outcome(m) != FAIL or not isinstance(att, dict):
                continue
            exp = str(m.get("experiment") or model.exp_id(r))
            base = "check-" + _slug(exp, m.get("name", ""), m.get("controller", ""),
                                    model.case(r), model.point(r), model.origin(r))
            seen[base] = seen.get(base, 0) + 1
            anchor = base if seen[base] == 1 else f"{base}-{seen[base]}"
            caption = _caption(m, att, r)
            fig, problem = None, ""
            try:
                if att.get("kind") == "band":
                    fig = band_figure(att, _title(m), caption)
                elif att.get("kind") == "step":
                    fig = step_figure(att, _title(m), caption)
                else:
                    problem = (f"attachment of kind {att.get('kind')!r}: this page draws "
                               f"{', '.join(KINDS)}")
            except BadAttachment as err:
                problem = f"attachment not drawn: {err}"
            out.append(CheckPlot(anchor, exp, str(m.get("name", "?")),
                                 str(m.get("controller") or "—"), caption,
                                 is_expected_fail(m), fig, problem))
    return out


__all__ = ["CheckPlot", "KINDS", "band_figure", "step_figure", "failed_checks"]
