"""The wire protocol (docs/protocol.md): codec, serial framing, the DBC and the links."""

from __future__ import annotations

import dataclasses
import random
import struct
import threading
import time
import uuid
from pathlib import Path

import cantools
import pytest

from drivers.can_link import DEFAULT_BASE_ID, CanLink
from drivers.cobs import CobsDecodeError, cobs_decode, cobs_encode
from drivers.errors import FrameError, LinkError
from drivers.framing import (RAW_BYTES, WIRE_BYTES, CrcError, Deframer, crc16, decode_frame,
                             encode_frame)
from drivers.link import TO_BENCH, TO_DUT
from drivers.protocol import (ACT_OVERRUN, CAP_COMMIT, FLAG_LOCKSTEP, Committed, NackRule, FLAG_TRUTH, MESSAGE_TYPES,
                              PARAM_SET_IDS, PARAM_SLOTS, PARAM_VALUE_IDS, PAYLOAD_BYTES,
                              V1_IDS, Actuation, Command, Control, Hello, Ident, IdentBuild,
                              IdentCaps, MsgId, Nack, NackReason, ParamGet, ParamSet,
                              ParamValue, Reference, SensorCur, SensorPos, TruthId, TruthIq,
                              TruthOmega, TruthTheta, decode, message_name, seq16)
from drivers.serial_link import PtyPair, SerialLink

DBC_PATH = Path(__file__).resolve().parents[1] / "drivers" / "pmsm_hil.dbc"

#: one non-trivial instance of every message type, extremes included
SAMPLES = [
    Hello(version=1, ts_ns=100_000, flags=FLAG_LOCKSTEP | FLAG_TRUTH),
    Hello(version=0xFFFF, ts_ns=0xFFFF_FFFF, flags=0, reserved=0),
    Ident(version=1, fw_major=2, fw_minor=255, name=b"SIMD"),
    Control(command=Command.RESET),
    Control(command=Command.STOP, reason=7),
    Reference(1.2345678901234567),
    Reference(-1e300),
    TruthTheta(-0.0),
    TruthOmega(1e-310),
    TruthId(float("inf")),
    TruthIq(-3.75),
    SensorPos(seq=0, encoder_count=-2**31, status=1),
    SensorPos(seq=0xFFFF, encoder_count=2**31 - 1),
    SensorCur(seq=1, adc_a=0, adc_b=4095, vdc_dv=5400),
    SensorCur(seq=0xFFFF, adc_a=0xFFFF, adc_b=2048, vdc_dv=0),
    Actuation(seq=258, state=5, flags=0, horizon=3, loop_time_100ns=123),
    Actuation(seq=0xFFFF, state=7, flags=ACT_OVERRUN, horizon=0xFFFF, loop_time_100ns=0xFFFF),
    Actuation(seq=0, state=0, flags=0, horizon=1, loop_time_100ns=0),
    ParamGet(pid=4),
    ParamSet(pid=4, value=struct.pack("<d", 300.0)),
    ParamSet(pid=31, value=bytes(range(1, 9))),
    ParamValue(pid=0, value=bytes([2]) + bytes(7)),
    Nack(msg_id=0x44, pid=4, reason=NackReason.OUT_OF_RANGE),
    Nack(msg_id=0x03, pid=3, reason=NackReason.BAD_VALUE, rule=NackRule.LAMBDAS_BOTH_ZERO),
    IdentCaps(param_mask=0x7FFFF, controller_mask=0x0F),
    IdentCaps(param_mask=0x7FFFF, controller_mask=0x0F, features=CAP_COMMIT),
    Control(command=Command.COMMIT),
    Committed(staged=23),
    IdentBuild(build=b"g3124bba"),
]


