#!/usr/bin/env python
"""Fuzz benchmark: ≥ 10⁵ random and mutated inputs through every input parser of the bench.

Run from the repository root::

    python benchmarks/fuzz.py                       # 100 000 inputs, seed 0 (≈ 2 min on 2 cores)
    python benchmarks/fuzz.py --count 20000         # fewer
    python benchmarks/fuzz.py --seed 7 --json f.json
    python benchmarks/fuzz.py --only deframer,runlog
    python benchmarks/fuzz.py --replay runlog:1234  # rerun one input, traceback not caught

``tests/test_fuzz.py`` is CI's short deterministic set (hypothesis); this is the long run.
Plain ``random.Random``: input *i* of parser *p* is drawn from its own generator seeded
with ``(seed, p, i)``, so every input can be rebuilt alone (``--replay p:i``) and a run
with the same ``--seed`` and ``--count`` tries the same inputs.

Parsers (``--count`` is split between them by the weights in ``PARSERS``):

* ``deframer``: byte streams of valid, corrupted and garbage COBS/CRC frames, cut into
  random chunks, through ``drivers.framing.Deframer`` + ``decode_frame``; every frame
  after a delimiter must be recovered, the buffer must stay ≤ ``MAX_PACKET``;
* ``protocol``: ``drivers.protocol.decode`` on any id and payload (bytes, bytearray,
  memoryview, any length); a decoded message must re-encode to the same payload;
* ``serial_link``: the same streams through ``SerialLink.recv`` (``drivers/link.py``),
  on a scripted port and (one input in eight) on a real raw pty pair; every packet is
  exactly one message or one error count;
* ``can_link``: classic and FD, standard and extended, data/remote/error frames of any
  length on a python-can ``virtual`` bus through ``CanLink.recv``;
* ``bench_toml`` / ``thresholds_toml``: files made by mutating ``bench.example.toml`` and
  ``testcases/thresholds.toml`` (bytes, lines, values: huge integers, nan, dates, deep
  nesting, arrays, inline tables …) through ``load_bench`` (then ``link_spec`` and the
  target table's ``emulated_options``) and ``load_thresholds``;
* ``runlog``: a small real MCAP run log (E1 for 0.03 s on the model target, with events and
  link stats, written by ``hil.run.log_run``) truncated, bit-flipped, spliced, with length
  fields set huge, and valid MCAP containers with hostile JSON on our topics, through
  ``runrecord.read_run``; memory (max RSS) may not grow by more than 64 MiB per input;
* ``controller_json``: ``dsp_sim.process.controller_from_json`` (JSON, then
  ``ControllerParams.from_dict``) on mutated JSON: what ``hil dsp-sim --controller-json``
  parses;
* ``cli``: ``hil run`` argument vectors (good and bad options and values, bench files)
  through the parser, the experiment lookup, the option checks and the target factory's
  request check (nothing is started or run).

Every input must parse or raise the parser's documented error: ``FrameError`` (framing,
protocol; a link counts it and never raises), ``ConfigError`` (TOML files, controller
settings, CLI values; argparse's own usage error, exit 2, for the CLI), ``RunLogError``
(MCAP) — all ``HilError`` (``plant_rt/errors.py``, ``drivers/errors.py``,
``runrecord/schema.py``). Anything else — another exception, a broken property, an input
still running after ``--timeout-s`` (SIGALRM), leaked file descriptors — is a **finding**,
printed with its parser, input index, exception and the innermost repository frame
(deduplicated; ``--findings-dir`` keeps each first input). Numbers only: the exit code is
0 unless the fuzzer itself crashes; the verdict is in the SUMMARY line.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import io
import json
import math
import os
import platform
import random
import resource
import signal
import struct
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if importlib.util.find_spec("plant_rt") is None:     # not pip-installed: use this checkout
    sys.path.insert(0, str(REPO))

from drivers.errors import FrameError  # noqa: E402
from plant_rt.errors import ConfigError, HilError  # noqa: E402

#: parser → share of --count
PARSERS = {"deframer": 0.20, "protocol": 0.20, "serial_link": 0.13, "can_link": 0.10,
           "bench_toml": 0.08, "thresholds_toml": 0.07, "runlog": 0.08,
           "controller_json": 0.07, "cli": 0.07}
MEM_LIMIT_MIB = 64
#: this many descriptors left open by one parser's inputs (after its warm-up) is a leak;
#: fewer are listed (e.g. a lock a module keeps for the life of the process)
FD_LEAK = 3


class Hang(BaseException):
    """Raised by the SIGALRM guard; a BaseException so no ``except Exception`` hides it."""


class PropertyBroken(AssertionError):
    """The parser returned, but not what it must (a lost frame, a wrong count …)."""


def expect(cond, what: str) -> None:
    if not cond:
        raise PropertyBroken(what)


# ------------------------------------------------------------------ random material

INTERESTING_INTS = [0, 1, -1, 2, 7, 8, 127, 128, 255, 256, 0x7FFF, 0x8000, 0xFFFF, 0x10000,
                    2**31 - 1, 2**31, 2**32 - 1, 2**32, 2**53, 2**63 - 1, 2**64, 10**15,
                    10**15 + 1, 10**309, -10**309, 2**1024, -(2**63)]
INTERESTING_FLOATS = [0.0, -0.0, 1e-300, 5e-324, 1e308, -1e308, math.inf, -math.inf,
                      math.nan, 0.1, 1e-4, 1e4, 1e6, 0.5, 2.5]


def rbytes(rng: random.Random, n: int) -> bytes:
    return rng.getrandbits(8 * n).to_bytes(n, "little") if n else b""


def rint(rng: random.Random) -> int:
    r = rng.random()
    if r < 0.4:
        return rng.choice(INTERESTING_INTS)
    if r < 0.7:
        return rng.randint(-300, 300_000)
    return rng.getrandbits(rng.choice((8, 16, 32, 64, 128))) * rng.choice((1, -1))


def rfloat(rng: random.Random) -> float:
    r = rng.random()
    if r < 0.4:
        return rng.choice(INTERESTING_FLOATS)
    if r < 0.7:
        return rng.uniform(-1e6, 1e6)
    return struct.unpack("<d", rbytes(rng, 8))[0]


def mutate_bytes(rng: random.Random, data: bytes, ops: int | None = None) -> bytes:
    """Byte-level mutations: set, flip, delete, insert, duplicate, runs, truncate."""
    b = bytearray(data)
    for _ in range(ops or rng.randint(1, 8)):
        n = len(b)
        i = rng.randrange(n) if n else 0
        op = rng.random()
        if not n or op < 0.08:
            b[i:i] = rbytes(rng, rng.randint(1, 32))
        elif op < 0.35:
            b[i] = rng.getrandbits(8)
        elif op < 0.55:
            b[i] ^= 1 << rng.randrange(8)
        elif op < 0.65:
            del b[i:i + rng.randint(1, 64)]
        elif op < 0.72:
            j = rng.randrange(n)
            b[i:i] = b[j:j + rng.randint(1, 64)]
        elif op < 0.80:
            b[i:i + 8] = (b"\xff" if rng.random() < 0.5 else b"\x00") * rng.randint(1, 8)
        elif op < 0.90:
            fmt = rng.choice(("<I", "<Q", "<H"))
            v = rng.choice((0, 1, 0x7FFFFFFF, 0xF0000000, 0xFFFFFFFF, 2**63, 2**64 - 1, 0xFFFF))
            v &= (1 << (8 * struct.calcsize(fmt))) - 1
            b[i:i + struct.calcsize(fmt)] = struct.pack(fmt, v)
        else:
            del b[rng.randrange(n + 1):]
    return bytes(b)


# ------------------------------------------------------------------ link frames

def random_message(rng: random.Random):
    from drivers.protocol import (Actuation, Control, Hello, Ident, Reference, SensorCur,
                                  SensorPos, TRUTH_TYPES)
    u = lambda bits: rng.getrandbits(bits)  # noqa: E731
    kind = rng.randrange(8)
    if kind == 0:
        return Hello(version=u(16), ts_ns=u(32), flags=u(8), reserved=u(8))
    if kind == 1:
        return Ident(version=u(16), fw_major=u(8), fw_minor=u(8), name=rbytes(rng, 4))
    if kind == 2:
        return Control(command=u(8), reason=u(8))
    if kind == 3:
        return Reference(theta_ref_rad=rfloat(rng))
    if kind == 4:
        return rng.choice(TRUTH_TYPES)(value=rfloat(rng))
    if kind == 5:
        return SensorPos(seq=u(16), encoder_count=rng.randint(-2**31, 2**31 - 1),
                         status=u(8), reserved=u(8))
    if kind == 6:
        return SensorCur(seq=u(16), adc_a=u(16), adc_b=u(16), vdc_dv=u(16))
    return Actuation(seq=u(16), state=rng.randint(0, 7), flags=u(8), horizon=u(16),
                     loop_time_100ns=u(16))


def random_stream(rng: random.Random) -> tuple[bytes, list]:
    """Bytes of frames, corrupted frames, garbage and delimiters, and the messages a
    correct deframer must recover (every valid frame at the start or after a 0x00)."""
    from drivers.framing import MAX_PACKET, encode_frame
    out, expected = bytearray(), []
    for _ in range(rng.randint(0, 25)):
        r = rng.random()
        if r < 0.45:
            msg = random_message(rng)
            if not out or out[-1] == 0:
                expected.append(msg)
            out += encode_frame(msg)
        elif r < 0.65:
            out += mutate_bytes(rng, encode_frame(random_message(rng)), rng.randint(1, 3))
        elif r < 0.78:
            out += rbytes(rng, rng.randint(0, 3 * MAX_PACKET))
        elif r < 0.86:
            out += rbytes(rng, rng.randint(0, 3 * MAX_PACKET)).replace(b"\x00", b"\x01")
        else:
            out += rng.choice((b"\x00", b"\x00\x00", b"\x01\x00", b"\xff\x00"))
    return bytes(out), expected


def chunks_of(rng: random.Random, data: bytes) -> list[bytes]:
    cuts = sorted({rng.randint(0, len(data)) for _ in range(rng.randint(0, 30))}
                  | {0, len(data)})
    return [data[a:b] for a, b in zip(cuts, cuts[1:]) if b > a]


def same_message(a, b) -> bool:
    return a.ID == b.ID and a.pack() == b.pack()     # pack(): NaN-safe equality


def t_deframer(rng, ctx, out: Counter):
    from drivers.framing import MAX_PACKET, Deframer, decode_frame
    from drivers.protocol import MESSAGE_TYPES, Message
    stream, expected = random_stream(rng)
    d = Deframer()
    decoded = []
    for chunk in chunks_of(rng, stream):
        for packet in d.feed(chunk):
            expect(len(packet) <= MAX_PACKET + len(chunk), "packet longer than its input")
            try:
                msg = decode_frame(packet)
            except FrameError as err:
                out[type(err).__name__] += 1
                continue
            expect(isinstance(msg, Message) and type(msg) is MESSAGE_TYPES[msg.ID],
                   f"decode_frame returned {msg!r}")
            decoded.append(msg)
            out["ok"] += 1
        expect(len(d._buf) <= MAX_PACKET, f"deframer buffer {len(d._buf)} > MAX_PACKET")
    it = iter(decoded)
    for want in expected:
        expect(any(same_message(want, got) for got in it),
               f"valid frame {want} after a delimiter was not recovered")
    return stream


def t_protocol(rng, ctx, out: Counter):
    from drivers.protocol import MESSAGE_TYPES, decode
    ids = list(MESSAGE_TYPES)
    r = rng.random()
    msg_id = (rng.choice(ids) if r < 0.6 else rng.randrange(256) if r < 0.85
              else rng.choice((-1, -256, 256, 2**31, 2**70, -2**70)))
    n = 8 if rng.random() < 0.75 else rng.randint(0, 20)
    payload = rbytes(rng, n)
    if rng.random() < 0.5 and n == 8:                # valid encodings, then mutated
        payload = mutate_bytes(rng, random_message(rng).pack(), rng.randint(0, 2)) \
            if rng.random() < 0.5 else payload
    payload = rng.choice((bytes, bytearray, memoryview))(payload)
    try:
        msg = decode(msg_id, payload)
    except FrameError as err:
        out[type(err).__name__] += 1
        return (msg_id, bytes(payload))
    out["ok"] += 1
    expect(msg.ID == msg_id and len(payload) == 8, f"decoded {msg!r} from {bytes(payload)!r}")
    expect(decode(msg_id, msg.pack()).pack() == msg.pack(), f"round trip of {msg!r}")
    return (msg_id, bytes(payload))


class ScriptedPort:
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


def t_serial_link(rng, ctx, out: Counter):
    from drivers.framing import MAX_PACKET, Deframer
    from drivers.serial_link import PtyPair, SerialLink
    stream, _ = random_stream(rng)
    chunks = chunks_of(rng, stream)
    role = rng.choice(("bench", "dut"))
    ref = Deframer()
    n_packets = sum(len(ref.feed(c)) for c in chunks)
    pty = rng.random() < 0.125
    pair = None
    if pty:
        out["via_pty"] += 1
        pair = PtyPair()
        link = pair.master_link(role=role)
        for c in chunks:
            os.write(pair.slave_fd, c)
    else:
        link = SerialLink("fuzz://", role=role, port=ScriptedPort(chunks))
    try:
        got = 0
        idle = 0
        for _ in range(10 * (n_packets + len(chunks)) + 20):
            msg = link.recv(0.002 if pty else 0.0)
            if msg is not None:
                expect(msg.ID in link._accepts, f"{msg!r} is not for the {role}")
                got += 1
                idle = 0
                continue
            if pty:
                idle += 1
                if idle >= 2 and not link._pending and link._port.in_waiting == 0:
                    break
            elif not link._port.chunks and not link._pending:
                break
        else:
            raise PropertyBroken("recv never drained its input")
        s = link.stats
        expect(s.received == got, "received count differs from messages returned")
        counted = s.received + s.crc_errors + s.framing_errors + s.unknown_ids \
            + s.wrong_direction
        expect(counted == n_packets, f"{n_packets} packets but {counted} counted ({s})")
        expect(len(link._deframer._buf) <= MAX_PACKET, "link deframer buffer unbounded")
        for k, v in s.as_dict().items():
            if v and k not in ("sent", "timeouts"):
                out[k] += v
    finally:
        link.shutdown()
        if pair is not None:
            pair.close()
    return stream


def _can_setup(ctx):
    """A bench link and an FD-capable DUT link, each on its own virtual channel with its
    own sender (a frame must reach only the link that is read next)."""
    if "can" not in ctx:
        import can

        from drivers.can_link import CanLink
        links = {}
        for role, fd in (("bench", False), ("dut", True)):
            channel = f"fuzz-{os.getpid()}-{role}"
            links[role] = (can.Bus(interface="virtual", channel=channel),
                           CanLink("virtual", channel, role=role, fd=fd))
        ctx["can"] = (can, links)
    return ctx["can"]


def t_can_link(rng, ctx, out: Counter):
    from drivers.can_link import DEFAULT_BASE_ID
    from drivers.protocol import Actuation, MsgId, decode
    can, links = _can_setup(ctx)
    frames = []
    for _ in range(rng.randint(1, 4)):
        r = rng.random()
        arb = (DEFAULT_BASE_ID + rng.choice((MsgId.IDENT, MsgId.ACTUATION, MsgId.SENSOR_CUR,
                                             MsgId.HELLO)) if r < 0.5
               else rng.randint(DEFAULT_BASE_ID, DEFAULT_BASE_ID + 0x21) if r < 0.75
               else rng.randint(0, 0x7FF) if r < 0.9 else rng.getrandbits(29))
        fd = rng.random() < 0.2
        n = 8 if rng.random() < 0.7 else rng.choice((0, 1, 7, 9, 12, 16, 32, 64) if fd
                                                      else range(0, 9))
        data = rbytes(rng, n)
        if n == 8 and rng.random() < 0.5:
            data = random_message(rng).pack()
        frames.append(dict(arbitration_id=arb, data=data, is_fd=fd,
                           is_extended_id=rng.random() < 0.15,
                           is_remote_frame=rng.random() < 0.08,
                           is_error_frame=rng.random() < 0.08,
                           dlc=n if rng.random() < 0.9 else rng.randint(0, 15)))
    role = "dut" if rng.random() < 0.3 else "bench"
    sender, link = links[role]
    for f in frames:
        before = link.stats.as_dict()
        sender.send(can.Message(check=False, **f))
        msg = link.recv(0.0)
        after = link.stats.as_dict()
        delta = {k: after[k] - before[k] for k in after if after[k] != before[k]}
        counted = {k: v for k, v in delta.items() if k not in ("received", "events_dropped")}
        plain = not (f["is_extended_id"] or f["is_remote_frame"] or f["is_error_frame"])
        msg_id = f["arbitration_id"] - DEFAULT_BASE_ID
        if msg is None:
            expect(len(counted) == 1 and list(counted.values()) == [1],
                   f"frame {f} moved counters {delta}")
            out[next(iter(counted))] += 1
        else:
            expect(delta == {"received": 1} and plain and msg.ID == msg_id
                   and msg.ID in link._accepts
                   and msg.pack() == decode(msg_id, bytes(f["data"])).pack(),
                   f"frame {f} gave {msg!r}, counters {delta}")
            out["received"] += 1
        if role == "bench" and plain and msg_id == MsgId.ACTUATION and len(f["data"]) == 8 \
                and f["data"][2] <= 7:
            expect(isinstance(msg, Actuation), f"valid actuation {f} was not received")
    return frames


# ------------------------------------------------------------------ TOML files

TOML_VALUES = ['"emulated"', '"hil"', '"sil"', '"serial"', '"can"', '"lockstep"',
               '"realtime"', '""', "0", "-1", "1", "1e4", "nan", "inf", "-inf", "-0.0",
               "true", "false", "1979-05-27T07:32:00Z", "07:32:00", "1979-05-27",
               "[1, 2, [3]]", "[]", "{ a = 1 }", "{}", "0x7fffffffffffffff", "1_000",
               "'lit'", '"""multi\nline"""', '"\\u0000"', '"\\ud800"', "1" + "0" * 309,
               "-1" + "0" * 20, "9223372036854775807", "1e309", '"{link}"', '"/dev/ttyUSB0"',
               '"ünïcödé"', "[" * 40 + "]" * 40, "{ x = { y = { z = 1 } } }"]
TOML_FRAGMENTS = ["[target]\n", "[link]\n", "[dut]\n", "[timing]\n", "[station]\n",
                  "[[arr]]\n", "[E1.itae_pos.aave]\n", "[E1]\n", "[E1.itae_pos]\n",
                  "[a.b.c.d]\n", "kind = ", "type = ", "min = ", "max = ", "unit = ",
                  "why = ", "paper = ", "fs_hz = ", "retries = ", "= ", "\n", "#", "[",
                  "]", "{", "}", '"', "'", '"""', "\\", "\x00", "\r\n", "\t"]


