"""A campaign's block in its experiment's section: how sure each number is.

A campaign record (``campaign_<E>.mcap``, written by the bench at the end of
``--campaign N``) holds every run's draw, digest and metrics, the distributions and the
paired gains, so this block is drawn from it alone: the rules and the perturbations
the numbers rest on, one strip plot per metric (every run a point, the median a bar,
its confidence interval a whisker), the paired gain of each cell with HOLDS / FAILS /
INCONCLUSIVE, and how many runs each rests on. The campaign's measurements are rows of
the Summary table like any other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from reports import model, svg
from reports.figures import Plots, figure
from reports.render import file_link

#: CSS class of a gain verdict (report.css colours them like outcomes)
VERDICT_CLASS = {"HOLDS": "pass", "FAILS": "fail", "INCONCLUSIVE": "inconclusive"}
#: cells beyond which a metric's runs are drawn one figure per controller
_CELLS_PER_FIGURE = 12


def is_campaign(rec) -> bool:
    return model.meta(rec, "kind") == "campaign"


def campaign(rec) -> dict:
    c = model.meta(rec, "campaign", {})
    return c if isinstance(c, dict) else {}


def adopted_logs(records: list) -> set:
    """(folder, file name) of the runs a campaign took from the result cache: made by
    an earlier session, booked by this one (their session log is not needed)."""
    out = set()
    for rec in records:
        folder = str(Path(rec.path).resolve().parent)
        for item in campaign(rec).get("items", ()):
            if isinstance(item, dict) and item.get("cached"):
                out.add((folder, str(item.get("log"))))
    return out


def curves_wanted(meta: dict) -> bool:
    """Whether a report reads a run's per-period data: not for a campaign's draws after
    the first, which are points of the campaign's plots, never curves (the report of a
    64-run campaign read 15 s of blocks it did not draw)."""
    c = meta.get("campaign") if isinstance(meta, dict) else None
    d = c.get("draw") if isinstance(c, dict) else None
    return not isinstance(d, dict) or d.get("index") in (None, 0)


def _num(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) \
        and math.isfinite(v) else None


@dataclass
class StatRow:
    cell: str
    controller: str
    metric: str
    median: float | None
    low: float | None
    high: float | None
    minimum: float | None
    maximum: float | None
    n: int
    runs: int


@dataclass
class GainRow:
    cell: str
    claim: str
    text: str
    verdict: str
    cls: str
    n: int


@dataclass
class CampaignBlock:
    file: object                     # render.Link to the campaign record
    items: list                      # (key, text) lines
    stats: list = field(default_factory=list)
    gains: list = field(default_factory=list)
    plots: Plots | None = None


def _cell(s: dict, several: bool) -> str:
    return f"{s.get('case')}/{s.get('point')}" if several else str(s.get("point"))


def block(rec, base: Path, hints) -> CampaignBlock:
    c = campaign(rec)
    rules = c.get("rules", {}) if isinstance(c.get("rules"), dict) else {}
    stats = [s for s in c.get("statistics", ()) if isinstance(s, dict)]
    gains = [g for g in c.get("gains", ()) if isinstance(g, dict)]
    runs = int(c.get("runs", 0) or 0)
    cases = {s.get("case") for s in stats}
    several = len(cases) > 1
    items = [("runs", f"{runs} draw(s) per case × point × controller, "
                      f"{len(c.get('items', ()))} run logs ({c.get('ran', 0)} made by this "
                      f"session, {c.get('cached', 0)} taken from the result cache)"),
             ("perturbations", str(c.get("perturbation_text", "—"))),
             ("judged by", f"rule {rules.get('rule', '?')}: a limit holds when ≥ "
                           f"{_pct(rules.get('pass_rate'))} of runs meet it"
              if rules.get("rule") == "pass_rate" else
              f"rule {rules.get('rule', '?')}: the {_pct(rules.get('quantile'))} quantile's "
              "bound within the limit"),
             ("confidence", f"{_pct(rules.get('confidence'))} (Clopper–Pearson bounds, "
                            "order-statistic intervals of the median, t intervals of the "
                            "paired gain; scipy.stats)"),
             ("code version", str(c.get("code_version", "—")))]
    unjudged = [str(x) for x in c.get("unjudged", ()) or ()]
    if unjudged:        # what the campaign's verdict says nothing of
        items.append(("not judged", unjudged))
    b = CampaignBlock(file=file_link(rec.path, base), items=items)
    for s in stats:
        b.stats.append(StatRow(_cell(s, several), str(s.get("controller")),
                               str(s.get("metric")), _num(s.get("median")), _num(s.get("low")),
                               _num(s.get("high")), _num(s.get("min")), _num(s.get("max")),
                               int(s.get("n", 0) or 0), runs))
    for g in gains:
        v = str(g.get("verdict"))
        b.gains.append(GainRow(_cell(g, several), f"{g.get('proposed')} vs {g.get('baseline')}",
                               str(g.get("text")), v, VERDICT_CLASS.get(v, "info"),
                               int(g.get("n", 0) or 0)))
    b.plots = _plots(stats, gains, hints, several)
    return b


def _pct(v) -> str:
    return f"{v:.0%}" if isinstance(v, (int, float)) else "?"


def _plots(stats: list, gains: list, hints, several: bool) -> Plots | None:
    figures = []
    metrics = list(dict.fromkeys(str(s.get("metric")) for s in stats))
    for metric in metrics[:3]:      # the report metrics come first (the bench's order)
        rows = [s for s in stats if s.get("metric") == metric]
        cells = list(dict.fromkeys(_cell(s, several) for s in rows))
        ctrls = hints.sort_controllers(str(s.get("controller")) for s in rows)
        per = ([(None, rows)] if len(cells) * len(ctrls) <= _CELLS_PER_FIGURE
               else [(ctrl, [s for s in rows if s.get("controller") == ctrl]) for ctrl in ctrls])
        for ctrl, part in per:
            groups = [((f"{_cell(s, several)} " if len(cells) > 1 else "")
                       + ("" if ctrl else str(s.get("controller"))),
                       [v for v in s.get("values", ()) if _num(v) is not None],
                       hints.controller(str(s.get("controller"))).colour,
                       (_num(s.get("low")), _num(s.get("high"))))
                      for s in part]
            unit = hints.unit(metric)
            title = f"{metric}{' — ' + ctrl if ctrl else ''}: every run, median (bar), " \
                    "its confidence interval (whisker)"
            figures.append(figure(title, svg.strip_plot(groups, title=title,
                                                        ylabel=metric, yunit=unit)))
    claims = list(dict.fromkeys(str(g.get("proposed")) for g in gains))
    for proposed in claims:
        mine = [g for g in gains if str(g.get("proposed")) == proposed]
        groups = [(_cell(g, several) if len(mine) > 1 else proposed,
                   [v for v in g.get("gains_pct", ()) if _num(v) is not None],
                   "#7f7f7f" if g.get("verdict") == "INCONCLUSIVE" else
                   "#2ca02c" if g.get("verdict") == "HOLDS" else "#d62728",
                   (_num(g.get("low_pct")), _num(g.get("high_pct"))))
                  for g in mine]
        g0 = mine[0]
        title = (f"paired gain of {g0.get('proposed')} over {g0.get('baseline')} on "
                 f"{g0.get('metric')} per draw (green HOLDS, red FAILS, grey within noise)")
        figures.append(figure(title, svg.strip_plot(groups, title=title, ylabel="gain",
                                                    yunit="%")))
    return Plots(figures) if figures else None


__all__ = ["CampaignBlock", "GainRow", "StatRow", "adopted_logs", "block", "campaign",
           "is_campaign"]
