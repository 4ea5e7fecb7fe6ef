"""The C reference firmware (firmware/, docs/firmware.md) proven by the bench.

Both host builds are compiled once (``hil.targets.sil_build.build``); then

(a) recorded sensor streams (plant emulator + the Python reference controller, E1 ideal
    and E7 realistic sensing) are replayed to the C binary over a real pty with the wire
    protocol: the float build chooses the Python reference's switching state in
    ≥ 99.9 % of the periods and the same horizon P in every period;
(b) the fixed-point build, in closed loop through the bench (``run_emulated``), stays
    within the E1/E2/E7 thresholds of testcases/thresholds.toml;
(c) the float build in closed loop E1 matches the ``model`` target (and, configured over
    the wire before every run, any controller of a run);
(d) protocol conformance: bad frames, ident/version (v2: IDENT_CAPS, IDENT_BUILD),
    parameter write/readback/NACK, incomplete samples, re-sent periods (cached answer,
    frames used up), STOP, the tripped flag, bad command-line arguments (no settings
    there), a lost port, idle time-out, no spinning;
(e) the build API (rebuild when stale, no compiler → SilUnavailable, ``hil sil build``)
    and the C unit tests (``make check``).

No C compiler: the whole module is skipped with that reason.
"""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from hil.targets import sil_build as sil

if sil.compiler() is None:
    pytest.skip("no C compiler: install gcc (apt-get install gcc) or set CC; the SIL "
                "tests build firmware/ with it", allow_module_level=True)

from drivers.framing import encode_frame                                     # noqa: E402
from drivers.protocol import (ACT_FAULT, CAP_COMMIT, FLAG_LOCKSTEP, FLAG_TRUTH,  # noqa: E402
                              SENSE_TRIPPED, Actuation, Command, Committed, Control, Hello,
                              Ident, IdentBuild, IdentCaps, Nack, NackReason, NackRule,
                              ParamGet, ParamSet, ParamValue, Reference, SensorCur, SensorPos,
                              seq16)
from dsp_sim.controllers.wire_parameters import (BY_ID, BY_NAME, PARAMETERS,  # noqa: E402
                                                 encode_value, wire_settings)
from drivers.serial_link import PtyPair                                       # noqa: E402
from dsp_sim.controllers.settings import ControllerParams                     # noqa: E402
from hil.conformance.stream import ModelStream                                # noqa: E402
from hil.dut.dut_process import DutOptions                                    # noqa: E402
from hil.targets.emulated import EmulatedOptions, run_emulated                # noqa: E402
from hil.plan.experiments import EXPERIMENTS, paper_value                     # noqa: E402
from hil.plan.run_plan import build_configs                                   # noqa: E402
from hil.targets.model import run_once                                        # noqa: E402
from runrecord.thresholds import load_thresholds                              # noqa: E402
from plant_rt import layout as PL                                             # noqa: E402

REPO = Path(__file__).resolve().parent.parent
THRESHOLDS = load_thresholds(REPO / "testcases" / "thresholds.toml")


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def binaries():
    return {numeric: sil.build(numeric) for numeric in sil.NUMERICS}


#: a recorded closed-loop run of the model target (θ*, sensor samples, the reference's
#: choices), replayed to the firmware period by period
Stream = ModelStream


_STREAMS: dict = {}


def stream(exp_id, controller, periods=None) -> Stream:
    key = (exp_id, controller, periods)
    if key not in _STREAMS:
        _STREAMS[key] = Stream(exp_id, controller, periods)
    return _STREAMS[key]


