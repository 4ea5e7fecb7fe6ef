"""The compiled per-period paths against the readable reference, byte for byte.

Three pairs, each fed the same input:

* frames: :func:`drivers.wire_kernels.put_frame` / ``unframe`` against
  :func:`drivers.framing.encode_frame` / ``decode_packet`` (good frames, bad CRC, bad
  COBS, wrong lengths);
* the bench's period: :func:`hil.targets.period_kernels.begin_period` against the
  recorder kernels + ``_Sender`` (the bytes written and the record row);
* the simulated DSP: :class:`dsp_sim.loop.CompiledDspLoop` fed bytes against
  :meth:`SimulatedDsp.handle` fed messages, over streams with lost, duplicated,
  reordered and corrupted frames and settings changes in between.

End to end (two processes, a pty): E1 and E7 in lockstep give the same record with
either codec on both ends.
"""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from drivers.framing import Deframer, decode_packet, encode_frame
from drivers.errors import FrameError
from drivers.protocol import (ACT_OVERRUN, FLAG_LOCKSTEP, FLAG_TRUTH, Actuation, Command,
                              Control, Hello, ParamGet, ParamSet, Reference, SensorCur,
                              SensorPos, TruthId, TruthIq, TruthOmega, TruthTheta)
from drivers.wire_kernels import FRAME_OK, ByteQueue, put_frame, unframe
from dsp_sim.controllers import wire_parameters as P
from dsp_sim.controllers.settings import ControllerParams
from dsp_sim.loop import CompiledDspLoop
from dsp_sim.process import SimulatedDsp
from hil.run.recorder import LINK_COLUMNS, new_record
from hil.targets.emulated import _CompiledPath, _ReferencePath, _Run, EmulatedOptions
from plant_rt import layout as PL


def _raw(msg) -> np.ndarray:
    raw = np.zeros(16, dtype=np.uint8)
    raw[0] = msg.ID
    raw[1:9] = np.frombuffer(msg.pack(), dtype=np.uint8)
    return raw


def _period_messages(rng: random.Random):
    seq = rng.randrange(65536)
    return [Reference(rng.uniform(-1e4, 1e4)), TruthTheta(rng.uniform(-10, 10)),
            TruthOmega(rng.choice([0.0, -0.0, 1e-300, rng.uniform(-3e3, 3e3)])),
            TruthId(rng.uniform(-50, 50)), TruthIq(rng.uniform(-50, 50)),
            SensorPos(seq=seq, encoder_count=rng.randrange(-2**31, 2**31),
                      status=rng.randrange(2)),
            SensorCur(seq=seq, adc_a=rng.randrange(65536), adc_b=rng.randrange(65536),
                      vdc_dv=rng.randrange(65536)),
            Actuation(seq=seq, state=rng.randrange(8), flags=rng.randrange(4),
                      horizon=rng.randrange(65536), loop_time_100ns=rng.randrange(65536))]


def test_put_frame_writes_what_encode_frame_writes():
    rng = random.Random(1)
    buf = np.zeros(64, dtype=np.uint8)
    for _ in range(300):
        for msg in _period_messages(rng) + [Hello(), Control(command=Command.STOP)]:
            end = put_frame(buf, 0, _raw(msg))
            assert buf[:end].tobytes() == encode_frame(msg), msg


def test_unframe_takes_good_frames_and_leaves_every_bad_one_to_the_reference():
    rng = random.Random(2)
    raw = np.zeros(16, dtype=np.uint8)
    for _ in range(2000):
        msg = rng.choice(_period_messages(rng))
        packet = bytearray(encode_frame(msg)[:-1])
        how = rng.choice(["good", "flip", "cut", "extend", "zero", "empty"])
        if how == "flip":
            packet[rng.randrange(len(packet))] ^= 1 << rng.randrange(8)
        elif how == "cut":
            del packet[rng.randrange(len(packet)):]
        elif how == "extend":
            packet += bytes([rng.randrange(1, 256)])
        elif how == "zero":
            packet[rng.randrange(len(packet))] = 0
        elif how == "empty":
            packet = bytearray()
        src = np.frombuffer(bytes(packet) + b"\xff", dtype=np.uint8)
        verdict = unframe(src, 0, len(packet), raw)
        try:
            ref = decode_packet(bytes(packet))
        except (FrameError, ValueError):
            ref = None
        if verdict == FRAME_OK:
            assert ref is not None and raw[0] == ref.ID and \
                raw[1:9].tobytes() == ref.pack(), (how, packet.hex())
        else:      # left to the reference: it must be one the reference refuses
            assert ref is None, (how, packet.hex())


