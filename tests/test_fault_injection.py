"""Fault injection on the real link: every dropped, corrupted, duplicated, delayed or
reordered frame is detected — retried or counted — within a bounded time.

The faults come from :class:`drivers.faulty_link.FaultyLink` (``EmulatedOptions.faults``),
wrapped around the real pty serial link to the real simulated DSP process. The tests
replace ``drivers.faulty_link.FaultyLink`` by a subclass that also records, in order,
every frame it sends and receives with the fault drawn for it, so that each injected
fault can be traced to what the bench did about it (a retry, a stale count, a late period).

* **Lockstep**: the run completes, its switching sequence equals the model target's bit
  for bit, no retry happens without a fault behind it, every first attempt that lost a
  frame is retried, every extra answer is counted as stale.
* **Real time at 1 kHz** (slow enough for this host): with the DSP's answers dropped on
  receive, the late periods logged in the MCAP file equal the injected drops plus the
  answers that arrived late on their own (none on an idle host), and every period whose
  answer was dropped is one of them.

Figures (``record_property``) feed ``benchmarks/reliability_report.py``.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import Counter

import numpy as np
import pytest

import drivers.faulty_link as faulty_link
from drivers.faulty_link import FaultSpec, FaultyLink
from drivers.protocol import Actuation, Reference, SensorCur, SensorPos, seq16
from hil.dut.dut_process import DutOptions
from hil.targets.emulated import EmulatedOptions, run_emulated
from hil.plan.experiments import EXPERIMENTS
from hil.targets.model import run_once
from hil.run.log_run import write_run_log
from runrecord import read_run

from helpers import fake_dut, plant_1khz_unprotected

#: The lockstep tests count re-sends exactly against a 30 ms response time-out. A host
#: stall that long (another xdist worker's load) adds a retry that no fault caused; the
#: wire log tells it apart (an answer that came after its time-out: ``slow_retries``), so
#: those tests hold on a busy host and run beside the others. The real-time tests depend
#: on the host keeping time and run alone (``@pytest.mark.timing``, tests/parallel_suite.py).

E1, E7 = EXPERIMENTS["E1"], EXPERIMENTS["E7"]
TIMEOUT_S = 0.03          # lockstep response timeout per attempt: the DSP answers in ~0.2 ms,
                          # so a fault times out; a host stall longer than this (25 ms seen
                          # under load) makes a slow retry, which check_lockstep_accounting
                          # tells apart
RETRIES = 8


def short(exp, seconds):
    return dataclasses.replace(exp, duration_s=seconds)


class _Logged:
    """A FaultSpec whose every draw is written into the last entry of ``log``."""

    def __init__(self, spec: FaultSpec, log: list):
        self.spec, self.log = spec, log

    def draw(self, rng):
        fault = self.spec.draw(rng)
        self.log[-1]["fault"] = fault
        return fault


class _InnerProxy:
    """The wrapped link, seen by FaultyLink: records what reaches and leaves the wire."""

    def __init__(self, inner, owner):
        self._inner, self._owner = inner, owner

    def _recv_internal(self, timeout_s):
        msg = self._inner._recv_internal(timeout_s)
        if msg is not None:
            self._owner.log.append({"dir": "rx", "msg": msg, "fault": None,
                                    "t": time.perf_counter()})
        return msg

    def _send(self, msg):
        self._owner.wire.append(msg)
        self._inner._send(msg)

    def write_raw(self, data):
        self._owner.wire.append(("corrupted", data))
        self._inner.write_raw(data)

    def __getattr__(self, name):
        return getattr(self._inner, name)


class RecordingFaultyLink(FaultyLink):
    """FaultyLink + an ordered log of every frame and the fault drawn for it."""

    last: "RecordingFaultyLink | None" = None

    def __init__(self, inner, tx=None, rx=None, seed=0, only=None):
        super().__init__(inner, tx=tx, rx=rx, seed=seed, only=only)
        self.log: list[dict] = []        # {"dir": "tx"|"rx", "msg", "fault", "t"}
        self.wire: list = []             # what was really written, in order
        self.tx = _Logged(self.tx, self.log)
        self.rx = _Logged(self.rx, self.log)
        self.inner = _InnerProxy(inner, self)
        self.received_before = inner.stats.received     # the handshake's IDENT
        RecordingFaultyLink.last = self

    def _send(self, msg):
        self.log.append({"dir": "tx", "msg": msg, "fault": None, "t": time.perf_counter()})
        super()._send(msg)


@pytest.fixture
def recording(monkeypatch):
    """run_emulated imports FaultyLink when it applies the faults: give it ours."""
    monkeypatch.setattr(faulty_link, "FaultyLink", RecordingFaultyLink)
    RecordingFaultyLink.last = None
    yield
    RecordingFaultyLink.last = None


def run(exp, controller="aave", plant=None, **opts):
    return run_emulated(exp, exp.cases[0], exp.points()[0], controller, plant=plant,
                        options=EmulatedOptions(**opts))


# ------------------------------------------------------------------ analysis helpers

def attempts(log: list) -> list[dict]:
    """The bench's attempts in order: each starts with its REFERENCE (one send_batch)."""
    out = []
    for i, e in enumerate(log):
        if e["dir"] == "tx" and isinstance(e["msg"], Reference):
            out.append({"start": i, "period": None, "tx_faults": [], "rx_faults": [],
                        "frames": []})
        if not out:
            continue
        a = out[-1]
        if e["dir"] == "tx":
            a["frames"].append((type(e["msg"]).__name__, e["fault"]))
            if e["fault"]:
                a["tx_faults"].append((type(e["msg"]).__name__, e["fault"]))
            if isinstance(e["msg"], (SensorPos, SensorCur)):
                a["period"] = e["msg"].seq
        elif e["fault"]:
            a["rx_faults"].append((e["msg"].seq, e["fault"]))
    return out


