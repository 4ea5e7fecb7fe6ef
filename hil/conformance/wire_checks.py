"""The clauses checked frame by frame: handshake, parameters, configuration, periods,
broken frames, loop time.

Each check takes a :class:`Probe` (and what it needs) and returns outcomes. The expected
NACK reason of a refused value is the reference DUT's own rule
(:func:`dsp_sim.controllers.wire_parameters.refusal`), the one docs/protocol.md states.
"""

from __future__ import annotations

import math

from drivers.protocol import (ACT_FAULT, ACT_OVERRUN, FLAG_LOCKSTEP, PARAM_SLOTS,
                              SENSE_TRIPPED, Committed, MsgId, Nack, NackReason, NackRule,
                              ParamGet, ParamSet, ParamValue)

from dsp_sim.controllers import wire_parameters as P
from dsp_sim.controllers.settings import ControllerParams
from hil.conformance import clauses as C
from hil.conformance.clauses import FAIL, NOT_APPLICABLE, NOT_CLAIMED, PASS, Outcome
from hil.conformance.probe import SILENCE_S
from hil.errors import DutCannotConfigure, DutConfigMismatch


def claimed(caps, p) -> bool:
    return caps is not None and bool(caps.param_mask >> p.pid & 1)


# --------------------------------------------------------------------------- handshake
def check_handshake(probe) -> tuple[list[Outcome], object]:
    """HELLO twice: both answered with IDENT (+ IDENT_CAPS + IDENT_BUILD for v2)."""
    out, caps = [], None
    answers = [probe.hello(FLAG_LOCKSTEP) for _ in range(2)]
    idents = [a[0] for a in answers]
    if any(i is None for i in idents):
        out.append(Outcome(C.HELLO, FAIL, f"HELLO {idents.index(None) + 1} of 2 got no IDENT"))
        return out, None
    ident = idents[0]
    name = bytes(ident.name).rstrip(b"\0")
    if ident.version not in (1, 2):
        out.append(Outcome(C.HELLO, FAIL, f"IDENT version {ident.version} (1 or 2 allowed)"))
    elif not (1 <= len(name) <= 4 and all(32 <= b < 127 for b in name)) or \
            any(bytes(ident.name)[len(name):]):
        out.append(Outcome(C.HELLO, FAIL, f"IDENT name {bytes(ident.name)!r} is not 1–4 "
                                          "printable ASCII characters padded with 0x00"))
    else:
        out.append(Outcome(C.HELLO, PASS, f"both HELLOs answered: {ident.firmware}, "
                                          f"protocol {ident.version}"))
    if ident.version < 2:
        out.append(Outcome(C.CAPS, NOT_CLAIMED, "a version-1 DUT sends no IDENT_CAPS"))
        return out, None
    missing = [f"HELLO {n + 1}: no {what}" for n, (_, c, b) in enumerate(answers)
               for what, m in (("IDENT_CAPS", c), ("IDENT_BUILD", b)) if m is None]
    build = answers[0][2]
    if missing:
        out.append(Outcome(C.CAPS, FAIL, "; ".join(missing)))
    else:
        caps = answers[0][1]
        text = bytes(build.build).rstrip(b"\0")
        if not all(32 <= b < 127 for b in text) or any(bytes(build.build)[len(text):]):
            out.append(Outcome(C.CAPS, FAIL, f"IDENT_BUILD {bytes(build.build)!r} is not "
                                             "ASCII padded with 0x00"))
        elif bytes(caps.reserved) != bytes(len(caps.reserved)):
            out.append(Outcome(C.CAPS, FAIL, f"IDENT_CAPS reserved bytes "
                                             f"{bytes(caps.reserved).hex()} are not 0"))
        else:
            out.append(Outcome(C.CAPS, PASS, f"param_mask 0x{caps.param_mask:08x}, "
                                             f"controller_mask 0x{caps.controller_mask:02x}, "
                                             f"features 0x{caps.features:02x}, build "
                                             f"{build.text!r}"))
    return out, caps


# --------------------------------------------------------------------------- parameters
def _held(probe, p):
    answer = probe.request(ParamGet(pid=p.pid))
    return answer.value if isinstance(answer, ParamValue) else None


def _write(probe, caps, pid: int, raw: bytes):
    """PARAM_SET (+ COMMIT for a DUT that stages): (answer to the SET, answer to COMMIT)."""
    answer = probe.request(ParamSet(pid=pid, value=raw))
    committed = probe.commit() if caps.commits and isinstance(answer, ParamValue) else None
    return answer, committed