def test_byte_queue_keeps_bytes_across_pushes_and_drops_overlong_runs():
    q = ByteQueue(capacity=32)
    data = b"".join(encode_frame(Reference(float(i))) for i in range(20))
    for i in range(0, len(data), 7):
        q.push(data[i:i + 7])
    assert q.buf[q.start:q.end].tobytes() == data          # grew, nothing lost
    q = ByteQueue()
    q.push(b"\x01" * 100)
    q.trim(64)
    assert q.overruns == 1 and q.start == q.end


# ------------------------------------------------------------------ the bench's period

class _Capture:
    """A link that keeps what it is given: message objects or raw bytes."""

    takes_frame_bytes = True

    def __init__(self):
        self.data = bytearray()
        from drivers.link import LinkStats
        self.stats = LinkStats()

    def send_batch(self, msgs):
        self.data += b"".join(encode_frame(m) for m in msgs)
        self.stats.sent += len(msgs)

    def write_raw(self, data):
        self.data += bytes(data)


def _bench_run(exp_id: str, controller: str = "aave"):
    from hil.plan.experiments import EXPERIMENTS
    from hil.plan.run_plan import plan_run
    from plant_rt.emulator import PlantEmulator
    exp = dataclasses.replace(EXPERIMENTS[exp_id], duration_s=0.02)
    plan = plan_run(exp, exp.cases[0], exp.points()[0], controller)
    load_t, load_v = plan.load.arrays()
    run = _Run(plan=plan, options=EmulatedOptions(), theta_ref=plan.theta_ref(),
               rec=new_record(plan.periods), c=plan.control.as_array(), load_t=load_t,
               load_v=load_v)
    run.emu = PlantEmulator(plan.plant, plan.load)
    return run, plan.control.sensing == "ideal"


@pytest.mark.parametrize("exp_id", ["E1", "E7"])
def test_bench_period_kernels_write_and_record_what_the_reference_does(exp_id):
    """Same frames on the wire, same record rows, same plant state, period by period,
    with answers that sweep all eight switching states."""
    runs, links = [], []
    for path_type in (_ReferencePath, _CompiledPath):
        run, truth = _bench_run(exp_id)
        link = _Capture()
        path = path_type(run, link, truth)
        for k in range(run.theta_ref.size):
            path.record(k)
            path.send(k)
            path.send(k)                   # a lockstep retry sends the same bytes
            act = Actuation(seq=k % 65536, state=(3 * k) % 8, horizon=k % 9,
                            loop_time_100ns=k % 50) if k % 5 else None
            assert path.apply(k, act, act.state if act else 0)
        runs.append(run)
        links.append(link)
    assert links[0].data == links[1].data
    assert links[0].stats.sent == links[1].stats.sent
    np.testing.assert_array_equal(runs[0].rec, runs[1].rec)
    np.testing.assert_array_equal(runs[0].emu.state, runs[1].emu.state)


def test_a_sample_that_does_not_fit_its_field_is_left_to_the_reference_path():
    """−1 from the kernel; the reference path then raises, in its own words."""
    from hil.targets.emulated import _Sender
    from hil.targets.period_kernels import frame_sample
    tx, raw, f64 = np.zeros(91, dtype=np.uint8), np.zeros(16, dtype=np.uint8), np.zeros(1)
    meas = np.zeros(PL.NM)
    meas[PL.M_VDC] = 540.0
    assert frame_sample(tx, 0, 0.0, meas, False, 0, raw, f64) == 3 * 13
    for slot, value in ((PL.M_ADC_A, 70000.0), (PL.M_ADC_B, -3.0),
                        (PL.M_ENC_COUNT, np.nan), (PL.M_VDC, 7000.0), (PL.M_VDC, np.inf)):
        bad = meas.copy()
        bad[slot] = value
        assert frame_sample(tx, 0, 0.0, bad, False, 0, raw, f64) == -1, (slot, value)
        with pytest.raises((FrameError, ValueError, OverflowError)):
            _Sender(_Capture(), False).send(0, 0.0, bad)