class PtyDut:
    """One firmware process on a fresh pty, driven frame by frame from the test."""

    def __init__(self, argv_for_link, flags=FLAG_LOCKSTEP, handshake=True):
        self.pair = PtyPair()
        self.link = self.pair.master_link("bench")
        self.stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(argv_for_link(f"serial:{self.pair.slave_path}"),
                                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=self.stderr, start_new_session=True)
        self.ident = None
        if handshake:
            try:
                self.ident = self.hello(flags)
            except BaseException:
                self.close()
                raise
            self.pair.close_slave()         # from now on EOF/EIO on read = the DUT is gone

    def hello(self, flags, version=1) -> Ident:
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            self.link.send(Hello(version=version, flags=flags))
            msg = self.link.recv(0.25)
            if isinstance(msg, Ident):
                return msg
            assert self.proc.poll() is None, self.stderr_text()
        raise AssertionError(f"no IDENT: {self.stderr_text()}")

    def write(self, data: bytes) -> None:
        self.link.write_raw(data)

    def request(self, msg, timeout=2.0):
        """Send a PARAM_SET / PARAM_GET; its PARAM_VALUE or NACK."""
        self.link.send(msg)
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            answer = self.link.recv(left)
            if isinstance(answer, (ParamValue, Nack)) and answer.pid == msg.pid:
                return answer
        raise AssertionError(f"no answer to {msg}: {self.stderr_text()}")

    def configure(self, control) -> None:
        """What the bench does before a run (protocol v2): every setting written (staged),
        then applied together by COMMIT."""
        for pid, raw in wire_settings(control).items():
            answer = self.request(ParamSet(pid=pid, value=raw))
            assert answer == ParamValue(pid=pid, value=raw), answer
        assert isinstance(self.commit(), Committed), self.stderr_text()

    def commit(self, timeout=2.0):
        """CONTROL COMMIT; its COMMITTED or NACK."""
        self.link.send(Control(command=Command.COMMIT))
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            answer = self.link.recv(left)
            if isinstance(answer, (Committed, Nack)):
                return answer
        raise AssertionError(f"no answer to COMMIT: {self.stderr_text()}")

    def actuation(self, timeout=2.0) -> Actuation | None:
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = self.link.recv(left)
            if isinstance(msg, Actuation):
                return msg
        return None

    def stderr_text(self) -> str:
        self.stderr.seek(0)
        return self.stderr.read().decode("utf-8", "replace")

    def stop(self, timeout=3.0) -> int:
        self.link.send(Control(command=Command.STOP))
        return self.proc.wait(timeout=timeout)

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(timeout=5)
        self.link.shutdown()
        self.pair.close()
        self.stderr.close()


def dut(binary, control, **kw) -> PtyDut:
    d = PtyDut(lambda link: sil.dut_argv(binary, link), **kw)
    if d.ident is not None:
        try:
            d.configure(control)
        except BaseException:
            d.close()
            raise
    return d


def replay(binary, s: Stream, resend_every: int = 0):
    """Replay ``s`` period by period over a pty; returns (states, horizons, stderr)."""
    flags = FLAG_LOCKSTEP | (FLAG_TRUTH if s.truth else 0)
    d = dut(binary, s.control, flags=flags)
    n = s.theta_ref.size
    states, horizons = np.full(n, -1), np.full(n, -1)
    try:
        d.link.send(Control(command=Command.RESET))
        for k in range(n):
            group = s.period_bytes(k)
            d.write(group)
            act = d.actuation()
            assert act is not None and act.seq == seq16(k), f"period {k}: {act}"
            if resend_every and k % resend_every == 0:      # the bench retries a period
                d.write(group)
                again = d.actuation()
                assert again == act, f"period {k}: re-sent answer {again} != {act}"
            states[k], horizons[k] = act.state, act.horizon
        assert d.stop() == 0
        return states, horizons, d.stderr_text()
    finally:
        d.close()


def emulated(binary, exp_id, controller, case):
    exp = EXPERIMENTS[exp_id]
    point = exp.points()[0]
    _, control = build_configs(exp, controller, point)
    cmd = shlex.join(sil.dut_argv(binary, "{link}"))
    return run_emulated(exp, case, point, controller,
                        options=EmulatedOptions(dut=DutOptions(dut_cmd=cmd)))


def check(exp_id, metric, controller, value):
    thr = THRESHOLDS[(exp_id, metric, controller)]
    return thr.limit.check(value), f"{exp_id} {metric} {controller} = {value:.4f} " \
                                   f"(limit {thr.limit.text(thr.unit)}, paper {paper_value(exp_id, metric, controller)})"