def check_power_on(probe, caps, started: bool) -> list[Outcome]:
    if not started:
        return [Outcome(C.DEFAULTS, NOT_APPLICABLE, "the DUT was not started for this check "
                                                    "(a board, or a DUT earlier runs "
                                                    "configured): its power-on state is "
                                                    "not known")]
    wrong = []
    for p in P.PARAMETERS:
        if claimed(caps, p):
            raw = _held(probe, p)
            if raw != P.encode_value(p, p.default):
                wrong.append(f"{p.name} = {P.shown(p, raw) if raw else 'no answer'} "
                             f"(default {p.default!r})")
    if wrong:
        return [Outcome(C.DEFAULTS, FAIL, "; ".join(wrong))]
    return [Outcome(C.DEFAULTS, PASS, "every claimed parameter reads its default")]


def probe_value(p, caps):
    """A valid value other than the default; for an f64 one a binary32 cannot hold (a
    port that keeps a setting as a 32-bit float fails the readback)."""
    d = p.default
    if p.type == "enum":
        for name, code in p.choices:
            if name != d and (p.name != "controller" or caps.controller_mask >> code & 1):
                return name
        return d
    if p.type == "f64":
        v = d * (1 + 2.0 ** -40) if d else 2.0 ** -30
    else:
        v = d + 1
    if P.refusal(p, P.encode_value(p, v)) is not None:
        v = d * (1 - 2.0 ** -40) if p.type == "f64" else d - 1
    return v


def refusal_cases(p) -> list[tuple[str, bytes]]:
    """(label, raw) a DUT must refuse, each with the reason refusal() gives."""
    cases = []
    rule = p.rule
    if p.type == "f64":
        for bound in ("le", "lt"):
            if bound in rule:
                cases.append((f"{p.name} = {rule[bound] * 2 + 1!r}",
                              P.encode_value(p, rule[bound] * 2 + 1)))
        for bound in ("ge", "gt"):
            if bound in rule:
                v = rule[bound] - 1.0 if rule[bound] else -1.0
                cases.append((f"{p.name} = {v!r}", P.encode_value(p, v)))
        cases.append((f"{p.name} = NaN", P.encode_value(p, math.nan)))
        cases.append((f"{p.name} = inf", P.encode_value(p, math.inf)))
    elif p.type == "enum":
        cases.append((f"{p.name} = code 0xFE", bytes([0xFE]) + bytes(7)))
    else:
        # one above the range, when the wire type can carry it (a u16 ranging to 65535
        # cannot: the byte-7 case below covers values wider than the type)
        if "le" in rule and int(rule["le"]) + 1 < 1 << (8 * P.WIDTHS[p.type]):
            cases.append((f"{p.name} = {int(rule['le']) + 1}", P.encode_value(p, int(rule["le"]) + 1)))
        low = rule.get("ge", rule.get("gt", 0) + 1 if "gt" in rule else None)
        if low is not None and low - 1 >= 0:
            cases.append((f"{p.name} = {int(low) - 1}", P.encode_value(p, int(low) - 1)))
    if p.type != "f64":
        raw = bytearray(P.encode_value(p, p.default))
        raw[7] = 0x01
        cases.append((f"{p.name} with byte 7 = 0x01", bytes(raw)))
    return [(label, raw) for label, raw in cases if P.refusal(p, raw) is not None]


def check_parameters(probe, caps) -> list[Outcome]:
    out = []
    for p in P.PARAMETERS:
        if not claimed(caps, p):
            out += [Outcome(c, NOT_CLAIMED, "not in IDENT_CAPS param_mask", p.name)
                    for c in (C.READBACK, C.REFUSED)]
            continue
        held = _held(probe, p)
        if held is None:
            out += [Outcome(C.READBACK, FAIL, "PARAM_GET not answered", p.name)]
            continue
        out.append(_readback(probe, caps, p, held))
        _write(probe, caps, p.pid, held)                       # as it was
        out.append(_refusals(probe, caps, p, held))
    return out