# ------------------------------------------------------------------ the simulated DSP

def _dsp_stream(rng: random.Random, sensing: str, periods: int):
    """Messages of a session with faults: the order a bench and a bad link produce."""
    truth = sensing == "ideal"
    msgs = [Hello(flags=FLAG_LOCKSTEP | (FLAG_TRUTH if truth else 0)),
            Control(command=Command.RESET)]
    count = rng.randrange(-2**31, 2**31)
    for k in range(periods):
        seq = k % 65536
        count = (count + rng.randrange(-40, 40) + 2**31) % 2**32 - 2**31
        group = [Reference(rng.uniform(-50, 50))]
        if truth:
            group += [TruthTheta(rng.uniform(-3, 3)), TruthOmega(rng.uniform(-900, 900)),
                      TruthId(rng.uniform(-5, 5)), TruthIq(rng.uniform(-5, 5))]
        group += [SensorPos(seq=seq, encoder_count=count),
                  SensorCur(seq=seq, adc_a=rng.randrange(1500, 2600),
                            adc_b=rng.randrange(1500, 2600), vdc_dv=5400)]
        fault = rng.random()
        if fault < 0.05:
            group.pop(rng.randrange(len(group)))                      # one frame lost
        elif fault < 0.10:
            group += group                                            # re-sent period
        elif fault < 0.13:
            i = rng.randrange(len(group) - 1)
            group[i], group[i + 1] = group[i + 1], group[i]           # reordered
        elif fault < 0.15:
            msgs.append(Control(command=Command.RESET))
        elif fault < 0.17:
            p = P.BY_NAME["lambda_i"]
            msgs.append(ParamSet(pid=p.pid, value=P.encode_value(p, rng.uniform(0, 2))))
            msgs.append(ParamGet(pid=p.pid))
        msgs += group
    return msgs


def _wire(msgs, rng: random.Random) -> bytes:
    """The messages as bytes, a few corrupted, with garbage between some."""
    out = bytearray()
    for m in msgs:
        frame = bytearray(encode_frame(m))
        r = rng.random()
        if r < 0.02:
            frame[rng.randrange(len(frame) - 1)] ^= 0x10                 # bad CRC / COBS
        elif r < 0.03:
            out += b"\x07\x13\x37\xff\x00"                               # garbage
        out += frame
    return bytes(out)


@pytest.mark.parametrize("sensing,seed", [("codes", 3), ("ideal", 4), ("codes", 5)])
def test_compiled_dsp_loop_answers_exactly_as_the_reference_dsp(sensing, seed):
    rng = random.Random(seed)
    data = _wire(_dsp_stream(rng, sensing, 600), rng)
    control = ControllerParams(sensing=sensing)

    ref = SimulatedDsp(control)
    expected = bytearray()
    deframer = Deframer()
    for packet in deframer.feed(data):
        try:
            msg = decode_packet(packet)
        except (FrameError, ValueError):
            continue
        reply = ref.handle(msg)
        if reply is None or reply == "stop":
            continue
        for m in reply if isinstance(reply, tuple) else (reply,):
            expected += encode_frame(m)

    fast = CompiledDspLoop(SimulatedDsp(control))
    got = bytearray()
    i = 0
    while i < len(data):                      # arbitrary read sizes, frames split
        n = rng.choice([1, 5, 13, 39, 91, 400])
        got += fast.feed(data[i:i + n])
        i += n
    answers = _answers_without_loop_time(got)
    assert answers == _answers_without_loop_time(expected)
    assert len(got) == len(expected)
    assert sum(isinstance(a, tuple) for a in answers) > 400      # most periods answered
    # the last loop time is a measurement, and so is the overrun flag it sets (a step
    # that took longer than Ts on a loaded host): both are left out, as in the answers
    from dsp_sim import kernels as K
    keep = [s for s in range(ref.asm.size) if s not in (K.A_LAST_LOOP, K.A_LAST_FLAGS)]
    np.testing.assert_array_equal(fast.dsp.asm[keep], ref.asm[keep])
    assert int(fast.dsp.asm[K.A_LAST_FLAGS]) & ~ACT_OVERRUN == \
        int(ref.asm[K.A_LAST_FLAGS]) & ~ACT_OVERRUN
    np.testing.assert_array_equal(fast.dsp.x, ref.x)


