"""A tiny, dependency-free SVG plotting helper for the HTML report (numpy only).

Every function returns one ``<svg>`` string with a ``viewBox`` and ``width="100%"``
so the page can inline it and the browser scales it. Every piece of text that goes in
(title, legend names, axis labels and units, tick and category labels, colours, dash
patterns) passes :func:`esc`, and every number is formatted here, so the pages may
insert the result as markup as it is (:func:`reports.figures.figure`).

* :func:`line_plot` — named series over a shared x axis, one or more stacked panels
  (:class:`Panel`), ticks, axis labels with units, a legend. ``Series(step=True)``
  draws a step plot (the horizon P, loop times); ``Panel(bands=[Band(...)])`` shades
  a tolerance band under the curves (a signal check's plot).
* :func:`histogram` — overlaid histograms of several named data sets.
* :func:`sweep_plot` — x–y lines with markers for sweeps; x numeric or categorical.
* :func:`strip_plot` — a column of points per group (a campaign's runs), with the
  median as a bar and its confidence interval as a whisker.

Long series (15 000 – 30 000 samples) are decimated to ``max_points`` with a
min/max-preserving scheme: every bucket contributes its minimum and its maximum in
time order, so the envelope of the switching ripple stays visible.
"""

from __future__ import annotations

import html
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

#: colour cycle for series without an explicit colour (colour-blind friendly-ish)
PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
           "#e377c2", "#17becf", "#7f7f7f", "#bcbd22")

WIDTH = 640
PANEL_HEIGHT = 170
MARGIN_L, MARGIN_R, MARGIN_T, MARGIN_B = 62, 12, 8, 40
LEGEND_ROW = 18
FONT = "font-family:sans-serif"
_CLIP_IDS = itertools.count(1)


def reset_ids() -> None:
    """Start the clip-path ids again at 1: a page built twice is then byte-identical
    (call once at the start of each page; ids are unique within one page only)."""
    global _CLIP_IDS
    _CLIP_IDS = itertools.count(1)


def esc(text) -> str:
    """Escape any value for use as SVG/HTML text or attribute."""
    return html.escape(str(text), quote=True)


@dataclass
class Series:
    """One named curve. ``x`` and ``y`` are array-likes of equal length (NaN = gap)."""

    name: str
    x: object
    y: object
    color: str | None = None
    step: bool = False
    dash: str | None = None          # e.g. "4 3"
    width: float = 1.3
    markers: bool = False


@dataclass
class Band:
    """A shaded area between ``low`` and ``high`` over ``x`` (a tolerance band), drawn
    under the panel's curves as ``<polygon class="band">``; NaN = gap."""

    name: str
    x: object
    low: object
    high: object
    color: str = "#2ca02c"
    opacity: float = 0.18


@dataclass
class Panel:
    """One plot area; several panels of a :func:`line_plot` share the x axis."""

    series: list = field(default_factory=list)
    ylabel: str = ""
    yunit: str = ""
    ylim: tuple | None = None
    height: int = PANEL_HEIGHT
    bands: list = field(default_factory=list)       # Band, drawn under the series


# ------------------------------------------------------------------ numbers

