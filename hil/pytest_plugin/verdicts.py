"""What pytest decided, made honest and written down (part of the ``hil`` plugin).

Three jobs, each a hook:

* **Known deviations** (``@pytest.mark.known_deviation("the paper's claim")``): a
  paper claim this bench measurably does not reproduce. The test states the claim with
  the ``claim(holds, measured)`` fixture; a claim not met (:class:`ClaimNotMet`, raised
  only there, after the measurement ran) becomes XFAIL whose reason is the claim *and
  this run's numbers*; a pass becomes a FAIL ("the deviation is gone: remove the
  marker"); anything else — a setup error, an incomplete run, a missing threshold, a
  crash — stays what it is. So an expected failure is never a setup problem in
  disguise.
* **INCONCLUSIVE**: a test that used a run whose bench broke its own contract (or a
  campaign's claim within its noise)
  (:mod:`hil.run.bench_contract`) is neither passed nor failed: its report gets the
  category ``inconclusive`` (pytest's summary line counts it, the session exits
  non-zero) and the reasons.
* **The session log**: every report of an acceptance test (one that uses the bench or
  belongs to an experiment) goes, the moment it is decided, to ``session.mcap``
  (:mod:`runrecord.session_log`) with its category, reason and duration, so that the
  report's per-test table equals pytest's count of them by construction. Framework
  self-tests (``tests/``) are only counted, apart: they never decide an acceptance
  verdict. Written by the process that prints the summary (the xdist controller,
  or the only process).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.pytest_plugin.stash import session_key

INCONCLUSIVE = "inconclusive"
MAX_REASON = 600


class ClaimNotMet(AssertionError):
    """A paper claim this run's numbers do not meet (the message holds the numbers)."""


def check_claim(holds: bool, measured: str) -> None:
    """The ``claim`` fixture: assert a paper claim; ``measured`` says this run's numbers."""
    if not holds:
        raise ClaimNotMet(measured)


def _hil_session(config):
    return config.stash.get(session_key, None)


def _experiment_of(item) -> str:
    marker = item.get_closest_marker("experiment")
    if marker and marker.args:
        return str(marker.args[0])
    module = getattr(item, "module", None)
    return str(getattr(module, "EXP", "") or "")