def _answers_without_loop_time(data: bytes) -> list:
    """Decoded replies with the measured loop time (and the overrun flag it sets) out."""
    out = []
    for packet in Deframer().feed(bytes(data)):
        msg = decode_packet(packet)
        if isinstance(msg, Actuation):
            msg = (msg.seq, msg.state, msg.horizon)
        out.append(msg)
    return out


# ------------------------------------------------------------------ end to end

@pytest.mark.parametrize("exp_id", ["E1", "E7"])
def test_both_codecs_give_the_same_run_over_a_pty(exp_id):
    from hil.dut.dut_process import DutOptions
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.emulated import run_emulated
    exp = dataclasses.replace(EXPERIMENTS[exp_id], duration_s=0.05)
    results = []
    for codec in ("reference", "compiled"):
        opts = EmulatedOptions(codec=codec, dut=DutOptions(dsp_codec=codec))
        r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave", options=opts)
        assert r.complete, r.error
        results.append(r)
    a, b = results
    for name, values in a.data.items():
        if name in LINK_COLUMNS:
            continue
        np.testing.assert_array_equal(values, b.data[name], err_msg=name)
    assert a.link_stats["received"] == b.link_stats["received"]


@pytest.mark.parametrize("link", ["socket", "serial"])
def test_the_descriptor_kernels_give_the_run_python_reads_and_writes_give(link, monkeypatch):
    """E7 and E1 in lockstep with both ends' reads and writes in the kernels
    (drivers/fd_kernels.py) and from Python (HIL_FD_KERNELS=0): the same record."""
    from drivers import fd_kernels
    from hil.dut.dut_process import DutOptions
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.emulated import run_emulated
    if not fd_kernels.AVAILABLE:
        pytest.skip("the descriptor kernels are off here (little-endian POSIX, "
                    f"{fd_kernels.ENV} unset)")
    for exp_id in ("E7", "E1"):
        exp = dataclasses.replace(EXPERIMENTS[exp_id], duration_s=0.05)
        results = []
        for inside in (True, False):
            monkeypatch.setattr(fd_kernels, "AVAILABLE", inside)
            monkeypatch.setenv(fd_kernels.ENV, "1" if inside else "0")
            r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave",
                             options=EmulatedOptions(dut=DutOptions(link=link)))
            assert r.complete, r.error
            results.append(r)
        a, b = results
        for name, values in a.data.items():
            if name not in LINK_COLUMNS:
                np.testing.assert_array_equal(values, b.data[name], err_msg=name)
        for counter in ("crc_errors", "framing_errors", "stale", "late", "wrong_direction"):
            assert a.link_stats[counter] == b.link_stats[counter] == 0, counter
        # (sent/received/timeouts also count the start-up's HELLO tries: the DUT's pace)
        assert a.link_stats["received"] > a.periods_done


def test_a_burst_of_re_sent_periods_larger_than_the_answer_buffer_is_answered_in_full():
    """Every SENSOR_CUR of a re-sent period is answered again: 6 000 of them in one read
    are 78 000 answer bytes, more than the loop's 64 KiB answer buffer."""
    dsp = SimulatedDsp(ControllerParams(sensing="codes"))
    loop = CompiledDspLoop(dsp)
    one = b"".join(encode_frame(m) for m in (
        Hello(flags=FLAG_LOCKSTEP), Reference(0.1), SensorPos(seq=0, encoder_count=5),
        SensorCur(seq=0, adc_a=2048, adc_b=2048, vdc_dv=5400)))
    first = _answers_without_loop_time(loop.feed(one))
    again = encode_frame(SensorCur(seq=0, adc_a=2048, adc_b=2048, vdc_dv=5400))
    out = loop.feed(again * 6000)
    answers = _answers_without_loop_time(out)
    assert len(out) == 6000 * 13 and answers == [first[-1]] * 6000


# ------------------------------------------------- the simulated DSP on its descriptor