def nice_ticks(lo: float, hi: float, n: int = 6) -> list[float]:
    """About ``n`` round tick values covering [lo, hi]."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return []
    if hi < lo:
        lo, hi = hi, lo
    if hi == lo:
        return [lo]
    raw = (hi - lo) / max(1, n - 1)
    mag = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 2.5, 5, 10):
        step = m * mag
        if step >= raw:
            break
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + step * 1e-9 and len(ticks) < 50:
        ticks.append(0.0 if abs(v) < step * 1e-9 else v)
        v += step
    return ticks


def fmt_tick(v: float, ticks: list[float] | None = None) -> str:
    """Short label for a tick value (``1e+03`` style only for extreme magnitudes)."""
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e5 or a < 1e-3:
        return f"{v:.3g}"
    if ticks and len(ticks) > 1:
        step = abs(ticks[1] - ticks[0])
        decimals = max(0, -int(math.floor(math.log10(step) + 1e-9))) if step > 0 else 0
        if step * 10 ** decimals % 1 > 1e-6 and decimals < 6:   # e.g. step 2.5
            decimals += 1
        return f"{v:.{min(decimals, 6)}f}"
    return f"{v:.4g}"


def _axis_label(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def _range(values: list[np.ndarray], pad: float = 0.05) -> tuple[float, float]:
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return 0.0, 1.0
    lo = min(float(v.min()) for v in finite)
    hi = max(float(v.max()) for v in finite)
    if hi == lo:
        d = abs(hi) * 0.1 or 1.0
        return lo - d, hi + d
    d = (hi - lo) * pad
    return lo - d, hi + d


# ------------------------------------------------------------------ decimation

#: samples a vectorised pass of decimate_minmax looks at in one go (≈ 30 MB of scratch)
_DECIMATE_CELLS = 1 << 20


def decimate_minmax(x, y, max_points: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` samples: each bucket keeps its min and its max, in order.

    NaNs are kept as gap markers (a bucket that contains a NaN emits one), so a
    curve with holes still shows them.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    if n <= max_points or max_points < 4:
        return x, y
    nb = max(1, max_points // 2)
    edges = np.linspace(0, n, nb + 1).astype(int)
    lo, hi = edges[:-1], edges[1:]             # every bucket has a sample: n > 2·nb
    width = int((hi - lo).max())
    step = max(1, _DECIMATE_CELLS // width)    # buckets at a time: bounded scratch memory
    parts = [_extremes(x, y, lo[i:i + step], hi[i:i + step], width)
             for i in range(0, nb, step)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _extremes(x, y, lo, hi, width):
    """decimate_minmax for the buckets [lo, hi): one row per bucket, padded with the
    bucket's last sample (a repeat after it changes neither its first min/max nor whether
    it is finite throughout). Vectorised, it was a Python loop of 750 buckets per curve,
    a fifth of building a report."""
    nb = lo.size
    seg = y[np.minimum(lo[:, None] + np.arange(width)[None, :], (hi - 1)[:, None])]
    finite = np.isfinite(seg)
    any_finite, all_finite = finite.any(axis=1), finite.all(axis=1)
    nan = np.isnan(seg)
    i_min = lo + np.argmin(np.where(nan, np.inf, seg), axis=1)     # nanargmin
    i_max = lo + np.argmax(np.where(nan, -np.inf, seg), axis=1)    # nanargmax
    first, second = np.minimum(i_min, i_max), np.maximum(i_min, i_max)
    # up to three points per bucket, in order: its first extreme (or a gap marker when
    # nothing in it is finite), its other extreme, a gap marker after a hole in it
    xs = np.stack([np.where(any_finite, x[first], x[lo]), x[second], x[hi - 1]], axis=1)
    ys = np.stack([np.where(any_finite, y[first], np.nan), y[second],
                   np.full(nb, np.nan)], axis=1)
    keep = np.stack([np.ones(nb, dtype=bool), any_finite & (second != first),
                     any_finite & ~all_finite], axis=1)
    return xs[keep], ys[keep]


def _step_compress(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a step signal keep only the samples where the value changes (and the last)."""
    if y.size < 3:
        return x, y
    same = np.zeros(y.size, dtype=bool)
    same[1:] = (y[1:] == y[:-1]) | (np.isnan(y[1:]) & np.isnan(y[:-1]))
    same[-1] = False
    return x[~same], y[~same]


# ------------------------------------------------------------------ drawing

def _svg_open(height: float, title: str) -> list[str]:
    # inline SVG in HTML5 needs no xmlns (and the page must not name any URL)
    return [f'<svg viewBox="0 0 {WIDTH} {height:.0f}" '
            f'width="100%" preserveAspectRatio="xMidYMid meet" role="img" '
            f'class="plot" style="max-width:{WIDTH}px;{FONT}">',
            f'<title>{esc(title)}</title>',
            f'<rect x="0" y="0" width="{WIDTH}" height="{height:.0f}" fill="#fff"/>']


