"""An interrupted bench is not a failing DUT, and a bench that never started leaves nothing.

Real pytest sessions in subprocesses, killed with SIGKILL mid-run; the report built
from what they left (``hil report``) is INCOMPLETE with its own exit status, never FAIL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from reports.cli import EXIT_INCOMPLETE
from runrecord.session_log import read_session

ROOT = Path(__file__).resolve().parent.parent
THRESHOLDS = ROOT / "testcases" / "thresholds.toml"

#: E1 on the emulated DSP, long enough to be killed while it runs
LONG_RUN = """
import dataclasses
from hil.plan.experiments import EXPERIMENTS
EXP = "E1"
E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=30.0)

def test_itae(hil_session, measure):
    r = hil_session.run(E1, ("aave",)).get(controller="aave")
    m = measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="aave", run=r)
    assert m.passed, m.describe()
"""


def _hil(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_a_session_killed_during_its_first_run_is_incomplete_not_fail(pytester, tmp_path):
    """Killed while E1 runs (before any test ended): the session log is there, cut
    short; the report says INCOMPLETE and `hil report` exits 3."""
    pytester.makepyfile(test_long=LONG_RUN)
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                             "--target", "emulated", "--runs-dir", str(runs), "--thresholds",
                             str(THRESHOLDS)], cwd=pytester.path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not [p for p in runs.rglob("E1_*.mcap") if p.stat().st_size > 20_000]:
            assert proc.poll() is None and time.monotonic() < deadline, "E1 never ran"
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)     # the bench and its DUT process
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    session_dir = next(runs.rglob("session.mcap")).parent
    record = read_session(session_dir / "session.mcap")
    assert record.truncated and record.outcomes == []
    out = tmp_path / "report.html"
    proc = _hil("report", str(session_dir), "-o", str(out))
    assert proc.returncode == EXIT_INCOMPLETE, proc.stdout + proc.stderr
    page = out.read_text(encoding="utf-8")
    assert "Overall: INCOMPLETE" in page and "Overall: FAIL" not in page
    assert "add their session.mcap" not in page
    assert "cut mid-run" in page


def test_a_session_that_cannot_reach_its_board_leaves_no_session(tmp_path):
    """`pytest testcases --hil --bench board.toml` with no board: one clear exit 4, and
    no session folder, no run log of a run that never happened, runs/latest untouched."""
    bench = tmp_path / "board.toml"
    bench.write_text('[target]\nkind = "hil"\n[link]\ntype = "serial"\n'
                     'url = "/dev/ttyUSB_absent_for_test"\n[dut]\nstartup_timeout_s = 1\n')
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "earlier").mkdir()
    (runs / "latest").symlink_to("earlier")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                           "testcases", "--hil", "--bench", str(bench), "--runs-dir",
                           str(runs), "-x"], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 4, proc.stdout[-3000:]
    assert "cannot reach the board" in proc.stdout + proc.stderr
    assert sorted(p.name for p in runs.iterdir()) == ["earlier", "latest"]
    assert os.readlink(runs / "latest") == "earlier"
