"""One MCAP file per experiment run: writer (:class:`RunLog`) and reader (:func:`read_run`).

Channels (JSON messages with JSON-schema, so Foxglove opens the file). Per-period
data are written in blocks of ``BLOCK`` periods: one message holds arrays, e.g.
``/plant_state`` → ``{"k0": 0, "t0_s": 0.0, "ts_s": 1e-4, "theta_rad": [...], ...}``
(in Foxglove, plot ``/plant_state.theta_rad[:]``). Blocks keep the cost at a few
µs per period instead of ≈ 18 µs per JSON message (FIELD-NOTES.md).

Metadata records: ``run`` (experiment, controller, target, DUT ident, git
revision, bench file, parameters, thresholds, package versions) at the start and
``result`` (complete, trip, error, periods) at the end. Chunks are small and the
file is flushed after every block, so a run killed mid-way leaves a file that
:func:`read_run` reads up to the last complete chunk and marks *incomplete*.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plant_rt.errors import HilError

BLOCK = 100
CHUNK_BYTES = 32 * 1024
PROFILE = "pmsm-hil"

#: topic → (field names); every field an array of one value per period
BLOCK_CHANNELS = {
    "/reference": ("theta_ref_rad", "omega_ref_rad_s"),
    "/plant_state": ("theta_rad", "omega_rad_s", "i_d_a", "i_q_a", "load_nm"),
    "/sensor": ("theta_meas_rad", "omega_meas_rad_s"),
    "/actuation": ("chosen_state", "applied_state"),
    "/horizon": ("horizon",),
    "/loop_time": ("f2812_model_us", "loop_time_dut_us"),
    "/link": ("response_us", "late", "bench_lateness_us"),
}
EVENT_TOPIC = "/events"
MEASUREMENT_TOPIC = "/measurements"
LINK_STATS_TOPIC = "/link_stats"


class RunLogError(HilError):
    """An MCAP file cannot be read as one of our run logs."""


def _block_schema(topic: str) -> dict:
    props = {"k0": {"type": "integer", "description": "index of the first period"},
             "t0_s": {"type": "number"}, "ts_s": {"type": "number"}}
    for name in BLOCK_CHANNELS[topic]:
        props[name] = {"type": "array", "items": {"type": ["number", "null"]}}
    return {"title": topic.strip("/"), "type": "object", "properties": props}


_EVENT_SCHEMA = {"title": "event", "type": "object", "properties": {
    "time_s": {"type": "number"}, "kind": {"type": "string"}, "detail": {"type": "string"}}}
_MEAS_SCHEMA = {"title": "measurement", "type": "object", "properties": {
    "name": {"type": "string"}, "value": {"type": "number"}, "unit": {"type": "string"},
    "limit_text": {"type": "string"}, "paper": {"type": ["number", "null"]},
    "outcome": {"type": "string"}}}
_STATS_SCHEMA = {"title": "link_stats", "type": "object"}


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def _finite_or_none(obj):
    """JSON has no NaN/inf: recursively turn them into null (never crash a log)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def _metadata(values: dict) -> dict:
    """MCAP metadata is str → str: strict JSON per value (NaN/inf become null)."""
    return {k: json.dumps(_finite_or_none(_plain(v)), default=_json_default, allow_nan=False)
            for k, v in values.items()}