def _bench_end_writes(link, data: bytes, rng: random.Random, got: bytearray) -> None:
    """The bench's side: ``data`` in chunks of any size (frames split across reads),
    some after a pause, then STOP; every byte answered is kept in ``got``."""
    import threading
    import time

    def drain():
        while True:
            try:
                chunk = link.read_available(2.0)
            except Exception:                       # noqa: BLE001 — the DUT end closed
                return
            if not chunk:
                return
            got.extend(chunk)
    reader = threading.Thread(target=drain)
    reader.start()
    i = 0
    while i < len(data):
        n = rng.choice([1, 5, 13, 39, 91, 400, 3000])
        link.write_raw(data[i:i + n])
        i += n
        if rng.random() < 0.05:
            time.sleep(0.002)                       # the DUT waits in poll(), not spins
    link.write_raw(encode_frame(Control(command=Command.STOP)))
    reader.join(timeout=30)


@pytest.mark.parametrize("transport,spin_us", [("socket", 0.0), ("socket", 300.0),
                                               ("serial", 0.0)])
def test_the_dsp_served_on_its_descriptor_answers_as_it_does_fed_bytes(transport, spin_us):
    """:func:`dsp_sim.loop.serve_compiled` reads, answers and writes in one kernel
    (drivers/fd_kernels.py); over a real socket pair or pty, with frames split, lost,
    re-sent, corrupted, garbage and an over-long run in between and settings changed
    through the reference path, it writes exactly the bytes :meth:`CompiledDspLoop.feed`
    returns for the same input, ends 0 on STOP and counts what it took."""
    import threading
    from drivers import fd_kernels
    from drivers.registry import open_child_link, open_link
    from dsp_sim.loop import serve_compiled
    if not fd_kernels.AVAILABLE:
        pytest.skip("the descriptor kernels need a little-endian POSIX host")
    rng = random.Random(11)
    data = _wire(_dsp_stream(rng, "codes", 800), rng)
    cut = len(data) // 2
    data = data[:cut] + b"\x55" * 300 + b"\x00" + data[cut:]     # an over-long run
    control = ControllerParams(sensing="codes")
    expected = CompiledDspLoop(SimulatedDsp(control)).feed(data)

    child = open_child_link(transport)
    dut_link = open_link(child.dut_spec, role="dut")
    dut_link.spin_s = spin_us * 1e-6
    dsp = SimulatedDsp(control)
    got = bytearray()
    bench = threading.Thread(target=_bench_end_writes, args=(child.link, data, rng, got))
    bench.start()
    try:
        status = serve_compiled(dut_link, dsp, idle_timeout_s=10.0)
    finally:
        dut_link.shutdown()
        bench.join(timeout=30)
        child.link.shutdown()
    assert status == 0
    assert _answers_without_loop_time(got) == _answers_without_loop_time(expected)
    assert len(got) == len(expected) and len(got) > 400 * 13
    assert dut_link.stats.received > 2000 and dut_link.stats.sent > 400


def test_the_dsp_on_its_descriptor_keeps_the_idle_time_out_and_sees_the_bench_go():
    """Silence for the idle time-out ends the served loop with 4 (as the Python loop);
    the bench's end closed is a LinkError with the link's own words."""
    import time
    from drivers import fd_kernels
    from drivers.errors import LinkError
    from drivers.registry import open_child_link, open_link
    from dsp_sim.loop import serve_compiled
    if not fd_kernels.AVAILABLE:
        pytest.skip("the descriptor kernels need a little-endian POSIX host")
    child = open_child_link("socket")
    dut_link = open_link(child.dut_spec, role="dut")
    try:
        t0 = time.monotonic()
        assert serve_compiled(dut_link, SimulatedDsp(), idle_timeout_s=0.35) == 4
        assert 0.3 <= time.monotonic() - t0 < 5.0
        child.link.shutdown()
        with pytest.raises(LinkError, match="returned none|disconnected"):
            serve_compiled(dut_link, SimulatedDsp(), idle_timeout_s=5.0)
    finally:
        dut_link.shutdown()


# ------------------------------------------------------ the bench's answer off its descriptor

def _answer(seq, state=3, **kw) -> bytes:
    return encode_frame(Actuation(seq=seq, state=state, flags=kw.get("flags", 0),
                                  horizon=kw.get("horizon", 17), loop_time_100ns=5))


def _bad_state(seq) -> bytes:
    """An ACTUATION frame with a good CRC whose state (9) is no switching state."""
    raw = np.zeros(16, dtype=np.uint8)
    raw[0] = Actuation.ID
    raw[1:9] = np.frombuffer(Actuation(seq=seq, state=3).pack(), dtype=np.uint8)
    raw[3] = 9
    tx = np.zeros(16, dtype=np.uint8)
    return tx[:put_frame(tx, 0, raw)].tobytes()