def mutate_toml(rng: random.Random, seed_text: str) -> bytes:
    r = rng.random()
    if r < 0.30:                                   # values replaced, lines shuffled
        lines = seed_text.splitlines(keepends=True)
        for _ in range(rng.randint(1, 6)):
            if not lines:
                break
            i = rng.randrange(len(lines))
            op = rng.random()
            if op < 0.5 and "=" in lines[i]:
                key = lines[i].split("=", 1)[0]
                lines[i] = f"{key}= {rng.choice(TOML_VALUES)}\n"
            elif op < 0.65:
                del lines[i]
            elif op < 0.8:
                lines.insert(rng.randrange(len(lines) + 1), lines[i])
            elif op < 0.9:
                lines.insert(rng.randrange(len(lines) + 1),
                             f"{rng.choice(('kind', 'url', 'x', 'min', 'why', 'operator'))}"
                             f" = {rng.choice(TOML_VALUES)}\n")
            else:
                lines[i] = rng.choice(TOML_FRAGMENTS) + lines[i]
        return "".join(lines).encode("utf-8", "surrogatepass")
    if r < 0.60:                                   # bytes mutated
        return mutate_bytes(rng, seed_text.encode())
    if r < 0.85:                                   # fragments
        parts = [rng.choice(TOML_FRAGMENTS) if rng.random() < 0.6 else rng.choice(TOML_VALUES)
                 for _ in range(rng.randint(0, 30))]
        return "".join(parts).encode("utf-8", "surrogatepass")
    if r < 0.93:
        return rbytes(rng, rng.randint(0, 300))
    return rng.choice((b"a = " + b"[" * rng.randint(1, 3000),
                       b"a = " + b"{b = " * rng.randint(1, 1500),
                       b"[timing]\nfs_hz = 1" + b"0" * rng.randint(300, 5000) + b"\n",
                       b"[" + b"a." * rng.randint(1, 3000) + b"b]\n"))


