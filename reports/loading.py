"""MCAP files → :class:`runrecord.RunRecord`: which files a report reads, and reading them.

Kept apart from everything that draws, so that a page (or a script) can be given run
records from anywhere; and it never raises, because one bad file must not cost the
report of all the others: what cannot be read is returned as :class:`Unreadable`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Unreadable:
    """A file that is not one of our run logs, and why (the page lists it)."""

    path: str
    reason: str


def _is_session_log(path: Path) -> bool:
    from runrecord.session_log import SESSION_LOG_NAME
    return path.name == SESSION_LOG_NAME


def _collect(paths, want_session: bool) -> list[Path]:
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    out, seen = [], set()
    for p in paths:
        p = Path(p)
        found = sorted(q for q in p.rglob("*.mcap") if q.is_file()) if p.is_dir() else [p]
        for q in found:
            key = os.path.abspath(q)
            if key not in seen and _is_session_log(q) == want_session:
                seen.add(key)
                out.append(q)
    return out


def collect_mcap(paths) -> list[Path]:
    """Run logs to report on: directories expand recursively to their ``*.mcap`` files
    (sorted) but the session logs (``session.mcap``); a file named explicitly is taken
    whatever its name (a missing one too, so that it is reported as unreadable).
    Duplicates are dropped, order kept."""
    return _collect(paths, want_session=False)


def collect_sessions(paths) -> list[Path]:
    """The session logs (``session.mcap``: pytest's outcomes) under ``paths``."""
    return _collect(paths, want_session=True)


def load_sessions(files) -> tuple[list, list[Unreadable]]:
    """Read session logs; never raises (like :func:`load_runs`)."""
    from runrecord.session_log import read_session
    sessions, bad = [], []
    for f in files:
        try:
            sessions.append(read_session(f))
        except Exception as err:  # noqa: BLE001 — a report never aborts on one file
            bad.append(Unreadable(str(f), f"{type(err).__name__}: {err}"))
    return sessions, bad


def load_runs(files, keep_data=None) -> tuple[list, list[Unreadable]]:
    """Read every file; never raises: what cannot be read goes to the second list.
    ``keep_data(meta)``: whether a run's per-period blocks are read (default: all)."""
    from runrecord import RunLogError, read_run
    runs, bad = [], []
    for f in files:
        try:
            runs.append(read_run(f, keep_data))
        except RunLogError as err:
            bad.append(Unreadable(str(f), str(err)))
        except Exception as err:  # noqa: BLE001 — a report never aborts on one file
            bad.append(Unreadable(str(f), f"{type(err).__name__}: {err}"))
    return runs, bad


__all__ = ["Unreadable", "collect_mcap", "collect_sessions", "load_runs", "load_sessions"]
