"""Check a DUT against every clause of docs/protocol.md: :func:`check_conformance`.

The DUT is reached exactly as a test run reaches it (the target factory: the simulated
DSP, the C firmware's host or PIL build, a program of the user's, a board), always in
lockstep, so every answer can be waited for. The order matters and is fixed: power-on
defaults first (nothing written yet), then the frame-by-frame clauses, then the short
runs, then STOP and, unless ``quick``, the idle time-out on a fresh DUT process.
"""

from __future__ import annotations

import subprocess
import time
from dataclasses import dataclass, field
from importlib import metadata

from drivers.protocol import FLAG_LOCKSTEP, Command, Control
from plant_rt.params import PlantConfig

from hil.conformance import clauses as C
from hil.conformance.clauses import FAIL, NOT_APPLICABLE, PASS, SKIPPED, Outcome
from hil.conformance.probe import Probe
from hil.conformance.run_checks import (check_controllers, check_estimators, check_ideal,
                                        check_protection, main_controller)
from hil.conformance.stream import ModelStream
from hil.conformance import wire_checks as W
from hil.dut.dut_process import DutSession
from hil.run.code_version import code_version


#: the period clauses replay E7 from here (0.03 s in: the motor moves)
PERIODS_FROM = 300


@dataclass
class ConformanceResult:
    target: str
    link: str
    dut: str = "?"
    build: str = "?"
    outcomes: list = field(default_factory=list)
    started: str = ""
    wall_s: float = 0.0
    itae_tolerance: float = 0.0
    quick: bool = False

    @property
    def failed(self) -> list:
        return [o for o in self.outcomes if o.verdict == FAIL]

    @property
    def passed(self) -> bool:
        """Every claimed clause checked passed (and at least one was checked)."""
        return not self.failed and any(o.verdict == PASS for o in self.outcomes)

    def counts(self) -> dict:
        return {v: sum(o.verdict == v for o in self.outcomes) for v in C.VERDICTS}

    def as_dict(self) -> dict:
        return {"dut": self.dut, "build": self.build, "target": self.target,
                "link": self.link, "bench": bench_version(), "started": self.started,
                "wall_s": round(self.wall_s, 2), "itae_tolerance": self.itae_tolerance,
                "quick": self.quick, "passed": self.passed, "counts": self.counts(),
                "outcomes": [o.as_dict() for o in self.outcomes]}


def bench_version() -> str:
    try:
        version = metadata.version("pmsm-hil")
    except metadata.PackageNotFoundError:
        version = "?"
    return f"pmsm-hil {version} (code {code_version()})"


def check_conformance(target, *, quick: bool = False, itae_tolerance: float = 0.0,
                      idle_timeout_s: float = 30.0, progress=None) -> ConformanceResult:
    """Every clause against the DUT of ``target`` (an EmulatedTarget that keeps its DUT,
    as the target factory makes them). ``progress(outcome)`` is called per outcome."""
    t0 = time.monotonic()
    result = ConformanceResult(target=target.name, link=target.link,
                               started=time.strftime("%Y-%m-%d %H:%M:%S %Z"),
                               itae_tolerance=itae_tolerance, quick=quick)

    def add(outcomes):
        for o in outcomes:
            result.outcomes.append(o)
            if progress is not None:
                progress(o)

    stream_ts = PlantConfig().ts_s           # the control period every experiment runs at
    # power-on is known only for a DUT process started here, not for one that earlier
    # runs of the session configured, nor for a board
    fresh = target.kept_dut is None
    dut = target.dut_session(stream_ts, FLAG_LOCKSTEP)
    result.dut, result.build = dut.firmware, dut.build or "—"
    probe = Probe(dut)
    started = fresh and dut.proc is not None
    outcomes, caps = W.check_handshake(probe)
    add(outcomes)
    if caps is None:
        rest = [c for c in C.CLAUSES if c not in (C.HELLO, C.CAPS)]
        add(Outcome(c, NOT_APPLICABLE, "no IDENT_CAPS: the DUT takes no settings") for c in rest)
        result.wall_s = time.monotonic() - t0
        return result
    add(W.check_power_on(probe, caps, started))
    add(W.check_parameters(probe, caps))
    add(W.check_unknown_id(probe, caps))
    add(W.check_lambda_rule(probe, caps, dut))
    stream = ModelStream("E7", main_controller(caps), periods=PERIODS_FROM + 20)
    dut.configure(stream.control)
    add(W.check_periods(probe, stream.window(PERIODS_FROM, 20)))
    add(check_controllers(target, caps, itae_tolerance))
    add(check_estimators(target, caps, itae_tolerance))
    add(check_ideal(target, caps, itae_tolerance))
    add(check_protection(target, caps))
    add([_check_stop(target, stream_ts)])
    if quick:
        add([Outcome(C.IDLE, SKIPPED, f"--quick: waits up to {idle_timeout_s:g} s")])
    else:
        add([_check_idle(target, stream_ts, idle_timeout_s)])
    result.wall_s = time.monotonic() - t0
    return result


def _check_stop(target, ts_s: float) -> Outcome:
    dut = target.dut_session(ts_s, FLAG_LOCKSTEP)
    if dut.proc is None:
        return Outcome(C.STOP, NOT_APPLICABLE, "a board: STOP lets it stop, the bench cannot "
                                               "see that")
    dut.link.send(Control(command=Command.STOP))
    try:
        code = dut.proc.wait(timeout=3.0)
    except subprocess.TimeoutExpired:
        return Outcome(C.STOP, FAIL, "the DUT process was still running 3 s after STOP")
    finally:
        target.forget_dut()     # (killed if still running); a later run starts a new one
    if code != 0:
        return Outcome(C.STOP, FAIL, f"the DUT process exited with status {code} after STOP "
                                     "(expected 0)")
    return Outcome(C.STOP, PASS, "exited with status 0")


def _check_idle(target, ts_s: float, idle_timeout_s: float) -> Outcome:
    if target.options.dut.link_spec is not None:
        return Outcome(C.IDLE, NOT_APPLICABLE, "a board has no process to exit")
    with DutSession(target.options.dut, ts_s, FLAG_LOCKSTEP) as dut:
        t0 = time.monotonic()
        try:
            code = dut.proc.wait(timeout=idle_timeout_s + 5.0)
        except subprocess.TimeoutExpired:
            return Outcome(C.IDLE, FAIL, f"still running {idle_timeout_s + 5:g} s after the "
                                         f"last frame (its idle time-out: {idle_timeout_s:g} s, "
                                         "--idle-timeout-s)")
        waited = time.monotonic() - t0
    return Outcome(C.IDLE, PASS, f"exited (status {code}) {waited:.1f} s after the last frame")