def _readback(probe, caps, p, held: bytes) -> Outcome:
    value = probe_value(p, caps)
    raw = P.encode_value(p, value)
    answer, committed = _write(probe, caps, p.pid, raw)
    if isinstance(answer, Nack) and answer.reason == NackReason.OUT_OF_RANGE:
        # a DUT may support a narrower range: then its default must still read back
        answer, committed = _write(probe, caps, p.pid, held)
        raw, value = held, P.decode_value(p, held)
        note = f" (refuses {P.shown(p, P.encode_value(p, probe_value(p, caps)))}: narrower range)"
    else:
        note = ""
    if not isinstance(answer, ParamValue):
        return Outcome(C.READBACK, FAIL, f"PARAM_SET {P.shown(p, raw)}: "
                       f"{_said(answer)} (expected PARAM_VALUE)", p.name)
    if answer.value != raw:
        return Outcome(C.READBACK, FAIL, f"PARAM_SET {P.shown(p, raw)} answered PARAM_VALUE "
                       f"{P.shown(p, answer.value)}", p.name)
    if caps.commits and not isinstance(committed, Committed):
        return Outcome(C.READBACK, FAIL, f"COMMIT after {p.name}: {_said(committed)}", p.name)
    got = _held(probe, p)
    if got != raw:
        return Outcome(C.READBACK, FAIL, f"wrote {P.shown(p, raw)}, PARAM_GET reads "
                       f"{P.shown(p, got) if got else 'nothing'} ({raw.hex()} vs "
                       f"{got.hex() if got else '—'})", p.name)
    return Outcome(C.READBACK, PASS, f"{P.shown(p, raw)} written and read back{note}", p.name)


def _refusals(probe, caps, p, held: bytes) -> Outcome:
    wrong, done = [], []
    for label, raw in refusal_cases(p):
        want = P.refusal(p, raw)
        answer = probe.request(ParamSet(pid=p.pid, value=raw))
        if not (isinstance(answer, Nack) and answer.reason == want
                and answer.pid == p.pid and answer.msg_id == 0x40 + p.pid):
            wrong.append(f"{label}: {_said(answer)} (expected NACK {want.name})")
            continue
        if caps.commits:
            probe.commit()
        if _held(probe, p) != held:
            wrong.append(f"{label}: NACKed, but the value changed")
            continue
        done.append(f"{label} → {want.name}")
    if wrong:
        return Outcome(C.REFUSED, FAIL, "; ".join(wrong), p.name)
    return Outcome(C.REFUSED, PASS, "; ".join(done) + "; value kept", p.name)


def _said(answer) -> str:
    if answer is None:
        return "no answer"
    if isinstance(answer, Nack):
        return f"NACK {answer.reason_text}" + (f" ({answer.rule_text})" if answer.rule else "")
    if isinstance(answer, ParamValue):
        return f"PARAM_VALUE {answer.value.hex()}"
    return type(answer).__name__


def check_unknown_id(probe, caps) -> list[Outcome]:
    pid = next((i for i in range(PARAM_SLOTS - 1, -1, -1) if not caps.param_mask >> i & 1),
               None)
    if pid is None:
        return [Outcome(C.UNKNOWN, NOT_APPLICABLE, "every id 0 … 31 is claimed")]
    wrong = []
    for msg in (ParamSet(pid=pid, value=bytes(8)), ParamGet(pid=pid)):
        answer = probe.request(msg)
        if not (isinstance(answer, Nack) and answer.reason == NackReason.UNKNOWN_PARAM
                and answer.pid == pid):
            wrong.append(f"{type(msg).__name__} of id {pid}: {_said(answer)}")
    if wrong:
        return [Outcome(C.UNKNOWN, FAIL, "; ".join(wrong) + " (expected NACK UNKNOWN_PARAM)")]
    return [Outcome(C.UNKNOWN, PASS, f"PARAM_SET and PARAM_GET of id {pid} → NACK "
                                     "UNKNOWN_PARAM")]


