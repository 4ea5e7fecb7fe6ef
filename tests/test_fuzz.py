"""Fuzzing the bench's input paths: anything that arrives gives a result or a typed error.

Targets: the serial deframer and frame decoder (alone and through ``SerialLink.recv``),
the message codec, the CAN receive path (python-can ``virtual`` bus), the bench and
threshold TOML loaders, and the MCAP run-log reader. Property, for every target: either
a decoded result or a typed error (``FrameError``, ``ConfigError``, ``RunLogError`` — all
``HilError``), counted where the target counts; never another exception, never a hang
(each example runs under a SIGALRM guard), and bounded memory (the deframer's buffer,
tracemalloc peaks of the reader).

Deterministic: ``derandomize=True`` and no example database, so every run tries the
same inputs. The number of inputs tried per target is printed (``pytest -s``) and
recorded with ``record_property`` (``fuzz_inputs``), so it lands in the JUnit XML that
``benchmarks/reliability_report.py`` reads.

Bugs this file found (minimal inputs in ``FOUND``, each now a regression test
``test_found_*``; fixed in c8e320c): non-UTF-8 and deeply nested TOML and integers
beyond float range escaping the loaders as UnicodeDecodeError / RecursionError /
OverflowError; read_run preallocating a corrupted length prefix (3.75 GiB for a 25 kB
file) and letting TypeError/ValueError escape for valid MCAP files with foreign JSON on
our topics. Still open (strict xfail): ``test_bug_load_thresholds_on_a_directory``.
``benchmarks/fuzz.py`` (the long run, 10⁵ inputs) found four more, also in ``FOUND`` and
kept below as ``test_found_*``: 4300-digit TOML integers, integers beyond float range in
settings, MCAP blocks that start beyond the data, bad ``--controller-json``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import signal
import tracemalloc
from collections import Counter
from contextlib import contextmanager

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.can_link import DEFAULT_BASE_ID, CanLink
from drivers.errors import FrameError
from drivers.framing import MAX_PACKET, Deframer, decode_frame, encode_frame
from drivers.protocol import (MESSAGE_TYPES, TRUTH_TYPES, Actuation, Control, Hello, Ident,
                              Message, MsgId, Reference, SensorCur, SensorPos, decode)
from drivers.serial_link import SerialLink
from hil.targets.bench_config import BenchConfig, load_bench, parse_bench
from hil.targets.kinds import emulated_options
from runrecord import RunLogError, RunRecord, read_run
from runrecord.thresholds import load_thresholds, parse_thresholds
from plant_rt.errors import ConfigError

#: inputs tried per target (every call of the property body, shrinking included)
TRIED: Counter = Counter()
#: wall-clock bound of one example: a hang fails the test instead of blocking the suite
EXAMPLE_TIMEOUT_S = 5.0


def fuzz_settings(n: int):
    return settings(max_examples=n, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


class Hang(BaseException):
    """Raised by the SIGALRM guard; a BaseException so no ``except Exception`` hides it."""


@contextmanager
def bounded(seconds: float = EXAMPLE_TIMEOUT_S):
    def on_alarm(signum, frame):
        raise Hang(f"example still running after {seconds} s")
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def report(record_property, target: str, **extra) -> None:
    n = TRIED[target]
    record_property("fuzz_target", target)
    record_property("fuzz_inputs", n)
    for k, v in extra.items():
        record_property(k, json.dumps(v) if not isinstance(v, (int, float, str)) else v)
    more = "".join(f", {k} {v}" for k, v in extra.items())
    print(f"\nfuzz {target}: {n} inputs tried{more}")


# ------------------------------------------------------------------ strategies

u8, u16 = st.integers(0, 0xFF), st.integers(0, 0xFFFF)
u32, i32 = st.integers(0, 2**32 - 1), st.integers(-2**31, 2**31 - 1)
any_float = st.floats(allow_nan=True, allow_infinity=True)
MESSAGES = st.one_of(
    st.builds(Hello, version=u16, ts_ns=u32, flags=u8, reserved=u8),
    st.builds(Ident, version=u16, fw_major=u8, fw_minor=u8,
              name=st.binary(min_size=4, max_size=4)),
    st.builds(Control, command=u8, reason=u8),
    st.builds(Reference, theta_ref_rad=any_float),
    *(st.builds(cls, value=any_float) for cls in TRUTH_TYPES),
    st.builds(SensorPos, seq=u16, encoder_count=i32, status=u8, reserved=u8),
    st.builds(SensorCur, seq=u16, adc_a=u16, adc_b=u16, vdc_dv=u16),
    st.builds(Actuation, seq=u16, state=st.integers(0, 7), flags=u8, horizon=u16,
              loop_time_100ns=u16),
)


@st.composite
def corrupted_frame(draw):
    frame = bytearray(encode_frame(draw(MESSAGES)))
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(frame) - 1))
        frame[i] = draw(u8)
    return bytes(frame)


#: one piece of a byte stream: a valid frame, a corrupted one, garbage, delimiters
SEGMENT = st.one_of(
    st.tuples(st.just("frame"), MESSAGES),
    st.tuples(st.just("raw"), corrupted_frame()),
    st.tuples(st.just("raw"), st.binary(max_size=3 * MAX_PACKET)),
    st.tuples(st.just("raw"), st.binary(max_size=3 * MAX_PACKET).map(
        lambda b: b.replace(b"\x00", b"\x01"))),                 # long runs, no delimiter
    st.tuples(st.just("raw"), st.sampled_from([b"\x00", b"\x00\x00", b"\x01\x00"])),
)


def build_stream(segments) -> tuple[bytes, list]:
    """The bytes, and the messages a correct deframer must recover: every valid frame
    that starts the stream or follows a 0x00 (a frame carries its own delimiter)."""
    out = bytearray()
    expected = []
    for kind, item in segments:
        if kind == "frame":
            if not out or out[-1] == 0:
                expected.append(item)
            out += encode_frame(item)
        else:
            out += item
    return bytes(out), expected


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    pos = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(pos, pos[1:]) if b > a]


def same_message(a: Message, b: Message) -> bool:
    return a.ID == b.ID and a.pack() == b.pack()     # pack(): NaN-safe equality


# ------------------------------------------------------------------ serial framing

def test_fuzz_deframer_and_decode_frame(record_property):
    outcome = Counter()

    @fuzz_settings(600)
    @given(st.lists(SEGMENT, max_size=25), st.lists(st.integers(0, 10_000), max_size=30))
    def prop(segments, cuts):
        TRIED["deframer"] += 1
        stream, expected = build_stream(segments)
        chunks = chunked(stream, cuts)
        with bounded():
            d = Deframer()
            decoded = []
            for chunk in chunks:
                for packet in d.feed(chunk):
                    # memory: a packet is at most what was buffered plus this chunk
                    assert len(packet) <= MAX_PACKET + len(chunk)
                    try:
                        msg = decode_frame(packet)
                    except FrameError as err:
                        outcome[type(err).__name__] += 1
                        continue
                    assert isinstance(msg, Message) and type(msg) is MESSAGE_TYPES[msg.ID]
                    decoded.append(msg)
                    outcome["ok"] += 1
                assert len(d._buf) <= MAX_PACKET       # bounded between feeds
        # resynchronisation: every frame after a delimiter is recovered, in order
        it = iter(decoded)
        for want in expected:
            assert any(same_message(want, got) for got in it), \
                f"valid frame {want} after a delimiter was not recovered"

    prop()
    report(record_property, "deframer", outcomes=dict(outcome))


class BytesPort:
    """A pyserial-like port that returns the given chunks, one per read (no fd)."""

    def __init__(self, chunks):
        self.chunks = list(chunks)
        self.timeout = 0

    def fileno(self):
        raise OSError("no file descriptor")

    @property
    def in_waiting(self) -> int:
        return len(self.chunks[0]) if self.chunks else 0

    def read(self, n: int) -> bytes:
        return self.chunks.pop(0) if self.chunks else b""

    def write(self, data: bytes) -> int:
        return len(data)

    def close(self) -> None:
        pass


def test_fuzz_serial_link_recv_counts_every_packet(record_property):
    """Through the whole receive path: every packet is a message or exactly one count."""
    totals = Counter()

    @fuzz_settings(300)
    @given(st.lists(SEGMENT, max_size=20), st.lists(st.integers(0, 10_000), max_size=20),
           st.sampled_from(["bench", "dut"]))
    def prop(segments, cuts, role):
        TRIED["serial_link"] += 1
        stream, _ = build_stream(segments)
        chunks = chunked(stream, cuts)
        ref = Deframer()
        n_packets = sum(len(ref.feed(c)) for c in chunks)
        link = SerialLink("fuzz://", role=role, port=BytesPort(chunks))
        got = []
        with bounded():
            for _ in range(10 * (n_packets + len(chunks)) + 10):
                msg = link.recv(0.0)
                if msg is not None:
                    assert msg.ID in link._accepts
                    got.append(msg)
                elif not link._port.chunks and not link._pending:
                    break
            else:
                raise AssertionError("recv never drained its input")
        s = link.stats
        assert s.received == len(got)
        assert s.received + s.crc_errors + s.framing_errors + s.unknown_ids \
            + s.wrong_direction == n_packets
        assert s.timeouts == 0 and len(link._deframer._buf) <= MAX_PACKET
        link.shutdown()
        for k, v in s.as_dict().items():
            totals[k] += v

    prop()
    report(record_property, "serial_link", counters={k: v for k, v in totals.items() if v})


# ------------------------------------------------------------------ message codec

def test_fuzz_protocol_decode(record_property):
    outcome = Counter()

    @fuzz_settings(2000)
    @given(st.one_of(st.sampled_from([int(i) for i in MsgId]), st.integers(-2**70, 2**70)),
           st.one_of(st.binary(min_size=8, max_size=8), st.binary(max_size=20)))
    def prop(msg_id, payload):
        TRIED["protocol_decode"] += 1
        with bounded():
            try:
                msg = decode(msg_id, payload)
            except FrameError as err:
                outcome[type(err).__name__] += 1
                return
        outcome["ok"] += 1
        assert msg.ID == msg_id and len(payload) == 8
        assert decode(msg_id, msg.pack()).pack() == msg.pack()   # stable round trip

    prop()
    report(record_property, "protocol_decode", outcomes=dict(outcome))


def test_fuzz_protocol_round_trip(record_property):
    @fuzz_settings(400)
    @given(MESSAGES)
    def prop(msg):
        TRIED["protocol_round_trip"] += 1
        with bounded():
            frame = encode_frame(msg)
            assert len(frame) <= 13 and frame.count(0) == 1 and frame[-1] == 0
            assert same_message(decode_frame(frame[:-1]), msg)
            assert same_message(decode(int(msg.ID), msg.pack()), msg)

    prop()
    report(record_property, "protocol_round_trip")


# ------------------------------------------------------------------ CAN receive path

def test_fuzz_can_link_recv(record_property):
    can = pytest.importorskip("can")
    channel = f"fuzz-{os.getpid()}"
    sender = can.Bus(interface="virtual", channel=channel)
    link = CanLink("virtual", channel, role="bench")
    outcome = Counter()
    frame = st.fixed_dictionaries({
        "arbitration_id": st.one_of(st.sampled_from([DEFAULT_BASE_ID + MsgId.IDENT,
                                                     DEFAULT_BASE_ID + MsgId.ACTUATION]),
                                    st.integers(DEFAULT_BASE_ID, DEFAULT_BASE_ID + 0x21),
                                    st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF)),
        "is_extended_id": st.booleans(),
        "data": st.one_of(st.binary(min_size=8, max_size=8), st.binary(max_size=8)),
        "is_remote_frame": st.sampled_from([False, False, False, True]),
        "is_error_frame": st.sampled_from([False, False, False, True]),
    })

    @fuzz_settings(500)
    @given(st.lists(frame, min_size=1, max_size=4))
    def prop(frames):
        TRIED["can_link"] += 1
        for f in frames:
            before = link.stats.as_dict()
            sender.send(can.Message(check=False, **f))
            with bounded():
                msg = link.recv(0.0)
            after = link.stats.as_dict()
            delta = {k: after[k] - before[k] for k in after if after[k] != before[k]}
            counted = {k: v for k, v in delta.items()
                       if k not in ("received", "events_dropped")}
            msg_id = f["arbitration_id"] - DEFAULT_BASE_ID
            plain = not (f["is_extended_id"] or f["is_remote_frame"] or f["is_error_frame"])
            if msg is None:
                # not a message: exactly one error counter moved by exactly one
                assert len(counted) == 1 and list(counted.values()) == [1], (f, delta)
                outcome[next(iter(counted))] += 1
            else:
                assert delta == {"received": 1}, (f, delta)
                assert plain and msg.ID == msg_id and msg.ID in link._accepts
                assert msg.pack() == bytes(f["data"])
                outcome["received"] += 1
            if plain and msg_id == MsgId.ACTUATION and len(f["data"]) == 8 \
                    and f["data"][2] <= 7:
                assert isinstance(msg, Actuation)      # a valid actuation always gets in

    try:
        prop()
    finally:
        link.shutdown()
        sender.shutdown()
    report(record_property, "can_link", outcomes=dict(outcome))


# ------------------------------------------------------------------ bench / thresholds

#: TOML-like values (tomllib returns integers of any size, so some are beyond float range)
BIG = 2**1000
HUGE = st.sampled_from([10**309, -10**309, 2**1024, 10**400])
scalar = st.one_of(st.none(), st.booleans(), st.integers(-BIG, BIG), HUGE, any_float,
                   st.text(max_size=12), st.binary(max_size=4), st.dates(), st.datetimes(),
                   st.sampled_from(["emulated", "hil", "sil", "serial", "can", "lockstep",
                                    "realtime", "/dev/ttyUSB0", "SIMD", ""]),
                   st.integers(0, 200), st.floats(0, 1e6))
nested = st.recursive(scalar, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(max_size=6), inner, max_size=4),
                      max_leaves=12)
BENCH_KEYS = {"target": ["kind"],
              "link": ["type", "url", "baudrate", "interface", "channel", "bitrate"],
              "dut": ["command", "expect_name", "startup_timeout_s"],
              "timing": ["mode", "fs_hz", "response_timeout_s", "retries"]}
#: mostly valid values, so that the range and consistency checks are reached
GOOD = {"kind": st.sampled_from(["emulated", "hil", "sil"]),
        "type": st.sampled_from(["serial", "can"]), "url": st.text(max_size=12),
        "baudrate": st.integers(0, 200_000_000), "interface": st.text(max_size=8),
        "channel": st.text(max_size=8), "bitrate": st.integers(0, 10_000_000),
        "command": st.text(max_size=12), "expect_name": st.text(max_size=4),
        "startup_timeout_s": st.floats(-1, 5000) | st.integers(-1, 5000) | HUGE,
        "mode": st.sampled_from(["lockstep", "realtime"]),
        "fs_hz": st.floats(allow_nan=True) | st.integers(-10, 200_000) | HUGE,
        "response_timeout_s": st.floats(-1, 700), "retries": st.integers(-2, 120)}
near_valid_bench = st.fixed_dictionaries({}, optional={
    table: st.fixed_dictionaries({}, optional={k: GOOD[k] | scalar if i % 3 == 0 else GOOD[k]
                                               for i, k in enumerate(keys)})
    for table, keys in BENCH_KEYS.items()})
bench_docs = st.one_of(
    near_valid_bench, near_valid_bench,
    st.dictionaries(st.text(max_size=8), nested, max_size=5),
    st.dictionaries(st.sampled_from(sorted(BENCH_KEYS)) | st.text(max_size=4),
                    st.dictionaries(st.sampled_from(sorted({k for v in BENCH_KEYS.values()
                                                            for k in v})) | st.text(max_size=4),
                                    scalar | nested, max_size=6) | nested,
                    max_size=4))
THRESHOLD_KEYS = ["min", "max", "unit", "paper", "why"]
entry = st.dictionaries(st.sampled_from(THRESHOLD_KEYS) | st.text(max_size=4),
                        scalar | nested, max_size=6)
good_entry = st.fixed_dictionaries(
    {"unit": st.text(max_size=4), "why": st.text(max_size=8)},
    optional={"min": st.floats(allow_nan=True) | st.integers(-BIG, BIG) | HUGE,
              "max": st.floats(allow_nan=True) | st.integers(-BIG, BIG) | HUGE,
              "paper": st.floats() | st.none() | st.text(max_size=2)})
names = st.sampled_from(["E1", "E7", "itae_pos", "aave", "nmpsc"]) | st.text(max_size=4)
threshold_docs = st.one_of(
    st.dictionaries(names, st.dictionaries(names, st.dictionaries(names, good_entry,
                                                                  max_size=3), max_size=2),
                    max_size=2),
    st.dictionaries(st.text(max_size=6), nested, max_size=4),
    st.dictionaries(st.text(max_size=4), st.dictionaries(
        st.text(max_size=4), st.dictionaries(st.text(max_size=4), entry | nested, max_size=3)
        | nested, max_size=3) | nested, max_size=3))


def test_fuzz_parse_bench(record_property):
    outcome = Counter()

    @fuzz_settings(700)
    @given(bench_docs)
    def prop(doc):
        TRIED["parse_bench"] += 1
        with bounded():
            try:
                cfg = parse_bench(doc, "fuzz.toml")
            except ConfigError as err:
                assert "fuzz.toml" in str(err)           # every error names the file
                outcome["ConfigError"] += 1
                return
        assert isinstance(cfg, BenchConfig)
        emulated_options(cfg)
        outcome["ok"] += 1

    prop()
    report(record_property, "parse_bench", outcomes=dict(outcome))


def test_fuzz_parse_thresholds(record_property):
    outcome = Counter()

    @fuzz_settings(700)
    @given(threshold_docs)
    def prop(doc):
        TRIED["parse_thresholds"] += 1
        with bounded():
            try:
                out = parse_thresholds(doc, "fuzz.toml")
            except ConfigError as err:
                assert "fuzz.toml" in str(err)
                outcome["ConfigError"] += 1
                return
        assert isinstance(out, dict)
        outcome["ok" if out else "ok_empty"] += 1

    prop()
    report(record_property, "parse_thresholds", outcomes=dict(outcome))


#: TOML-ish text: fragments of real bench/threshold files, shuffled and mutated
TOML_FRAGMENTS = ["[target]\n", "kind = \"emulated\"\n", "kind = \"hil\"\n", "[link]\n",
                  "type = \"serial\"\n", "url = \"/dev/ttyUSB0\"\n", "baudrate = 12000000\n",
                  "[timing]\n", "mode = \"realtime\"\n", "fs_hz = 1e4\n", "retries = 3\n",
                  "response_timeout_s = 0.5\n", "[dut]\n", "command = \"x {link}\"\n",
                  "[E1.itae_pos.aave]\n", "max = 0.855\n", "min = -1\n", "unit = \"rad\"\n",
                  "why = \"paper\"\n", "paper = 0.7771\n", "a = [1, 2, [3]]\n",
                  "b = { c = 1 }\n", "t = 1979-05-27T07:32:00Z\n", "x = nan\n", "y = inf\n",
                  "\"\"\"", "'", "[[arr]]\n", "=", "\n", "#", "[", "]", "{", "}"]
toml_text = st.one_of(
    st.text(max_size=200),
    st.lists(st.sampled_from(TOML_FRAGMENTS) | st.text(max_size=6), max_size=20).map("".join))
#: file contents: TOML-ish text (UTF-8), arbitrary bytes, text with bytes spliced in
toml_bytes = st.one_of(
    toml_text.map(lambda t: t.encode("utf-8", "surrogatepass")),
    st.binary(max_size=300),
    st.tuples(toml_text, st.binary(min_size=1, max_size=4)).map(
        lambda tb: tb[0].encode("utf-8", "surrogatepass") + tb[1]),
    st.integers(1, 3000).map(lambda n: b"a = " + b"[" * n),
    st.integers(300, 420).map(lambda n: b"[timing]\nfs_hz = 1" + b"0" * n + b"\n"))


def _check_loader(tmp_path, loader, outcome, data: bytes, kind: str):
    path = tmp_path / f"fuzz-{kind}.toml"
    path.write_bytes(data)
    with bounded():
        try:
            loader(path)
        except ConfigError as err:
            assert str(path) in str(err)
            outcome["ConfigError"] += 1
            return
    outcome["ok"] += 1


def test_fuzz_load_bench_file(tmp_path, record_property):
    """Arbitrary bytes as a bench file."""
    outcome = Counter()

    @fuzz_settings(400)
    @given(toml_bytes)
    def prop(data):
        TRIED["load_bench"] += 1
        _check_loader(tmp_path, load_bench, outcome, data, "bench")

    prop()
    report(record_property, "load_bench", outcomes=dict(outcome))


def test_fuzz_load_thresholds_file(tmp_path, record_property):
    outcome = Counter()

    @fuzz_settings(400)
    @given(toml_bytes)
    def prop(data):
        TRIED["load_thresholds"] += 1
        _check_loader(tmp_path, load_thresholds, outcome, data, "thresholds")

    prop()
    report(record_property, "load_thresholds", outcomes=dict(outcome))


# --- bugs found by this file (fixed in c8e320c): minimal inputs, kept as regressions

FOUND = {
    "not_utf8": "load_bench/load_thresholds let UnicodeDecodeError escape for a file that "
                "is not UTF-8 (minimal input: the single byte b'\\x80'): tomllib.load "
                "decodes before parsing and only TOMLDecodeError/OSError were caught",
    "deep_nesting": "load_bench/load_thresholds let RecursionError escape for deeply nested "
                    "TOML (minimal input: 'a = ' + '[' * 1000): tomllib recurses per level",
    "huge_integer": "parse_bench raised OverflowError for an integer beyond float range, "
                    "which tomllib accepts ([dut] startup_timeout_s = 10**309: float() of "
                    "the int); parse_thresholds likewise for min/max (Limit called "
                    "math.isnan on the int)",
    "prealloc": "read_run allocated 3.75 GiB (tracemalloc peak) for a 25 kB log whose "
                "first metadata record's u32 name length (byte 50) was set to 0xF0000000: "
                "mcap's StreamReader calls file.read(length), and CPython's FileIO.read(n) "
                "allocates n bytes first; record_size_limit does not cover strings",
    "hostile_block": "read_run let TypeError/ValueError escape for a valid MCAP file with "
                     "a 'run' metadata record whose '/plant_state' message was the JSON 0 "
                     "(_assemble indexed m['k0'] outside the try), or a block without "
                     "fields (max() of nothing); {'k0': 10**12, …} asked np.full for 10**12 "
                     "floats",
    # found by benchmarks/fuzz.py (10⁵ inputs), fixed with it
    "long_integer": "load_bench/load_thresholds let ValueError escape for an integer of more "
                    "than 4300 digits (tomllib: 'Exceeds the limit (4300 digits) for integer "
                    "string conversion'); read_toml caught only TOMLDecodeError",
    "int_beyond_float": "check_range raised OverflowError (math.isfinite of an int beyond "
                        "float range) for `hil run E1 --n2 1000…0` (401 digits) and for "
                        "such an integer in --controller-json: a traceback instead of "
                        "'--n2 <1329-bit integer>: must be finite'",
    "block_beyond_data": "read_run allocated arrays as long as a block's k0 said: a 1 kB "
                         "valid MCAP file whose only /plant_state block had k0 = 99999999 "
                         "made _assemble fill 10**8-period arrays for every field (GBs, "
                         "still running after 5 s); a block may now start only where the "
                         "blocks before it end (else malformed, skipped)",
    "controller_json": "hil dsp-sim --controller-json let RecursionError ('[' * 100000) and "
                       "ValueError (a 5000-digit integer) escape: only JSONDecodeError was "
                       "caught (found writing the fuzz target; dsp_sim.process."
                       "controller_from_json now turns both into ConfigError)",
}


@pytest.mark.parametrize("loader", [load_bench, load_thresholds], ids=["bench", "thresholds"])
@pytest.mark.parametrize("data, why", [(b"\x80", "not_utf8"),
                                       (b"a = " + b"[" * 1000, "deep_nesting"),
                                       (b"[dut]\nstartup_timeout_s = 1" + b"0" * 309 + b"\n",
                                        "huge_integer"),
                                       (b"[E.m.c]\nmax = 1" + b"0" * 309
                                        + b"\nunit = ''\nwhy = 'x'\n", "huge_integer")],
                         ids=["not-utf8", "deep", "huge-bench", "huge-threshold"])
def test_found_loader_inputs_are_config_errors(tmp_path, loader, data, why):
    path = tmp_path / "found.toml"
    path.write_bytes(data)
    with pytest.raises(ConfigError):
        loader(path)


def test_found_huge_integer_in_parsed_dicts():
    with pytest.raises(ConfigError):
        parse_bench({"dut": {"startup_timeout_s": 10**309}})
    with pytest.raises(ConfigError):
        parse_thresholds({"E": {"m": {"c": {"max": 10**309, "unit": "", "why": "x"}}}})


BUG_DIRECTORY = ("load_thresholds lets IsADirectoryError (an OSError) escape when the path "
                 "is a directory or unreadable (minimal input: load_thresholds('/tmp')); "
                 "load_bench turns the same into ConfigError('cannot read bench file …'). "
                 "Fix in runrecord/thresholds.py load_thresholds: add `except OSError as err: raise "
                 "ConfigError(f\"cannot read thresholds file {p}: {err}\") from err` after "
                 "the FileNotFoundError clause")


def test_fixed_load_thresholds_on_a_directory(tmp_path):
    with pytest.raises(ConfigError):
        load_thresholds(tmp_path)


def test_load_bench_on_a_directory_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError):
        load_bench(tmp_path)


# ------------------------------------------------------------------ MCAP run-log reader

@pytest.fixture(scope="module")
def real_log(tmp_path_factory) -> bytes:
    """A real, complete run log: E1 for 0.03 s on the model target, written as the
    plugin writes it (with events and link stats, so every channel is present)."""
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.model import run_once
    from hil.run.log_run import write_run_log
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.03)
    r = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = dataclasses.replace(r, events=({"time_s": 0.01, "kind": "crc",
                                        "detail": "CRC mismatch"},),
                            link_stats={"sent": 1, "received": 1, "late": 0})
    path = tmp_path_factory.mktemp("fuzzlog") / "E1.mcap"
    log = write_run_log(r, exp, path)
    log.finish()
    data = path.read_bytes()
    assert read_run(path).complete
    return data


def _read(tmp_path, data: bytes, outcome, kind: str, mem_limit: int | None = None):
    path = tmp_path / f"fuzz-{kind}.mcap"
    path.write_bytes(data)
    if mem_limit:
        tracemalloc.start()
    rec = None
    try:
        with bounded():
            try:
                rec = read_run(path)
            except RunLogError:
                outcome["RunLogError"] += 1
    finally:
        if mem_limit:
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            outcome["peak_kib_max"] = max(outcome["peak_kib_max"], peak // 1024)
            assert peak < mem_limit, f"read_run used {peak / 2**20:.1f} MiB on " \
                                     f"{len(data)} bytes"
    if rec is None:
        return None
    assert isinstance(rec, RunRecord)
    outcome["complete" if rec.complete else "incomplete"] += 1
    if not rec.complete:
        assert rec.incomplete_reason
    return rec


MCAP_MAGIC = b"\x89MCAP0\r\n"


def test_fuzz_read_run_arbitrary_bytes(tmp_path, real_log, record_property):
    outcome = Counter()

    @fuzz_settings(300)
    @given(st.one_of(st.binary(max_size=2000),
                     st.binary(max_size=500).map(lambda b: MCAP_MAGIC + b),
                     st.integers(0, len(real_log)).flatmap(
                         lambda n: st.binary(max_size=300).map(
                             lambda b: real_log[:n] + b))))
    def prop(data):
        TRIED["read_run_bytes"] += 1
        _read(tmp_path, data, outcome, "bytes")

    prop()
    report(record_property, "read_run_bytes", outcomes=dict(outcome))


@st.composite
def mutated(draw, base: bytes):
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 8))):
        op = draw(st.sampled_from(["set", "set", "flip", "delete", "insert", "zero_run"]))
        i = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "set":
            data[i] = draw(u8)
        elif op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 64))]
        elif op == "insert":
            data[i:i] = draw(st.binary(min_size=1, max_size=32))
        else:
            data[i:i + 8] = b"\xff" * 8 if draw(st.booleans()) else b"\x00" * 8
        if not data:
            break
    return bytes(data)


def test_fuzz_read_run_mutated_log(tmp_path, real_log, record_property):
    outcome = Counter()

    @fuzz_settings(300)
    @given(st.data())
    def prop(data):
        TRIED["read_run_mutated"] += 1
        _read(tmp_path, data.draw(mutated(real_log)), outcome, "mutated",
              mem_limit=64 * 2**20)

    prop()
    report(record_property, "read_run_mutated", outcomes=dict(outcome),
           log_bytes=len(real_log))


def test_fuzz_read_run_truncated_log(tmp_path, real_log, record_property):
    """Every truncation point of a real log: readable (then incomplete) or a typed error,
    and never more periods than the complete log has."""
    outcome = Counter()
    full = read_run(_write(tmp_path, real_log)).data["theta_rad"].size
    step = max(1, len(real_log) // 400)
    for n in list(range(0, len(real_log), step)) + [len(real_log) - 1]:
        TRIED["read_run_truncated"] += 1
        rec = _read(tmp_path, real_log[:n], outcome, "truncated")
        if rec is not None:
            # cut after its result record (only the summary lost), the run is whole
            assert rec.truncated and (not rec.complete or rec.cut_after_result)
            assert rec.data.get("theta_rad", []).__len__() <= full
            if rec.complete:
                assert rec.data["theta_rad"].size == full
    report(record_property, "read_run_truncated", outcomes=dict(outcome),
           log_bytes=len(real_log))


def _write(tmp_path, data: bytes):
    p = tmp_path / "base.mcap"
    p.write_bytes(data)
    return p


def test_found_read_run_length_prefix_memory(tmp_path, real_log):
    """FOUND["prealloc"]: memory stays bounded by the file, not by a length prefix."""
    import struct
    data = bytearray(real_log)
    assert data[41] == 0x0C and data[54:57] == b"run"   # Metadata "run", name length at 50
    struct.pack_into("<I", data, 50, 0xF0000000)
    path = tmp_path / "prefix.mcap"
    path.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        try:
            read_run(path)
        except RunLogError:
            pass
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, f"peak {peak / 2**20:.0f} MiB for a {len(data)}-byte file"


# --- valid MCAP containers with hostile content on our topics

json_value = st.recursive(st.none() | st.booleans() | st.integers(-2**40, 2**40)
                          | st.floats(allow_nan=False) | st.text(max_size=6),
                          lambda inner: st.lists(inner, max_size=4)
                          | st.dictionaries(st.text(max_size=6), inner, max_size=4),
                          max_leaves=10)
block_payload = st.one_of(
    json_value,
    st.fixed_dictionaries({"k0": st.integers(-5, 400) | json_value, "t0_s": st.floats(0, 1)
                           | json_value, "ts_s": st.floats(0, 1) | json_value},
                          optional={"theta_rad": st.lists(st.floats(allow_nan=False)
                                                          | st.none(), max_size=20)
                                    | json_value,
                                    "omega_rad_s": st.lists(st.floats(0, 1), max_size=20)}))


def _foreign_mcap(messages, with_run: bool, metadata_values) -> bytes:
    from mcap.writer import Writer
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile="fuzz", library="fuzz")
    sid = w.register_schema(name="s", encoding="jsonschema", data=b"{}")
    chans = {}
    if with_run:
        w.add_metadata("run", {"experiment": json.dumps("E1")})
    for name, value in metadata_values:
        w.add_metadata(name, {"x": value})
    for topic, payload in messages:
        if topic not in chans:
            chans[topic] = w.register_channel(topic=topic, message_encoding="json",
                                              schema_id=sid)
        w.add_message(chans[topic], log_time=0, publish_time=0,
                      data=json.dumps(payload).encode())
    w.finish()
    return buf.getvalue()


hostile = st.tuples(
    st.lists(st.tuples(st.sampled_from(["/plant_state", "/events", "/measurements",
                                        "/link_stats", "/other"]), block_payload),
             max_size=5),
    st.booleans(),
    st.lists(st.tuples(st.sampled_from(["run", "result", "dut", "other"]),
                       st.text(max_size=10) | json_value.map(json.dumps)), max_size=3))
def test_fuzz_read_run_hostile_content(tmp_path, record_property):
    """Valid MCAP containers whose messages on our topics are arbitrary JSON: read (and
    then never complete if a block was malformed) or RunLogError, in bounded memory."""
    outcome = Counter()

    @fuzz_settings(300)
    @given(hostile)
    def prop(args):
        TRIED["read_run_hostile"] += 1
        messages, with_run, meta = args
        rec = _read(tmp_path, _foreign_mcap(messages, with_run, meta), outcome, "hostile",
                    mem_limit=64 * 2**20)
        if rec is not None and any(t == "/plant_state" and not _well_formed(m)
                                   for t, m in messages):
            assert not rec.complete

    prop()
    report(record_property, "read_run_hostile", outcomes=dict(outcome))


def _well_formed(m) -> bool:
    """A block message as our writer makes them."""
    if not isinstance(m, dict) or not isinstance(m.get("k0"), int) or m["k0"] < 0:
        return False
    if not all(isinstance(m.get(k), (int, float)) and not isinstance(m.get(k), bool)
               for k in ("t0_s", "ts_s")):
        return False
    fields = [m[f] for f in ("theta_rad", "omega_rad_s") if f in m]
    return bool(fields) and all(isinstance(v, list) and all(
        x is None or (isinstance(x, (int, float)) and not isinstance(x, bool)) for x in v)
        for v in fields)


@pytest.mark.parametrize("payload", [0, {"k0": 0, "t0_s": 0.0, "ts_s": 1e-4},
                                     {"k0": 10**12, "t0_s": 0, "ts_s": 0, "theta_rad": [0]}],
                         ids=["not-a-dict", "no-fields", "huge-k0"])
def test_found_read_run_hostile_block(tmp_path, payload):
    """FOUND["hostile_block"]: read, marked incomplete (malformed), small arrays."""
    path = tmp_path / "hostile.mcap"
    path.write_bytes(_foreign_mcap([("/plant_state", payload)], True, []))
    rec = read_run(path)
    assert not rec.complete and rec.incomplete_reason
    assert all(v.size < 10**6 for v in rec.data.values())


def test_fuzz_summary(record_property):
    """Runs last in this file: the totals (also printed with -s)."""
    total = sum(TRIED.values())
    record_property("fuzz_total_inputs", total)
    print("\nfuzz inputs per target: " + ", ".join(f"{k} {v}" for k, v in sorted(TRIED.items()))
          + f"; total {total}")


# --- bugs found by benchmarks/fuzz.py: minimal inputs, kept as regressions

@pytest.mark.parametrize("loader", [load_bench, load_thresholds], ids=["bench", "thresholds"])
def test_found_long_integer_in_toml_is_a_config_error(tmp_path, loader):
    """FOUND["long_integer"]."""
    path = tmp_path / "long.toml"
    path.write_bytes(b"[timing]\nfs_hz = 1" + b"0" * 5000 + b"\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        loader(path)


def test_found_integer_beyond_float_range_is_a_config_error():
    """FOUND["int_beyond_float"]: the check, not the float conversion, says no."""
    from dsp_sim.controllers.settings import ControllerParams
    from plant_rt import MotorParams
    for make in (lambda: ControllerParams(kp=10**400), lambda: ControllerParams(k2=-10**400),
                 lambda: ControllerParams(n2=10**400), lambda: MotorParams(rs_ohm=10**400)):
        with pytest.raises(ConfigError, match="must be finite"):
            make()
    with pytest.raises(ConfigError, match=r"^--n2 <1329-bit integer>: must be finite$"):
        ControllerParams.check_setting("n2", 10**400, where="--n2")


def test_found_cli_integer_beyond_float_range_exits_2_with_one_line():
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", "--n2",
                           "1" + "0" * 400], capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == "hil: error: --n2 <1329-bit integer>: must be finite"


def test_found_read_run_block_beyond_the_data(tmp_path):
    """FOUND["block_beyond_data"]: read at once, malformed, arrays as long as the data."""
    path = tmp_path / "far.mcap"
    path.write_bytes(_foreign_mcap([("/plant_state", {"k0": 99_999_999, "t0_s": 0.0,
                                                      "ts_s": 1e-4, "theta_rad": [0.0]})],
                                   True, []))
    with bounded(2.0):
        rec = read_run(path)
    assert rec.malformed == 1 and not rec.complete
    assert all(v.size == 0 for v in rec.data.values())


def test_blocks_written_in_order_still_read_with_a_topic_that_starts_late(tmp_path):
    """The rule behind the fix keeps what the writer does: a topic whose columns appear
    only in the final write (k0 > 0) starts where the other topics' blocks end."""
    block = lambda k0, name: {"k0": k0, "t0_s": k0 * 1e-4, "ts_s": 1e-4,  # noqa: E731
                              name: [float(k0 + i) for i in range(100)]}
    path = tmp_path / "late.mcap"
    path.write_bytes(_foreign_mcap([("/plant_state", block(0, "theta_rad")),
                                    ("/plant_state", block(100, "theta_rad")),
                                    ("/horizon", block(200, "horizon")),
                                    ("/plant_state", block(200, "theta_rad"))], True, []))
    rec = read_run(path)
    assert rec.malformed == 0
    assert rec.data["theta_rad"].size == 300 and rec.data["theta_rad"][299] == 299.0
    assert rec.data["horizon"][250] == 250.0


@pytest.mark.parametrize("text", ["[" * 100_000, '{"n2": 1' + "0" * 5000 + "}", "{",
                                  '{"n2": 0}'], ids=["deep", "long-int", "bad", "range"])
def test_found_controller_json_is_one_config_error(text):
    """FOUND["controller_json"]: hil dsp-sim's --controller-json parser."""
    from dsp_sim.process import controller_from_json
    with pytest.raises(ConfigError):
        controller_from_json(text)


def test_found_dsp_sim_bad_controller_json_exits_2():
    """(Protocol v2: hil dsp-sim takes no settings on its command line at all.)"""
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "dsp-sim", "--link",
                           "serial:/dev/null", "--controller-json", "[" * 100_000],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-500:]
    assert "unrecognized arguments: --controller-json" in proc.stderr
