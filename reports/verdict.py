"""Measurement outcomes and the overall verdict of a page.

An outcome is what the bench logged (PASS / FAIL / INFO); the report never re-judges a
measurement against its limit. An *expected* failure is one the log says is expected:
the measurement's ``expected_fail`` flag, set by the bench when the test that took it
is a strict xfail. It is shown as FAIL, marked, and not counted against the verdict.
Note text is never searched for it: a note is for people.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from runrecord import FAIL, INFO, PASS

from . import model
from .formatting import fmt_num

OUTCOMES = (PASS, FAIL, INFO)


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
                   expected=o != PASS and is_expected_fail(m))


@dataclass
class Verdict:
    """The summary of a page: the overall verdict, why, and the counts."""

    text: str
    cls: str                                    # pass / fail / info (CSS)
    why: list = field(default_factory=list)
    counts: list = field(default_factory=list)  # (label, number)


def verdict(meas: list[dict], runs: list, bad: list) -> Verdict:
    """FAIL on an unexpected failure or an incomplete run; PASS when something passed
    and nothing else failed; otherwise no verdict (nothing was checked)."""
    n = {PASS: 0, FAIL: 0, INFO: 0}
    expected = 0
    for m in meas:
        o = outcome(m)
        n[o] += 1
        if o == FAIL and is_expected_fail(m):
            expected += 1
    incomplete = [r for r in runs if not r.complete]
    unexpected = n[FAIL] - expected
    if unexpected or incomplete:
        text, cls = "FAIL", "fail"
    elif n[PASS]:
        text, cls = "PASS", "pass"
    else:
        text, cls = "NO VERDICT (no limits checked)", "info"
    why = []
    if unexpected:
        why.append(f"{unexpected} failed measurement(s)")
    if incomplete:
        why.append(f"{len(incomplete)} incomplete run(s)")
    if expected:
        why.append(f"{expected} expected failure(s) (xfail / known deviation) shown, "
                   "not counted against the verdict")
    if bad:
        why.append(f"{len(bad)} unreadable log(s)")
    counts = [("measurements", len(meas)), (PASS, n[PASS]), (FAIL, n[FAIL]),
              ("of them expected", expected), (INFO, n[INFO]), ("runs", len(runs)),
              ("incomplete runs", len(incomplete)), ("unreadable logs", len(bad))]
    return Verdict(text, cls, why, counts)


__all__ = ["PASS", "FAIL", "INFO", "OUTCOMES", "outcome",
           "is_expected_fail", "limit_text", "MeasurementRow", "Verdict", "verdict"]
