"""The session log: what one pytest session decided, test by test (``session.mcap``).

Run logs hold what the bench measured; this file holds the verdicts pytest gave, so
that the report's per-test table can agree with pytest's summary line by
construction: every report pytest counts (its ``pytest_report_teststatus``
category is not empty) is one ``/pytest/outcome`` message here, written and flushed
the moment pytest decides it (``hil run`` books one per run the same way).

Each outcome is a chunk of its own (the mcap writer's smallest chunking: a chunk size of
0 closes the chunk after every message), flushed at once: a session killed with
SIGKILL leaves every outcome decided before the kill readable by a stream reader, and
a finished file is indexed — its summary's chunk indexes cover every message, so an
indexed reader (``@mcap/core``'s ``McapIndexedReader``, which Foxglove uses; mcap's
``SeekingReader``) finds them all. An unchunked file has no chunk indexes, and such a
reader finds 0 messages in it.

Records: metadata ``session`` at the start (session id, target, settings, the
hashes of the bench and thresholds files, operator and station), one message per
counted report, metadata ``summary`` at the end (pytest's counts, the exit status,
session-level errors such as thresholds entries no test used).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from runrecord.reader import _BoundedReader
from runrecord.schema import PROFILE, RunLogError, _finite_or_none, _json_default, _metadata

SESSION_LOG_NAME = "session.mcap"
OUTCOME_TOPIC = "/pytest/outcome"
#: pytest's categories in the order its summary line names them, plus ours
CATEGORIES = ("failed", "passed", "skipped", "deselected", "xfailed", "xpassed",
              "error", "inconclusive")
_OUTCOME_SCHEMA = {"title": "pytest_outcome", "type": "object", "properties": {
    "nodeid": {"type": "string"}, "when": {"type": "string"},
    "category": {"type": "string"}, "reason": {"type": "string"},
    "duration_s": {"type": "number"}, "experiment": {"type": "string"}}}


class SessionLog:
    """Writer: ``SessionLog(path, meta)`` → ``outcome(...)`` per report → ``finish(summary)``."""

    def __init__(self, path: str | Path, meta: dict):
        from mcap.writer import CompressionType, Writer
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        # chunk_size 0: every message closes its chunk (written to the file at once)
        self._w = Writer(self._fh, chunk_size=0, compression=CompressionType.NONE)
        self._w.start(profile=PROFILE, library="pmsm-hil")
        sid = self._w.register_schema(name=_OUTCOME_SCHEMA["title"], encoding="jsonschema",
                                      data=json.dumps(_OUTCOME_SCHEMA).encode())
        self._channel = self._w.register_channel(topic=OUTCOME_TOPIC, message_encoding="json",
                                                 schema_id=sid)
        self._w.add_metadata("session", _metadata(meta))
        self._seq = 0
        self._finished = False
        self._fh.flush()

    def outcome(self, nodeid: str, when: str, category: str, reason: str = "",
                duration_s: float = 0.0, experiment: str = "", **extra) -> None:
        """One report pytest counts, flushed at once (a later kill cannot lose it)."""
        self._seq += 1
        payload = {"nodeid": nodeid, "when": when, "category": category, "reason": reason,
                   "duration_s": float(duration_s), "experiment": experiment, **extra}
        data = json.dumps(_finite_or_none(payload), default=_json_default,
                          allow_nan=False).encode()
        self._w.add_message(self._channel, log_time=self._seq, publish_time=self._seq,
                            data=data, sequence=self._seq)
        self._fh.flush()

    @property
    def finished(self) -> bool:
        return self._finished

    def discard(self) -> None:
        """Remove the file (and its folder, if nothing else is in it): the session never
        ran anything, so no log may say it did."""
        self._finished = True
        self._fh.close()
        self.path.unlink(missing_ok=True)
        try:
            self.path.parent.rmdir()
        except OSError:
            pass

    def finish(self, summary: dict) -> None:
        if self._finished:
            return
        self._finished = True
        self._w.add_metadata("summary", _metadata(summary))
        self._w.finish()
        self._fh.close()


@dataclass
class SessionRecord:
    """A session log read back."""

    path: str
    meta: dict = field(default_factory=dict)
    outcomes: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    truncated: bool = False

    def counts(self) -> dict[str, int]:
        """Reports per category, as pytest's summary line counts them."""
        out: dict[str, int] = {}
        for o in self.outcomes:
            out[o["category"]] = out.get(o["category"], 0) + 1
        deselected = self.summary.get("deselected") or self.meta.get("deselected") or 0
        if isinstance(deselected, int) and deselected:
            out["deselected"] = deselected
        return out


def read_session(path: str | Path) -> SessionRecord:
    """Read a session log; a file cut short (killed session) is read up to its end and
    marked ``truncated``; a file that is not a session log raises RunLogError."""
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader
    rec = SessionRecord(path=str(path))
    topics: dict[int, str] = {}
    footer = False
    try:
        fh = open(path, "rb")
    except OSError as err:
        raise RunLogError(f"cannot open session log {path}: {err}") from err
    with fh:
        try:
            for record in StreamReader(_BoundedReader(fh), record_size_limit=16 * 2**20).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message) and topics.get(record.channel_id) == \
                        OUTCOME_TOPIC:
                    payload = json.loads(record.data)
                    if isinstance(payload, dict) and isinstance(payload.get("category"), str) \
                            and isinstance(payload.get("nodeid"), str):
                        rec.outcomes.append(payload)
                elif isinstance(record, Metadata) and record.name in ("session", "summary"):
                    values = {k: _loads(v) for k, v in record.metadata.items()}
                    (rec.meta if record.name == "session" else rec.summary).update(values)
                elif isinstance(record, Footer):
                    footer = True
        except Exception as err:  # noqa: BLE001 — mcap raises assorted errors on garbage
            if not rec.meta:
                raise RunLogError(f"{path} is not a session log of this bench: "
                                  f"{type(err).__name__}: {err}") from err
            rec.truncated = True
    if not rec.meta:
        raise RunLogError(f"{path} is not a session log of this bench (no 'session' record)")
    rec.truncated = rec.truncated or not footer
    return rec


def _loads(value: str):
    try:
        return json.loads(value)
    except ValueError:
        return value


__all__ = ["CATEGORIES", "OUTCOME_TOPIC", "SESSION_LOG_NAME", "SessionLog", "SessionRecord",
           "read_session"]