def _toml_file(ctx, data: bytes, name: str) -> Path:
    path = ctx["tmp"] / name
    path.write_bytes(data)
    return path


def t_bench_toml(rng, ctx, out: Counter):
    from hil.targets.bench_config import BenchConfig, load_bench
    from hil.targets.kinds import emulated_options
    data = mutate_toml(rng, ctx["bench_seed"])
    path = _toml_file(ctx, data, "fuzz-bench.toml")
    try:
        cfg = load_bench(path)
    except ConfigError as err:
        expect(str(path) in str(err), f"error does not name the file: {err}")
        out["ConfigError"] += 1
        return data
    expect(isinstance(cfg, BenchConfig), f"load_bench returned {cfg!r}")
    try:
        cfg.link_spec()
        emulated_options(cfg)
    except ConfigError:
        out["ok_then_ConfigError"] += 1
        return data
    out["ok"] += 1
    return data


def t_thresholds_toml(rng, ctx, out: Counter):
    from runrecord.thresholds import load_thresholds
    data = mutate_toml(rng, ctx["thresholds_seed"])
    path = _toml_file(ctx, data, "fuzz-thresholds.toml")
    try:
        got = load_thresholds(path)
    except ConfigError as err:
        expect(str(path) in str(err), f"error does not name the file: {err}")
        out["ConfigError"] += 1
        return data
    expect(isinstance(got, dict), f"load_thresholds returned {type(got)}")
    out["ok" if got else "ok_empty"] += 1
    return data