def _plain(obj):
    """NumPy scalars/arrays → Python, so _finite_or_none sees floats."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.ndarray)):
        return _json_default(obj)
    return obj


def _clean(values: np.ndarray) -> list:
    """JSON has no NaN: missing values become null."""
    arr = np.asarray(values, dtype=float)
    out = arr.tolist()
    if np.isnan(arr).any():
        out = [None if math.isnan(v) else v for v in out]
    return out


class RunLog:
    """Writer: ``start`` (constructor) → ``write_blocks`` / ``event`` / ``measurement`` → ``finish``."""

    def __init__(self, path: str | Path, meta: dict):
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._w = Writer(self._fh, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._w.start(profile=PROFILE, library="pmsm-hil")
        self._channels = {}
        for topic in BLOCK_CHANNELS:
            self._channels[topic] = self._register(topic, _block_schema(topic))
        self._channels[EVENT_TOPIC] = self._register(EVENT_TOPIC, _EVENT_SCHEMA)
        self._channels[MEASUREMENT_TOPIC] = self._register(MEASUREMENT_TOPIC, _MEAS_SCHEMA)
        self._channels[LINK_STATS_TOPIC] = self._register(LINK_STATS_TOPIC, _STATS_SCHEMA)
        self._seq = 0
        self._written = 0            # periods already written as blocks
        self._finished = False
        self._result_written = False
        self._w.add_metadata("run", _metadata(meta))
        self._flush()

    def _register(self, topic, schema):
        sid = self._w.register_schema(name=schema["title"], encoding="jsonschema",
                                      data=json.dumps(schema).encode())
        return self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    def _add(self, topic: str, t_s: float, payload: dict) -> None:
        t_ns = max(0, int(round(t_s * 1e9)))
        self._seq += 1
        self._w.add_message(self._channels[topic], log_time=t_ns, publish_time=t_ns,
                            data=json.dumps(_finite_or_none(payload), default=_json_default,
                                            allow_nan=False).encode(), sequence=self._seq)

    def _flush(self) -> None:
        self._fh.flush()

    @property
    def periods_written(self) -> int:
        return self._written

    def write_blocks(self, data: dict, upto: int, ts_s: float) -> None:
        """Write the not-yet-written periods [written, upto) of ``data`` (name → array)."""
        for k0 in range(self._written, upto, BLOCK):
            k1 = min(k0 + BLOCK, upto)
            t0 = float(data["time_s"][k0]) if "time_s" in data else k0 * ts_s
            for topic, names in BLOCK_CHANNELS.items():
                present = [n for n in names if n in data]
                if not present:
                    continue
                payload = {"k0": k0, "t0_s": t0, "ts_s": ts_s}
                for n in present:
                    payload[n] = _clean(data[n][k0:k1])
                self._add(topic, t0, payload)
        self._written = max(self._written, upto)
        self._flush()

    def add_meta(self, name: str, values: dict) -> None:
        """A further metadata record (merged into ``meta`` by the reader)."""
        self._w.add_metadata(name, _metadata(values))
        self._flush()

    def write_result(self, result: dict) -> None:
        """The ``result`` record, written as soon as the run ends (before measurements)."""
        self._w.add_metadata("result", _metadata(result))
        self._result_written = True
        self._flush()

    def event(self, time_s: float, kind: str, detail: str) -> None:
        self._add(EVENT_TOPIC, time_s, {"time_s": float(time_s), "kind": kind,
                                        "detail": detail})
        self._flush()

    def measurement(self, m) -> None:
        self._add(MEASUREMENT_TOPIC, 0.0, m.to_dict())
        self._flush()

    def link_stats(self, stats: dict, time_s: float) -> None:
        self._add(LINK_STATS_TOPIC, time_s, stats)
        self._flush()

    def finish(self, result: dict | None = None) -> None:
        """Write the ``result`` record (unless already written) and the summary; idempotent."""
        if self._finished:
            return
        self._finished = True
        if result is None and not self._result_written:
            result = {"complete": False, "error": "log finished without a result"}
        if result is not None:
            self._w.add_metadata("result", _metadata(result))
        self._w.finish()
        self._fh.close()

    def close_without_summary(self) -> None:
        """Leave the file as a crash would (tests of the reader's incomplete path)."""
        self._finished = True
        self._fh.flush()
        self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self._finished:
            self.finish({"complete": False, "error": f"log closed by {exc_type.__name__}"
                         if exc_type else "log closed without a result"})


# ------------------------------------------------------------------ reader

@dataclass
class RunRecord:
    """A run log read back: metadata, per-period arrays, events, measurements."""

    path: str
    meta: dict = field(default_factory=dict)
    result: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)        # name → np.ndarray (NaN where null)
    events: list = field(default_factory=list)
    measurements: list = field(default_factory=list)
    link_stats: dict = field(default_factory=dict)
    truncated: bool = False
    read_error: str | None = None
    malformed: int = 0              # messages of an unexpected shape, skipped

    @property
    def complete(self) -> bool:
        return (not self.truncated and self.read_error is None and not self.malformed
                and bool(self.result.get("complete")))

    @property
    def incomplete_reason(self) -> str | None:
        if self.read_error:
            return self.read_error
        if self.truncated:
            return "file ends early (run killed or crashed): data up to the last chunk"
        if self.malformed:
            return f"{self.malformed} malformed message(s) skipped"
        if not self.result:
            return "no result record"
        if not self.result.get("complete"):
            return self.result.get("error") or self.result.get("trip") or "run incomplete"
        return None