def _short(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= MAX_REASON else text[:MAX_REASON - 1] + "…"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    hs = _hil_session(item.config)
    rep.hil_experiment = _experiment_of(item)
    # an acceptance test: it uses the bench, or it belongs to an experiment (a module's
    # EXP, the experiment marker); any other test is a framework self-test
    rep.hil_test = "hil_session" in getattr(item, "fixturenames", ()) or \
        bool(rep.hil_experiment)
    marker = item.get_closest_marker("known_deviation")
    if rep.hil_test and marker is None and hasattr(rep, "wasxfail"):
        # xfailed (setup or call) or xpassed: a plain xfail on a bench test cannot tell a
        # measured deviation from a setup error
        rep.outcome = "failed"
        rep.longrepr = (f"a bench test may not be a plain xfail ({rep.wasxfail}): it cannot "
                        "tell a measured deviation from a setup error; use "
                        "@pytest.mark.known_deviation(\"claim\") and claim(holds, measured)")
        del rep.wasxfail
        return
    if hs is None or rep.when != "call":
        return
    rep.hil_thresholds_used = sorted(hs.thresholds_used.get(item.nodeid, ()))
    rep.hil_measured = sorted(hs.measured.get(item.nodeid, ()))
    reasons = hs.inconclusive_reasons(item.nodeid)
    if reasons and not (rep.skipped and not hasattr(rep, "wasxfail")):
        rep.outcome = "failed"
        rep.hil_inconclusive = _short("; ".join(reasons))
        rep.longrepr = (f"INCONCLUSIVE: the bench broke its own contract, or a campaign's "
                        f"result lies within its noise: {rep.hil_inconclusive}")
        if hasattr(rep, "wasxfail"):
            del rep.wasxfail
        return
    if marker is None:
        return
    claim = marker.args[0] if marker.args else marker.kwargs.get("claim", "")
    if rep.passed:
        rep.outcome = "failed"
        rep.longrepr = (f"[known deviation did not occur] {claim} — this run meets the claim; "
                        "remove @pytest.mark.known_deviation from the test (strict)")
    elif rep.failed and call.excinfo is not None and call.excinfo.errisinstance(ClaimNotMet):
        if not hs.used_complete_runs(item.nodeid):
            rep.longrepr = (f"claim not met, but this test measured no complete run, so it is "
                            f"no known deviation: {call.excinfo.value}")
            return
        measured = _short(str(call.excinfo.value))
        rep.outcome = "skipped"
        rep.wasxfail = _short(f"known deviation: {claim} — this run: {measured}")


def pytest_report_teststatus(report, config):
    if getattr(report, "hil_inconclusive", None):
        return INCONCLUSIVE, "I", ("INCONCLUSIVE", {"yellow": True})
    return None


def reason_of(report) -> str:
    """Why a report ended as it did, in one line (the skip reason, the xfail reason with
    its numbers, the inconclusive reasons, the failure's message)."""
    if getattr(report, "hil_inconclusive", None):
        return report.hil_inconclusive
    if hasattr(report, "wasxfail"):
        return _short(report.wasxfail)
    longrepr = report.longrepr
    if report.skipped and isinstance(longrepr, tuple) and len(longrepr) == 3:
        return _short(longrepr[2])
    crash = getattr(longrepr, "reprcrash", None)
    if crash is not None and getattr(crash, "message", None):
        return _short(crash.message)
    if longrepr is not None:
        lines = [ln for ln in str(longrepr).splitlines() if ln.strip()]
        return _short(lines[-1]) if lines else ""
    return ""


class Booker:
    """Books what pytest counts into this config's session log. One per config (an
    in-process pytest run inside a bench session has its own), so hooks never look for
    "the" config in a global."""

    def __init__(self, config):
        self.config = config
        #: node id → its phases' durations so far: a test's time is setup + call (+
        #: teardown), not the call alone (a module's runs happen in its first setup)
        self._seconds: dict[str, float] = {}

    def pytest_runtest_logreport(self, report):
        self._seconds[report.nodeid] = self._seconds.get(report.nodeid, 0.0) + \
            float(report.duration or 0.0)
        self._book(report)

    def pytest_collectreport(self, report):
        if report.failed or report.skipped:
            self._book(report, collect=True)

    def pytest_deselected(self, items):
        hs = _hil_session(self.config)
        if items and hs is not None:
            hs.book.deselected += len(items)
            hs.book.partial_experiments.update(_experiment_of(i) for i in items)

    def _book(self, report, collect: bool = False) -> None:
        config = self.config
        if hasattr(config, "workerinput"):
            return                    # an xdist worker: the controller books its reports
        hs = _hil_session(config)
        if hs is None:
            return
        if collect:
            category = "error" if report.failed else "skipped"
            hs.book.add(report.nodeid, "collect", category, reason_of(report), 0.0, "",
                        hil=False)
            return
        category, _, _ = config.hook.pytest_report_teststatus(report=report, config=config)
        hs.book.note_report(report)
        if category and not getattr(report, "hil_test", False):
            hs.book.add_framework(category)      # a framework self-test: counted apart
        elif category:
            hs.book.add(report.nodeid, report.when, category, reason_of(report),
                        self._seconds.get(report.nodeid, 0.0),
                        getattr(report, "hil_experiment", ""), hil=True,
                        measured=getattr(report, "hil_measured", None) or ())


def unused_thresholds(config, hs) -> list[str]:
    """Thresholds entries no test of this session used, where that means something.

    An entry counts as unused only for an experiment whose tests all ran and passed (or
    met their known deviation): a skipped, deselected, failed or errored test may be
    the one that uses it. When tests were picked by file, node id, -k, -m, --lf or
    --deselect, the selection is partial (another file may hold the test that uses an
    entry) and nothing is checked.
    """
    if hs.settings.thresholds is None or not hs.book.entries:
        return []
    opt = config.option
    picked_files = any(Path(str(a).split("::")[0]).is_file() for a in config.args)
    if picked_files or any("::" in str(a) for a in config.args) or \
            getattr(opt, "keyword", "") or \
            getattr(opt, "markexpr", "") or getattr(opt, "lf", False) or \
            getattr(opt, "deselect", None):
        return []
    complete = {e for e, cats in hs.book.categories_by_experiment.items()
                if cats <= {"passed", "xfailed"} and e not in hs.book.partial_experiments}
    return sorted(f"[{e}.\"{m}\".{c}]" for (e, m, c) in hs.thresholds
                  if e in complete and f"{e}.{m}.{c}" not in hs.book.thresholds_used)