def _crc_reference(data: bytes) -> int:
    """Bitwise CRC-16/CCITT-FALSE exactly as the C snippet in docs/protocol.md."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _raw(msg_id: int, payload: bytes) -> bytes:
    body = bytes((msg_id,)) + payload
    return body + struct.pack("<H", crc16(body))


# --- messages ---------------------------------------------------------------------------

def test_samples_cover_every_message_type():
    assert {type(m) for m in SAMPLES} == set(MESSAGE_TYPES.values())
    assert len(V1_IDS) == 11 and len(MESSAGE_TYPES) == 16 + 2 * PARAM_SLOTS
    assert set(MESSAGE_TYPES) == set(TO_DUT) | set(TO_BENCH)
    assert not set(TO_DUT) & set(TO_BENCH)
    assert PARAM_SET_IDS <= TO_DUT and PARAM_VALUE_IDS <= TO_BENCH


def test_parameter_messages_carry_the_id_in_the_identifier():
    m = ParamSet(pid=4, value=struct.pack("<d", 300.0))
    assert m.ID == 0x44 and decode(0x44, m.pack()) == m
    assert decode(0x64, m.pack()) == ParamValue(pid=4, value=m.value)
    assert message_name(0x44) == "PARAM_SET_04" and message_name(0x02) == "IDENT"
    with pytest.raises(FrameError):
        ParamSet(pid=PARAM_SLOTS)
    assert Nack(0x44, 4, 3).reason_text == "OUT_OF_RANGE" and Nack(0, 0, 99).reason_text \
        == "reason 99"


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_pack_unpack_round_trip(msg):
    payload = msg.pack()
    assert len(payload) == PAYLOAD_BYTES
    if isinstance(msg, (ParamSet, ParamValue)):     # the parameter id is in the message id
        assert type(msg).unpack_id(msg.ID, payload) == msg
    else:
        assert type(msg).unpack(payload) == msg
    assert decode(msg.ID, payload) == msg


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_frame_round_trip(msg):
    wire = encode_frame(msg)
    assert len(wire) == WIRE_BYTES == 13
    assert wire[-1] == 0 and 0 not in wire[:-1]
    assert decode_frame(wire[:-1]) == msg


def test_layouts_are_little_endian_at_documented_offsets():
    assert Actuation(seq=258, state=5, horizon=3, loop_time_100ns=123).pack() == \
        bytes.fromhex("0201050003007b00")
    assert SensorPos(seq=1, encoder_count=-2).pack() == bytes.fromhex("0100feffffff0000")
    assert SensorCur(seq=0x0102, adc_a=0x0304, adc_b=0x0506, vdc_dv=0x0708).pack() == \
        bytes.fromhex("0201040306050807")
    assert Hello(version=1, ts_ns=100_000, flags=3).pack() == bytes.fromhex("0100a08601000300")
    assert Ident(version=1, fw_major=1, fw_minor=0, name=b"SIMD").pack() == b"\x01\x00\x01\x00SIMD"
    assert Control(command=Command.STOP).pack() == bytes.fromhex("0200000000000000")
    assert Reference(1.0).pack() == struct.pack("<d", 1.0)


def test_worked_cobs_example_of_the_docs():
    msg = Actuation(seq=258, state=5, flags=0, horizon=3, loop_time_100ns=123)
    assert crc16(bytes((MsgId.ACTUATION,)) + msg.pack()) == 0x8437
    assert encode_frame(msg) == bytes.fromhex("05200201050203027b03378400")


def test_actuation_state_8_is_rejected():
    with pytest.raises(FrameError, match="switching state"):
        Actuation(seq=1, state=8)
    payload = bytes(Actuation(seq=1, state=7).pack())
    bad = payload[:2] + b"\x08" + payload[3:]
    with pytest.raises(FrameError):
        decode(MsgId.ACTUATION, bad)
    packet = cobs_encode(_raw(MsgId.ACTUATION, bad))
    with pytest.raises(FrameError):
        decode_frame(packet)


def test_out_of_range_fields_do_not_encode():
    with pytest.raises(FrameError):
        SensorPos(seq=65536).pack()
    with pytest.raises(FrameError):
        SensorPos(seq=0, encoder_count=2**31).pack()
    with pytest.raises(FrameError):
        SensorCur(seq=0, adc_a=-1).pack()


def test_decode_rejects_unknown_id_and_short_payload():
    with pytest.raises(FrameError, match="unknown"):
        decode(0x9F, bytes(8))
    with pytest.raises(FrameError):
        decode(MsgId.SENSOR_CUR, bytes(7))


def test_seq_wraps_at_16_bits():
    assert seq16(0) == 0 and seq16(65535) == 65535 and seq16(65536) == 0
    assert seq16(65536 * 3 + 5) == 5


# --- CRC and COBS -----------------------------------------------------------------------

def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1
    assert _crc_reference(b"123456789") == 0x29B1


def test_crc_matches_bitwise_reference():
    rng = random.Random(7)
    for n in (0, 1, 9, 33, 200):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert crc16(data) == _crc_reference(data)


def _cobs_cases():
    rng = random.Random(20240601)
    cases = [b"", b"\x00", b"\x00\x00", b"\x01", b"\x00" * 300,
             bytes(range(1, 255)),              # 254 non-zero bytes: one full block
             bytes(range(1, 256)),              # 255 non-zero bytes: spills into a 2nd block
             b"\xff" * 253, b"\xff" * 254, b"\xff" * 255, b"\xff" * 508, b"\xff" * 509,
             b"\x00" + b"\x11" * 254 + b"\x00", b"\x22" * 254 + b"\x00" + b"\x33" * 254]
    for _ in range(300):
        n = rng.randrange(0, 700)
        zero_p = rng.choice((0.0, 0.05, 0.5, 0.95))
        cases.append(bytes(0 if rng.random() < zero_p else rng.randrange(1, 256)
                           for _ in range(n)))
    return cases


def test_cobs_round_trip_random_zeros_and_long_runs():
    for data in _cobs_cases():
        enc = cobs_encode(data)
        assert 0 not in enc
        assert len(enc) <= len(data) + len(data) // 254 + 2
        assert cobs_decode(enc) == data, data[:20]


def test_cobs_decode_rejects_malformed():
    with pytest.raises(CobsDecodeError):
        cobs_decode(b"")
    with pytest.raises(CobsDecodeError):
        cobs_decode(b"\x05\x01\x02")            # block runs past the end
    with pytest.raises(CobsDecodeError):
        cobs_decode(b"\x03\x01\x00")            # 0x00 inside


# --- decode_frame rejections ------------------------------------------------------------

GOOD = SensorCur(seq=0x1234, adc_a=2048, adc_b=2047, vdc_dv=5400)


def test_every_flipped_bit_of_the_raw_frame_is_a_crc_error():
    raw = _raw(GOOD.ID, GOOD.pack())
    for i in range(len(raw)):
        for bit in range(8):
            bad = bytearray(raw)
            bad[i] ^= 1 << bit
            with pytest.raises(CrcError):
                decode_frame(cobs_encode(bytes(bad)))


def test_every_flipped_bit_on_the_wire_is_rejected():
    packet = encode_frame(GOOD)[:-1]
    for i in range(len(packet)):
        for bit in range(8):
            bad = bytearray(packet)
            bad[i] ^= 1 << bit
            with pytest.raises(FrameError):
                decode_frame(bytes(bad))


def test_truncated_frame_is_rejected():
    packet = encode_frame(GOOD)[:-1]
    for n in range(len(packet)):
        with pytest.raises(FrameError):
            decode_frame(packet[:n])
    # a truncated frame that is still valid COBS: wrong length, not a CRC error
    with pytest.raises(FrameError, match="framing error"):
        decode_frame(cobs_encode(_raw(GOOD.ID, GOOD.pack())[:-1]))


def test_extra_byte_is_rejected():
    raw = _raw(GOOD.ID, GOOD.pack())
    with pytest.raises(FrameError, match=f"expected {RAW_BYTES}"):
        decode_frame(cobs_encode(raw + b"\x55"))
    with pytest.raises(FrameError):
        decode_frame(encode_frame(GOOD)[:-1] + b"\x07")


def test_unknown_id_is_rejected():
    packet = cobs_encode(_raw(0x9F, bytes(8)))
    with pytest.raises(FrameError, match="unknown") as info:
        decode_frame(packet)
    assert not isinstance(info.value, CrcError)


def test_zero_inside_a_packet_is_rejected():
    packet = encode_frame(GOOD)[:-1]
    for i in range(len(packet)):
        bad = bytearray(packet)
        bad[i] = 0
        with pytest.raises(FrameError):
            decode_frame(bytes(bad))


# --- Deframer ---------------------------------------------------------------------------

def _decoded(deframer, stream, rng):
    out, i = [], 0
    while i < len(stream):
        n = rng.randrange(1, 40)
        for packet in deframer.feed(stream[i:i + n]):
            try:
                out.append(decode_frame(packet))
            except FrameError:
                pass
        i += n
    return out


def test_deframer_resynchronises_after_garbage():
    rng = random.Random(99)
    frames = [SensorPos(seq=k, encoder_count=-k * 1000) for k in range(5)]
    for trial in range(200):
        garbage = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 150)))
        # garbage may hold zeros of its own; what ends it is the delimiter the line
        # carries after it (the previous frame's), from where COBS resynchronises
        stream = garbage + b"\x00" + b"".join(encode_frame(f) for f in frames)
        got = _decoded(Deframer(), stream, rng)
        assert got[-len(frames):] == frames, trial


def test_deframer_drops_long_runs_without_delimiter():
    d = Deframer()
    assert d.feed(b"\x01" * 100) == []
    assert d.overruns == 1
    assert d.feed(b"\x00") == [b""]
    assert [decode_frame(p) for p in d.feed(encode_frame(GOOD))] == [GOOD]


# --- the DBC ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC_PATH))


def test_dbc_has_every_message(db):
    """Every fixed-id message; the PARAM_SET_*/PARAM_VALUE_* of the parameter table
    (tests/test_parameters.py checks those against the table)."""
    fixed = {i for i in MESSAGE_TYPES if i not in PARAM_SET_IDS | PARAM_VALUE_IDS}
    params = {m.frame_id - DEFAULT_BASE_ID for m in db.messages} - fixed
    assert params <= PARAM_SET_IDS | PARAM_VALUE_IDS and params
    assert fixed <= {m.frame_id - DEFAULT_BASE_ID for m in db.messages}
    for msg_id in fixed | params:
        frame = db.get_message_by_frame_id(DEFAULT_BASE_ID + msg_id)
        assert frame.length == 8
        assert not frame.is_extended_frame
        if msg_id in fixed:
            assert frame.name == MsgId(msg_id).name
        assert frame.senders == (["DUT"] if msg_id in TO_BENCH else ["BENCH"])
        assert sum(s.length for s in frame.signals) <= 64
        assert all(s.byte_order == "little_endian" for s in frame.signals)


def _dbc_view(msg) -> dict:
    """The field values of ``msg`` as the DBC's physical signal values."""
    if isinstance(msg, Reference):
        return {"theta_ref": msg.theta_ref_rad}
    names = {TruthTheta: "theta_e", TruthOmega: "omega_e", TruthId: "i_d", TruthIq: "i_q"}
    if type(msg) in names:
        return {names[type(msg)]: msg.value}
    if isinstance(msg, Control):
        return {"command": msg.command, "reason": msg.reason}
    if isinstance(msg, Ident):
        return {"version": msg.version, "fw_major": msg.fw_major, "fw_minor": msg.fw_minor,
                "name": int.from_bytes(msg.name, "little")}
    if isinstance(msg, IdentBuild):
        return {"build": int.from_bytes(msg.build.ljust(8, b"\0"), "little")}
    view = {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}
    if isinstance(view.get("reserved"), bytes):     # (v2 messages keep reserved bytes)
        del view["reserved"]
    if isinstance(msg, SensorCur):
        view["vdc"] = view.pop("vdc_dv") / 10
    if isinstance(msg, Actuation):
        view["loop_time"] = view.pop("loop_time_100ns") / 10
    return view