def read_run(path: str | Path) -> RunRecord:
    """Read one run log. A truncated file is read up to its last complete chunk and
    marked ``truncated``; a file that is not an MCAP of ours raises :class:`RunLogError`."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader
    rec = RunRecord(path=str(path))
    try:
        fh = open(path, "rb")
    except OSError as err:
        raise RunLogError(f"cannot open run log {path}: {err}") from err
    channels: dict[int, str] = {}
    blocks: dict[str, list] = {}
    seen_footer = False
    profile_ok = False
    with fh:
        try:
            reader = StreamReader(_BoundedReader(fh), record_size_limit=64 * 2**20)
            for record in reader.records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    payload = json.loads(record.data)
                    if topic in BLOCK_CHANNELS:
                        if _valid_block(topic, payload):
                            blocks.setdefault(topic, []).append(payload)
                        else:
                            rec.malformed += 1
                    elif not isinstance(payload, dict):
                        rec.malformed += 1
                    elif topic == EVENT_TOPIC:
                        rec.events.append(payload)
                    elif topic == MEASUREMENT_TOPIC:
                        rec.measurements.append(payload)
                    elif topic == LINK_STATS_TOPIC:
                        rec.link_stats = payload
                elif isinstance(record, Metadata):
                    values = {k: _loads_or_text(v) for k, v in record.metadata.items()}
                    if record.name == "run":
                        rec.meta.update(values)
                        profile_ok = True
                    elif record.name == "result":
                        rec.result = values
                    elif record.name == "dut":  # the DUT ident, known after the handshake
                        rec.meta["dut"] = values.get("dut")
                elif isinstance(record, Footer):
                    seen_footer = True
        except (McapError, EOFError, ValueError, KeyError, OSError) as err:
            if not profile_ok and not channels:
                raise RunLogError(f"{path} is not an MCAP run log of this bench: {err}") from err
            rec.truncated = True
        except Exception as err:  # noqa: BLE001 — mcap raises assorted errors on garbage
            if not profile_ok and not channels:
                raise RunLogError(f"{path} is not an MCAP run log of this bench: "
                                  f"{type(err).__name__}: {err}") from err
            rec.truncated = True
    if not profile_ok:
        raise RunLogError(f"{path} is an MCAP file but not a run log of this bench (no 'run' "
                          "metadata record)")
    if not seen_footer:
        rec.truncated = True
    rec.data = _assemble(blocks)
    return rec


MAX_PERIODS = 10**8          # ≈ 2.8 h at 10 kHz: a k0 beyond is not one of our files
MAX_BLOCK = 10**6


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _valid_block(topic: str, m) -> bool:
    """A block message as the writer makes them; anything else is skipped and counted."""
    if not isinstance(m, dict):
        return False
    k0 = m.get("k0")
    if not isinstance(k0, int) or isinstance(k0, bool) or not 0 <= k0 < MAX_PERIODS:
        return False
    if not (_number(m.get("t0_s")) and _number(m.get("ts_s"))):
        return False
    fields = [m[f] for f in BLOCK_CHANNELS[topic] if f in m]
    if not fields:
        return False
    for values in fields:
        if not isinstance(values, list) or len(values) > MAX_BLOCK \
                or k0 + len(values) > MAX_PERIODS \
                or not all(v is None or _number(v) for v in values):
            return False
    return True


def _loads_or_text(value: str):
    try:
        return json.loads(value)
    except ValueError:
        return value


class _BoundedReader:
    """File reader that never asks for more than the bytes left.

    mcap's StreamReader reads string fields with ``read(length)``; CPython allocates
    ``length`` bytes before reading, so a corrupted length prefix (fuzzing found one)
    would allocate gigabytes for a kilobyte file. (Not an io.RawIOBase: StreamReader
    would wrap that in a BufferedReader, which allocates the requested size again.)
    """

    def __init__(self, fh):
        self._fh = fh
        fh.seek(0, os.SEEK_END)
        self._size = fh.tell()
        fh.seek(0)

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        left = self._size - self._fh.tell()
        return self._fh.read(left if n is None or n < 0 else min(n, left))

    def readinto(self, b) -> int:
        data = self.read(len(b))
        b[:len(data)] = data
        return len(data)

    def seekable(self) -> bool:
        return True

    def seek(self, offset, whence=os.SEEK_SET):
        return self._fh.seek(offset, whence)

    def tell(self) -> int:
        return self._fh.tell()


def _assemble(blocks: dict) -> dict:
    out = {}
    n = 0
    for topic, msgs in blocks.items():
        for m in msgs:
            n = max(n, m["k0"] + max((len(m[f]) for f in BLOCK_CHANNELS[topic] if f in m),
                                     default=0))
    for topic, msgs in blocks.items():
        for m in msgs:
            k0 = m["k0"]
            ts = m.get("ts_s", 0.0)
            for name in BLOCK_CHANNELS[topic]:
                if name not in m:
                    continue
                arr = out.setdefault(name, np.full(n, np.nan))
                vals = np.array([np.nan if v is None else v for v in m[name]], dtype=float)
                arr[k0:k0 + vals.size] = vals
            t = out.setdefault("time_s", np.full(n, np.nan))
            length = max(len(m[f]) for f in BLOCK_CHANNELS[topic] if f in m)
            t[k0:k0 + length] = m["t0_s"] + np.arange(length) * ts
    return out


def git_revision(root: str | Path | None = None) -> str:
    """Current git commit of the bench (``unknown`` outside a checkout)."""
    import subprocess
    root = Path(root or Path(__file__).resolve().parent.parent)
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        rev = out.stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions() -> dict:
    from importlib import metadata
    out = {}
    for name in ("pmsm-hil", "numpy", "numba", "pyserial", "python-can", "mcap", "pytest"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = ".".join(map(str, os.sys.version_info[:3]))
    return out
