"""Reports built from the MCAP run logs: :func:`build_report` writes the HTML page (logs of
several sessions / machines / workers merged), :func:`build_comparison` the side-by-side
comparison of two sets of logs (A vs B).

The package reads run records (:mod:`runrecord`) only, never :mod:`hil`: everything a
page needs to know about the bench (controller roles and colours, plot kinds, units,
sensing regimes) is in the logs. Modules, one job each:

* :mod:`~reports.loading` — MCAP files → run records;
* :mod:`~reports.model` — what a run record says (ids, keys, metrics, sweep points);
* :mod:`~reports.hints` — how to show runs, as their logs say (order, colours, plots);
* :mod:`~reports.paper` — the paper's values beside ours;
* :mod:`~reports.verdict` — outcomes, expected failures, the overall verdict;
* :mod:`~reports.matching` — pairing two sets of logs (A vs B), deltas;
* :mod:`~reports.figures` / :mod:`~reports.svg` — which plots, and drawing them;
* :mod:`~reports.render` — the Jinja2 environment (``templates/``, ``report.css``);
* :mod:`~reports.report_page`, :mod:`~reports.compare` — the two pages.
"""

from reports.compare import build_comparison
from reports.formatting import fmt_delta, fmt_num, fmt_pct
from reports.loading import collect_mcap
from reports.report_page import build_report

__all__ = ["build_report", "build_comparison", "collect_mcap", "fmt_num", "fmt_delta",
           "fmt_pct"]
