"""Writer of one run log (MCAP): metadata, per-period blocks, events, measurements, result.

Small chunks and a flush after every block: a run killed mid-way leaves a file the
reader reads up to its last complete chunk (see :mod:`runrecord.reader`).
"""

from __future__ import annotations

import json
from pathlib import Path


from runrecord.schema import (BLOCK, BLOCK_CHANNELS, CAPTURE_TOPIC, CHUNK_BYTES, EVENT_TOPIC,
    FAULT_TOPIC, LINK_STATS_TOPIC, MEASUREMENT_TOPIC, PROFILE, _CAPTURE_SCHEMA, _EVENT_SCHEMA,
    _FAULT_SCHEMA, _MEAS_SCHEMA, _STATS_SCHEMA,
    _block_schema, _clean, _finite_or_none, _json_default, _metadata)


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
        self._channels[FAULT_TOPIC] = self._register(FAULT_TOPIC, _FAULT_SCHEMA)
        self._channels[CAPTURE_TOPIC] = self._register(CAPTURE_TOPIC, _CAPTURE_SCHEMA)
        self._seq = 0
        self._written = 0            # periods already written as blocks
        self._finished = False
        self._result_written = False
        self._meta_names: set[str] = set()
        #: measurements and captures written: a log without any may still get some from a
        #: later reader of its run (hil/session/session.py keeps it open for that)
        self.readings = 0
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

    def _sync(self) -> None:
        """Put every message written so far on disk, now: close the open chunk.

        mcap keeps messages in memory until a chunk is full; a result or a measurement
        must not wait for that, or a SIGKILL later (while the next test runs) would lose
        it. (The writer's chunk and record buffers are private: mcap has no public call
        for this; metadata records it already writes at once.)
        """
        self._w._Writer__finalize_chunk()
        self._w._Writer__flush()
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
        self._meta_names.add(name)
        self._flush()

    def has_meta(self, name: str) -> bool:
        """A metadata record of that name was added (:meth:`add_meta`)."""
        return name in self._meta_names

    def write_result(self, result: dict) -> None:
        """The ``result`` record, written as soon as the run ends (before measurements)."""
        self._sync()                 # blocks, events and link stats before it
        self._w.add_metadata("result", _metadata(result))
        self._result_written = True
        self._flush()

    def event(self, time_s: float, kind: str, detail: str) -> None:
        self._add(EVENT_TOPIC, time_s, {"time_s": float(time_s), "kind": kind,
                                        "detail": detail})
        self._flush()

    def measurement(self, m) -> None:
        self.readings += 1
        self._add(MEASUREMENT_TOPIC, 0.0, m.to_dict())
        self._sync()

    def fault(self, window: dict) -> None:
        """One injected plant fault: what it was, its onset and end (FAULT_TOPIC)."""
        self._add(FAULT_TOPIC, window.get("onset_s") or 0.0, window)

    def capture(self, window: dict) -> None:
        """A triggered capture's window (CAPTURE_TOPIC), on disk at once like a
        measurement."""
        self.readings += 1
        self._add(CAPTURE_TOPIC, window.get("trigger_s") or 0.0, window)
        self._sync()

    def link_stats(self, stats: dict, time_s: float) -> None:
        self._add(LINK_STATS_TOPIC, time_s, stats)
        self._flush()

    @property
    def finished(self) -> bool:
        """The summary is written and the file closed: it is complete on disk."""
        return self._finished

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

    def discard(self) -> None:
        """Remove the file: the run never happened (e.g. the DUT could not take its
        settings), so no log may carry settings nobody confirmed."""
        self._finished = True
        self._fh.close()
        self.path.unlink(missing_ok=True)
        try:                         # the folder this log made, if nothing else is in it
            self.path.parent.rmdir()
        except OSError:
            pass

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