#: (what the DUT writes before the bench asks, in pieces with a pause between, the
#: period asked for, the bench's time-out) — each the bench's compiled reader must
#: answer as Link.recv does
_ANSWER_CASES = [
    ("the answer", [_answer(7)], 7, 1.0),
    ("split across two writes", [_answer(8)[:5], _answer(8)[5:]], 8, 1.0),
    ("a stale one first", [_answer(8) + _answer(9)], 9, 1.0),
    ("a bad CRC, then the answer", [_answer(10)[:-3] + b"\x01\x02\x00", _answer(10)], 10, 1.0),
    ("no switching state", [_bad_state(11), _answer(11)], 11, 1.0),
    ("garbage, then the answer", [b"\x07\x13\x37\xff\x00" + _answer(12)], 12, 1.0),
    ("an over-long run", [b"\x55" * 200, _answer(13)], 13, 1.0),
    ("half an answer at the time-out", [_answer(14)[:6]], 14, 0.05),
    ("its other half", [_answer(14)[6:]], 14, 1.0),
    ("nothing", [], 15, 0.05),
    ("nothing, not waiting", [], 15, 0.0),
    ("a frame for the DUT (wrong direction)", [encode_frame(Control(command=Command.STOP)),
                                               _answer(16)], 16, 1.0),
]


@pytest.mark.parametrize("spin_us", [0.0, 300.0])
def test_the_benchs_compiled_reader_takes_what_link_recv_takes(spin_us):
    """_CompiledPath.receive reads the one expected ACTUATION in a kernel and hands
    everything else to the link's reference path: over two socket pairs fed the same
    bytes, it returns the same message and leaves the same link statistics as
    Link.recv, case after case, and the same LinkError once the DUT's end is closed."""
    import threading
    import time
    from drivers import fd_kernels
    from drivers.errors import LinkError
    from drivers.registry import open_child_link, open_link
    if not fd_kernels.AVAILABLE:
        pytest.skip("the descriptor kernels need a little-endian POSIX host")
    pairs = []
    for _ in range(2):
        child = open_child_link("socket")
        child.link.spin_s = spin_us * 1e-6
        pairs.append((child.link, open_link(child.dut_spec, role="dut")))
    (fast_link, fast_dut), (ref_link, ref_dut) = pairs
    path = _CompiledPath(None, fast_link, False)
    assert path.fd is not None

    def write(dut, pieces):
        for i, piece in enumerate(pieces):
            if i:
                time.sleep(0.01)
            dut.write_raw(piece)
    try:
        for name, pieces, k, timeout_s in _ANSWER_CASES:
            got = []
            for dut, take in ((fast_dut, lambda: path.receive(k, timeout_s)),
                              (ref_dut, lambda: ref_link.recv(timeout_s))):
                writer = threading.Thread(target=write, args=(dut, pieces))
                writer.start()
                if len(pieces) < 2 and timeout_s:
                    writer.join()                 # all there before the bench asks
                messages = [take()]
                writer.join()
                while (m := (path.receive(k, 0.0) if dut is fast_dut
                             else ref_link.recv(0.0))) is not None:
                    messages.append(m)            # what else is in, in order
                got.append(messages)
            assert got[0] == got[1], name
            assert fast_link.stats == ref_link.stats, name
        assert fast_link.stats.received >= 8 and fast_link.stats.crc_errors >= 1
        assert fast_link.stats.framing_errors >= 2 and fast_link.stats.timeouts >= 2
        assert fast_link.stats.wrong_direction == 1
        errors = []
        for dut, take in ((fast_dut, lambda: path.receive(17, 1.0)),
                          (ref_dut, lambda: ref_link.recv(1.0))):
            dut.shutdown()
            with pytest.raises(LinkError) as err:
                take()
            errors.append(str(err.value).replace(fast_link.name, ref_link.name))
        assert errors[0] == errors[1]
    finally:
        for link, dut in pairs:
            link.shutdown()
            dut.shutdown()


@pytest.mark.timing            # (a late answer must come after the bench's time-out)
@pytest.mark.parametrize("faults", ["--late-every 40 --late-s 0.12", "--duplicate",
                                    "--garbage-every 7", "--stale-first"])