@pytest.mark.parametrize("msg", [m for m in SAMPLES if not isinstance(m, (ParamSet, ParamValue))],
                         ids=lambda m: type(m).__name__)
def test_dbc_decodes_real_payloads(db, msg):
    decoded = db.decode_message(DEFAULT_BASE_ID + msg.ID, msg.pack(), decode_choices=False)
    expected = _dbc_view(msg)
    assert set(decoded) == set(expected)
    for name, value in expected.items():
        assert decoded[name] == pytest.approx(value, rel=1e-12, abs=1e-12), name
    # and back: what a CAN tool would send is byte-identical to the codec
    assert db.encode_message(DEFAULT_BASE_ID + msg.ID, decoded, scaling=True) == msg.pack()


def test_dbc_scaling_examples(db):
    cur = db.decode_message(0x119, SensorCur(seq=9, adc_a=2048, adc_b=100, vdc_dv=5400).pack())
    assert cur["vdc"] == pytest.approx(540.0) and cur["adc_b"] == 100
    act = db.decode_message(0x120, Actuation(seq=3, state=6, horizon=4,
                                             loop_time_100ns=655).pack(), decode_choices=False)
    assert act["loop_time"] == pytest.approx(65.5) and act["state"] == 6
    pos = db.decode_message(0x118, SensorPos(seq=4, encoder_count=-123456).pack())
    assert pos["encoder_count"] == -123456
    ref = db.decode_message(0x110, Reference(3.141592653589793).pack())
    assert ref["theta_ref"] == 3.141592653589793
    assert db.get_message_by_name("SENSOR_CUR").get_signal_by_name("vdc").unit == "V"
    assert db.get_message_by_name("ACTUATION").get_signal_by_name("loop_time").unit == "us"