def _legend(names_colors: list[tuple[str, str, str | None]], y0: float) -> tuple[list[str], float]:
    """Legend entries laid out in rows from ``y0``; returns (svg parts, height used)."""
    parts, x, y = [], MARGIN_L, y0 + 12
    if not names_colors:
        return parts, 0.0
    for name, color, dash in names_colors:
        w = 30 + 6.6 * len(name)
        if x + w > WIDTH - MARGIN_R and x > MARGIN_L:
            x, y = MARGIN_L, y + LEGEND_ROW
        d = f' stroke-dasharray="{esc(dash)}"' if dash else ""
        parts.append(f'<line x1="{x}" y1="{y - 4}" x2="{x + 20}" y2="{y - 4}" '
                     f'stroke="{esc(color)}" stroke-width="2.5"{d}/>')
        parts.append(f'<text x="{x + 25}" y="{y}" font-size="12">{esc(name)}</text>')
        x += w
    return parts, y - y0 + 8


def _points_attr(px: np.ndarray, py: np.ndarray) -> list[str]:
    """SVG polyline point lists, split at NaN gaps."""
    out, cur = [], []
    for a, b in zip(px, py):
        if math.isfinite(a) and math.isfinite(b):
            cur.append(f"{a:.1f},{b:.1f}")
        elif cur:
            out.append(" ".join(cur)); cur = []
    if cur:
        out.append(" ".join(cur))
    return out


