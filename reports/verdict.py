"""Measurement outcomes and the overall verdict of a page.

An outcome is what the bench logged (PASS / FAIL / INFO); the report never re-judges a
measurement against its limit. An *expected* failure is one the log says is expected:
the measurement's ``expected_fail`` flag, set by the bench when the test that took it
is a strict xfail. It is shown as FAIL, marked, and not counted against the verdict.
Note text is never searched for it: a note is for people.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from runrecord import FAIL, INCONCLUSIVE, INFO, PASS

from reports import model
from reports.formatting import fmt_num

OUTCOMES = (PASS, FAIL, INFO, INCONCLUSIVE)
#: the page's verdicts; every one but PASS makes ``hil report`` exit non-zero
NO_VERDICT = "NO VERDICT"
#: the session did not run to its end (killed, interrupted, a setup error): no verdict,
#: and no FAIL either — an interrupted bench is not a failing DUT
INCOMPLETE = "INCOMPLETE"
VERDICTS = (PASS, FAIL, INCONCLUSIVE, INCOMPLETE, NO_VERDICT)


def outcome(m: dict) -> str:
    """The logged outcome; anything unknown reads as INFO (never as a PASS)."""
    o = str(m.get("outcome", INFO)).upper()
    return o if o in OUTCOMES else INFO


def is_expected_fail(m: dict) -> bool:
    return m.get("expected_fail") is True


def limit_text(m: dict) -> str:
    """The limit as the bench wrote it, else built from ``limit`` (low / high)."""
    if m.get("limit_text"):
        return str(m["limit_text"])
    lim = m.get("limit")
    if isinstance(lim, dict):
        lo, hi, u = lim.get("low"), lim.get("high"), m.get("unit", "")
        u = f" {u}" if u else ""
        if lo is not None and hi is not None:
            return f"{fmt_num(lo)} … {fmt_num(hi)}{u}"
        if hi is not None:
            return f"≤ {fmt_num(hi)}{u}"
        if lo is not None:
            return f"≥ {fmt_num(lo)}{u}"
    return "—"


FAR_FROM_PAPER_PCT = 50.0
"""|deviation from the paper| in % from which an INFO row is highlighted (``≫ paper``).

An INFO measurement has no limit, so nothing else on the page draws the eye to it,
and a reader signing the page may take it as agreeing with the paper. Where the bench
judges, its limits sit about 10 % from the paper's value, and the documented reasons
our numbers differ (sensing regime, integration, how a quantity is measured) move a
figure by tens of per cent at most. At half the paper's value or more away, the row
is not measuring the paper's quantity the paper's way (another definition, unit or
operating point) or the bench disagrees with the paper: E7's max speed 584 vs
118 rpm is one. Either needs reading before signing; the mark says so and judges
nothing. Judged rows (PASS / FAIL) show their deviation too but are not marked:
their limit already says what counts."""


def deviation_pct(value: float | None, paper: float | None) -> float | None:
    """``(ours − paper) / |paper|`` in %; None without both numbers or for a paper 0."""
    if value is None or paper is None or paper == 0 \
            or not math.isfinite(value) or not math.isfinite(paper):
        return None
    return (value - paper) / abs(paper) * 100.0


@dataclass(frozen=True)
class MeasurementRow:
    """One measurement as a table shows it."""

    experiment: str
    name: str
    controller: str
    origin: str
    value: float | None
    unit: str
    limit: str
    paper: float | None
    outcome: str
    note: str
    expected: bool              # an expected failure, to be marked as such

    @classmethod
    def of(cls, m: dict, rec) -> "MeasurementRow":
        o = outcome(m)
        return cls(experiment=str(m.get("experiment") or model.exp_id(rec)),
                   name=str(m.get("name", "?")), controller=str(m.get("controller") or "—"),
                   origin=model.origin(rec), value=model.as_number(m.get("value")),
                   unit=str(m.get("unit") or ""), limit=limit_text(m),
                   paper=model.as_number(m.get("paper")), outcome=o,
                   note=" ".join(x for x in (str(m.get("why") or ""),
                                             str(m.get("note") or "")) if x),
                   expected=o == FAIL and is_expected_fail(m))

    @property
    def deviation_pct(self) -> float | None:
        """How far ours is from the paper's value, in % of the paper's (None: no paper)."""
        return deviation_pct(self.value, self.paper)

    @property
    def far_from_paper(self) -> str:
        """``≫ paper`` / ``≪ paper`` for an INFO row at least :data:`FAR_FROM_PAPER_PCT`
        from the paper's value; "" otherwise (and always for a judged row)."""
        d = self.deviation_pct
        if self.outcome != INFO or d is None or abs(d) < FAR_FROM_PAPER_PCT:
            return ""
        return "≫ paper" if d > 0 else "≪ paper"


@dataclass
class Verdict:
    """The summary of a page: the overall verdict, why, and the counts."""

    text: str
    cls: str                                    # pass / fail / info / inconclusive (CSS)
    why: list = field(default_factory=list)
    counts: list = field(default_factory=list)  # (label, number)
    key: str = NO_VERDICT                       # one of VERDICTS (exit status, summaries)


def inconclusive_reasons(rec) -> list[str]:
    """Why the bench cannot stand behind a run (its result record says; [] if it can)."""
    reasons = model.result(rec).get("inconclusive") if model.result(rec) else None
    return [str(x) for x in reasons] if isinstance(reasons, list) else []


