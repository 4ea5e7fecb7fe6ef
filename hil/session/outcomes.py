"""The counted outcomes of a session, written to its ``session.mcap`` the moment each is
decided (:mod:`runrecord.session_log`).

pytest's reports (``hil/pytest_plugin/verdicts.py``) and ``hil run``'s runs
(``hil/cli/__init__.py``) are booked the same way, so the report's per-test table agrees
with what the front end printed, by construction.
"""

from __future__ import annotations


class OutcomeBook:
    """The counted outcomes of this session, written to its session log as they come.

    The log is opened with the first report of a bench test (a pytest run of the unit
    tests leaves no session folder behind); reports before it are kept and written then.
    Framework self-tests (tests of no experiment that use no bench) are counted apart,
    in :attr:`framework`: they never decide, nor are listed in, an acceptance verdict.
    """

    def __init__(self, session_dir, meta):
        self.session_dir = session_dir
        self._meta = meta                 # () → the session log's metadata
        self.entries: list[dict] = []
        self.log = None
        self.deselected = 0
        self.partial_experiments: set[str] = set()
        self.thresholds_used: set[str] = set()
        self.categories_by_experiment: dict[str, set] = {}
        #: category → count of the framework self-tests' reports (the summary says them)
        self.framework: dict[str, int] = {}

    def add_framework(self, category: str) -> None:
        self.framework[category] = self.framework.get(category, 0) + 1

    def note_report(self, report) -> None:
        self.thresholds_used.update(getattr(report, "hil_thresholds_used", None) or ())

    def add(self, nodeid, when, category, reason, duration_s, experiment, hil,
            measured=()) -> None:
        """``measured``: ``experiment.name.controller`` of the limited measurements the
        test wrote to run logs (its outcome names them: the report checks they are there)."""
        entry = {"nodeid": nodeid, "when": when, "category": category, "reason": reason,
                 "duration_s": duration_s, "experiment": experiment}
        if measured:
            entry["measured"] = sorted(measured)
        self.entries.append(entry)
        if experiment:
            self.categories_by_experiment.setdefault(experiment, set()).add(category)
        if self.log is None and hil:
            self._open()
        elif self.log is not None:
            self.log.outcome(**entry)

    def _open(self) -> None:
        from runrecord.session_log import SESSION_LOG_NAME, SessionLog
        self.log = SessionLog(self.session_dir / SESSION_LOG_NAME, self._meta())
        for entry in self.entries:
            self.log.outcome(**entry)

    def open(self) -> None:
        """Open the log now (a run is about to start): a session killed from here on
        leaves a session log cut short, which says so (the report: INCOMPLETE)."""
        if self.log is None:
            self._open()

    def discard(self) -> None:
        """The session never reached its DUT and booked nothing: no log says it ran."""
        if self.log is not None and not self.entries:
            self.log.discard()
            self.log = None

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for e in self.entries:
            out[e["category"]] = out.get(e["category"], 0) + 1
        if self.deselected:
            out["deselected"] = self.deselected
        return out

    def finish(self, summary: dict) -> None:
        if self.log is None and self.session_dir.is_dir() and \
                any(self.session_dir.glob("*.mcap")):
            self._open()                  # run logs exist: say what became of the tests
        if self.log is not None:
            self.log.finish({**summary, "counts": self.counts(),
                             "deselected": self.deselected, "framework": self.framework})
