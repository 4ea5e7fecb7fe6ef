"""Which session is the latest: ``RUNS/latest`` and ``RUNS/report.html`` point to it.

Every session writes its report into its own folder (``RUNS/<session>/report.html``),
so a short failed run never replaces an acceptance report. Two stable names follow
the newest session: the symlink ``RUNS/latest`` (to its folder) and
``RUNS/report.html``, a small page that forwards to its report (a page, not a symlink:
the report's links to its MCAP files are relative to its own folder). Both are
replaced atomically, so a reader never sees half of either.
"""

from __future__ import annotations

import html
import os
from pathlib import Path

LATEST = "latest"
LATEST_REPORT = "report.html"


def point_to_latest(runs_dir: str | Path, session_dir: str | Path,
                    report: str | Path) -> None:
    runs_dir, session_dir, report = Path(runs_dir), Path(session_dir), Path(report)
    link = runs_dir / LATEST
    tmp = runs_dir / f".{LATEST}.{os.getpid()}"
    try:
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        os.symlink(os.path.relpath(session_dir, runs_dir), tmp)
        os.replace(tmp, link)
    except OSError:
        pass                              # no symlinks here: the forwarding page remains
    href = html.escape(Path(os.path.relpath(report, runs_dir)).as_posix(), quote=True)
    page = (f'<!doctype html><meta charset="utf-8"><meta http-equiv="refresh" '
            f'content="0; url={href}"><title>latest report</title>'
            f'<p>The latest session\'s report: <a href="{href}">{href}</a></p>\n')
    tmp_page = runs_dir / f".{LATEST_REPORT}.{os.getpid()}"
    tmp_page.write_text(page, encoding="utf-8")
    os.replace(tmp_page, runs_dir / LATEST_REPORT)


def latest_session(runs_dir: str | Path) -> Path | None:
    """The latest session's folder: ``RUNS/latest``, else the newest folder holding run
    logs (session folders are named by start time); None when there is none."""
    runs_dir = Path(runs_dir)
    link = runs_dir / LATEST
    if link.is_dir():
        return link.resolve()
    found = sorted((p for p in runs_dir.iterdir() if p.is_dir() and any(p.glob("*.mcap"))),
                   key=lambda p: p.name) if runs_dir.is_dir() else []
    return found[-1] if found else None


__all__ = ["LATEST", "LATEST_REPORT", "latest_session", "point_to_latest"]