def verdict(meas: list[dict], runs: list, bad: list, tests=None,
            missing_sessions=()) -> Verdict:
    """INCOMPLETE when a session did not run to its end (its session log is cut short or
    says it was interrupted, or a run log was cut mid-run); else FAIL on an unexpected
    failure, an incomplete run, a failed or errored test or a thresholds entry no test
    used; else INCOMPLETE when the record given is not whole — a log that cannot be read,
    or a limited measurement a test took that no log given holds (a run log deleted or
    cut, or left out): what is missing cannot be judged, and a FAIL seen is still true;
    else INCONCLUSIVE when the bench broke its contract in a run or a test; PASS when
    something passed; otherwise no verdict.

    ``tests`` (a :class:`reports.tests_section.TestsSection`) brings the sessions'
    outcomes; ``missing_sessions``: sessions the run logs name whose session log is not
    among the inputs (left out, or a session of an older bench killed before it wrote
    one): no PASS, since not every outcome is known. What did finish is shown with its
    outcomes either way; the overall verdict waits for a session that runs to its end.
    """
    from reports.tests_section import FAILING, INCONCLUSIVE as INCONCLUSIVE_TESTS
    n = {PASS: 0, FAIL: 0, INFO: 0, INCONCLUSIVE: 0}
    expected = 0
    for m in meas:
        o = outcome(m)
        n[o] += 1
        if o == FAIL and is_expected_fail(m):
            expected += 1
    inconclusive_runs = [r for r in runs if inconclusive_reasons(r)]
    # a run log cut before its result record: the session was killed while it ran
    killed = [r for r in runs if getattr(r, "truncated", False) and not model.result(r)]
    # a run the bench cannot stand behind may end early because of that (late periods
    # hold a state until the motor trips): it is INCONCLUSIVE, not a FAIL
    incomplete = [r for r in runs if not r.complete and not inconclusive_reasons(r)
                  and r not in killed and not model.judged_by_campaign(r)]
    totals = tests.totals if tests is not None else {}
    failing = sum(totals.get(c, 0) for c in FAILING)
    inconclusive_tests = totals.get(INCONCLUSIVE_TESTS, 0)
    unused = list(tests.unused_thresholds) if tests is not None else []
    unfinished = list(tests.unfinished) if tests is not None else []
    unevidenced = list(tests.unevidenced) if tests is not None else []
    unexpected = n[FAIL] - expected
    if unfinished or killed:
        text, cls, key = f"{INCOMPLETE} (the session did not run to its end: no verdict)", \
            "info", INCOMPLETE
    elif unexpected or incomplete or failing or unused:
        text, cls, key = FAIL, "fail", FAIL
    elif bad or unevidenced:
        text, cls, key = f"{INCOMPLETE} (the logs given are not the whole record: no " \
            "verdict)", "info", INCOMPLETE
    elif inconclusive_runs or inconclusive_tests or n[INCONCLUSIVE]:
        text, cls, key = INCONCLUSIVE, "inconclusive", INCONCLUSIVE
    elif missing_sessions:
        text, cls, key = f"{NO_VERDICT} (not every test's outcome is known)", "info", \
            NO_VERDICT
    elif n[PASS]:
        text, cls, key = PASS, "pass", PASS
    else:
        text, cls, key = f"{NO_VERDICT} (no limits checked)", "info", NO_VERDICT
    why = []
    if unexpected:
        why.append(f"{unexpected} failed measurement(s)")
    if incomplete:
        why.append(f"{len(incomplete)} incomplete run(s)")
    if failing:
        why.append(f"{failing} failed or errored test report(s)")
    if unused:
        why.append(f"{len(unused)} thresholds entr(y/ies) no test used")
    why += [f"session {sid} {reason}" for sid, reason in unfinished]
    if missing_sessions:
        why.append(f"session(s) {', '.join(missing_sessions)} left no session log beside "
                   "their run logs (it was left out of the logs given, or an older bench "
                   "was killed before it wrote one): their tests' outcomes are unknown")
    if killed:
        why.append(f"{len(killed)} run log(s) cut mid-run (the session was killed while "
                   "they ran)")
    if inconclusive_runs or inconclusive_tests:
        why.append(f"{len(inconclusive_runs)} run(s) and {inconclusive_tests} test(s) "
                   "INCONCLUSIVE: the bench broke its own contract, or a campaign's "
                   "result lies within its noise")
    if expected:
        xfailed = totals.get("xfailed", 0)
        why.append(f"{expected} measurement(s) failed as expected (known deviations"
                   + (f"; {xfailed} xfailed test(s) in Tests" if xfailed else "")
                   + ") shown, not counted against the verdict")
    if bad:
        why.append(f"{len(bad)} unreadable log(s)")
    if unevidenced:
        why.append(f"{len(unevidenced)} limited measurement(s) that the session log says "
                   "its tests took are in none of the run logs given (a run log deleted, "
                   "cut or left out): "
                   + ", ".join(f"[{key}] of {nodeid}" for _, nodeid, key in unevidenced[:3])
                   + (" …" if len(unevidenced) > 3 else ""))
    counts = [("measurements", len(meas)), (PASS, n[PASS]), (FAIL, n[FAIL]),
              ("of them expected", expected), (INFO, n[INFO])]
    if n[INCONCLUSIVE] or inconclusive_runs:
        counts += [(INCONCLUSIVE, n[INCONCLUSIVE]), ("inconclusive runs", len(inconclusive_runs))]
    # every run that did not finish, as the page's list of them (cut by a kill, tripped,
    # ended early on an error or INCONCLUSIVE): the count and the list agree
    counts += [("runs", len(runs)),
               ("incomplete runs", sum(1 for r in runs if not r.complete)),
               ("unreadable logs", len(bad))]
    return Verdict(text, cls, why, counts, key)


__all__ = ["PASS", "FAIL", "INFO", "INCOMPLETE", "INCONCLUSIVE", "NO_VERDICT", "OUTCOMES", "VERDICTS",
           "outcome", "inconclusive_reasons", "is_expected_fail", "limit_text",
           "MeasurementRow", "Verdict", "verdict"]
