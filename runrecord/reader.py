"""Reader of one run log: :func:`read_run` → :class:`RunRecord` (truncated files too).

Never trusts the file: blocks are validated, sizes bounded, a file that is not one of
our run logs raises :class:`~runrecord.schema.RunLogError`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from runrecord.schema import (BLOCK_CHANNELS, CAPTURE_TOPIC, EVENT_TOPIC, FAULT_TOPIC,
                              LINK_STATS_TOPIC, MEASUREMENT_TOPIC, RunLogError)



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
    #: the injected plant faults (FAULT_TOPIC): index, name, onset and end period …
    faults: list = field(default_factory=list)
    #: triggered captures (CAPTURE_TOPIC): name, trigger period, window, columns
    captures: list = field(default_factory=list)
    truncated: bool = False
    #: the per-period blocks were not read (``read_run(keep_data=…)`` said so): ``data``
    #: is empty on purpose, and a truncated file then counts as incomplete
    data_skipped: bool = False
    read_error: str | None = None
    malformed: int = 0              # messages of an unexpected shape, skipped

    @property
    def cut_after_result(self) -> bool:
        """No summary at the end (the session was killed after this run), yet everything
        up to the result record is on disk — the writer puts it there before the result
        — and the data cover every period the result counts: the run itself is whole."""
        periods = self.result.get("periods")
        return (self.truncated and not self.data_skipped and bool(self.result.get("complete"))
                and isinstance(periods, int) and not isinstance(periods, bool)
                and len(self.data.get("time_s", ())) >= periods)

    @property
    def complete(self) -> bool:
        return ((not self.truncated or self.cut_after_result) and self.read_error is None
                and not self.malformed and bool(self.result.get("complete")))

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


def read_run(path: str | Path, keep_data=None) -> RunRecord:
    """Read one run log. A truncated file is read up to its last complete chunk and
    marked ``truncated``; a file that is not an MCAP of ours raises :class:`RunLogError`.

    ``keep_data(meta) -> bool``, when given, is asked once the ``run`` metadata is read
    (the writer puts it first): False skips decoding the per-period blocks, which is
    most of a read (a report draws the curves of one draw of a campaign, not of all)."""
    if keep_data is not None:
        quick = _without_blocks(path, keep_data)
        if quick is not None:
            return quick
    rec = RunRecord(path=str(path))
    blocks: dict[str, list] = {}
    for topic, payload in iter_blocks(path, rec, keep_data):
        blocks.setdefault(topic, []).append(payload)
    rec.data = _assemble(blocks)
    return rec


def iter_blocks(path: str | Path, record: RunRecord | None = None, keep_data=None):
    """The per-period block messages of a run log, ``(topic, payload)``, in file order.

    Yields exactly the blocks :func:`read_run` assembles its arrays from (validated by
    :func:`_valid_block`, none starting beyond the periods the blocks before it
    cover), one at a time, so a long run can be streamed in bounded memory
    (:func:`block_arrays` turns one into arrays). ``record``, when given, is filled
    with everything else the file holds as it is read (``meta``, ``result``,
    ``events``, ``measurements``, ``link_stats``, ``truncated``, ``malformed``);
    its ``data`` stays empty.

    Raises :class:`RunLogError` as :func:`read_run` does: at once for a file that
    cannot be opened or does not start as an MCAP file, and at the end — after any
    blocks it held — for an MCAP file without the ``run`` metadata record, so a
    consumer must not treat what it got as a run until the iterator is exhausted.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader
    rec = record if record is not None else RunRecord(path=str(path))
    try:
        fh = open(path, "rb")
    except OSError as err:
        raise RunLogError(f"cannot open run log {path}: {err}") from err
    channels: dict[int, str] = {}
    seen_footer = False
    profile_ok = False
    covered = 0                     # periods [0, covered) have a block so far
    with fh:
        try:
            reader = StreamReader(_BoundedReader(fh), record_size_limit=64 * 2**20)
            for record_ in reader.records:
                if isinstance(record_, Channel):
                    channels[record_.id] = record_.topic
                elif isinstance(record_, Message):
                    topic = channels.get(record_.channel_id)
                    if topic in BLOCK_CHANNELS and keep_data is not None:
                        if rec.data_skipped or (profile_ok and not keep_data(rec.meta)):
                            rec.data_skipped = True
                            continue
                    payload = json.loads(record_.data)
                    if topic in BLOCK_CHANNELS:
                        # the writer writes periods in order, so a block starts at most
                        # where the blocks so far end; one that starts beyond would make
                        # the arrays as long as its k0 says, not as the file holds
                        if _valid_block(topic, payload) and payload["k0"] <= covered:
                            covered = max(covered, payload["k0"] + _block_len(topic, payload))
                            yield topic, payload
                        else:
                            rec.malformed += 1
                    else:
                        _take_message(rec, topic, payload)
                elif isinstance(record_, Metadata):
                    profile_ok = _take_metadata(rec, record_) or profile_ok
                elif isinstance(record_, Footer):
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


