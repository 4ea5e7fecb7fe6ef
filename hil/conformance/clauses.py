"""Clauses of docs/protocol.md and their outcomes: what ``hil conformance`` reports.

A clause is one rule of the protocol page a DUT must keep, with the section that states
it. Checking it gives one :class:`Outcome` per subject (a parameter, a controller, an
estimator, or the clause itself). An outcome is PASS or FAIL only when it was checked;
a clause the DUT does not claim (a parameter outside its IDENT_CAPS, a controller it was
not built with) is NOT CLAIMED, one that cannot be seen on this link or DUT (a bad CRC
on CAN, STOP of a board) is NOT APPLICABLE, one left out at the user's request
(``--quick``) is SKIPPED. None of these three ever counts as passed.
"""

from __future__ import annotations

from dataclasses import dataclass

PASS, FAIL = "PASS", "FAIL"
NOT_CLAIMED, NOT_APPLICABLE, SKIPPED = "NOT CLAIMED", "NOT APPLICABLE", "SKIPPED"
VERDICTS = (PASS, FAIL, NOT_CLAIMED, NOT_APPLICABLE, SKIPPED)


@dataclass(frozen=True)
class Clause:
    key: str              # "params.readback"
    section: str          # where docs/protocol.md states it: "§1 Configuration messages"
    title: str            # what a conforming DUT does, one line
    family: str           # handshake, parameters, configuration, periods, frames, session,
                          # controllers, estimators, timing
    #: takes long (the idle time-out): left out with --quick
    slow: bool = False


@dataclass(frozen=True)
class Outcome:
    clause: Clause
    verdict: str
    detail: str = ""
    subject: str = ""     # the parameter, controller or estimator, if the clause has several

    @property
    def line(self) -> str:
        what = self.clause.key + (f"[{self.subject}]" if self.subject else "")
        return (f"{self.verdict:<14} {what:<34} {self.clause.section}: "
                f"{self.detail or self.clause.title}")

    def as_dict(self) -> dict:
        return {"clause": self.clause.key, "subject": self.subject, "verdict": self.verdict,
                "section": self.clause.section, "family": self.clause.family,
                "title": self.clause.title, "detail": self.detail}


def _c(key, section, title, family, slow=False) -> Clause:
    return Clause(key, section, title, family, slow)


HELLO = _c("hello.ident", "§1 HELLO / IDENT",
           "every HELLO is answered by IDENT: version 1 or 2, a 4-character ASCII name",
           "handshake")
CAPS = _c("hello.caps_build", "§1 IDENT_CAPS / IDENT_BUILD",
          "a version-2 IDENT is followed by IDENT_CAPS and IDENT_BUILD (ASCII, 0x00-padded)",
          "handshake")
DEFAULTS = _c("params.power_on", "§1 Parameters",
              "at power-on every parameter holds the table's default", "parameters")
READBACK = _c("params.readback", "§1 Configuration messages",
              "PARAM_SET is answered by PARAM_VALUE with the bytes written, PARAM_GET reads "
              "them back bit for bit", "parameters")
REFUSED = _c("params.refused", "§1 Configuration messages",
             "a value out of range → NACK OUT_OF_RANGE, NaN/∞ or an unknown enum code → NACK "
             "BAD_VALUE, non-zero bytes beyond a narrow type → refused; the old value kept",
             "parameters")
UNKNOWN = _c("params.unknown_id", "§1 Configuration messages",
             "PARAM_SET and PARAM_GET of an id the DUT does not have → NACK UNKNOWN_PARAM",
             "parameters")
LAMBDA = _c("config.lambda_rule", "§1 Configuration messages; §3 step 2",
            "going from (λω, λi) = (1, 0) to (0, 1) configures without a NACK; (0, 0) is "
            "refused naming the rule, nothing of it applied", "configuration")
RESET = _c("session.reset", "§3 Session, step 3",
           "RESET returns the controller to its power-on state (the same samples get the "
           "same answers) and keeps the settings", "session")
ANSWER = _c("periods.answer", "§2 One control period",
            "a complete sample gets one ACTUATION with its seq, a state 0 … 7, horizon ≥ 1",
            "periods")
RESEND = _c("periods.resend", "§2 One control period",
            "a re-sent period gets the stored answer, and the controller is not run again",
            "periods")
INCOMPLETE = _c("periods.incomplete", "§2 One control period",
                "a sample missing its SENSOR_POS gets no answer; the complete re-send does",
                "periods")
TRIPPED = _c("periods.tripped", "§1 SENSOR_POS",
             "a SENSE_TRIPPED sample is answered, if at all, V0 with ACT_FAULT, until RESET",
             "periods")
BAD_CRC = _c("frames.bad_crc", "§6 Error handling",
             "a frame with a bad CRC is dropped (the sample it belonged to stays incomplete)",
             "frames")
TRUNCATED = _c("frames.truncated", "§6 Error handling",
               "a truncated frame is dropped (the sample it belonged to stays incomplete)",
               "frames")
LOOP_TIME = _c("timing.loop_time", "§1 ACTUATION",
               "loop_time_100ns = floor(ns / 100) saturating at 0xFFFF, ACT_OVERRUN exactly "
               "when the loop time exceeds Ts", "timing")
CONTROLLER = _c("controllers.run", "docs/controllers.md",
                "each controller in controller_mask runs a short E7 as the model target does",
                "controllers")
ESTIMATOR = _c("estimators.run", "docs/controllers.md (speed estimators)",
               "each speed estimator the DUT accepts runs a short E7 as the model target does",
               "estimators")
IDEAL = _c("sensing.ideal", "§1 TRUTH_*",
           "ideal sensing (TRUTH_* frames) runs a short E1 as the model target does",
           "controllers")
PROTECTION = _c("protection.reaction", "§1 Drive protection",
                "each check (over-current, no motion, DC-link under / over-voltage) trips in "
                "the sample the model target's does, with its code, in an F1–F4 fault run",
                "protection")
STOP = _c("session.stop", "§3 Session, step 6", "CONTROL STOP: the DUT process exits with status 0",
          "session")
IDLE = _c("session.idle_timeout", "§3 Session, step 6",
          "a DUT process that hears nothing for its idle time-out exits", "session", slow=True)

#: every clause, in the order they are checked and reported
CLAUSES = (HELLO, CAPS, DEFAULTS, READBACK, REFUSED, UNKNOWN, LAMBDA, RESET, ANSWER, RESEND,
           INCOMPLETE, TRIPPED, BAD_CRC, TRUNCATED, LOOP_TIME, CONTROLLER, ESTIMATOR, IDEAL,
           PROTECTION, STOP, IDLE)
BY_KEY = {c.key: c for c in CLAUSES}