# ---------------------------------------------------------------- (a) recorded streams
STREAMS = [("E1", "aave", None), ("E1", "nmpsc", 3000), ("E7", "aave", None),
           ("E7", "aave-rising", 15000)]


@pytest.mark.parametrize("exp_id, controller, periods", STREAMS,
                         ids=[f"{e}-{c}" for e, c, _ in STREAMS])
def test_float_build_chooses_as_the_python_reference(binaries, record_property, exp_id,
                                                     controller, periods):
    s = stream(exp_id, controller, periods)
    states, horizons, _ = replay(binaries["float"], s)
    agreement = float(np.mean(states == s.state))
    record_property("state_agreement", agreement)
    print(f"{s.label} float: {s.state.size} periods, state agreement "
          f"{100 * agreement:.4f} %, horizon equal in {np.mean(horizons == s.horizon):.4%}")
    assert agreement >= 0.999, f"{s.label}: {100 * agreement:.3f} % of the states agree"
    np.testing.assert_array_equal(horizons, s.horizon)
    if controller == "aave":
        assert s.horizon[0] == s.control.n2 and s.horizon[-1] == 1


@pytest.mark.parametrize("exp_id, controller, periods", STREAMS[::2],
                         ids=[f"{e}-{c}" for e, c, _ in STREAMS[::2]])
def test_fixed_build_on_the_recorded_streams(binaries, record_property, exp_id, controller,
                                             periods):
    """Not required to be exact, but Q24 per unit is close: measured ≥ 99.99 %."""
    s = stream(exp_id, controller, periods)
    states, horizons, _ = replay(binaries["fixed"], s)
    agreement = float(np.mean(states == s.state))
    record_property("state_agreement", agreement)
    print(f"{s.label} fixed: state agreement {100 * agreement:.4f} %, horizon agreement "
          f"{100 * np.mean(horizons == s.horizon):.4f} %")
    assert agreement >= 0.995
    assert np.mean(horizons == s.horizon) >= 0.995


def test_resent_periods_get_the_cached_answer_and_do_not_advance_the_controller(binaries):
    s = stream("E7", "aave-rising", 3000)
    states, horizons, err = replay(binaries["float"], s, resend_every=7)
    assert np.array_equal(states, s.state) and np.array_equal(horizons, s.horizon)
    assert f"resent={len(range(0, 3000, 7))} " in err and "periods=3000 " in err


# ---------------------------------------------------- (b) fixed point in closed loop
def test_fixed_build_e1_within_thresholds(binaries, record_property):
    r = emulated(binaries["fixed"], "E1", "aave", EXPERIMENTS["E1"].cases[0])
    assert r.complete, r.error or r.trip
    assert r.dut == "CFWQ 2.0" and r.dut_build == "c99-q24"
    assert r.dut_settings["controller"] == "aave" and r.dut_settings["sensing"] == "ideal"
    ok, text = check("E1", "itae_pos", "aave", r.metrics["itae_pos"])
    record_property("E1.itae_pos.aave", r.metrics["itae_pos"])
    print(text)
    assert ok, text


@pytest.mark.parametrize("case", ["+", "-"])
def test_fixed_build_e2_within_thresholds(binaries, record_property, case):
    exp = EXPERIMENTS["E2"]
    r = emulated(binaries["fixed"], "E2", "aave", next(c for c in exp.cases if c.label == case))
    assert r.complete, r.error or r.trip
    ok, text = check("E2", f"itae_pos[{case}]", "aave", r.metrics["itae_pos"])
    record_property(f"E2.itae_pos[{case}].aave", r.metrics["itae_pos"])
    print(text)
    assert ok, text