# ------------------------------------------------------------------ MCAP run logs

def make_real_log(tmp: Path) -> bytes:
    """A real, complete run log: E1 for 0.03 s on the model target, written as the
    plugin writes it, with an event and link stats so every channel is present."""
    from hil.plan.experiments import EXPERIMENTS
    from hil.run.log_run import write_run_log
    from hil.targets.model import run_once
    from runrecord import read_run
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.03)
    r = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = dataclasses.replace(r, events=({"time_s": 0.01, "kind": "crc",
                                        "detail": "CRC mismatch"},),
                            link_stats={"sent": 1, "received": 1, "late": 0})
    path = tmp / "real-E1.mcap"
    log = write_run_log(r, exp, path)
    log.finish()
    rec = read_run(path)
    if not rec.complete:
        raise RuntimeError(f"the real log does not read back complete: {rec.incomplete_reason}")
    return path.read_bytes()


def mcap_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the top-level MCAP records (to aim length mutations)."""
    out, i = [], 8
    while i + 9 <= len(data):
        op, n = data[i], struct.unpack_from("<Q", data, i + 1)[0]
        out.append((i, op, n))
        i += 9 + n
    return out


def hostile_mcap(rng: random.Random) -> bytes:
    """A valid MCAP container with arbitrary JSON on our topics and metadata."""
    from mcap.writer import Writer
    buf = io.BytesIO()
    w = Writer(buf)
    w.start(profile=rng.choice(("pmsm-hil", "fuzz")), library="fuzz")
    sid = w.register_schema(name="s", encoding="jsonschema", data=b"{}")
    if rng.random() < 0.8:
        w.add_metadata("run", {"experiment": json.dumps("E1")})
    for _ in range(rng.randint(0, 3)):
        w.add_metadata(rng.choice(("run", "result", "dut", "other")),
                       {rng.choice(("x", "complete", "dut", "k")):
                        json.dumps(random_json(rng)) if rng.random() < 0.8
                        else rbytes(rng, 5).decode("latin-1")})
    chans = {}
    for _ in range(rng.randint(0, 6)):
        topic = rng.choice(("/plant_state", "/actuation", "/link", "/events", "/measurements",
                            "/link_stats", "/other"))
        if topic not in chans:
            chans[topic] = w.register_channel(topic=topic, message_encoding="json",
                                              schema_id=sid)
        if rng.random() < 0.5:
            n = rng.randint(0, 20)
            payload = {"k0": rng.choice((0, 100, -1, 10**12, 99_999_999, "0", None)),
                       "t0_s": rng.choice((0.0, 1e300, "x", None, True)),
                       "ts_s": rng.choice((1e-4, 0, -1.0, None))}
            for f in rng.sample(("theta_rad", "omega_rad_s", "applied_state", "late"),
                                rng.randint(0, 3)):
                payload[f] = [rng.choice((rfloat(rng), None, 1, "x", [], True))
                              if rng.random() < 0.1 else rng.uniform(-1, 1)
                              for _ in range(n)]
            if rng.random() < 0.3:
                payload[rng.choice(("theta_rad", "k0"))] = random_json(rng)
        else:
            payload = random_json(rng)
        try:
            raw = json.dumps(payload, allow_nan=rng.random() < 0.5).encode()
        except ValueError:
            raw = b"NaN"
        w.add_message(chans[topic], log_time=rng.getrandbits(63), publish_time=0,
                      data=raw if rng.random() < 0.9 else mutate_bytes(rng, raw))
    w.finish()
    return buf.getvalue()


def random_json(rng: random.Random, depth: int = 0):
    r = rng.random()
    if depth > 3 or r < 0.5:
        return rng.choice((None, True, False, rint(rng), rng.uniform(-1e3, 1e3), "",
                           rbytes(rng, 3).decode("latin-1"), "E1", "aave"))
    if r < 0.75:
        return [random_json(rng, depth + 1) for _ in range(rng.randint(0, 4))]
    return {rng.choice(("k0", "t0_s", "theta_rad", "kind", "x", "name", "complete",
                        rbytes(rng, 2).decode("latin-1"))): random_json(rng, depth + 1)
            for _ in range(rng.randint(0, 4))}


def runlog_input(rng: random.Random, ctx) -> bytes:
    from runrecord.schema import PROFILE  # noqa: F401 — the profile our writer uses
    real = ctx["log"]
    r = rng.random()
    if r < 0.25:                                    # truncated
        return real[:rng.randint(0, len(real))]
    if r < 0.55:                                    # mutated anywhere
        return mutate_bytes(rng, real)
    if r < 0.70:                                    # a record's length field set huge
        data = bytearray(real)
        off, _op, _n = rng.choice(ctx["records"])
        struct.pack_into("<Q", data, off + 1, rng.choice((0, 1, 2**31, 2**32 - 1, 2**40,
                                                          2**63, 2**64 - 1)))
        if rng.random() < 0.5:                      # … or a u32 string length inside it
            j = min(len(data) - 4, off + 9 + rng.randint(0, 40))
            struct.pack_into("<I", data, j, rng.choice((0xF0000000, 0xFFFFFFFF, 2**20)))
        return bytes(data)
    if r < 0.80:                                    # spliced
        i, j = rng.randint(0, len(real)), rng.randint(0, len(real))
        return real[:i] + real[j:]
    if r < 0.92:
        return hostile_mcap(rng)
    return rng.choice((b"", b"\x89MCAP0\r\n", b"\x89MCAP0\r\n" + rbytes(rng, 200),
                       rbytes(rng, rng.randint(0, 2000))))


def t_runlog(rng, ctx, out: Counter):
    from runrecord import RunLogError, RunRecord, read_run
    data = runlog_input(rng, ctx)
    path = ctx["tmp"] / "fuzz.mcap"
    path.write_bytes(data)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    try:
        rec = read_run(path)
    except RunLogError:
        out["RunLogError"] += 1
        rec = None
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    expect(grown < MEM_LIMIT_MIB, f"max RSS grew {grown:.0f} MiB reading {len(data)} bytes")
    if rec is None:
        return data
    expect(isinstance(rec, RunRecord), f"read_run returned {type(rec)}")
    sizes = [v.size for v in rec.data.values()]
    expect(all(n <= 10**6 for n in sizes), f"arrays of {max(sizes, default=0)} values from "
                                           f"{len(data)} B")
    if rec.complete:
        out["complete"] += 1
    else:
        expect(bool(rec.incomplete_reason), "incomplete without a reason")
        out["incomplete"] += 1
    return data


# ------------------------------------------------------------------ controller JSON, CLI

def t_controller_json(rng, ctx, out: Counter):
    from dsp_sim.process import controller_from_json
    doc = json.loads(json.dumps(ctx["controller_doc"]))
    r = rng.random()
    if r < 0.8:
        for _ in range(rng.randint(1, 4)):
            key = rng.choice(list(doc) + ["bogus"])
            target = doc
            if isinstance(doc.get(key), dict) and rng.random() < 0.6:
                target = doc[key]
                key = rng.choice(list(target) + ["bogus"])
            v = rng.random()
            target[key] = (rint(rng) if v < 0.35 else rfloat(rng) if v < 0.6
                           else random_json(rng) if v < 0.8
                           else rng.choice(("aave", "mpsc", "nmpsc", "ideal", "codes", "")))
            if rng.random() < 0.1:
                target.pop(key, None)
        text = json.dumps(doc, allow_nan=True)
    elif r < 0.88:
        text = json.dumps(random_json(rng))
    elif r < 0.97:
        text = mutate_bytes(rng, json.dumps(doc).encode()).decode("latin-1")
    else:                            # what json.loads refuses without a JSONDecodeError
        text = rng.choice(('{"n2": 1' + "0" * rng.randint(4300, 6000) + "}",
                           "[" * rng.randint(1000, 100_000),
                           '{"model": ' * rng.randint(1000, 5000)))
    try:
        controller_from_json(text)
    except ConfigError as err:
        out["not_json" if "not valid JSON" in str(err) else "ConfigError"] += 1
        return text
    out["ok"] += 1
    return text


CLI_VALUES = {
    "--target": ["model", "emulated", "sil", "hil", "fpga", ""],
    "--controller": ["aave", "nmpsc", "mpsc", "aave-rising", "pid", "AAVE"],
    "--n2": ["0", "1", "3", "100", "1000", "1001", "-5", "1.5", "1e3", "0x10", "nan",
             "1" + "0" * 400, "1" + "0" * 5000, "٣", "1_000", " 7 ", ""],
    "--kp": ["300", "0", "-5", "nan", "inf", "-inf", "1e309", "1e-320", "1_000", "0x1p3",
             "1" + "0" * 400, "", "abc"],
    "--link": ["serial", "can", "usb"], "--timing": ["lockstep", "realtime", "asap"],
    "--dut-cmd": ["./fw {link}", "", "x"], "--sil-numeric": ["float", "fixed", "double"],
}


def t_cli(rng, ctx, out: Counter):
    from hil.cli import build_parser, controller_overrides
    from hil.plan.experiments import get_experiment
    from hil.targets.factory import TargetRequest, check_request
    argv = ["run", rng.choice(("E1", "E7", "e2", "E8", "E9", "", "E1 ", "x" * 50))]
    opts = list(CLI_VALUES) + ["--bench", "--full", "--json", "--bogus", "-x"]
    for _ in range(rng.randint(0, 5)):
        opt = rng.choice(opts)
        argv.append(opt)
        if opt in CLI_VALUES:
            argv.append(rng.choice(CLI_VALUES[opt]) if rng.random() < 0.9
                        else rbytes(rng, 4).decode("latin-1"))
        elif opt == "--bench":
            if rng.random() < 0.7:
                p = _toml_file(ctx, mutate_toml(rng, ctx["bench_seed"])
                               if rng.random() < 0.7 else ctx["bench_seed"].encode(),
                               "fuzz-cli-bench.toml")
                argv.append(str(p))
            else:
                argv.append(rng.choice(("no/such.toml", "/", "")))
    if rng.random() < 0.1:
        i = rng.randrange(len(argv) + 1)
        argv.insert(i, rbytes(rng, rng.randint(1, 6)).decode("latin-1"))
    parser = build_parser()
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            args = parser.parse_args(argv)
    except SystemExit as e:
        expect(e.code == 2 and "error:" in err.getvalue(),
               f"argparse exit {e.code}: {err.getvalue()[-200:]}")
        out["usage_error"] += 1
        return argv
    try:
        get_experiment(args.experiment)
        controller_overrides(args)
        check_request(TargetRequest(kind=args.target, default_kind="model", bench=args.bench,
                                    link=args.link, timing=args.timing, dut_cmd=args.dut_cmd,
                                    sil_numeric=args.sil_numeric))
    except HilError as e:
        expect("\n" not in str(e).strip() or "Traceback" not in str(e), "multi-line error")
        out["ConfigError"] += 1
        return argv
    out["ok"] += 1
    return argv


TARGETS = {"deframer": t_deframer, "protocol": t_protocol, "serial_link": t_serial_link,
           "can_link": t_can_link, "bench_toml": t_bench_toml,
           "thresholds_toml": t_thresholds_toml, "runlog": t_runlog,
           "controller_json": t_controller_json, "cli": t_cli}


# ------------------------------------------------------------------ driver

def input_rng(seed: int, name: str, i: int) -> random.Random:
    return random.Random(f"{seed}/{name}/{i}")


@contextlib.contextmanager
def bounded(seconds: float):
    def on_alarm(signum, frame):
        raise Hang(f"input still running after {seconds:g} s")
    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def where_in_repo(tb) -> str:
    """The innermost frame of the traceback inside this repository (not this file)."""
    here = Path(__file__).resolve()
    best = "?"
    for fr in traceback.extract_tb(tb):
        p = Path(fr.filename).resolve()
        if p != here and REPO in p.parents and ".venv" not in p.parts:
            best = f"{p.relative_to(REPO)}:{fr.lineno} ({fr.name})"
    return best


def setup(tmp: Path) -> dict:
    from dsp_sim.controllers.settings import ControllerParams
    log = make_real_log(tmp)
    return {"tmp": tmp, "log": log, "records": mcap_records(log),
            "bench_seed": (REPO / "bench.example.toml").read_text(),
            "thresholds_seed": (REPO / "testcases" / "thresholds.toml").read_text(),
            "controller_doc": ControllerParams().to_dict()}


def teardown(ctx: dict) -> None:
    if "can" in ctx:
        _can, links = ctx.pop("can")
        for sender, link in links.values():
            link.shutdown()
            sender.shutdown()


def run_parser(name: str, n: int, seed: int, ctx: dict, timeout_s: float,
               findings: dict, findings_dir: Path | None) -> dict:
    fn = TARGETS[name]
    out: Counter = Counter()
    fds0 = None
    warm = min(n, 50)                # fds opened once (imports, caches) are not leaks
    t0 = time.perf_counter()
    for i in range(n):
        if i == warm:
            fds0 = open_fds()
        rng = input_rng(seed, name, i)
        try:
            with bounded(timeout_s):
                fn(rng, ctx, out)
        except Exception as err:  # noqa: BLE001 — any other exception is a finding
            _finding(findings, findings_dir, name, i, seed, err, ctx)
            out["FINDING"] += 1
        except Hang as err:
            _finding(findings, findings_dir, name, i, seed, err, ctx)
            out["FINDING"] += 1
    wall = time.perf_counter() - t0
    if name == "can_link":
        teardown(ctx)
    fds1 = open_fds()
    grown = {fd: t for fd, t in fds1.items() if fds0 is not None and fd not in fds0}
    if len(grown) >= FD_LEAK:
        findings.setdefault((name, "fd leak", ""), {
            "parser": name, "kind": "fd leak", "where": "", "count": 1, "first_input": None,
            "message": f"{len(grown)} file descriptors more after {n - warm} inputs "
                       f"(counted from input {warm}): {sorted(set(grown.values()))[:5]}"})
    return {"inputs": n, "seconds": wall, "per_s": n / wall if wall else 0.0,
            "outcomes": dict(sorted(out.items())),
            "fds_left_open": sorted(set(grown.values()))}


def open_fds() -> dict:
    out = {}
    for fd in os.listdir("/proc/self/fd"):
        try:
            out[fd] = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:              # the listing's own fd, closed by now
            pass
    return out


def _finding(findings, findings_dir, name, i, seed, err, ctx):
    kind = type(err).__name__
    where = "property" if isinstance(err, PropertyBroken) else where_in_repo(err.__traceback__)
    key = (name, kind, where)
    f = findings.get(key)
    if f is None:
        f = findings[key] = {"parser": name, "kind": kind, "where": where, "count": 0,
                             "first_input": i, "message": str(err)[:300],
                             "replay": f"python benchmarks/fuzz.py --seed {seed} "
                                       f"--replay {name}:{i}"}
        if findings_dir is not None:
            findings_dir.mkdir(parents=True, exist_ok=True)
            (findings_dir / f"{name}-{i}.txt").write_text(
                f"{kind} at {where}: {err}\n\n"
                + "".join(traceback.format_exception(err))[-4000:])
    f["count"] += 1


def split(count: int, only: list[str]) -> dict[str, int]:
    weights = {k: PARSERS[k] for k in only}
    total = sum(weights.values())
    counts = {k: int(count * w / total) for k, w in weights.items()}
    first = next(iter(counts))
    counts[first] += count - sum(counts.values())
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=100_000,
                    help="inputs in all, split between the parsers (default 100000)")
    ap.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    ap.add_argument("--only", help="comma-separated parsers (default all: "
                                   f"{', '.join(PARSERS)})")
    ap.add_argument("--timeout-s", type=float, default=5.0,
                    help="an input still running after this is a hang (default 5)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--findings-dir", help="write each finding's traceback here")
    ap.add_argument("--replay", metavar="PARSER:INDEX",
                    help="rebuild one input and run it without catching anything")
    a = ap.parse_args(argv)
    only = a.only.split(",") if a.only else list(PARSERS)
    unknown = [p for p in only if p not in PARSERS]
    if unknown:
        ap.error(f"unknown parser(s) {', '.join(unknown)}: choose from {', '.join(PARSERS)}")
    with tempfile.TemporaryDirectory(prefix="fuzz-") as tmp:
        ctx = setup(Path(tmp))
        if a.replay:
            name, _, index = a.replay.partition(":")
            try:
                got = TARGETS[name](input_rng(a.seed, name, int(index)), ctx, Counter())
            finally:
                teardown(ctx)
            print(f"{name}:{index} input: {got!r}"[:2000])
            print("parsed or raised its documented error: no finding")
            return 0
        counts = split(a.count, only)
        print(f"fuzz: {a.count} inputs, seed {a.seed}, real log {len(ctx['log'])} bytes "
              f"({len(ctx['records'])} records); nproc {os.cpu_count()}, Python "
              f"{platform.python_version()}", flush=True)
        findings: dict = {}
        results = {}
        t0 = time.perf_counter()
        for name in only:
            results[name] = run_parser(name, counts[name], a.seed, ctx, a.timeout_s, findings,
                                       Path(a.findings_dir) if a.findings_dir else None)
            r = results[name]
            print(f"  {name:16s} {r['inputs']:7d} inputs  {r['seconds']:7.1f} s  "
                  f"{r['per_s']:8.0f} /s  {r['outcomes']}"
                  f"{'  fds left open: ' + str(r['fds_left_open']) if r['fds_left_open'] else ''}",
                  flush=True)
        wall = time.perf_counter() - t0
        teardown(ctx)
    total = sum(r["inputs"] for r in results.values())
    print("-" * 78)
    print(f"{total} inputs in {wall:.1f} s ({total / wall:.0f} inputs/s), seed {a.seed}")
    if findings:
        print(f"findings ({len(findings)} distinct):")
        for f in findings.values():
            print(f"  [{f['parser']}] {f['kind']} at {f['where']}: {f['message'][:200]} "
                  f"(×{f['count']}; first input {f['first_input']}"
                  f"{'; ' + f['replay'] if f.get('replay') else ''})")
    else:
        print("findings: none")
    print(f"SUMMARY: {'PASS' if not findings else 'FAIL'} — {total} inputs, "
          f"{total / wall:.0f} inputs/s, {len(findings)} findings "
          f"({sum(f['count'] for f in findings.values())} inputs)")
    if a.json:
        Path(a.json).write_text(json.dumps({
            "count": total, "seed": a.seed, "seconds": wall, "per_s": total / wall,
            "nproc": os.cpu_count(), "python": platform.python_version(),
            "parsers": results, "findings": list(findings.values())}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
