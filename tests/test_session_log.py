"""``session.mcap`` is indexed and crash-safe: one chunk per outcome, on disk at once."""

from __future__ import annotations

from mcap.reader import make_reader

from runrecord.session_log import OUTCOME_TOPIC, SessionLog, read_session

OUTCOMES = [("t.py::a", "passed"), ("t.py::b", "failed"), ("t.py::c", "skipped")]


def _write(path, finish: bool):
    log = SessionLog(path, {"session": "s1", "target": "target model (in-process)"})
    for nodeid, category in OUTCOMES:
        log.outcome(nodeid, "call", category, reason="", duration_s=0.1, experiment="E1")
    if finish:
        log.finish({"exitstatus": 1})
    return log


def test_an_indexed_reader_finds_every_outcome(tmp_path):
    """The summary's chunk indexes cover every message, as @mcap/core's
    McapIndexedReader (Foxglove) needs; mcap's seeking reader reads through them."""
    path = tmp_path / "session.mcap"
    _write(path, finish=True)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(OUTCOMES)
        assert len(summary.chunk_indexes) == len(OUTCOMES)      # one chunk per outcome
        topics = {c.id: c.topic for c in summary.channels.values()}
        indexed = [(topics[m.channel_id], m.data) for _, _, m in reader.iter_messages()]
    assert [t for t, _ in indexed] == [OUTCOME_TOPIC] * len(OUTCOMES)
    assert [o["category"] for o in read_session(path).outcomes] == [c for _, c in OUTCOMES]


def test_every_outcome_is_on_disk_the_moment_it_is_booked(tmp_path):
    """No finish (as after a SIGKILL): every booked outcome is in the file already."""
    path = tmp_path / "session.mcap"
    log = _write(path, finish=False)
    copy = tmp_path / "copy.mcap"                  # what a kill now would leave
    copy.write_bytes(path.read_bytes())
    record = read_session(copy)
    assert record.truncated
    assert [(o["nodeid"], o["category"]) for o in record.outcomes] == OUTCOMES
    log.finish({})