def test_fixed_build_e7_within_thresholds(binaries, record_property):
    r = emulated(binaries["fixed"], "E7", "aave", EXPERIMENTS["E7"].cases[0])
    assert r.complete, r.error or r.trip
    assert r.control.sensing == "codes" and r.plant.timing.compute_delay_periods == 1
    texts = []
    for metric in ("itae_pos", "max_static_error_rad"):
        ok, text = check("E7", metric, "aave", r.metrics[metric])
        record_property(f"E7.{metric}.aave", r.metrics[metric])
        texts.append(text)
        assert ok, text
    print("; ".join(texts))
    assert r.metrics["loop_time_dut_max_us"] > 0


# ---------------------------------------------------- (c) float closed loop vs model
def test_float_build_e1_closed_loop_matches_the_model_target(binaries, record_property):
    exp = EXPERIMENTS["E1"]
    case, point = exp.cases[0], exp.points()[0]
    model = run_once(exp, case, point, "aave")
    r = emulated(binaries["float"], "E1", "aave", case)
    assert r.complete, r.error or r.trip
    assert r.dut == "CFW0 2.0"
    agreement = float(np.mean(r.data["applied_state"] == model.data["applied_state"]))
    rel = abs(r.metrics["itae_pos"] / model.metrics["itae_pos"] - 1)
    record_property("state_agreement", agreement)
    record_property("itae_pos_rel_diff", rel)
    print(f"E1 aave float SIL vs model: state agreement {100 * agreement:.4f} %, itae_pos "
          f"{r.metrics['itae_pos']:.6f} vs {model.metrics['itae_pos']:.6f} (rel {rel:.2e}), "
          f"identical switching sequence: {r.switching_digest == model.switching_digest}")
    assert agreement >= 0.999
    assert rel < 0.01
    for metric in ("max_static_error_rad", "mean_horizon"):
        assert r.metrics[metric] == pytest.approx(model.metrics[metric], rel=0.01)


def test_one_dut_cmd_runs_every_controller_configured_over_the_wire(binaries):
    """One dut_cmd (no settings on it) for every run of an experiment: the bench writes
    each run's settings before it (protocol v2)."""
    import dataclasses
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.3)
    case, point = exp.cases[0], exp.points()[0]
    cmd = f"{shlex.quote(str(binaries['float']))} --link {{link}}"
    for controller in ("nmpsc", "aave-rising"):
        r = run_emulated(exp, case, point, controller,
                         options=EmulatedOptions(dut=DutOptions(dut_cmd=cmd)))
        assert r.complete, r.error
        assert r.dut_settings["controller"] == controller
        assert r.switching_digest == run_once(exp, case, point, controller).switching_digest


# ------------------------------------------------------------ (d) protocol conformance
def _control(**kw):
    return ControllerParams(**{"sensing": "codes", "n2": 4, **kw})


@pytest.mark.parametrize("numeric", sil.NUMERICS)
def test_ident_and_version(binaries, numeric):
    d = PtyDut(lambda link: sil.dut_argv(binaries[numeric], link), handshake=False)
    try:
        d.link.send(Hello(flags=FLAG_LOCKSTEP))
        got = [d.link.recv(2.0) for _ in range(3)]      # IDENT, IDENT_CAPS, IDENT_BUILD
        assert isinstance(got[0], Ident) and got[0].version == 2
        assert got[0].firmware == f"{sil.FIRMWARE_NAMES[numeric]} {sil.FIRMWARE_VERSION}"
        assert got[1] == IdentCaps(param_mask=(1 << len(PARAMETERS)) - 1, controller_mask=0x0F,
                                   features=CAP_COMMIT)
        assert isinstance(got[2], IdentBuild)
        assert got[2].text == {"float": "c99-f64", "fixed": "c99-q24"}[numeric]
        # a bench speaking another version still gets IDENT, with the firmware's version 2
        assert d.hello(FLAG_LOCKSTEP, version=7).version == 2
        assert d.stop() == 0
        assert "version_mismatch=1 " in d.stderr_text()
    finally:
        d.close()