# --- serial link ------------------------------------------------------------------------

@pytest.fixture
def loop_link():
    link = SerialLink("loop://", role="bench")
    yield link
    link.shutdown()


def test_serial_loop_counts_crc_error_and_returns_next_good_frame(loop_link):
    good = Actuation(seq=11, state=3, horizon=2, loop_time_100ns=40)
    bad = bytearray(_raw(MsgId.ACTUATION, Actuation(seq=10, state=1).pack()))
    bad[3] ^= 0x10
    loop_link.write_raw(cobs_encode(bytes(bad)) + b"\x00" + encode_frame(good))
    assert loop_link.recv(1.0) == good
    assert loop_link.stats.crc_errors == 1
    assert loop_link.stats.received == 1
    assert [e.kind for e in loop_link.events] == ["crc"]


def test_serial_loop_truncated_frame_then_good_one(loop_link):
    good = Ident(version=1, fw_major=1, fw_minor=0, name=b"SIMD")
    loop_link.write_raw(encode_frame(Actuation(seq=1))[:6] + b"\x00" + encode_frame(good))
    assert loop_link.recv(1.0) == good
    assert loop_link.stats.framing_errors == 1
    assert loop_link.stats.crc_errors == 0


def test_serial_loop_unknown_id_and_wrong_direction(loop_link):
    good = Actuation(seq=2, state=4)
    loop_link.write_raw(cobs_encode(_raw(0x9F, bytes(8))) + b"\x00"
                        + encode_frame(SensorPos(seq=2)) + encode_frame(good))
    assert loop_link.recv(1.0) == good
    assert loop_link.stats.unknown_ids == 1
    assert loop_link.stats.wrong_direction == 1