def retry_events(events: list) -> Counter:
    """period → number of retries, from the run's events."""
    import re
    out = Counter()
    for ev in events:
        if ev["kind"] == "retry":
            out[int(re.search(r"for period (\d+)", ev["detail"]).group(1))] += 1
    return out


def check_lockstep_accounting(r, link: RecordingFaultyLink, n: int) -> dict:
    """The accounting every lockstep fault run must satisfy; returns the figures."""
    att = attempts(link.log)
    retries = retry_events(r.events)
    n_retries = sum(retries.values())
    injected = Counter(link.injected)
    # 1. one group of frames per attempt: n periods + one per retry
    assert len(att) == n + n_retries, (len(att), n, n_retries)
    by_period: dict[int, list] = {}
    for a in att:
        by_period.setdefault(a["period"], []).append(a)
    assert sorted(by_period) == list(range(n))
    loss = {"drop", "corrupt"}
    known_bug: list = []    # stays empty: kept for the report script's column
    slow_retries = 0
    for k, tries in by_period.items():
        # 2. every attempt but the last of a period was retried, the last one succeeded
        assert len(tries) == retries[k] + 1, (k, len(tries), retries[k])
        # 3. a first attempt that lost a frame on the way out is always retried (the DSP
        #    consumes REFERENCE/TRUTH with the SENSOR_POS that follows them, so a lost
        #    one can never be replaced by a re-sent period's)
        lost = [(m, f) for m, f in tries[0]["tx_faults"] if f in loss]
        if lost and retries[k] == 0:
            raise AssertionError(f"period {k}: lost frame {lost} went unnoticed")
        # 4. no retry without an injected fault in that attempt (or one held over from
        #    the attempt before it — for a first attempt, the previous period's last one,
        #    whose delayed frame is sent or received during this one): nothing else makes
        #    this bench miss an answer
        #    — or a slow answer: attempt i was answered, only after its timeout (host
        #    stall), so two answers for k arrive after attempt i + 1 began (the late one,
        #    counted stale, and the re-answer). Slow is not lost; it is counted apart.
        for i, a in enumerate(tries[:-1]):
            here = a["tx_faults"] or a["rx_faults"]
            prev = tries[i - 1] if i > 0 else (by_period[k - 1][-1] if k > 0 else None)
            before = prev is not None and bool(prev["tx_faults"] or prev["rx_faults"])
            answers_after = sum(1 for e in link.log[tries[i + 1]["start"]:]
                                if e["dir"] == "rx" and isinstance(e["msg"], Actuation)
                                and e["msg"].seq == seq16(k))
            slow = not (here or before) and answers_after >= 2
            slow_retries += slow
            assert here or before or slow, f"period {k} attempt {i + 1} retried with no fault"
    # 5. a period none of whose answers got through its first attempt (each dropped or
    #    held back on receive) is retried
    for k, tries in by_period.items():
        a0 = tries[0]
        end = tries[1]["start"] if len(tries) > 1 else len(link.log)
        answers = [e["fault"] for e in link.log[a0["start"]:end]
                   if e["dir"] == "rx" and isinstance(e["msg"], Actuation)
                   and e["msg"].seq == seq16(k)]
        if answers and all(f not in (None, "duplicate") for f in answers):
            assert retries[k] >= 1, f"period {k}: its answers were {answers}, no retry"
    # 6. every answer that reached the bench was used once or counted as stale
    s = r.link_stats
    arrived = sum(1 for e in link.log if e["dir"] == "rx")
    delivered = arrived - injected["rx_drop"] + injected["rx_duplicate"] \
        - len(link._rx_held) - len(link._rx_ready)
    got = s["received"] - link.received_before
    assert got == delivered, (got, delivered)
    assert s["stale"] == got - n, (s["stale"], got, n)
    # 7. bounded time: the retries' timeouts plus a generous per-period allowance
    assert r.host_wall_s < n_retries * TIMEOUT_S + n * 2e-3 + 5.0, r.host_wall_s
    return {"periods": n, "attempts": len(att), "retries": n_retries, "stale": s["stale"],
            "injected": dict(injected), "host_wall_s": round(r.host_wall_s, 3),
            "retried_periods": len(retries),
            "undetected_known_bug_periods": known_bug,
            "slow_retries": slow_retries,
            "first_attempt_losses": sum(1 for t in by_period.values()
                                        if loss & {f for _, f in t[0]["tx_faults"]})}