@pytest.mark.parametrize("numeric", sil.NUMERICS)
def test_parameters_are_written_read_back_and_refused_over_the_wire(binaries, numeric):
    control = ControllerParams(controller="aave-rising", n2=7, lambda_omega=0.6,
                               lambda_i=0.2, kp=250.0, k1=0.04, sensing="codes",
                               model=ControllerParams().model.scaled(rs=2.0, ls=0.5))
    d = dut(binaries[numeric], control)           # every PARAM_SET answered with its value
    try:
        for pid, raw in wire_settings(control).items():
            assert d.request(ParamGet(pid=pid)) == ParamValue(pid=pid, value=raw)
        refused = [(BY_NAME["n2"], 0, NackReason.OUT_OF_RANGE),
                   (BY_NAME["kp"], -1.0, NackReason.OUT_OF_RANGE),
                   (BY_NAME["kp"], float("nan"), NackReason.BAD_VALUE),
                   (BY_NAME["adc_bits"], 17, NackReason.OUT_OF_RANGE)]
        for p, value, reason in refused:
            raw = encode_value(p, value)
            assert d.request(ParamSet(pid=p.pid, value=raw)) == \
                Nack(msg_id=0x40 + p.pid, pid=p.pid, reason=reason), p.name
        bad_kind = ParamSet(pid=BY_NAME["controller"].pid, value=bytes([9]) + bytes(7))
        assert d.request(bad_kind).reason == NackReason.BAD_VALUE
        assert d.request(ParamSet(pid=31, value=bytes(8))).reason == NackReason.UNKNOWN_PARAM
        assert d.request(ParamGet(pid=31)).reason == NackReason.UNKNOWN_PARAM
        # refused writes changed nothing
        for pid, raw in wire_settings(control).items():
            assert d.request(ParamGet(pid=pid)).value == raw
        # writes are staged: lambda_omega = 0 and lambda_i = 0 are each taken, the COMMIT
        # of both refuses with the rule, and nothing of it is applied
        zero = encode_value(BY_NAME["lambda_omega"], 0.0)
        assert isinstance(d.request(ParamSet(pid=2, value=zero)), ParamValue)
        assert isinstance(d.request(ParamSet(pid=3, value=zero)), ParamValue)
        assert d.commit() == Nack(msg_id=0x03, pid=2, reason=NackReason.BAD_VALUE,
                                  rule=NackRule.LAMBDAS_BOTH_ZERO)
        for pid, raw in wire_settings(control).items():
            assert d.request(ParamGet(pid=pid)).value == raw
        # (1, 0) -> (0, 1) in id order: each write is checked alone, the set at COMMIT
        for pid, value in ((2, 1.0), (3, 0.0)):
            d.request(ParamSet(pid=pid, value=encode_value(BY_ID[pid], value)))
        assert isinstance(d.commit(), Committed)
        for pid, value in ((2, 0.0), (3, 1.0)):
            d.request(ParamSet(pid=pid, value=encode_value(BY_ID[pid], value)))
        assert d.commit() == Committed(staged=2)
        assert d.request(ParamGet(pid=2)).value == zero
        assert d.stop() == 0
        assert f"param_sets={len(PARAMETERS) + 6} commits=3 " in d.stderr_text()
    finally:
        d.close()


def _raw_frame(msg_id: int, payload: bytes, crc_xor: int = 0) -> bytes:
    """A serial frame with any id and, optionally, a wrong CRC."""
    import binascii
    import struct

    from drivers.cobs import cobs_encode
    body = bytes([msg_id]) + payload
    crc = binascii.crc_hqx(body, 0xFFFF) ^ crc_xor
    return cobs_encode(body + struct.pack("<H", crc)) + b"\x00"