def test_serial_send_batch_is_one_write_of_13_bytes_each(loop_link):
    msgs = [Actuation(seq=k, state=k % 8) for k in range(3)]
    loop_link.send_batch(msgs)
    assert loop_link.stats.sent == 3
    assert [loop_link.recv(1.0) for _ in msgs] == msgs


def test_serial_recv_waits_for_the_rest_of_a_split_frame(loop_link):
    frame = encode_frame(Actuation(seq=5, state=2))
    loop_link.write_raw(frame[:5])
    timer = threading.Timer(0.05, loop_link.write_raw, args=(frame[5:],))
    timer.start()
    try:
        assert loop_link.recv(1.0) == Actuation(seq=5, state=2)
    finally:
        timer.join()


def test_pty_master_raises_link_error_once_the_dut_is_gone():
    pair = PtyPair()
    bench = pair.master_link("bench")
    dut = SerialLink(pair.slave_path, role="dut")
    try:
        bench.send(Hello(ts_ns=100_000, flags=FLAG_LOCKSTEP))
        assert dut.recv(2.0) == Hello(ts_ns=100_000, flags=FLAG_LOCKSTEP)
        dut.send(Ident(name=b"TEST"))
        assert bench.recv(2.0) == Ident(name=b"TEST")
        dut.shutdown()
        pair.close_slave()
        t0 = time.perf_counter()
        with pytest.raises(LinkError, match="Input/output error|EIO|Errno 5"):
            bench.recv(2.0)
        assert time.perf_counter() - t0 < 1.5
    finally:
        dut.shutdown()
        bench.shutdown()
        pair.close()


