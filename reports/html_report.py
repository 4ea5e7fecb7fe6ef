"""The report's historical import path, kept as a thin facade.

``from reports.html_report import build_report`` is how the pytest plugin builds the
report at the end of a session; the page itself is made by :mod:`reports.report_page`.
"""

from reports.report_page import build_report

__all__ = ["build_report"]