def record(record_property, name: str, figures: dict) -> None:
    record_property("faults", json.dumps({"name": name, **figures}))
    print(f"\n{name}: {figures}")


# ------------------------------------------------------------------ lockstep

@pytest.fixture(scope="module")
def e1_model():
    exp = short(E1, 0.05)
    return exp, run_once(exp, exp.cases[0], exp.points()[0], "aave")


TX_MIX = FaultSpec(drop=0.01, corrupt=0.01, duplicate=0.01, delay=0.01, reorder=0.01)
RX_MIX = FaultSpec(drop=0.02, corrupt=0.01, duplicate=0.02, delay=0.02, reorder=0.01)


def test_lockstep_mixed_tx_and_rx_faults_are_all_detected_and_the_run_is_exact(
        recording, e1_model, record_property):
    """E1 (ideal sensing: 7 frames down, 1 up per period), every fault kind both ways."""
    exp, model = e1_model
    t0 = time.monotonic()
    r = run(exp, faults=(TX_MIX, RX_MIX, 11), retries=RETRIES, response_timeout_s=TIMEOUT_S)
    wall = time.monotonic() - t0
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    np.testing.assert_array_equal(r.data["applied_state"], model.data["applied_state"])
    link = RecordingFaultyLink.last
    assert r.link_stats["faults_injected"] == dict(link.injected)
    for kind in ("tx_drop", "tx_corrupt", "tx_duplicate", "tx_delay", "tx_reorder",
                 "rx_drop", "rx_duplicate", "rx_delay"):
        assert link.injected[kind] > 0, f"no {kind} injected: the test proves nothing"
    figures = check_lockstep_accounting(r, link, model.periods_done)
    figures["digest_equal"] = True
    figures["wall_s"] = round(wall, 2)
    record(record_property, "lockstep E1 serial, tx+rx mix", figures)


