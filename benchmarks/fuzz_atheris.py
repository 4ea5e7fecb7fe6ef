#!/usr/bin/env python
"""Coverage-guided fuzzing with atheris (libFuzzer for Python): optional, not a test.

    pip install atheris
    python benchmarks/fuzz_atheris.py deframer -atheris_runs=200000
    python benchmarks/fuzz_atheris.py runlog -max_total_time=60
    python benchmarks/fuzz_atheris.py --list

Targets (the same properties as tests/test_fuzz.py, which is the deterministic,
always-run version): ``deframer`` (Deframer + decode_frame on a byte stream),
``protocol`` (decode of an id byte + payload), ``can`` (CanLink.recv on a python-can
virtual bus), ``bench`` / ``thresholds`` (the TOML loaders on a file's bytes), ``runlog``
(read_run on a file's bytes). Anything but a decoded result or the target's typed error
(FrameError / ConfigError / RunLogError) is a crash: libFuzzer stops, prints the input
and writes it to ``crash-<sha1>`` (replay: ``python benchmarks/fuzz_atheris.py TARGET
crash-…``). Known bugs (tests/test_fuzz.py ``test_bug_*``) are found within seconds on
``bench``, ``thresholds`` and ``runlog``; pass ``--skip-known`` to count them instead.
libFuzzer options (``-runs``, ``-max_total_time``, ``-dict``, a corpus folder) pass through.
"""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if importlib.util.find_spec("plant_rt") is None:
    sys.path.insert(0, str(REPO))

try:
    import atheris
except ImportError:  # pragma: no cover - optional tool
    sys.exit("atheris is not installed: pip install atheris (needs a C++ toolchain or a "
             "prebuilt wheel for this Python)")

with atheris.instrument_imports():
    from drivers.can_link import CanLink
    from drivers.errors import FrameError
    from drivers.framing import MAX_PACKET, Deframer, decode_frame
    from drivers.protocol import decode
    from hil.targets.bench_config import load_bench
    from runrecord import RunLogError, read_run
    from runrecord.thresholds import load_thresholds
    from plant_rt.errors import ConfigError

OUTCOMES: Counter = Counter()
SKIP_KNOWN = "--skip-known" in sys.argv
if SKIP_KNOWN:
    sys.argv.remove("--skip-known")
_TMP = Path(tempfile.mkdtemp(prefix="atheris-"))
_CAN = {}


def t_deframer(data: bytes) -> None:
    fdp = atheris.FuzzedDataProvider(data)
    d = Deframer()
    while fdp.remaining_bytes():
        chunk = fdp.ConsumeBytes(fdp.ConsumeIntInRange(1, 200))
        for packet in d.feed(chunk):
            try:
                decode_frame(packet)
                OUTCOMES["ok"] += 1
            except FrameError:
                OUTCOMES["FrameError"] += 1
        assert len(d._buf) <= MAX_PACKET


def t_protocol(data: bytes) -> None:
    if not data:
        return
    try:
        decode(data[0], data[1:])
        OUTCOMES["ok"] += 1
    except FrameError:
        OUTCOMES["FrameError"] += 1


def t_can(data: bytes) -> None:
    import can
    if not _CAN:
        _CAN["tx"] = can.Bus(interface="virtual", channel="atheris")
        _CAN["link"] = CanLink("virtual", "atheris", role="bench")
    fdp = atheris.FuzzedDataProvider(data)
    link = _CAN["link"]
    before = sum(v for k, v in link.stats.as_dict().items() if k != "timeouts")
    msg = can.Message(check=False, arbitration_id=fdp.ConsumeIntInRange(0, 0x1FFFFFFF),
                      is_extended_id=fdp.ConsumeBool(), is_remote_frame=fdp.ConsumeBool(),
                      is_error_frame=fdp.ConsumeBool(), data=fdp.ConsumeBytes(8))
    _CAN["tx"].send(msg)
    got = link.recv(0.0)
    after = sum(v for k, v in link.stats.as_dict().items() if k != "timeouts")
    assert after == before + 1, "a CAN frame was neither received nor counted"
    OUTCOMES["received" if got is not None else "counted"] += 1


def _file_target(loader, error, known):
    def target(data: bytes) -> None:
        path = _TMP / "input"
        path.write_bytes(data)
        try:
            loader(path)
            OUTCOMES["ok"] += 1
        except error:
            OUTCOMES[error.__name__] += 1
        except known as err:
            if not SKIP_KNOWN:
                raise
            OUTCOMES[f"known bug: {type(err).__name__}"] += 1
    return target


TARGETS = {
    "deframer": t_deframer, "protocol": t_protocol, "can": t_can,
    # known (tests/test_fuzz.py test_bug_*): non-UTF-8, deep nesting, huge integers
    "bench": _file_target(load_bench, ConfigError,
                          (UnicodeDecodeError, RecursionError, OverflowError)),
    "thresholds": _file_target(load_thresholds, ConfigError,
                               (UnicodeDecodeError, RecursionError, OverflowError)),
    # known: hostile block payloads (TypeError/KeyError/ValueError) where not yet fixed
    "runlog": _file_target(read_run, RunLogError, (TypeError, KeyError, MemoryError)),
}


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] in ("-h", "--help", "--list"):
        print(__doc__)
        print("targets:", ", ".join(TARGETS))
        return
    name = sys.argv.pop(1)
    if name not in TARGETS:
        sys.exit(f"unknown target {name!r}: choose one of {', '.join(TARGETS)}")
    import atexit
    atexit.register(lambda: print(f"\n{name}: outcomes {dict(OUTCOMES)}", file=sys.stderr))
    atheris.Setup(sys.argv, TARGETS[name])
    atheris.Fuzz()


if __name__ == "__main__":
    main()
