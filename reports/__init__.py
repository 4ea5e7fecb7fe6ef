"""Reports built from the MCAP run logs: :func:`build_report` writes the HTML page (logs of
several sessions / machines / workers merged), :func:`build_comparison` the side-by-side
comparison of two sets of logs (A vs B)."""

from .compare import build_comparison
from .html_report import build_report, collect_mcap

__all__ = ["build_report", "build_comparison", "collect_mcap"]