def test_lockstep_periods_in_one_kernel_run_as_the_period_loop_does(faults, monkeypatch):
    """Lockstep's kernel of many periods (period_kernels.lockstep_periods) hands back to
    the readable loop whatever is not one good answer: against a DUT that answers late,
    twice, after garbage or after a stale answer, the run, its counters and its events
    are those of the period-by-period loop."""
    from drivers import fd_kernels
    from hil.dut.dut_process import DutOptions
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.emulated import run_emulated
    from helpers import fake_dut
    if not fd_kernels.AVAILABLE:
        pytest.skip("the descriptor kernels are off here (little-endian POSIX, "
                    f"{fd_kernels.ENV} unset)")
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.012)
    calls, results = [], []
    fused = _CompiledPath.simple_periods

    def counted(self, k, stop, timeout_s):
        calls.append(k)
        return fused(self, k, stop, timeout_s)
    for simple_periods in (counted, _ReferencePath.simple_periods):
        monkeypatch.setattr(_CompiledPath, "simple_periods", simple_periods)
        r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave",
                         options=EmulatedOptions(dut=DutOptions(dut_cmd=fake_dut(faults)),
                                                 response_timeout_s=0.08))
        assert r.complete, r.error
        results.append(r)
    a, b = results
    assert len(calls) >= 2                      # the kernel ran, handed back, ran again
    if faults.startswith(("--late", "--garbage")):      # seldom: long stretches in it
        assert len(calls) < a.periods_done / 4
    assert a.switching_digest == b.switching_digest
    for name, values in a.data.items():
        if name not in LINK_COLUMNS:
            np.testing.assert_array_equal(values, b.data[name], err_msg=name)
    for counter in ("crc_errors", "framing_errors", "stale", "wrong_direction"):
        assert a.link_stats[counter] == b.link_stats[counter], counter
    assert a.link_stats["events_by_kind"] == b.link_stats["events_by_kind"]
    assert a.link_stats["stale"] + a.link_stats["crc_errors"] > 0 or "late" in faults
    assert sum(a.link_stats["events_by_kind"].values()) > 0


@pytest.mark.timing            # (a real-time run: no period may be late for the comparison)
def test_a_real_time_turn_in_one_kernel_steps_and_sends_as_four_calls_do(monkeypatch):
    """Real time's turn (step period k, record and send k+1) in one kernel call
    (period_kernels.end_and_begin) against the path's four calls, 10 kHz, E1 over the
    socket: the same run, and the same trip at the same period when the plant trips (a
    current trip at 5 A, which E1's start passes within milliseconds). A host that makes
    a period late skips it: late periods make two real-time runs differ."""
    from drivers import fd_kernels
    from hil.dut.dut_process import DutOptions
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.emulated import run_emulated
    from plant_rt.params import PlantConfig, ProtectionParams
    if not fd_kernels.AVAILABLE:
        pytest.skip("the descriptor kernels are off here (little-endian POSIX, "
                    f"{fd_kernels.ENV} unset)")
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.03)
    turns = []
    in_one = _CompiledPath.apply_and_send_next

    def counted(self, *args):
        turns.append(args[0])
        return in_one(self, *args)
    tripping = PlantConfig(protection=ProtectionParams(max_current_a=5.0))
    for plant, trips in ((None, False), (tripping, True)):
        results = []
        for turn in (counted, _ReferencePath.apply_and_send_next):
            monkeypatch.setattr(_CompiledPath, "apply_and_send_next", turn)
            r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave", plant=plant,
                             options=EmulatedOptions(timing="realtime",
                                                     dut=DutOptions(link="socket")))
            if r.link_stats["late"]:
                pytest.skip(f"this host made {r.link_stats['late']} of {r.periods_done} "
                            "periods late at 10 kHz: the two runs cannot be compared")
            results.append(r)
        a, b = results
        assert bool(a.trip) == trips and a.trip == b.trip, (a.trip, b.trip)
        assert a.periods_done == b.periods_done and a.switching_digest == b.switching_digest
        for name, values in a.data.items():
            if name not in LINK_COLUMNS:
                np.testing.assert_array_equal(values, b.data[name], err_msg=name)
    assert len(turns) > 100