# --- CAN link (python-can virtual bus) --------------------------------------------------

@pytest.fixture
def can_pair():
    channel = f"test_protocol_{uuid.uuid4().hex}"
    bench = CanLink("virtual", channel, role="bench")
    dut = CanLink("virtual", channel, role="dut")
    yield bench, dut
    bench.shutdown()
    dut.shutdown()


def test_can_round_trip_both_directions(can_pair):
    bench, dut = can_pair
    sample = [Reference(0.5), SensorPos(seq=7, encoder_count=-5),
              SensorCur(seq=7, adc_a=2048, adc_b=2048, vdc_dv=5400)]
    bench.send_batch(sample)
    assert [dut.recv(1.0) for _ in sample] == sample
    dut.send(Actuation(seq=7, state=2, horizon=3, loop_time_100ns=99))
    assert bench.recv(1.0) == Actuation(seq=7, state=2, horizon=3, loop_time_100ns=99)
    assert bench.stats.sent == 3 and dut.stats.received == 3


def test_can_unknown_and_extended_ids_are_counted(can_pair):
    bench, dut = can_pair
    bench.send_raw(0x1FF, bytes(8))                                  # not in the table
    bench.send_raw(DEFAULT_BASE_ID + MsgId.SENSOR_POS, SensorPos(seq=1).pack(),
                   is_extended_id=True)                              # right number, 29 bit
    bench.send(SensorPos(seq=2, encoder_count=42))
    assert dut.recv(1.0) == SensorPos(seq=2, encoder_count=42)
    assert dut.stats.unknown_ids == 2
    assert dut.stats.framing_errors == 0
    assert any("extended" in e.detail for e in dut.events)


def test_can_bad_dlc_is_a_framing_error(can_pair):
    bench, dut = can_pair
    bench.send_raw(DEFAULT_BASE_ID + MsgId.SENSOR_CUR, bytes(6))
    bench.send(SensorCur(seq=3))
    assert dut.recv(1.0) == SensorCur(seq=3)
    assert dut.stats.framing_errors == 1


def test_can_wrong_direction_is_counted(can_pair):
    bench, dut = can_pair
    dut.send(SensorPos(seq=1))             # a DUT never sends sensor frames
    dut.send(Actuation(seq=1, state=1))
    assert bench.recv(1.0) == Actuation(seq=1, state=1)
    assert bench.stats.wrong_direction == 1
    bench.send(Actuation(seq=1, state=1))  # nor does the bench send actuations
    assert dut.recv(0.05) is None
    assert dut.stats.wrong_direction == 1


def test_can_recv_times_out(can_pair):
    bench, _ = can_pair
    t0 = time.perf_counter()
    assert bench.recv(0.05) is None
    assert time.perf_counter() - t0 < 2.0
    assert bench.stats.timeouts == 1
    assert bench.recv(0.0) is None          # a poll is not a timeout
    assert bench.stats.timeouts == 1


def test_shutdown_is_idempotent(can_pair):
    bench, dut = can_pair
    for link in (bench, dut):
        link.shutdown()
        link.shutdown()
        assert link.closed
    serial = SerialLink("loop://")
    with serial:
        pass
    serial.shutdown()
    assert serial.closed