def check_lambda_rule(probe, caps, dut) -> list[Outcome]:
    lw, li = P.BY_NAME["lambda_omega"], P.BY_NAME["lambda_i"]
    if not (claimed(caps, lw) and claimed(caps, li)):
        return [Outcome(C.LAMBDA, NOT_CLAIMED, "lambda_omega or lambda_i not in param_mask")]
    base = ControllerParams()
    try:
        dut.configure(base.with_(lambda_omega=1.0, lambda_i=0.0))
        dut.configure(base.with_(lambda_omega=0.0, lambda_i=1.0))
    except (DutCannotConfigure, DutConfigMismatch) as err:
        return [Outcome(C.LAMBDA, FAIL, f"(1, 0) → (0, 1) as the bench configures it: {err}")]
    zero = P.encode_value(li, 0.0)
    if caps.commits:
        # in id order, staged: lambda_omega = 0 first is fine, the set is checked at COMMIT
        answer = probe.request(ParamSet(pid=li.pid, value=zero))
        verdict = probe.commit()
        ok = isinstance(answer, ParamValue) and isinstance(verdict, Nack) and \
            verdict.reason == NackReason.BAD_VALUE and \
            verdict.rule == NackRule.LAMBDAS_BOTH_ZERO and verdict.msg_id == MsgId.CONTROL
        how = f"lambda_i = 0 staged: {_said(answer)}; COMMIT: {_said(verdict)}"
        want = "COMMIT → NACK BAD_VALUE (LAMBDAS_BOTH_ZERO)"
    else:
        verdict = probe.request(ParamSet(pid=li.pid, value=zero))
        ok = isinstance(verdict, Nack) and verdict.reason == NackReason.BAD_VALUE
        how = f"lambda_i = 0 written: {_said(verdict)}"
        want = "NACK BAD_VALUE"
    kept = _held(probe, li) == P.encode_value(li, 1.0) and _held(probe, lw) == zero
    dut.configure(base)
    if not ok or not kept:
        return [Outcome(C.LAMBDA, FAIL, f"{how} (expected {want}"
                        + ("" if kept else "; and the held values changed") + ")")]
    style = "staged, one COMMIT" if caps.commits else \
        "first v2 (no CAP_COMMIT): the bench writes the lambda that becomes non-zero first"
    return [Outcome(C.LAMBDA, PASS, f"(1, 0) → (0, 1) configured ({style}); (0, 0) → "
                                    f"{_said(verdict)}, nothing applied")]


# --------------------------------------------------------------------------- periods
def _key(a):
    """What must repeat exactly between two runs of the same samples (not the loop time,
    which is a measurement)."""
    return None if a is None else (a.seq, a.state, a.flags & ACT_FAULT, a.horizon)


def _run(probe, stream, ks) -> list:
    return [probe.period(stream.messages(k)) for k in ks]


def check_periods(probe, stream) -> list[Outcome]:
    """Baseline, RESET, re-send, incomplete sample, tripped sample: each from RESET."""
    out = []
    n = min(20, stream.periods)
    probe.reset()
    baseline = _run(probe, stream, range(n))
    bad = [(k, a) for k, a in enumerate(baseline)
           if a is None or a.seq != k or not 0 <= a.state <= 7 or a.horizon < 1
           or a.flags & ACT_FAULT]
    if bad:
        k, a = bad[0]
        out.append(Outcome(C.ANSWER, FAIL, f"period {k}: {a or 'no ACTUATION'}"))
        return out + [Outcome(c, NOT_APPLICABLE, "no baseline: periods are not answered")
                      for c in (C.RESET, C.RESEND, C.INCOMPLETE, C.TRIPPED, C.BAD_CRC,
                                C.TRUNCATED, C.LOOP_TIME)]
    extra = probe.drain(0.05)
    if any(getattr(m, "seq", None) is not None for m in extra):
        out.append(Outcome(C.ANSWER, FAIL, f"more than one ACTUATION per sample: {extra[0]}"))
    else:
        out.append(Outcome(C.ANSWER, PASS, f"{n} periods ({stream.label}) answered once each"))
    base = [_key(a) for a in baseline]

    probe.reset()
    again = [_key(a) for a in _run(probe, stream, range(n))]
    out.append(_same(C.RESET, again, base, "after RESET the same samples got the same answers"))

    probe.reset()
    first, wrong = [], None
    for k in range(n):                   # periods 5 … 14 each sent twice
        first.append(probe.period(stream.messages(k)))
        if 5 <= k < 15:
            again = probe.period(stream.messages(k))
            if again != first[-1] and wrong is None:
                wrong = f"period {k} re-sent: {again} (stored answer {first[-1]})"
    if wrong:
        out.append(Outcome(C.RESEND, FAIL, wrong))
    else:
        out.append(_same(C.RESEND, [_key(a) for a in first], base, "periods 5 … 14 each "
                         "re-sent got the stored answer (loop time included), and every "
                         "answer as without the re-sends"))
    out.append(_incomplete(probe, stream, base, C.INCOMPLETE, lambda msgs: probe.link.send_batch(
        msgs[:-2] + msgs[-1:]), "SENSOR_POS left out"))
    if probe.serial:
        out.append(_incomplete(probe, stream, base, C.BAD_CRC, lambda msgs: (
            probe.send_bad_crc(msgs[0]), probe.link.send_batch(msgs[1:])),
            "REFERENCE with a changed byte and the old CRC"))
    else:
        out.append(Outcome(C.BAD_CRC, NOT_APPLICABLE, "on CAN the controller drops a bad CRC "
                                                      "in hardware"))
    out.append(_incomplete(probe, stream, base, C.TRUNCATED, lambda msgs: (
        probe.link.send_batch(msgs[:-2]), probe.send_truncated(msgs[-2]),
        probe.link.send_batch(msgs[-1:])), "SENSOR_POS truncated to 6 bytes"))
    out.append(_tripped(probe, stream, base))
    out.append(_loop_time(baseline + first, probe.dut.ts_s))
    return out