@pytest.mark.parametrize("kind", ["drop", "corrupt", "duplicate", "delay", "reorder"])
def test_lockstep_each_tx_fault_kind(recording, kind, record_property):
    """One kind at a time on the way to the DUT (E7: realistic sensing, 3 frames down)."""
    exp = short(E7, 0.03)
    model = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = run(exp, faults=(FaultSpec(**{kind: 0.05}), FaultSpec(), 5), retries=RETRIES,
            response_timeout_s=TIMEOUT_S)
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    link = RecordingFaultyLink.last
    assert link.injected[f"tx_{kind}"] > 0 and set(link.injected) == {f"tx_{kind}"}
    figures = check_lockstep_accounting(r, link, model.periods_done)
    slow = figures["slow_retries"]          # answers a host stall made late: not faults
    if kind in ("drop", "corrupt"):
        # every lost frame costs its period an attempt (two losses may share one)
        assert 1 <= figures["retries"] - slow <= link.injected[f"tx_{kind}"]
    if kind == "duplicate":
        # a duplicated SENSOR_CUR makes the DSP answer twice: the extra one is stale
        # (as is the late answer of each slow retry)
        dup_cur = sum(1 for e in link.log if e["dir"] == "tx" and e["fault"] == "duplicate"
                      and isinstance(e["msg"], SensorCur))
        assert r.link_stats["stale"] == dup_cur + slow and figures["retries"] == slow
    record(record_property, f"lockstep E7 serial, tx {kind} 5 %", figures)


@pytest.mark.parametrize("kind", ["drop", "duplicate", "delay"])
def test_lockstep_each_rx_fault_kind_is_counted_exactly(recording, kind, record_property):
    """Faults on the DUT's answers: each costs exactly one retry (drop, delay) or one
    stale count (duplicate, delay: the held answer arrives after the re-sent one)."""
    exp = short(E7, 0.03)
    model = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = run(exp, faults=(FaultSpec(), FaultSpec(**{kind: 0.05}), 9), retries=RETRIES,
            response_timeout_s=TIMEOUT_S)
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    link = RecordingFaultyLink.last
    n_inj = link.injected[f"rx_{kind}"]
    assert n_inj > 0 and set(link.injected) == {f"rx_{kind}"}
    figures = check_lockstep_accounting(r, link, model.periods_done)
    unread = len(link._rx_held) + len(link._rx_ready)
    slow = figures["slow_retries"]    # each: one retry and one stale answer, no fault
    if kind == "drop":
        assert figures["retries"] == n_inj + slow and figures["stale"] == slow
    elif kind == "duplicate":
        assert figures["retries"] == slow and figures["stale"] == n_inj - unread + slow
    else:
        assert figures["retries"] == n_inj + slow and figures["stale"] == n_inj - unread + slow
    record(record_property, f"lockstep E7 serial, rx {kind} 5 %", figures)


def test_an_answer_later_than_its_time_out_is_a_slow_retry_not_a_fault(recording,
                                                                      record_property):
    """What a host stall does, made on purpose: a DUT that answers every 40th answer
    50 ms late (past the 30 ms time-out), no fault injected. Each such answer costs its
    period one retry and one stale answer, and the accounting calls that retry slow —
    the allowance the counts above make for a busy host."""
    exp = short(E7, 0.03)
    model = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = run(exp, faults=(FaultSpec(), FaultSpec(), 1), retries=RETRIES,
            response_timeout_s=TIMEOUT_S,
            dut=DutOptions(dut_cmd=fake_dut("--late-every 40 --late-s 0.05")))
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    link = RecordingFaultyLink.last
    assert not link.injected
    figures = check_lockstep_accounting(r, link, model.periods_done)
    assert figures["slow_retries"] >= model.periods_done // 40 - 1, figures
    assert figures["retries"] == figures["slow_retries"] == figures["stale"]
    record(record_property, "lockstep E7 serial, an answer 50 ms late every 40", figures)


# ------------------------------------------------------------------ real time, 1 kHz

RT_PLANT = plant_1khz_unprotected()
RT_SECONDS = 2.0
#: above this fraction of late periods without faults the host is too busy to say
#: anything (below it the per-period accounting still holds exactly: late answers are told
#: apart from dropped ones on the wire)
RT_MAX_BASELINE_LATE = 0.5


def answer_timing(link: RecordingFaultyLink, n: int):
    """Per period, from the wire log: was its answer dropped, read only after the bench
    had moved on (sent the next period: late on its own), or never seen at all?"""
    dropped = np.zeros(n, bool)
    late_own = np.zeros(n, bool)
    seen = np.zeros(n, bool)
    period = -1                                  # the period the bench is in
    for e in link.log:
        if e["dir"] == "tx" and isinstance(e["msg"], SensorPos):
            period = e["msg"].seq
        elif e["dir"] == "rx" and isinstance(e["msg"], Actuation):
            k = e["msg"].seq
            seen[k] = True
            if e["fault"] == "drop":
                dropped[k] = True
            elif k < period:
                late_own[k] = True
    return dropped, late_own, seen


