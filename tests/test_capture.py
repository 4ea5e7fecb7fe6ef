"""Triggered capture (hil/run/capture.py): the window starts exactly pre_s/Ts before the
trigger period, each trigger fires where it says, the window reaches the run's log and
the report, and bad captures are refused by name."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from plant_rt.errors import ConfigError

from hil.plan.experiments import EXPERIMENTS
from hil.plan.run_plan import plan_run
from hil.run.capture import Capture, OnDutFault, OnFaultOnset, OnLevel, take_capture
from hil.targets.model import ModelTarget


@pytest.fixture(scope="module")
def faulted():
    """F3's DC sag, shortened: fault at period 1000, the DUT's under-voltage at once."""
    exp = dataclasses.replace(EXPERIMENTS["F3"], duration_s=0.12)
    case = next(c for c in exp.cases if c.label == "dc sag")
    return ModelTarget().run(plan_run(exp, case, exp.points()[0], "aave"))


def test_window_starts_exactly_pre_before_the_trigger(faulted):
    w = take_capture(faulted.data, faulted.plant.ts_s,
                     Capture("sag", OnFaultOnset(0), pre_s=0.0015, post_s=0.0042))
    assert w.trigger_period == 1000
    assert (w.k0, w.k1) == (1000 - 15, 1000 + 42 + 1)
    assert np.array_equal(w.data["time_s"], faulted.data["time_s"][w.k0:w.k1])
    assert w.data["plant_faults"][15] == 1 and w.data["plant_faults"][14] == 0


def test_each_trigger_fires_where_it_says(faulted):
    ts = faulted.plant.ts_s
    dut = take_capture(faulted.data, ts, Capture("dut", OnDutFault(), 0.001, 0.001))
    assert dut.trigger_period == faulted.metrics["detection_period"]
    speed = faulted.data["omega_rad_s"]
    level = 0.5 * float(np.max(speed))
    lvl = take_capture(faulted.data, ts, Capture("ω", OnLevel("omega_rad_s", level), 0, 0))
    assert lvl.trigger_period == int(np.argmax(speed >= level))
    assert (lvl.k0, lvl.k1) == (lvl.trigger_period, lvl.trigger_period + 1)
    assert take_capture(faulted.data, ts, Capture("x", OnLevel("i_q_a", 1e6), 0, 0)) is None
    assert take_capture(faulted.data, ts, Capture("x", OnFaultOnset(3), 0, 0)) is None


def test_window_is_clipped_to_the_run(faulted):
    w = take_capture(faulted.data, faulted.plant.ts_s,
                     Capture("all", OnFaultOnset(0), pre_s=1.0, post_s=1.0))
    assert (w.k0, w.k1) == (0, faulted.periods_done)


@pytest.mark.parametrize("make,field", [
    (lambda: OnLevel("speed", 1.0), "column"),
    (lambda: OnLevel("i_q_a", 1.0, edge="up"), "edge"),
    (lambda: Capture("x", OnDutFault(), pre_s=-1.0), "pre_s"),
    (lambda: Capture("x", "onset"), "trigger"),
    (lambda: Capture(" ", OnDutFault()), "name"),
])
def test_bad_captures_name_their_field(make, field):
    with pytest.raises(ConfigError, match=field):
        make()


def test_capture_reaches_the_log_and_the_report(tmp_path):
    """Through a real session on the emulated target (lockstep): the /capture message in
    the run's MCAP log, the window exact, the zoomed figure on the report."""
    import subprocess
    import sys
    test = tmp_path / "test_cap.py"
    test.write_text(
        "from hil.run.capture import OnFaultOnset\n"
        "def test_cap(hil_session, capture):\n"
        "    r = hil_session.run('F4').get(controller='aave', case='locked rotor')\n"
        "    w = capture(r, OnFaultOnset(0), pre_s=0.003, post_s=0.01, name='jam')\n"
        "    assert (w.k0, w.trigger_period) == (970, 1000)\n")
    runs = tmp_path / "runs"
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        str(test), "--runs-dir", str(runs)], capture_output=True, text=True,
                       timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    from runrecord import read_run
    (session,) = [d for d in runs.iterdir() if d.is_dir() and not d.is_symlink()
                  and d.name not in ("cache", "latest")]
    logs = sorted(session.glob("F4_locked_rotor*.mcap"))
    rec = read_run(logs[0])
    (cap,) = rec.captures
    assert (cap["name"], cap["k0"], cap["trigger_period"], cap["k1"]) == ("jam", 970, 1000, 1101)
    assert len(cap["columns"]["i_q_a"]) == 131
    assert "capture “jam”" in (session / "report.html").read_text()


def test_the_faults_and_captures_are_exported_with_the_run(tmp_path):
    """hil export of a faulted run with a capture: the plant_faults and dut_fault columns,
    the /faults messages and the capture's window in the run document."""
    import json

    from scipy.io import loadmat

    from hil.run.log_run import write_run_log
    from runrecord.export import export_run
    exp = dataclasses.replace(EXPERIMENTS["F3"], duration_s=0.12)
    case = next(c for c in exp.cases if c.label == "dc sag")
    r = ModelTarget().run(plan_run(exp, case, exp.points()[0], "aave"))
    log = write_run_log(r, exp, tmp_path / "run.mcap")
    w = take_capture(r.data, r.plant.ts_s, Capture("sag", OnFaultOnset(0), 0.001, 0.002))
    log.capture(w.to_message())
    log.finish()
    csv = export_run(tmp_path / "run.mcap", "csv", tmp_path / "run.csv").path
    header = csv.read_text().splitlines()[0]
    assert "plant_faults" in header and "dut_fault" in header
    mat = loadmat(export_run(tmp_path / "run.mcap", "mat", tmp_path / "run.mat").path)
    doc = json.loads(str(mat["meta"]["export_json"][0, 0][0]))
    assert doc["faults"][0]["name"] == "DcLinkSag" and doc["faults"][0]["onset_period"] == 1000
    assert doc["captures"][0]["k0"] == 990 and "columns" not in doc["captures"][0]
    assert json.loads(str(mat["meta"]["faults_json"][0, 0][0])) == doc["faults"]
