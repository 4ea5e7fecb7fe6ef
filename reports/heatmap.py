"""The gain heat map of a sensing map (E9), from the run logs only.

An experiment's logs ask for it in ``meta.report.heatmap``: ``metric`` (lower is better),
``baseline`` (the controller the gain is over), ``rows`` and ``cols`` (names of the
``name=value`` parts of the point labels that make a row / a column), ``paper_gain_pct``
and ``paper_note`` (the paper's gain, marked on the colour scale and in cells that reach
it) and ``claim`` (what "holds" means: gain > 0). One map per other controller; each
cell: gain = 100·(1 − metric / baseline's metric) at that point, or why there is none
(a run tripped, stopped or is missing); ``rows_order`` / ``cols_order`` order them. Cells where the claim holds are outlined; ★
where the gain reaches the paper's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from reports import model, svg
from reports.figures import Plots, figure


@dataclass(frozen=True)
class Cell:
    row: str
    col: str
    gain: float | None          # % (a campaign's: the mean paired gain)
    why: str = ""               # no gain: "trip", "incomplete", "not run"
    #: a campaign's cell: the interval's half width (%), HOLDS / FAILS / INCONCLUSIVE
    #: and the paired runs it rests on
    half_width: float | None = None
    verdict: str | None = None
    n: int | None = None


@dataclass(frozen=True)
class GainMap:
    controller: str
    baseline: str
    metric: str
    rows: list
    cols: list
    cells: dict                 # (row, col) → Cell
    paper_pct: float | None
    paper_note: str
    claim: str

    @property
    def holds(self) -> list:
        """Cells where the claim holds: gain > 0 of one run, or a campaign's HOLDS."""
        return [c for c in self.cells.values() if c.gain is not None and (
            c.verdict == "HOLDS" if c.verdict is not None else c.gain > 0)]

    def count(self, verdict: str, with_gain: bool | None = None) -> int:
        """Cells of a campaign's ``verdict`` (``with_gain``: only those with / without
        a gain — a cell without one has no paired draw)."""
        return sum(1 for c in self.cells.values() if c.verdict == verdict and (
            with_gain is None or (c.gain is not None) == with_gain))


def spec_of(runs: list) -> dict | None:
    """The heat-map request of the runs' logs (the latest that has one)."""
    found = None
    for r in sorted(runs, key=lambda r: str(model.meta(r, "started_utc", ""))):
        rep = model.meta(r, "report", {})
        hm = rep.get("heatmap") if isinstance(rep, dict) else None
        if isinstance(hm, dict) and hm.get("metric") and hm.get("baseline"):
            found = hm
    return found


def _parts(label: str) -> dict:
    out = {}
    for part in label.split(","):
        if "=" in part:
            k, v = part.split("=", 1)
            out[k.strip()] = v.strip()
    return out


def _key(parts: dict, names) -> str | None:
    vals = [parts.get(n) for n in names]
    return None if any(v is None for v in vals) else " · ".join(vals)


def _ordered(keys: list, order) -> list:
    """Distinct keys in the order the logs give (``rows_order`` / ``cols_order``), the
    others after them as first seen."""
    keys = list(dict.fromkeys(keys))
    order = [str(k) for k in order] if isinstance(order, (list, tuple)) else []
    return [k for k in order if k in keys] + [k for k in keys if k not in order]


def gain_maps(runs: list, spec: dict) -> list[GainMap]:
    metric, base = str(spec["metric"]), str(spec["baseline"])
    rows_by = [str(n) for n in (spec.get("rows") or [])]
    cols_by = spec.get("cols")
    cols_by = [str(cols_by)] if isinstance(cols_by, str) else [str(n) for n in cols_by or []]
    at = {}
    rows, cols = [], []
    for r in runs:
        parts = _parts(model.point(r))
        row, col = _key(parts, rows_by), _key(parts, cols_by)
        if row is None or col is None:
            continue
        rows.append(row)
        cols.append(col)
        at.setdefault((row, col, model.controller(r)), r)
    rows, cols = _ordered(rows, spec.get("rows_order")), _ordered(cols, spec.get("cols_order"))
    others = [c for c in dict.fromkeys(model.controller(r) for r in runs) if c != base]
    paper = spec.get("paper_gain_pct")
    paper = float(paper) if isinstance(paper, (int, float)) else None
    maps = []
    for ctrl in others:
        cells = {}
        for row in rows:
            for col in cols:
                a, b = at.get((row, col, ctrl)), at.get((row, col, base))
                if a is None or b is None:
                    cells[(row, col)] = Cell(row, col, None, "not run")
                    continue
                bad = [x for x in (a, b) if not x.complete]
                if bad:
                    who = "both" if len(bad) == 2 else model.controller(bad[0])
                    trip = any(model.result(x).get("trip") for x in bad)
                    cells[(row, col)] = Cell(row, col, None,
                                             f"{'trip' if trip else 'incomplete'} ({who})")
                    continue
                va, vb = model.metric_value(a, metric), model.metric_value(b, metric)
                if va is None or vb is None or not vb:
                    cells[(row, col)] = Cell(row, col, None, f"no {metric}")
                    continue
                cells[(row, col)] = Cell(row, col, 100.0 * (1.0 - va / vb))
        maps.append(GainMap(ctrl, base, metric, rows, cols, cells, paper,
                            str(spec.get("paper_note", "")), str(spec.get("claim", ""))))
    return maps


