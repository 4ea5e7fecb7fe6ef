"""Reports built from the MCAP run logs: :func:`build_report` writes the HTML page."""

from .html_report import build_report, collect_mcap

__all__ = ["build_report", "collect_mcap"]