@pytest.mark.timing
def test_realtime_dropped_answers_are_exactly_the_late_periods_in_the_log(
        recording, tmp_path, record_property):
    """1 kHz real time, E7; the DSP's ACTUATIONs dropped on receive at 2 % (after the
    handshake the bench receives nothing else, so the drops hit ACTUATION only).

    A period is late when its answer is not in by its deadline. With drops only, every
    answer is on time, dropped, or late on its own (read only after the bench sent the
    next period). The wire log tells which, per period; the MCAP log's late periods must
    be exactly the dropped ones plus the late-on-their-own ones, and their count the
    injected count plus those. On this bench the DSP's first few answers are always late
    on their own (test_bug_dsp_first_sample_pays_the_compilation); on an idle host there
    are no others, so late − (start-up) = injected."""
    exp = short(E7, 1.0)
    base = run(exp, plant=RT_PLANT, timing="realtime")
    assert base.error is None, base.error
    base_late = int(base.data["late"].sum())
    if base_late > RT_MAX_BASELINE_LATE * base.periods_done:
        pytest.skip(f"this host does not keep 1 kHz real time now: {base_late} of "
                    f"{base.periods_done} periods late without any fault")
    exp = short(E7, RT_SECONDS)
    t0 = time.monotonic()
    r = run(exp, plant=RT_PLANT, timing="realtime",
            faults=(FaultSpec(), FaultSpec(drop=0.02), 3))
    wall = time.monotonic() - t0
    assert r.error is None and r.trip is None and r.complete, r.error or r.trip
    assert wall < RT_SECONDS + 10
    link = RecordingFaultyLink.last
    injected = link.injected["rx_drop"]
    assert injected > 10 and set(link.injected) == {"rx_drop"}
    # the log, as written and read back
    log = write_run_log(r, exp, tmp_path / "rt.mcap")
    log.finish()
    rec = read_run(tmp_path / "rt.mcap")
    assert rec.complete
    late = rec.data["late"].astype(bool)
    n = r.periods_done
    assert late.size == n
    assert int(late.sum()) == r.metrics["late_periods"] == r.link_stats["late"]
    dropped, late_own, seen = answer_timing(link, n)
    assert int(dropped.sum()) == injected
    # the answers of the last periods may still be on their way when the run ends (a
    # host stall near the end: CI saw 3): a short trailing run, never a gap mid-run
    unseen = np.nonzero(~seen)[0]
    assert np.array_equal(unseen, np.arange(n - unseen.size, n)) \
        and unseen.size <= max(1, n // 100), f"periods never answered: {unseen}"
    expect = dropped | late_own
    expect[unseen] = late[unseen]
    mismatch = np.nonzero(late != expect)[0]
    assert mismatch.size == 0, f"late in the log but not dropped/late on the wire (or the " \
                               f"reverse) at periods {mismatch[:20]}"
    own = int((late_own & ~dropped).sum())
    assert int(late.sum()) == injected + own + int((late & ~seen).sum())
    # the bench's own count of answers that came after their deadline agrees
    assert r.link_stats["stale"] == own
    # every late period has its event, counted even where the event list (the latest
    # 1000) had to drop the oldest; each event kept in the log is a late period's
    assert r.link_stats["events_by_kind"]["late"] == int(late.sum())
    kept = sum(1 for ev in rec.events if ev["kind"] == "late")
    assert kept <= int(late.sum())
    assert kept + r.link_stats["events_dropped"] >= int(late.sum())
    k = np.nonzero(late)[0]
    k = k[k > 0]
    np.testing.assert_array_equal(rec.data["chosen_state"][k], rec.data["chosen_state"][k - 1])
    startup = int(np.argmax(~late_own)) if late_own.any() else 0   # leading run of own-late
    own_after_startup = int(late_own[startup:].sum())
    record(record_property, "realtime 1 kHz E7 serial, rx drop 2 %",
           {"periods": n, "injected": {"rx_drop": injected}, "late_in_mcap": int(late.sum()),
            "late_on_their_own": own, "of_which_dsp_startup": startup,
            "late_on_their_own_after_startup": own_after_startup,
            "late_minus_startup_equals_injected": int(late.sum()) - startup == injected,
            "baseline_late_without_faults": base_late, "wall_s": round(wall, 2)})


# ------------------------------------------------------------------ bugs found

def _dsp(sensing="ideal"):
    from drivers.protocol import FLAG_LOCKSTEP, FLAG_TRUTH, Command, Control, Hello
    from dsp_sim.controllers.settings import ControllerParams
    from dsp_sim.process import SimulatedDsp
    dsp = SimulatedDsp(ControllerParams(sensing=sensing))
    dsp.handle(Hello(flags=FLAG_LOCKSTEP | (FLAG_TRUTH if sensing == "ideal" else 0)))
    dsp.handle(Control(command=Command.RESET))
    return dsp


def _group(k, theta_ref, omega):
    from drivers.protocol import TruthId, TruthIq, TruthOmega, TruthTheta
    return [Reference(theta_ref), TruthTheta(0.01 * k), TruthOmega(omega), TruthId(0.0),
            TruthIq(0.0), SensorPos(seq=k, encoder_count=k), 
            SensorCur(seq=k, adc_a=2048, adc_b=2048, vdc_dv=5400)]


BUG_RESEND = ("dsp_sim/process.py SimulatedDsp._compute: the re-send branch (a SENSOR_CUR whose "
              "seq equals the last answer's) returns the cached ACTUATION without clearing "
              "have_ref / truth_seen / pos_ok, so the REFERENCE and TRUTH_* frames of the "
              "re-sent period count as the next period's: if one of those is lost in the "
              "next period the DSP computes with the previous period's value and answers, "
              "and the bench never retries. Found by the mixed lockstep fault run (seed 11, "
              "period 253: TRUTH_OMEGA corrupted, computed with ω of period 252). Minimal "
              "input: group(0); group(0) again; group(1) without TRUTH_OMEGA → answered. "
              "Fix: in that branch also set self.have_ref = False; self.truth_seen = set(); "
              "self.pos_ok = False before returning self.last_answer")


@pytest.mark.parametrize("lost", ["Reference", "TruthOmega"])
def test_fixed_dsp_resend_keeps_the_resent_frames(lost):
    dsp = _dsp("ideal")
    first = [dsp.handle(m) for m in _group(0, 0.0, 1.0)][-1]
    assert isinstance(first, Actuation)
    again = [dsp.handle(m) for m in _group(0, 0.0, 1.0)][-1]   # the bench's retry
    assert again == first and dsp.periods == 1                  # cached, not recomputed
    nxt = [m for m in _group(1, 0.5, 2.0) if type(m).__name__ != lost]
    replies = [dsp.handle(m) for m in nxt]
    assert replies[-1] is None, f"sample 1 without its {lost} was computed (with the " \
                                "previous period's value) and answered"


BUG_WARMUP = ("dsp_sim/process.py main(): the warm-up (a SENSOR_POS and a SENSOR_CUR with no "
              "REFERENCE before them) is no longer a complete sample since the DSP computes "
              "only complete ones, so controller_step is never called before the first "
              "frame and the first real sample pays numba's cache load (≈ 3 ms of "
              "loop_time, ≈ 5 late periods at the start of a 1 kHz real-time run, "
              "≈ 50 at 10 kHz). Fix: warm.handle(Reference(0.0)) before the SENSOR_POS. "
              "Bench side, same effect: run_emulated's first emu.step and load_torque_at "
              "happen inside the paced loop (≈ 4 ms on a process's first real-time run); "
              "fix: step a throw-away PlantEmulator(plant_cfg, case.load) once and call "
              "load_torque_at before t0 in _realtime")


@pytest.mark.timing
def test_fixed_dsp_first_sample_pays_the_compilation():
    """The DSP's own loop time for its first sample, against the real `hil dsp-sim`."""
    exp = short(E7, 0.002)
    r = run(exp)
    assert r.complete, r.error
    lt = r.data["loop_time_dut_us"]
    print(f"\nDSP loop time, first sample {lt[0]:.0f} µs, then median "
          f"{np.median(lt[1:]):.1f} µs")
    assert lt[0] < 500, f"first sample took {lt[0]:.0f} µs (then {np.median(lt[1:]):.1f})"