def campaign_maps(gains: list, spec: dict) -> list[GainMap]:
    """The maps of a campaign: each cell its paired gain's mean, interval and verdict
    (hil/session/campaign_verdicts.py wrote them into the campaign record)."""
    rows_by = [str(n) for n in (spec.get("rows") or [])]
    cols_by = spec.get("cols")
    cols_by = [str(cols_by)] if isinstance(cols_by, str) else [str(n) for n in cols_by or []]
    paper = spec.get("paper_gain_pct")
    paper = float(paper) if isinstance(paper, (int, float)) else None
    maps = []
    for ctrl in dict.fromkeys(str(g.get("proposed")) for g in gains):
        mine = [g for g in gains if str(g.get("proposed")) == ctrl]
        cells, rows, cols = {}, [], []
        base, metric = str(mine[0].get("baseline")), str(mine[0].get("metric"))
        for g in mine:
            parts = _parts(str(g.get("point")))
            row, col = _key(parts, rows_by), _key(parts, cols_by)
            if row is None or col is None:
                continue
            rows.append(row)
            cols.append(col)
            mean, n = g.get("mean_pct"), int(g.get("n") or 0)
            ok = isinstance(mean, (int, float)) and math.isfinite(mean) and n > 0
            low, high = g.get("low_pct"), g.get("high_pct")
            hw = (high - low) / 2 if all(isinstance(v, (int, float)) and math.isfinite(v)
                                         for v in (low, high)) else None
            why = "" if ok else (f"{ctrl} trips" if g.get("only_baseline") else
                                 "both trip" if g.get("neither") else "not run")
            cells[(row, col)] = Cell(row, col, float(mean) if ok else None, why, hw,
                                     str(g.get("verdict")), n)
        rows = _ordered(rows, spec.get("rows_order"))
        cols = _ordered(cols, spec.get("cols_order"))
        for row in rows:
            for col in cols:
                cells.setdefault((row, col), Cell(row, col, None, "not run"))
        maps.append(GainMap(ctrl, base, metric, rows, cols, cells, paper,
                            str(spec.get("paper_note", "")), str(spec.get("claim", ""))))
    return maps


def _colour(g: float, span: float) -> str:
    """Diverging: red (worse) — white (0) — blue (better), saturating at ±span."""
    t = max(-1.0, min(1.0, g / span))
    if t >= 0:
        r, gg, b = 255 - 200 * t, 255 - 140 * t, 255 - 10 * t
    else:
        r, gg, b = 255 + 0 * t, 255 + 175 * t, 255 + 175 * t
    return f"#{int(r):02x}{int(gg):02x}{int(b):02x}"