def test_bad_frames_are_counted_and_never_stop_it(binaries):
    s = stream("E7", "aave", 3000)
    d = dut(binaries["float"], s.control)
    try:
        d.write(_raw_frame(0x10, bytes(range(1, 9)), crc_xor=0x0101)     # CRC error
                + b"\x00\x00"                                           # 2 empty packets
                + b"\x55" * 100 + b"\x00"                                # overlong run
                + b"\x07\x01\x02\x00"                                   # COBS past the end
                + bytes(range(1, 40)) + b"\x00"                           # wrong length
                + _raw_frame(0x9F, bytes(8))                              # unknown id
                + encode_frame(Actuation(seq=1, state=2))                 # wrong direction
                + encode_frame(Control(command=9)))                       # unknown command
        d.link.send(Control(command=Command.RESET))
        d.write(s.period_bytes(0))
        act = d.actuation()
        assert act is not None and act.seq == 0 and act.state == s.state[0]
        assert d.proc.poll() is None
        assert d.stop() == 0
        err = d.stderr_text()
        for counter in ("crc_errors=1 ", "unknown_ids=1 ", "wrong_direction=1 ",
                        "bad_commands=1 ", "periods=1 "):
            assert counter in err, err
        framing = int(err.split("framing_errors=")[1].split()[0])
        assert framing >= 5, err
    finally:
        d.close()


def test_incomplete_sample_gets_no_answer_then_the_retry_does(binaries):
    s = stream("E7", "aave", 3000)
    d = dut(binaries["float"], s.control)
    try:
        d.link.send(Control(command=Command.RESET))
        group = s.period_bytes(0)
        d.write(group[13:])                                     # REFERENCE lost
        assert d.actuation(timeout=0.3) is None
        d.write(group)                                          # the bench re-sends it
        act = d.actuation()
        assert act is not None and act.seq == 0 and act.state == s.state[0]
        # a lone SENSOR_CUR with the last seq: the cached answer again
        d.write(group[-13:])
        assert d.actuation() == act
        assert d.stop() == 0
        assert "incomplete=1 " in d.stderr_text() and "resent=1 " in d.stderr_text()
    finally:
        d.close()


@pytest.mark.parametrize("exp_id, lost", [("E7", 0), ("E1", 2)],
                         ids=["realistic-reference-lost", "ideal-truth-omega-lost"])
def test_a_resent_period_does_not_lend_its_frames_to_the_next(binaries, exp_id, lost):
    """group(0); group(0) again; group(1) missing one frame → no answer for period 1
    (the bug tests/test_fault_injection.py documents in dsp_sim/process.py)."""
    s = stream(exp_id, "aave", 3000)
    d = dut(binaries["fixed"], s.control, flags=FLAG_LOCKSTEP | (FLAG_TRUTH if s.truth else 0))
    try:
        d.link.send(Control(command=Command.RESET))
        d.write(s.period_bytes(0))
        first = d.actuation()
        d.write(s.period_bytes(0))
        assert d.actuation() == first
        group = s.period_bytes(1)
        d.write(group[:13 * lost] + group[13 * (lost + 1):])     # one frame of period 1 lost
        assert d.actuation(timeout=0.3) is None
        d.write(group)
        act = d.actuation()
        assert act is not None and act.seq == 1 and act.state == s.state[1]
        assert d.stop() == 0
    finally:
        d.close()


def test_tripped_sample_answers_v0_with_the_fault_flag(binaries):
    s = stream("E7", "aave", 3000)
    d = dut(binaries["fixed"], s.control)
    try:
        d.link.send(Control(command=Command.RESET))
        m = s.meas[0]
        d.link.send_batch([Reference(0.0), SensorPos(seq=0, encoder_count=0,
                                                     status=SENSE_TRIPPED),
                           SensorCur(seq=0, adc_a=int(m[PL.M_ADC_A]),
                                     adc_b=int(m[PL.M_ADC_B]), vdc_dv=5400)])
        act = d.actuation()
        assert act is not None and act.state == 0 and act.flags & ACT_FAULT
        assert d.stop() == 0
    finally:
        d.close()


def test_lost_port_exits_non_zero_with_a_message(binaries):
    d = dut(binaries["float"], _control())
    try:
        d.link.shutdown()                                       # the bench goes away
        assert d.proc.wait(timeout=5) == 5
        assert "link lost" in d.stderr_text()
    finally:
        d.close()


