"""MCAP run logs: round trip, Foxglove-friendly schema, truncation, kill mid-run, bad files."""

import dataclasses
import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hil.plan.experiments import EXPERIMENTS
from runrecord.measurements import Limit, Measurement
from hil.targets.model import run_once
from hil.run.log_run import write_run_log
from runrecord import BLOCK_CHANNELS, RunLogError, read_run


@pytest.fixture(scope="module")
def e1_run():
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.3)
    return exp, run_once(exp, exp.cases[0], exp.points()[0], "aave")


def test_round_trip_keeps_every_sample_exactly(tmp_path, e1_run):
    exp, r = e1_run
    log = write_run_log(r, exp, tmp_path / "e1.mcap", {"test": "t"})
    log.measurement(Measurement("itae_pos", r.metrics["itae_pos"], "rad·s²", Limit(high=1.0),
                                0.7771, "E1", "aave"))
    log.finish()
    rec = read_run(tmp_path / "e1.mcap")
    assert rec.complete and not rec.truncated
    for name in ("theta_rad", "omega_rad_s", "i_d_a", "i_q_a", "horizon", "applied_state"):
        np.testing.assert_array_equal(rec.data[name], r.data[name])
    np.testing.assert_allclose(rec.data["f2812_model_us"], 5 + 20 * r.data["horizon"])
    assert rec.meta["experiment"] == "E1" and rec.meta["controller"] == "aave"
    assert rec.meta["git_revision"] and rec.meta["package_versions"]["numba"]
    assert rec.result["metrics"]["itae_pos"] == r.metrics["itae_pos"]
    assert rec.measurements[0]["outcome"] == "PASS"


def test_channels_carry_json_schemas(tmp_path, e1_run):
    """Foxglove needs a schema per channel: jsonschema-encoded, JSON messages."""
    from mcap.reader import make_reader
    exp, r = e1_run
    write_run_log(r, exp, tmp_path / "s.mcap").finish()
    with open(tmp_path / "s.mcap", "rb") as fh:
        summary = make_reader(fh).get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(BLOCK_CHANNELS) <= set(topics)
    for ch in topics.values():
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "jsonschema" and ch.message_encoding == "json"
        assert json.loads(schema.data)["type"] == "object"


def test_truncated_file_is_read_up_to_the_last_chunk_and_marked(tmp_path, e1_run):
    exp, r = e1_run
    write_run_log(r, exp, tmp_path / "full.mcap").finish()
    raw = (tmp_path / "full.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(raw[: int(len(raw) * 0.6)])
    rec = read_run(tmp_path / "cut.mcap")
    assert rec.truncated and not rec.complete
    assert "file ends early" in rec.incomplete_reason
    got = np.count_nonzero(~np.isnan(rec.data["theta_rad"]))
    assert 0.3 * r.periods_done < got < r.periods_done


@pytest.mark.parametrize("content, words", [
    (b"", "not an MCAP run log"),
    (b"\x89MCAP0\r\n" + b"\x00" * 40, "not"),
    (b"PK\x03\x04 a zip file, not an mcap", "invalid magic"),
])
def test_files_that_are_not_ours_raise_a_clear_error(tmp_path, content, words):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    with pytest.raises(RunLogError, match=words):
        read_run(p)


def test_valid_mcap_from_elsewhere_is_refused(tmp_path):
    from mcap.writer import Writer
    with open(tmp_path / "other.mcap", "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 0, b"{}", 0)
        w.finish()
    with pytest.raises(RunLogError, match="not a run log of this bench"):
        read_run(tmp_path / "other.mcap")


KILL_SCRIPT = r"""
import sys
from hil.plan.experiments import EXPERIMENTS
from hil.targets.emulated import EmulatedTarget
from hil.run.log_run import start_run_log
from hil.plan.run_plan import plan_run
E1 = EXPERIMENTS["E1"]
plan = plan_run(E1, E1.cases[0], E1.points()[0], "nmpsc")
target = EmulatedTarget()
target.run(plan, log=start_run_log(plan, target, sys.argv[1]))
"""


def test_a_run_killed_mid_way_leaves_a_readable_incomplete_log(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(path)])
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > 600_000:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the run never wrote its log")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    rec = read_run(path)
    assert not rec.complete and rec.truncated
    periods = np.count_nonzero(~np.isnan(rec.data["theta_rad"]))
    assert periods >= 1000 and periods % 100 == 0
    assert rec.meta["controller"] == "nmpsc"


def test_a_log_cut_after_its_result_keeps_the_run_and_its_measurements(tmp_path):
    """The writer puts every message on disk before the result record and with each
    measurement: a process killed later (the next test running) leaves a file without a
    summary whose run is whole — complete, with its measurements — and only that."""
    e1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)
    r = run_once(e1, e1.cases[0], e1.points()[0], "aave")
    log = write_run_log(r, e1, tmp_path / "cut.mcap")
    log.measurement(Measurement(name="itae_pos", value=1.0, limit=Limit(high=2.0)))
    log.close_without_summary()                  # as a SIGKILL would leave it
    rec = read_run(tmp_path / "cut.mcap")
    assert rec.truncated and rec.cut_after_result and rec.complete
    assert [m["name"] for m in rec.measurements] == ["itae_pos"]
    assert np.array_equal(rec.data["theta_rad"], r.data["theta_rad"])
    # cut before its result record, the same file is not whole
    raw = (tmp_path / "cut.mcap").read_bytes()
    (tmp_path / "short.mcap").write_bytes(raw[:len(raw) // 2])
    assert not read_run(tmp_path / "short.mcap").complete


def test_a_finished_log_whose_blocks_are_not_wanted_is_read_through_its_index(tmp_path,
                                                                             e1_run):
    """What a report reads of a campaign's later draws: everything but the blocks, the
    same as a full read; a log cut short is read the long way and is not complete."""
    exp, r = e1_run
    log = write_run_log(r, exp, tmp_path / "e1.mcap", {"campaign": {"draw": {"index": 3}}})
    log.measurement(Measurement("itae_pos", r.metrics["itae_pos"], "rad·s²", Limit(high=1.0),
                                0.7771, "E1", "aave"))
    log.event(0.1, "note", "an event")
    log.finish()
    full = read_run(tmp_path / "e1.mcap")
    asked = []
    quick = read_run(tmp_path / "e1.mcap", keep_data=lambda meta: asked.append(meta) or False)
    assert asked and asked[0]["campaign"]["draw"]["index"] == 3
    assert quick.data_skipped and not quick.data and quick.complete
    assert (quick.meta, quick.result, quick.measurements, quick.events) == \
        (full.meta, full.result, full.measurements, full.events)
    assert read_run(tmp_path / "e1.mcap", keep_data=lambda meta: True).data.keys() == \
        full.data.keys()
    raw = (tmp_path / "e1.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(raw[: int(len(raw) * 0.6)])
    cut = read_run(tmp_path / "cut.mcap", keep_data=lambda meta: False)
    assert cut.truncated and cut.data_skipped and not cut.complete