def heatmap_svg(m: GainMap, title: str) -> str:
    cw, ch, left, top = 118, 30, 190, 44
    width = max(svg.WIDTH, left + cw * len(m.cols) + 20)
    height = top + ch * len(m.rows) + 110
    gains = [c.gain for c in m.cells.values() if c.gain is not None]
    span = max([abs(g) for g in gains] + [abs(m.paper_pct or 0.0), 1.0])
    parts = [f'<svg viewBox="0 0 {width} {height}" width="100%" role="img" class="plot heatmap" '
             f'style="max-width:{width}px;{svg.FONT}">', f'<title>{svg.esc(title)}</title>',
             f'<rect x="0" y="0" width="{width}" height="{height}" fill="#fff"/>']
    for j, col in enumerate(m.cols):
        parts.append(f'<text x="{left + cw * j + cw / 2:.0f}" y="{top - 8}" font-size="12" '
                     f'text-anchor="middle">{svg.esc(col)}</text>')
    for i, row in enumerate(m.rows):
        y = top + ch * i
        parts.append(f'<text x="{left - 8}" y="{y + ch / 2 + 4:.0f}" font-size="12" '
                     f'text-anchor="end">{svg.esc(row)}</text>')
        for j, col in enumerate(m.cols):
            c, x = m.cells[(row, col)], left + cw * j
            if c.gain is None:
                fill, text, cls = "#e8e8e8", c.why, "cell none"
            else:
                fill = _colour(c.gain, span)
                star = " ★" if m.paper_pct is not None and c.gain >= m.paper_pct else ""
                spread = f" ± {c.half_width:.1f}" if c.half_width is not None else ""
                text = f"{c.gain:+.1f}{spread} %{star}"
                if c.verdict is not None:     # a campaign's: the interval decides
                    cls = {"HOLDS": "cell holds", "FAILS": "cell fails"}.get(
                        c.verdict, "cell noise")
                else:
                    cls = "cell holds" if c.gain > 0 else "cell fails"
                if cls == "cell noise":       # within noise: the colour, faded
                    fill = _colour(c.gain * 0.35, span)
            stroke = ('stroke="#000" stroke-width="3"' if cls == "cell holds"
                      else 'stroke="#777" stroke-width="2" stroke-dasharray="5 3"'
                      if cls == "cell noise" else 'stroke="#fff" stroke-width="1"')
            parts.append(f'<rect class="{cls}" x="{x}" y="{y}" width="{cw}" height="{ch}" '
                         f'fill="{fill}" {stroke}><title>{svg.esc(row)}, {svg.esc(col)}: '
                         f'{svg.esc(text)}</title></rect>')
            parts.append(f'<text x="{x + cw / 2:.0f}" y="{y + ch / 2 + 4:.0f}" font-size='
                         f'"{11 if c.gain is None else 12}" text-anchor="middle">'
                         f'{svg.esc(text)}</text>')
    # colour scale with the paper's gain marked
    y0, x0, sw = top + ch * len(m.rows) + 22, left, cw * max(len(m.cols), 3)
    n = 40
    for k in range(n):
        g = -span + 2 * span * (k + 0.5) / n
        parts.append(f'<rect x="{x0 + sw * k / n:.1f}" y="{y0}" width="{sw / n + 0.5:.1f}" '
                     f'height="12" fill="{_colour(g, span)}"/>')
    for g in (-span, 0.0, span):
        x = x0 + sw * (g + span) / (2 * span)
        parts.append(f'<text x="{x:.0f}" y="{y0 + 26}" font-size="11" text-anchor="middle">'
                     f'{svg.esc(f"{g:+.0f} %")}</text>')
    if m.paper_pct is not None and math.isfinite(m.paper_pct):
        x = x0 + sw * (min(m.paper_pct, span) + span) / (2 * span)
        parts.append(f'<line class="paper" x1="{x:.1f}" y1="{y0 - 4}" x2="{x:.1f}" '
                     f'y2="{y0 + 16}" stroke="#000" stroke-width="2"/>')
        parts.append(f'<text x="{x:.0f}" y="{y0 + 40}" font-size="11" text-anchor="middle">'
                     f'{svg.esc(f"paper {m.paper_pct:+.1f} %")}</text>')
    parts.append(f'<text x="{x0 - 8}" y="{y0 + 10}" font-size="11" text-anchor="end">'
                 f'{svg.esc(f"gain in {m.metric}")}</text>')
    legend = (["outlined: the claim HOLDS (its whole interval above 0);",
               "dashed, faded: within the noise; ★: the paper’s gain reached"]
              if any(c.verdict for c in m.cells.values()) else
              ["outlined: the claim holds (gain > 0); ★: the paper’s gain reached"])
    for k, line in enumerate(legend):
        parts.append(f'<text x="{x0}" y="{height - 8 - 14 * (len(legend) - 1 - k)}" '
                     f'font-size="11">{svg.esc(line)}</text>')
    parts.append("</svg>")
    return "\n".join(parts)


def heatmap_plots(exp: str, runs: list, campaign_gains=()) -> Plots | None:
    """The gain heat maps of ``exp``'s runs, or None when the logs ask for none; with a
    campaign's gains (its record), the campaign's maps: mean ± half interval per cell."""
    spec = spec_of(runs)
    if spec is None:
        return None
    figs = []
    maps = campaign_maps(list(campaign_gains), spec) if campaign_gains else \
        gain_maps(runs, spec)
    for m in maps:
        if not m.rows or not m.cols:
            continue
        holds = m.holds
        if campaign_gains:
            n = sorted({c.n for c in m.cells.values() if c.n})
            cap = (f"{exp} campaign: paired gain of {m.controller} over {m.baseline} in "
                   f"{m.metric}, mean ± half its interval over "
                   f"{n[-1] if n else 0} draws per cell"
                   + (f" (fewer where draws tripped: {n[0]} at least)" if len(n) > 1 else "")
                   + f"; the claim ({m.claim}) HOLDS in {len(holds)}, FAILS in "
                   f"{m.count('FAILS')}"
                   + (f" ({m.count('FAILS', False)} of them: {m.controller} trips where "
                      f"{m.baseline} completes)" if m.count('FAILS', False) else "")
                   + f", is within the noise in {m.count('INCONCLUSIVE', True)}"
                   + (f", has no comparison in {m.count('INCONCLUSIVE', False)} (both trip)"
                      if m.count('INCONCLUSIVE', False) else "")
                   + f" of {len(m.cells)} cells"
                   + (f"; paper: {m.paper_note}" if m.paper_note else ""))
        else:
            cap = (f"{exp}: gain of {m.controller} over {m.baseline} in {m.metric}, "
                   f"100·(1 − {m.controller}/{m.baseline}); the claim ({m.claim}) holds in "
                   f"{len(holds)} of {len(m.cells)} cells"
                   + (f"; paper: {m.paper_note}" if m.paper_note else ""))
        figs.append(figure(cap, heatmap_svg(m, f"{exp} sensing map: {m.controller} vs "
                                                f"{m.baseline}")))
    return Plots(figs, compact=True) if figs else None


__all__ = ["Cell", "GainMap", "spec_of", "gain_maps", "campaign_maps", "heatmap_svg",
           "heatmap_plots"]