def test_idle_timeout_and_no_spinning(binaries):
    argv = lambda link: sil.dut_argv(binaries["float"], link) + [  # noqa: E731
        "--idle-timeout", "1.0"]
    d = PtyDut(argv)
    try:
        time.sleep(0.6)
        with open(f"/proc/{d.proc.pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        cpu_s = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        assert cpu_s < 0.1, f"the firmware used {cpu_s} s CPU while idle: it spins"
        assert d.proc.wait(timeout=5) == 4
        assert "no frame for 1 s" in d.stderr_text()
    finally:
        d.close()


@pytest.mark.parametrize("args, message", [
    (["--bogus", "1"], "--bogus: unknown option"),
    (["--kp", "300"], "--kp: unknown option (settings are taken over the wire"),
    (["--controller-json", "{}"], "--controller-json: unknown option"),
    (["--kp"], "--kp: needs a value"),
    (["--idle-timeout", "-1"], "--idle-timeout -1: must be seconds >= 0"),
    (["--link", "serial:/dev/null@123"], "baud rate 123 is not supported"),
], ids=["unknown", "no-settings", "no-json", "missing-value", "idle", "baud"])
def test_bad_arguments_exit_2_with_a_message(binaries, args, message):
    for numeric in sil.NUMERICS:
        r = subprocess.run([str(binaries[numeric]), "--link", "serial:/dev/null", *args],
                           capture_output=True, text=True, timeout=10)
        assert r.returncode == 2 and message in r.stderr, r.stderr


def test_missing_link_and_unopenable_port(binaries):
    r = subprocess.run([str(binaries["float"])], capture_output=True, text=True, timeout=10)
    assert r.returncode == 2 and "--link: is required" in r.stderr
    r = subprocess.run([str(binaries["float"]), "--link", "serial:/nonexistent/tty"],
                       capture_output=True, text=True, timeout=10)
    assert r.returncode == 3 and "cannot open /nonexistent/tty" in r.stderr


# ----------------------------------------------------------------- build API and C tests
def test_dut_argv_names_the_link_only(binaries):
    """Like a board, the firmware takes its settings over the wire, not as arguments."""
    argv = sil.dut_argv(binaries["float"], "serial:/dev/pts/9")
    assert argv == [str(binaries["float"]), "--link", "serial:/dev/pts/9"]
    # the "{link}" placeholder survives shlex.join for DutOptions.dut_cmd
    cmd = shlex.join(sil.dut_argv(binaries["float"], "{link}"))
    assert shlex.split(cmd.replace("{link}", "serial:/dev/pts/3"))[2] == "serial:/dev/pts/3"


def test_build_rebuilds_only_when_stale(tmp_path, monkeypatch):
    monkeypatch.setenv("PMSM_SIL_BUILD_DIR", str(tmp_path))
    b = sil.build("fixed")
    assert b == tmp_path / "pmsm_fw_fixed" and b.exists()
    t_built = b.stat().st_mtime_ns
    assert sil.build("fixed").stat().st_mtime_ns == t_built             # up to date
    os.utime(b, ns=(1_000_000_000, 1_000_000_000))                      # older than src
    assert sil.build("fixed").stat().st_mtime_ns > 1_000_000_000


def test_no_compiler_raises_sil_unavailable(monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "/nonexistent")
    assert sil.compiler() is None
    with pytest.raises(sil.SilUnavailable, match=r"no C compiler found: install gcc"):
        sil.build("float")
    assert issubclass(sil.SilUnavailable, sil.HilError)


def test_cli_build_prints_the_paths(binaries, capsys):
    from hil.cli.firmware import sil_main
    assert sil_main(["build"]) == 0
    out = capsys.readouterr().out.split()
    assert out == [str(binaries["float"]), str(binaries["fixed"])]


def test_c_unit_tests(tmp_path):
    import shutil
    if shutil.which("make") is None:
        pytest.skip("make not installed: the C unit tests are built by firmware/Makefile")
    r = subprocess.run(["make", "--no-print-directory", "-C", str(sil.FIRMWARE),
                        f"CC={sil.compiler()}", f"BUILD={tmp_path}", "check"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "CFW0 unit tests (float build): ok" in r.stdout
    assert "CFWQ unit tests (fixed build): ok" in r.stdout
