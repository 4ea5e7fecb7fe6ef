"""The report's "Tests" section: what pytest decided, test by test, from session logs.

Its counts are the session logs' counts, which are pytest's summary line by
construction (runrecord.session_log): one entry per report pytest counts, in pytest's
own categories plus ``inconclusive``. Known deviations (XFAIL, each with the numbers
of the run it was decided on) and skips (with their reasons) get lists of their own,
because they are what a reader signing the page must see.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from runrecord.session_log import CATEGORIES

from reports import model
from reports.formatting import fmt_duration

#: categories that make the page FAIL / INCONCLUSIVE
FAILING = ("failed", "error", "xpassed")
#: pytest exit statuses of a session that ran to its end (0 all passed, 1 some failed)
FINISHED_EXIT = (0, 1)
INCONCLUSIVE = "inconclusive"
#: CSS class per category (report.css)
CSS = {"passed": "pass", "failed": "fail", "error": "fail", "xpassed": "fail",
       "xfailed": "expected", "skipped": "info", "inconclusive": "inconclusive",
       "deselected": "info"}


@dataclass(frozen=True)
class TestRow:
    nodeid: str
    when: str
    category: str
    css: str
    reason: str
    duration: str
    session: str


@dataclass
class TestsSection:
    """Everything the Tests section shows (empty ``sessions``: no session log given)."""

    sessions: list = field(default_factory=list)        # (session id, state text)
    counts: list = field(default_factory=list)          # (category, n) in pytest's order
    summary_line: str = ""                              # "3 passed, 1 xfailed" as pytest
    rows: list = field(default_factory=list)
    deviations: list = field(default_factory=list)      # TestRow (xfailed)
    deviation_measurements: list = field(default_factory=list)   # MeasurementRow
    skips: list = field(default_factory=list)           # TestRow (skipped)
    inconclusive: list = field(default_factory=list)    # TestRow (inconclusive)
    unused_thresholds: list = field(default_factory=list)  # (session, key)
    #: (session, node id, key): a limited measurement the session log says the test took
    #: (its ``measured``) that is in none of the run logs given
    unevidenced: list = field(default_factory=list)
    totals: dict = field(default_factory=dict)
    #: a re-judgement: these outcomes were decided against the old limits
    rejudged: bool = False
    #: (session, why) of sessions that did not finish: killed, interrupted, exited early
    unfinished: list = field(default_factory=list)
    #: who decided the outcomes: "pytest", "hil run" (the session logs' ``front_end``)
    front_ends: list = field(default_factory=list)
    #: the framework self-tests of the same sessions, as pytest's words ("764 passed,
    #: 2 failed"): shown apart, never part of the verdict; "" when there were none
    framework_line: str = ""


def summary_line(counts: dict) -> str:
    """The counts as pytest's summary line words them ("2 passed, 1 error")."""
    order = list(CATEGORIES) + sorted(set(counts) - set(CATEGORIES))
    parts = []
    for cat in order:
        n = counts.get(cat, 0)
        if n:
            word = {"error": "errors"}.get(cat, cat) if n != 1 else cat
            parts.append(f"{n} {word}")
    return ", ".join(parts) or "no tests ran"


def tests_section(sessions: list, measurement_rows: list,
                  logged: frozenset = frozenset()) -> TestsSection:
    """``logged``: (session id, ``experiment.name.controller``) of every measurement the
    run logs given hold, to check each outcome's ``measured`` against."""
    sec = TestsSection()
    totals: dict[str, int] = {}
    framework: dict[str, int] = {}
    for s in sorted(sessions, key=lambda s: str(s.meta.get("session", ""))):
        sid = str(s.meta.get("session", "?"))
        status = s.summary.get("exitstatus")
        state = "killed or still running: outcomes up to the last one decided" \
            if s.truncated else f"exit status {status}"
        sec.sessions.append((sid, state))
        front_end = str(s.meta.get("front_end") or "pytest")   # (older logs: pytest's)
        if front_end not in sec.front_ends:
            sec.front_ends.append(front_end)
        if s.truncated:
            sec.unfinished.append((sid, "killed or still running"))
        elif status not in FINISHED_EXIT:
            sec.unfinished.append((sid, f"ended with exit status {status} (interrupted, a "
                                        "usage or setup error, or an internal error): not "
                                        "every test ran"))
        for cat, n in s.counts().items():
            totals[cat] = totals.get(cat, 0) + n
        for o in s.outcomes:
            cat = str(o.get("category", "?"))
            row = TestRow(nodeid=str(o.get("nodeid", "?")), when=str(o.get("when", "")),
                          category=cat, css=CSS.get(cat, "info"),
                          reason=str(o.get("reason") or ""),
                          duration=fmt_duration(model.as_number(o.get('duration_s'))),
                          session=sid)
            sec.rows.append(row)
            for key in o.get("measured") or ():
                if (sid, str(key)) not in logged:
                    sec.unevidenced.append((sid, row.nodeid, str(key)))
            {"xfailed": sec.deviations, "skipped": sec.skips,
             INCONCLUSIVE: sec.inconclusive}.get(cat, []).append(row)
        for cat, n in (s.summary.get("framework") or {}).items():
            if isinstance(n, int):
                framework[str(cat)] = framework.get(str(cat), 0) + n
        for key in s.summary.get("unused_thresholds") or ():
            sec.unused_thresholds.append((sid, str(key)))
    sec.totals = totals
    order = list(CATEGORIES) + sorted(set(totals) - set(CATEGORIES))
    sec.counts = [(c, totals[c]) for c in order if totals.get(c)]
    sec.summary_line = summary_line(totals)
    sec.framework_line = summary_line(framework) if framework else ""
    sec.deviation_measurements = [r for r in measurement_rows if r.expected]
    return sec


__all__ = ["FAILING", "INCONCLUSIVE", "TestRow", "TestsSection", "summary_line",
           "tests_section"]
