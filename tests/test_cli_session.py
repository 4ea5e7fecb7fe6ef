"""``hil run`` is a bench session: every run leaves its record, a refused run is kept as refused."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

from mcap.reader import make_reader

from helpers import fake_dut
from hil.cli import EXIT_FAILED, EXIT_INCOMPLETE, EXIT_OK, EXIT_REFUSED, main
from reports.dut_settings_section import settings_row
from runrecord import read_run
from runrecord.session_log import read_session


def _hil_report(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil.cli", "report", *args],
                          capture_output=True, text=True, timeout=300)


def test_hil_run_leaves_logs_session_log_report_and_latest(tmp_path, capsys):
    runs = tmp_path / "runs"
    code = main(["run", "E1", "--runs-dir", str(runs)])
    err = capsys.readouterr().err
    # E1's conventional delay is a known deviation of the test cases; hil run judges the
    # thresholds file's limits only, so the session is FAIL and says so
    assert code == EXIT_FAILED
    session = (runs / "latest").resolve()
    assert session.parent == runs and session.name != "latest"
    names = sorted(p.name for p in session.iterdir())
    assert names == ["E1_sine_nominal_aave.mcap", "E1_sine_nominal_nmpsc.mcap", "report.html",
                     "session.mcap"]
    assert f"run logs (MCAP): {session}" in err and "verdict FAIL" in err
    # the session log through mcap's indexed path: every outcome, one per run
    with open(session / "session.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_summary().statistics.message_count == 2
        outcomes = [json.loads(m.data) for _, _, m in reader.iter_messages()]
    assert [(o["nodeid"], o["category"]) for o in outcomes] == [
        ("hil run E1::sine/nominal/aave", "passed"), ("hil run E1::sine/nominal/nmpsc", "failed")]
    assert "max_delay_s" in outcomes[1]["reason"]
    assert read_session(session / "session.mcap").meta["front_end"] == "hil run"
    # the measurements are in the run logs, with the thresholds entries' limits
    aave = read_run(session / "E1_sine_nominal_aave.mcap")
    assert {m["name"]: m["outcome"] for m in aave.measurements} == {
        "horizon_convergence_s": "PASS", "itae_pos": "PASS", "max_delay_s": "PASS",
        "max_static_error_rad": "PASS"}
    assert _hil_report(str(runs / "latest")).returncode == 1          # FAIL


def test_a_passing_hil_run_reports_pass_and_hil_report_exits_0(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["run", "E1", "--controller", "aave", "--runs-dir", str(runs)]) == EXIT_OK
    assert "verdict PASS" in capsys.readouterr().err
    proc = _hil_report(str(runs / "latest"), "-o", str(tmp_path / "again.html"))
    assert proc.returncode == 0 and "PASS" in proc.stdout + proc.stderr


def test_a_run_with_its_own_settings_is_not_judged_against_the_papers_limits(tmp_path,
                                                                             capsys):
    runs = tmp_path / "runs"
    assert main(["run", "E1", "--controller", "nmpsc", "--n2", "3", "--runs-dir",
                 str(runs)]) == EXIT_OK
    log = read_run(next((runs / "latest").glob("E1_*.mcap")))
    assert log.measurements == []
    assert "NO VERDICT" in capsys.readouterr().err


def test_a_run_the_dut_refuses_is_kept_as_refused_and_the_others_are_printed(tmp_path):
    """A DUT without mpsc: aave's run is printed (text and --json) and logged, mpsc is
    recorded as refused with the DUT's reason, the command exits non-zero."""
    runs = tmp_path / "runs"
    base = [sys.executable, "-m", "hil.cli", "run", "E1", "--target", "emulated",
            "--dut-cmd", fake_dut("--without-controller", "mpsc"), "--controller", "aave",
            "--controller", "mpsc", "--runs-dir", str(runs)]
    text = subprocess.run(base, capture_output=True, text=True, timeout=300)
    assert text.returncode == EXIT_REFUSED, text.stderr[-3000:]
    assert "aave" in text.stdout and "itae_pos" in text.stdout
    assert "REFUSED sine nominal mpsc: DUT SIMD 2.0 cannot set controller = mpsc: it " \
           "answered NACK UNSUPPORTED" in text.stdout
    proc = subprocess.run([*base, "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == EXIT_REFUSED, proc.stderr[-3000:]
    doc = json.loads(proc.stdout)
    assert [r["controller"] for r in doc["runs"]] == ["aave"] and doc["runs"][0]["complete"]
    assert doc["refused"] == [{"experiment": "E1", "case": "sine", "point": "nominal",
                               "controller": "mpsc", "status": "REFUSED",
                               "refused": "DUT SIMD 2.0 cannot set controller = mpsc: it "
                                          "answered NACK UNSUPPORTED"}]
    session = (runs / "latest").resolve()
    assert doc["session"] == str(session) and doc["verdict"] == "PASS"
    assert sorted(p.name for p in session.glob("*.mcap")) == ["E1_sine_nominal_aave.mcap",
                                                              "session.mcap"]
    outcomes = read_session(session / "session.mcap").outcomes
    assert [(o["nodeid"], o["category"]) for o in outcomes] == [
        ("hil run E1::sine/nominal/aave", "passed"),
        ("hil run E1::sine/nominal/mpsc", "skipped")]
    assert "refused by the DUT: DUT SIMD 2.0 cannot set controller = mpsc" in \
        outcomes[1]["reason"]


def test_a_dut_that_reads_back_other_settings_is_no_usage_error(tmp_path, capsys):
    """A DUT that takes a setting but reads back another has misbehaved, the user has
    not: the run is refused, ``hil run`` says what the DUT did and exits 3 (INCOMPLETE),
    as its report says, not 2 (usage error)."""
    runs = tmp_path / "runs"
    code = main(["run", "E1", "--target", "emulated", "--controller", "aave", "--dut-cmd",
                 fake_dut("--misreport", "lambda_i"), "--runs-dir", str(runs)])
    err = capsys.readouterr().err
    assert code == EXIT_INCOMPLETE, err[-3000:]
    assert "hil: the DUT failed: DUT SIMD 2.0 reads back other settings than the bench " \
           "wrote: lambda_i = 0.75 (written 0.5)" in err
    assert "Traceback" not in err and "verdict INCOMPLETE" in err


def test_the_report_sets_what_the_dut_confirmed_beside_the_plan(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["run", "E1", "--target", "emulated", "--controller", "aave", "--runs-dir",
                 str(runs)]) == EXIT_OK
    page = ((runs / "latest") / "report.html").read_text()
    assert "Settings the DUT confirmed" in page and "28 of 28 planned" in page
    log = read_run(next((runs / "latest").glob("E1_*.mcap")))
    row = settings_row(log)
    assert row.dut == "SIMD 2.0 / py-ref" and not row.differences
    assert ("kp", "300.0", "300.0", False) in row.parameters


def test_a_setting_the_dut_holds_otherwise_is_highlighted():
    """No complete run can differ today (the bench refuses it); should a log ever hold
    one, the table names the parameter with both values."""
    rec = SimpleNamespace(meta={"planned_settings": {"kp": 300.0, "n2": 100},
                                "controller": "aave", "experiment": "E1", "dut": "X 2.0"},
                          result={"dut_settings": {"kp": 450.0, "n2": 100},
                                  "dut_build": "b1"})
    row = settings_row(rec)
    assert row.differences == ["kp: planned 300.0, DUT 450.0"]
    assert ("kp", "300.0", "450.0", True) in row.parameters
    assert ("n2", "100", "100", False) in row.parameters
    assert settings_row(SimpleNamespace(meta={}, result={"dut_settings": None})) is None