def _step_points(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Expand (x_i, y_i) to a staircase: hold y_i until x_{i+1}."""
    if x.size < 2:
        return x, y
    xs = np.empty(2 * x.size - 1)
    ys = np.empty(2 * x.size - 1)
    xs[0::2] = x
    ys[0::2] = y
    xs[1::2] = x[1:]
    ys[1::2] = y[:-1]
    return xs, ys


def _y_axis(parts, ticks, ymap, top, bottom, label, unit, log: bool = False):
    """Grid lines, tick labels and the rotated axis label; ``log``: the ticks are
    decades (exponents), labelled 10^t, and the axis label says "(log)"."""
    for t in ticks:
        py = ymap(t)
        if top - 0.5 <= py <= bottom + 0.5:
            parts.append(f'<line x1="{MARGIN_L}" y1="{py:.1f}" x2="{WIDTH - MARGIN_R}" '
                         f'y2="{py:.1f}" stroke="#e4e4e4" stroke-width="1"/>')
            text = f"{10 ** t:g}" if log else fmt_tick(t, ticks)
            parts.append(f'<text x="{MARGIN_L - 5}" y="{py + 4:.1f}" font-size="11" '
                         f'text-anchor="end">{esc(text)}</text>')
    if label or unit or log:
        cy = (top + bottom) / 2
        text = _axis_label(label, unit) + (" (log)" if log else "")
        parts.append(f'<text x="14" y="{cy:.1f}" font-size="12" text-anchor="middle" '
                     f'transform="rotate(-90 14 {cy:.1f})">{esc(text)}</text>')


def _frame(parts, top, bottom):
    parts.append(f'<rect x="{MARGIN_L}" y="{top:.1f}" width="{WIDTH - MARGIN_L - MARGIN_R}" '
                 f'height="{bottom - top:.1f}" fill="none" stroke="#888" stroke-width="1"/>')


def line_plot(panels, *, title: str = "", xlabel: str = "t", xunit: str = "s",
              max_points: int = 1500, xlim: tuple | None = None) -> str:
    """Line (or step) plot of named series; ``panels`` is a :class:`Panel`, a list of
    panels (stacked, sharing x) or a plain list of :class:`Series` (one panel)."""
    if isinstance(panels, Panel):
        panels = [panels]
    elif panels and isinstance(panels[0], Series):
        panels = [Panel(series=list(panels))]
    panels = [p for p in panels if p is not None]
    # colours: same name → same colour across panels
    colors: dict[str, str] = {}
    legend: list[tuple[str, str, str | None]] = []
    for p in panels:
        for b in p.bands:
            if b.name not in colors:
                colors[b.name] = b.color
                legend.append((b.name, b.color, None))
        for s in p.series:
            if s.name not in colors:
                colors[s.name] = s.color or PALETTE[len(colors) % len(PALETTE)]
                legend.append((s.name, colors[s.name], s.dash))
    prepared = []
    xs_all = []
    for p in panels:
        ser = []
        for b in p.bands:
            bx, lo, hi = _band_arrays(b, max_points)
            ser.append((b, bx, np.concatenate([lo, hi])))
            xs_all.append(bx)
        for s in p.series:
            x = np.asarray(s.x, dtype=float).ravel()
            y = np.asarray(s.y, dtype=float).ravel()
            n = min(x.size, y.size)
            x, y = x[:n], y[:n]
            if s.step:
                x, y = _step_compress(x, y)
            x, y = decimate_minmax(x, y, max_points)
            ser.append((s, x, y))
            xs_all.append(x)
        prepared.append((p, ser))
    x0, x1 = xlim or _range(xs_all, pad=0.0)
    if x1 <= x0:
        x1 = x0 + 1.0
    legend_parts, legend_h = _legend(legend, 2)
    top0 = MARGIN_T + legend_h + 4
    total_h = top0 + sum(p.height for p in panels) + 10 * (len(panels) - 1) + MARGIN_B
    parts = _svg_open(total_h, title or "plot")
    parts += legend_parts
    xspan = WIDTH - MARGIN_L - MARGIN_R

    def xmap(v):
        return MARGIN_L + (v - x0) / (x1 - x0) * xspan

    xticks = nice_ticks(x0, x1, 9)
    top = top0
    for i, (p, ser) in enumerate(prepared):
        bottom = top + p.height
        y0, y1 = p.ylim or _range([y for _, _, y in ser])
        if y1 <= y0:
            y1 = y0 + 1.0

        def ymap(v, y0=y0, y1=y1, top=top, bottom=bottom):
            return bottom - (v - y0) / (y1 - y0) * (bottom - top)

        yticks = nice_ticks(y0, y1, 5)
        _y_axis(parts, yticks, ymap, top, bottom, p.ylabel, p.yunit)
        for t in xticks:
            px = xmap(t)
            parts.append(f'<line x1="{px:.1f}" y1="{top:.1f}" x2="{px:.1f}" y2="{bottom:.1f}" '
                         f'stroke="#f0f0f0" stroke-width="1"/>')
        clip = f"clip{next(_CLIP_IDS)}"
        parts.append(f'<clipPath id="{clip}"><rect x="{MARGIN_L}" y="{top:.1f}" '
                     f'width="{xspan}" height="{p.height}"/></clipPath>')
        parts.append(f'<g clip-path="url(#{clip})" fill="none">')
        for b, x, y in ser:
            if isinstance(b, Band):
                _band_polygons(parts, b, x, y, xmap, y0, y1, top, bottom)
        for s, x, y in ser:
            if isinstance(s, Band):
                continue
            if s.step:
                x, y = _step_points(x, y)
            px = MARGIN_L + (x - x0) / (x1 - x0) * xspan
            py = bottom - (y - y0) / (y1 - y0) * (bottom - top)
            d = f' stroke-dasharray="{esc(s.dash)}"' if s.dash else ""
            for pts in _points_attr(px, py):
                parts.append(f'<polyline points="{pts}" stroke="{esc(colors[s.name])}" '
                             f'stroke-width="{float(s.width)}" stroke-opacity="0.85" '
                             f'stroke-linejoin="round"{d}/>')
        parts.append('</g>')
        _frame(parts, top, bottom)
        if p.series and not any(np.isfinite(y).any() for _, _, y in ser):
            parts.append(f'<text x="{MARGIN_L + xspan / 2}" y="{(top + bottom) / 2}" '
                         f'font-size="13" text-anchor="middle" fill="#999">no data</text>')
        last = i == len(prepared) - 1
        for t in xticks:
            px = xmap(t)
            parts.append(f'<line x1="{px:.1f}" y1="{bottom:.1f}" x2="{px:.1f}" '
                         f'y2="{bottom + 4:.1f}" stroke="#888"/>')
            if last:
                parts.append(f'<text x="{px:.1f}" y="{bottom + 16:.1f}" font-size="11" '
                             f'text-anchor="middle">{esc(fmt_tick(t, xticks))}</text>')
        if last and (xlabel or xunit):
            parts.append(f'<text x="{MARGIN_L + xspan / 2:.1f}" y="{bottom + 33:.1f}" '
                         f'font-size="12" text-anchor="middle">'
                         f'{esc(_axis_label(xlabel, xunit))}</text>')
        top = bottom + 10
    parts.append('</svg>')
    return "\n".join(parts)


def _band_arrays(b: Band, max_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, low, high of a band, of one length, at most ``max_points`` (evenly thinned:
    a band is smooth; the curve drawn over it keeps its own min/max decimation)."""
    x = np.asarray(b.x, dtype=float).ravel()
    lo = np.asarray(b.low, dtype=float).ravel()
    hi = np.asarray(b.high, dtype=float).ravel()
    n = min(x.size, lo.size, hi.size)
    x, lo, hi = x[:n], lo[:n], hi[:n]
    if n > max_points > 1:
        idx = np.unique(np.linspace(0, n - 1, max_points).astype(int))
        x, lo, hi = x[idx], lo[idx], hi[idx]
    return x, lo, hi


def _band_polygons(parts, b: Band, x, lohi, xmap, y0, y1, top, bottom) -> None:
    """One ``<polygon class="band">`` per stretch where x, low and high are finite."""
    n = x.size
    lo, hi = lohi[:n], lohi[n:]
    ok = np.isfinite(x) & np.isfinite(lo) & np.isfinite(hi)

    def ymap(v):
        return bottom - (v - y0) / (y1 - y0) * (bottom - top)

    start = None
    for i in range(n + 1):
        if i < n and ok[i]:
            start = i if start is None else start
            continue
        if start is not None and i - start >= 2:
            seg = range(start, i)
            pts = [f"{xmap(x[k]):.1f},{ymap(hi[k]):.1f}" for k in seg]
            pts += [f"{xmap(x[k]):.1f},{ymap(lo[k]):.1f}" for k in reversed(seg)]
            parts.append(f'<polygon class="band" points="{" ".join(pts)}" '
                         f'fill="{esc(b.color)}" fill-opacity="{float(b.opacity):g}" '
                         f'stroke="none"><title>{esc(b.name)}</title></polygon>')
        start = None


def step_plot(series: list[Series], **kw) -> str:
    """:func:`line_plot` with every series drawn as steps; ``ylabel``/``yunit`` go to the panel."""
    panel = Panel(series=[Series(s.name, s.x, s.y, s.color, True, s.dash, s.width)
                          for s in series],
                  ylabel=kw.pop("ylabel", ""), yunit=kw.pop("yunit", ""),
                  ylim=kw.pop("ylim", None))
    return line_plot(panel, **kw)


def histogram(datasets: list[tuple[str, object]], *, title: str = "", xlabel: str = "",
              xunit: str = "", bins: int = 40, colors: dict | None = None,
              dashes: dict | None = None, density: bool = True,
              height: int = PANEL_HEIGHT) -> str:
    """Overlaid histograms; y = share of samples in % (``density``) or counts.

    ``dashes`` draws a dataset's outline dashed, lightly filled, with the same dash in
    its legend swatch: two datasets of one colour (a controller's F2812 model and its
    DUT's measured loop time) stay told apart in the legend as on the plot."""
    colors, dashes = dict(colors or {}), dict(dashes or {})
    clean = []
    for i, (name, values) in enumerate(datasets):
        v = np.asarray(values, dtype=float).ravel()
        v = v[np.isfinite(v)]
        colors.setdefault(name, PALETTE[i % len(PALETTE)])
        clean.append((name, v))
    allv = [v for _, v in clean if v.size]
    if allv:
        lo = min(float(v.min()) for v in allv)
        hi = max(float(v.max()) for v in allv)
    else:
        lo, hi = 0.0, 1.0
    if hi == lo:
        lo, hi = lo - 0.5 * (abs(lo) * 0.1 or 1), hi + 0.5 * (abs(hi) * 0.1 or 1)
    edges = np.linspace(lo, hi, max(1, int(bins)) + 1)
    counts = []
    for name, v in clean:
        c, _ = np.histogram(v, bins=edges)
        c = c.astype(float)
        if density and v.size:
            c = c / v.size * 100.0
        counts.append((name, c))
    ymax = max((float(c.max()) for _, c in counts if c.size), default=1.0) or 1.0
    legend_parts, legend_h = _legend([(n, colors[n], dashes.get(n)) for n, _ in clean], 2)
    top = MARGIN_T + legend_h + 4
    bottom = top + height
    total_h = bottom + MARGIN_B
    parts = _svg_open(total_h, title or "histogram")
    parts += legend_parts
    xspan = WIDTH - MARGIN_L - MARGIN_R
    pad = (hi - lo) * 0.02
    x0, x1 = lo - pad, hi + pad
    y0, y1 = 0.0, ymax * 1.08

    def xmap(v):
        return MARGIN_L + (v - x0) / (x1 - x0) * xspan

    def ymap(v):
        return bottom - (v - y0) / (y1 - y0) * (bottom - top)

    yticks = nice_ticks(y0, y1, 5)
    _y_axis(parts, yticks, ymap, top, bottom, "share of samples" if density else "count",
            "%" if density else "")
    for name, c in counts:
        col = esc(colors[name])
        pts = [f"{xmap(edges[0]):.1f},{ymap(0):.1f}"]
        for k, cnt in enumerate(c):
            pts.append(f"{xmap(edges[k]):.1f},{ymap(cnt):.1f}")
            pts.append(f"{xmap(edges[k + 1]):.1f},{ymap(cnt):.1f}")
        pts.append(f"{xmap(edges[-1]):.1f},{ymap(0):.1f}")
        dash = dashes.get(name)
        look = (f'fill-opacity="0.08" stroke-dasharray="{esc(dash)}"' if dash
                else 'fill-opacity="0.25"')
        parts.append(f'<polygon points="{" ".join(pts)}" fill="{col}" {look} '
                     f'stroke="{col}" stroke-width="1.5"/>')
    _frame(parts, top, bottom)
    xticks = nice_ticks(x0, x1, 9)
    for t in xticks:
        px = xmap(t)
        parts.append(f'<line x1="{px:.1f}" y1="{bottom:.1f}" x2="{px:.1f}" y2="{bottom + 4:.1f}" '
                     f'stroke="#888"/>')
        parts.append(f'<text x="{px:.1f}" y="{bottom + 16:.1f}" font-size="11" '
                     f'text-anchor="middle">{esc(fmt_tick(t, xticks))}</text>')
    if xlabel or xunit:
        parts.append(f'<text x="{MARGIN_L + xspan / 2:.1f}" y="{bottom + 33:.1f}" font-size="12" '
                     f'text-anchor="middle">{esc(_axis_label(xlabel, xunit))}</text>')
    parts.append('</svg>')
    return "\n".join(parts)


def sweep_plot(x, series: list[Series], *, title: str = "", xlabel: str = "",
               xunit: str = "", ylabel: str = "", yunit: str = "",
               logx: bool = False, logy: bool | str = "auto",
               height: int = PANEL_HEIGHT + 30) -> str:
    """Sweep figure: ``x`` is a list of numbers or of category labels (strings);
    each :class:`Series` gives one y per x (``Series.x`` is ignored; NaN = missing)."""
    categorical = any(isinstance(v, str) for v in x)
    labels = [str(v) for v in x]
    if categorical:
        xv = np.arange(len(labels), dtype=float)
    else:
        xv = np.asarray(x, dtype=float)
    ys = [np.asarray(s.y, dtype=float).ravel() for s in series]
    finite = np.concatenate([y[np.isfinite(y)] for y in ys]) if ys else np.array([])
    if logy == "auto":
        logy = bool(finite.size and finite.min() > 0 and finite.max() / finite.min() > 100)
    if logy and finite.size and finite.min() <= 0:
        logy = False
    if logx and (categorical or not xv.size or np.nanmin(xv) <= 0):
        logx = False
    tx = np.log10(xv) if logx else xv
    colors, legend = {}, []
    for i, s in enumerate(series):
        colors[s.name] = s.color or PALETTE[i % len(PALETTE)]
        legend.append((s.name, colors[s.name], s.dash))
    legend_parts, legend_h = _legend(legend, 2)
    top = MARGIN_T + legend_h + 4
    bottom = top + height
    longest = max((len(lb) for lb in labels), default=0)
    rotate = categorical and (longest * 6.5 > (WIDTH - MARGIN_L - MARGIN_R) / max(1, len(labels)))
    maxlab = 28 if rotate else 40
    xlab_h = (min(longest, maxlab) * 3.6 + 16) if rotate else 18
    total_h = bottom + xlab_h + (22 if (xlabel or xunit) else 6)
    parts = _svg_open(total_h, title or "sweep")
    parts += legend_parts
    xspan = WIDTH - MARGIN_L - MARGIN_R
    if categorical:
        x0, x1 = -0.5, len(labels) - 0.5
    else:
        x0, x1 = _range([tx], pad=0.05)
    ty = [np.log10(np.where(y > 0, y, np.nan)) if logy else y for y in ys]
    y0, y1 = _range(ty, pad=0.08)
    if not logy and finite.size and finite.min() >= 0 and y0 < 0:
        y0 = 0.0

    def xmap(v):
        return MARGIN_L + (v - x0) / (x1 - x0) * xspan

    def ymap(v):
        return bottom - (v - y0) / (y1 - y0) * (bottom - top)

    if logy:
        yticks = [float(k) for k in range(math.floor(y0), math.ceil(y1) + 1)]
        _y_axis(parts, yticks, ymap, top, bottom, ylabel, yunit, log=True)
    else:
        _y_axis(parts, nice_ticks(y0, y1, 5), ymap, top, bottom, ylabel, yunit)
    for i, (s, y) in enumerate(zip(series, ty)):
        col = esc(colors[s.name])
        px = np.array([xmap(v) for v in tx])
        py = np.array([ymap(v) if math.isfinite(v) else np.nan for v in y[:px.size]])
        if py.size < px.size:
            py = np.concatenate([py, np.full(px.size - py.size, np.nan)])
        d = f' stroke-dasharray="{esc(s.dash)}"' if s.dash else ""
        for pts in _points_attr(px, py):
            parts.append(f'<polyline points="{pts}" fill="none" stroke="{col}" '
                         f'stroke-width="1.6"{d}/>')
        for a, b in zip(px, py):
            if math.isfinite(b):
                parts.append(f'<circle cx="{a:.1f}" cy="{b:.1f}" r="3.5" fill="{col}"/>')
    _frame(parts, top, bottom)
    if categorical:
        for k, lb in enumerate(labels):
            px = xmap(k)
            parts.append(f'<line x1="{px:.1f}" y1="{bottom:.1f}" x2="{px:.1f}" '
                         f'y2="{bottom + 4:.1f}" stroke="#888"/>')
            short = lb if len(lb) <= maxlab else lb[:maxlab - 1] + "…"
            if rotate:
                parts.append(f'<text x="{px:.1f}" y="{bottom + 10:.1f}" font-size="10" '
                             f'text-anchor="end" transform="rotate(-35 {px:.1f} '
                             f'{bottom + 10:.1f})">{esc(short)}</text>')
            else:
                parts.append(f'<text x="{px:.1f}" y="{bottom + 16:.1f}" font-size="11" '
                             f'text-anchor="middle">{esc(short)}</text>')
    else:
        if logx:
            xticks = [float(k) for k in range(math.floor(x0), math.ceil(x1) + 1)]
            vals = [x for x in sorted(set(tx.tolist()))]
            xticks = vals if len(vals) <= 12 else xticks
            lab = [f"{10 ** t:g}" for t in xticks]
        else:
            xticks = nice_ticks(x0, x1, 9)
            lab = [fmt_tick(t, xticks) for t in xticks]
        for t, lb in zip(xticks, lab):
            px = xmap(t)
            if MARGIN_L - 1 <= px <= WIDTH - MARGIN_R + 1:
                parts.append(f'<line x1="{px:.1f}" y1="{bottom:.1f}" x2="{px:.1f}" '
                             f'y2="{bottom + 4:.1f}" stroke="#888"/>')
                parts.append(f'<text x="{px:.1f}" y="{bottom + 16:.1f}" font-size="11" '
                             f'text-anchor="middle">{esc(lb)}</text>')
    if xlabel or xunit:
        parts.append(f'<text x="{MARGIN_L + xspan / 2:.1f}" y="{total_h - 6:.1f}" '
                     f'font-size="12" text-anchor="middle">'
                     f'{esc(_axis_label(xlabel, xunit) + (" (log)" if logx else ""))}</text>')
    parts.append('</svg>')
    return "\n".join(parts)


def strip_plot(groups: list[tuple[str, object, str | None, tuple | None]], *,
               title: str = "", ylabel: str = "", yunit: str = "",
               height: int = PANEL_HEIGHT) -> str:
    """One column of points per group (a campaign's runs of one controller), with its
    median as a bar and ``interval`` (low, high) as a whisker when given.

    ``groups``: (label, values, colour or None, interval or None). The points of a
    column are spread sideways by their rank, so equal values stay countable."""
    clean = []
    for i, (label, values, color, interval) in enumerate(groups):
        v = np.asarray(values, dtype=float).ravel()
        clean.append((label, v[np.isfinite(v)], color or PALETTE[i % len(PALETTE)],
                      interval))
    allv = [v for _, v, _, _ in clean if v.size]
    allv += [np.asarray([x for x in iv if x is not None and math.isfinite(x)])
             for _, _, _, iv in clean if iv]
    y0, y1 = _range([a for a in allv if a.size] or [np.array([0.0, 1.0])])
    top, bottom = MARGIN_T + 4, MARGIN_T + 4 + height
    slanted = len(clean) > 6        # many columns: labels at a slant, below the axis
    longest = max((len(f"{g[0]} ({g[1].size})") for g in clean), default=0)
    total_h = bottom + (MARGIN_B if not slanted else 16 + 4.6 * longest)
    parts = _svg_open(total_h, title or "strip plot")

    def ymap(v):
        return bottom - (v - y0) / (y1 - y0) * (bottom - top)

    _y_axis(parts, nice_ticks(y0, y1, 5), ymap, top, bottom, ylabel, yunit)
    span = (WIDTH - MARGIN_L - MARGIN_R) / max(1, len(clean))
    for k, (label, v, color, interval) in enumerate(clean):
        cx = MARGIN_L + span * (k + 0.5)
        col = esc(color)
        order = np.argsort(np.argsort(v, kind="stable"), kind="stable") if v.size else v
        for val, rank in zip(v, order):
            dx = ((rank % 9) - 4) * min(6.0, span / 20)
            parts.append(f'<circle cx="{cx + dx:.1f}" cy="{ymap(val):.1f}" r="2.6" '
                         f'fill="{col}" fill-opacity="0.55"/>')
        if v.size:
            my = ymap(float(np.median(v)))
            parts.append(f'<line x1="{cx - span * 0.3:.1f}" y1="{my:.1f}" '
                         f'x2="{cx + span * 0.3:.1f}" y2="{my:.1f}" stroke="{col}" '
                         'stroke-width="2.5"/>')
        if interval and all(x is not None and math.isfinite(x) for x in interval):
            lo_y, hi_y = ymap(interval[0]), ymap(interval[1])
            wx = cx + span * 0.34
            parts.append(f'<line x1="{wx:.1f}" y1="{lo_y:.1f}" x2="{wx:.1f}" y2="{hi_y:.1f}" '
                         f'stroke="#333" stroke-width="1.5"/>')
            for yy in (lo_y, hi_y):
                parts.append(f'<line x1="{wx - 4:.1f}" y1="{yy:.1f}" x2="{wx + 4:.1f}" '
                             f'y2="{yy:.1f}" stroke="#333" stroke-width="1.5"/>')
        if slanted:
            parts.append(f'<text x="{cx:.1f}" y="{bottom + 10:.1f}" font-size="10" '
                         f'text-anchor="end" transform="rotate(-50 {cx:.1f} '
                         f'{bottom + 10:.1f})">{esc(label)} ({v.size})</text>')
        else:
            parts.append(f'<text x="{cx:.1f}" y="{bottom + 16:.1f}" font-size="11" '
                         f'text-anchor="middle">{esc(label)} ({v.size})</text>')
    _frame(parts, top, bottom)
    parts.append('</svg>')
    return "\n".join(parts)