def _same(clause, got, want, ok_text, offset=0) -> Outcome:
    for k, (g, w) in enumerate(zip(got, want)):
        if g != w:
            return Outcome(clause, FAIL, f"period {k + offset}: (seq, state, fault, horizon) "
                                         f"= {g}, expected {w}")
    return Outcome(clause, PASS, ok_text)


def _incomplete(probe, stream, base, clause, send_broken, what) -> Outcome:
    """Periods 0 … 4, period 5 broken (no answer may come), then period 5 complete and
    6 … 9: the answers of the baseline."""
    probe.reset()
    head = [_key(a) for a in _run(probe, stream, range(5))]
    send_broken(stream.messages(5))
    early = probe.answer(5, SILENCE_S)
    if early is not None:
        return Outcome(clause, FAIL, f"{what}: period 5 was answered anyway ({early})")
    tail = [_key(a) for a in _run(probe, stream, range(5, 10))]
    return _same(clause, head + tail, base[:10], f"{what}: no answer; the complete re-send "
                                                 "and the periods after it as in the baseline")


def _tripped(probe, stream, base) -> Outcome:
    probe.reset()
    _run(probe, stream, range(5))
    answers = [probe.period(stream.messages(5, status=SENSE_TRIPPED), SILENCE_S),
               probe.period(stream.messages(6), SILENCE_S)]
    for k, a in zip((5, 6), answers):
        if a is not None and not (a.state == 0 and a.flags & ACT_FAULT):
            return Outcome(C.TRIPPED, FAIL, f"period {k} after SENSE_TRIPPED answered {a} "
                                            "(expected V0 with ACT_FAULT, or no answer)")
    probe.reset()
    after = [_key(a) for a in _run(probe, stream, range(5))]
    if after != base[:5]:
        return Outcome(C.TRIPPED, FAIL, "after RESET the DUT does not answer as before the "
                                        f"trip: {after[0]} vs {base[0]}")
    how = "no answer" if answers[0] is None else "V0 with ACT_FAULT"
    return Outcome(C.TRIPPED, PASS, f"tripped sample: {how}; the next too; RESET recovers")


def _loop_time(answers, ts_s: float) -> Outcome:
    ts_ns = int(round(ts_s * 1e9))
    for a in answers:
        over = bool(a.flags & ACT_OVERRUN)
        # loop_time_100ns = floor(ns / 100): an overrun (ns > Ts) has a field ≥ (Ts-99)/100
        if over and a.loop_time_100ns * 100 + 99 <= ts_ns or \
                not over and a.loop_time_100ns * 100 > ts_ns and a.loop_time_100ns < 0xFFFF:
            return Outcome(C.LOOP_TIME, FAIL, f"period {a.seq}: loop_time_100ns "
                           f"{a.loop_time_100ns} ({a.loop_time_100ns / 10:g} µs) with "
                           f"ACT_OVERRUN {'set' if over else 'clear'} at Ts = {ts_ns} ns")
    times = [a.loop_time_100ns / 10 for a in answers]
    if not any(times):
        return Outcome(C.LOOP_TIME, PASS, f"{len(times)} answers, loop time 0 in all (the DUT "
                                          "does not measure it)")
    return Outcome(C.LOOP_TIME, PASS, f"{len(times)} answers, loop time {min(times):g} … "
                                      f"{max(times):g} µs, ACT_OVERRUN consistent")