def _take_message(rec: RunRecord, topic: str, payload) -> None:
    """A message that is not a per-period block, into ``rec``."""
    if not isinstance(payload, dict):
        rec.malformed += 1
    elif topic == EVENT_TOPIC:
        rec.events.append(payload)
    elif topic == MEASUREMENT_TOPIC:
        rec.measurements.append(payload)
    elif topic == LINK_STATS_TOPIC:
        rec.link_stats = payload
    elif topic == FAULT_TOPIC:
        rec.faults.append(payload)
    elif topic == CAPTURE_TOPIC:
        rec.captures.append(payload)


def _take_metadata(rec: RunRecord, record_) -> bool:
    """A metadata record into ``rec``; True for the ``run`` record (our profile)."""
    values = {k: _loads_or_text(v) for k, v in record_.metadata.items()}
    if record_.name == "run":
        rec.meta.update(values)
        return True
    if record_.name == "result":
        rec.result = values
    elif record_.name == "dut":          # what the DUT said in the handshake
        for key in ("dut", "dut_build", "dut_settings"):
            if key in values:
                rec.meta[key] = values[key]
    return False


def _without_blocks(path, keep_data) -> RunRecord | None:
    """A finished log whose blocks ``keep_data`` does not want, through its index: the
    metadata records and the few non-block messages only, no chunk of blocks
    decompressed. None — read it the long way — when the file has no summary (cut
    short), is not ours, or its blocks are wanted."""
    from mcap.reader import make_reader
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None or not summary.metadata_indexes:
                return None
            rec = RunRecord(path=str(path))
            profile_ok = False
            for md in reader.iter_metadata():
                profile_ok = _take_metadata(rec, md) or profile_ok
            if not profile_ok or keep_data(rec.meta):
                return None
            for _schema, channel, message in reader.iter_messages(
                    topics=[EVENT_TOPIC, MEASUREMENT_TOPIC, LINK_STATS_TOPIC, FAULT_TOPIC,
                            CAPTURE_TOPIC],
                    log_time_order=False):
                _take_message(rec, channel.topic, json.loads(message.data))
    except Exception:  # noqa: BLE001 — anything odd: the streaming reader decides
        return None
    rec.data_skipped = True
    return rec


def block_arrays(topic: str, m: dict) -> tuple[int, int, dict, np.ndarray]:
    """One block of :func:`iter_blocks` as arrays: ``(k0, length, {name: values},
    time_s)``, values float (NaN where null) — what :func:`read_run` puts into
    ``data[name][k0:k0 + len(values)]`` and ``data["time_s"][k0:k0 + length]``."""
    # (numpy turns None into NaN itself: a list of numbers and nulls, as validated)
    values = {name: np.array(m[name], dtype=float)
              for name in BLOCK_CHANNELS[topic] if name in m}
    length = max(len(m[f]) for f in BLOCK_CHANNELS[topic] if f in m)
    ts = m.get("ts_s", 0.0)
    return m["k0"], length, values, m["t0_s"] + np.arange(length) * ts


MAX_PERIODS = 10**8          # ≈ 2.8 h at 10 kHz: a k0 beyond is not one of our files
MAX_BLOCK = 10**6


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


#: what a block's value may be once JSON-decoded (json gives exactly these types, never
#: a subclass but bool, which is refused); checked by type in C, not per value in Python:
#: the per-value check was half of building a report (22 million values for one default
#: session)
_VALUE_TYPES = frozenset((int, float, type(None)))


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
                or not _VALUE_TYPES.issuperset(map(type, values)):
            return False
    return True


def _block_len(topic: str, m: dict) -> int:
    return max(len(m[f]) for f in BLOCK_CHANNELS[topic] if f in m)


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
            k0, length, values, t_block = block_arrays(topic, m)
            for name, vals in values.items():
                if name not in out:
                    out[name] = np.full(n, np.nan)
                out[name][k0:k0 + vals.size] = vals
            if "time_s" not in out:
                out["time_s"] = np.full(n, np.nan)
            out["time_s"][k0:k0 + length] = t_block
    return out
