"""Protocol v2 on the bench side: before every run the bench writes the run's settings,
reads them back and refuses the run when they differ; a DUT that cannot take a setting
(version 1, a NACK) means the run is not made (DutCannotConfigure: pytest skips); the
result records what the DUT confirmed."""

import dataclasses
import sys
import textwrap

import pytest

from hil.dut.dut_process import DutOptions
from hil.errors import DutCannotConfigure, DutConfigMismatch
from hil.plan.experiments import EXPERIMENTS
from hil.plan.run_plan import plan_run
from hil.targets.emulated import EmulatedOptions, EmulatedTarget, run_emulated
from hil.targets.model import run_once

from helpers import fake_dut as fake

E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.02)


def run(dut_cmd=None, controller="aave", overrides=None):
    options = EmulatedOptions(dut=DutOptions(dut_cmd=dut_cmd))
    return run_emulated(E1, E1.cases[0], E1.points()[0], controller, overrides,
                        options=options)


def test_the_run_records_what_the_dut_confirmed():
    r = run(overrides={"kp": 400.0, "n2": 7})
    assert r.complete, r.error
    assert r.dut == "SIMD 2.0" and r.dut_build == "py-ref"
    assert r.dut_settings["kp"] == 400.0 and r.dut_settings["n2"] == 7
    assert r.dut_settings["controller"] == "aave" and r.dut_settings["rs"] == 2.875
    summary = r.summary()
    assert summary["dut_settings"] == r.dut_settings and summary["dut_build"] == "py-ref"
    model = run_once(E1, E1.cases[0], E1.points()[0], "aave", {"kp": 400.0, "n2": 7})
    assert r.switching_digest == model.switching_digest


def test_the_run_log_keeps_the_dut_build_and_settings_for_the_report(tmp_path):
    """What the DUT confirmed reaches the log's metadata (the report's sign-off block)."""
    from hil.run.log_run import write_run_log
    from runrecord import read_run
    r = run(overrides={"kp": 400.0})
    write_run_log(r, E1, tmp_path / "e1.mcap").finish()
    meta = read_run(tmp_path / "e1.mcap").meta
    assert meta["dut"] == "SIMD 2.0" and meta["dut_build"] == "py-ref"
    assert meta["dut_settings"]["kp"] == 400.0


def test_a_controller_the_dut_was_told_runs_not_its_default():
    """The issue's case: the same DUT labelled nmpsc must really run nmpsc."""
    r = run(controller="mpsc")
    assert r.complete and r.dut_settings["controller"] == "mpsc"
    assert r.metrics["mean_horizon"] == 1.0
    assert r.switching_digest == run_once(E1, E1.cases[0], E1.points()[0],
                                          "mpsc").switching_digest


def test_a_version_1_dut_cannot_take_settings():
    with pytest.raises(DutCannotConfigure, match=r"DUT FAKE 9\.9 cannot set controller, n2, "
                       r".*kp.*protocol version 1"):
        run(fake("--version 1"))


def test_a_refused_setting_says_which_and_why():
    with pytest.raises(DutCannotConfigure,
                       match=r"DUT SIMD 2\.0 cannot set kp = 300\.0 1/s: it answered NACK "
                             r"UNSUPPORTED"):
        run(fake("--refuse kp"))


def test_a_readback_that_differs_refuses_the_run():
    with pytest.raises(DutConfigMismatch, match=r"kp = 450\.0 \(written 300\.0\); the run "
                                                r"is refused"):
        run(fake("--misreport kp"))


def test_a_dut_command_with_settings_is_refused():
    from hil.errors import BenchSetupError
    with pytest.raises(BenchSetupError, match="over the wire"):
        run(fake("--controller-json {controller_json}"))


def test_the_target_raises_it_for_every_plan():
    target = EmulatedTarget(EmulatedOptions(dut=DutOptions(dut_cmd=fake("--version 1"))))
    try:
        with pytest.raises(DutCannotConfigure):
            target.run(plan_run(E1, E1.cases[0], E1.points()[0], "nmpsc"))
    finally:
        target.close()


def test_hil_run_names_the_rung_of_an_external_dut_everywhere():
    import json
    import subprocess
    cmd = fake()
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", "--target",
                           "emulated", "--dut-cmd", cmd, "--controller", "mpsc", "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout)
    assert doc["target"] == "external-sil"
    assert [r["target"] for r in doc["runs"]] == ["external-sil"]
    assert doc["runs"][0]["dut_settings"]["controller"] == "mpsc"


def test_hil_run_shows_the_dut_stderr_when_it_refuses_the_run():
    import subprocess
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", "--target",
                           "emulated", "--dut-cmd", fake("--misreport kp"), "--controller",
                           "mpsc"], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert "reads back other settings" in proc.stderr and "kp = 450.0" in proc.stderr
    assert "--- DUT stderr" in proc.stderr and "fake_dut: misreporting kp" in proc.stderr


def test_pytest_skips_the_tests_a_dut_cannot_run_with_the_reason(pytester):
    """A v1 DUT (or a refused setting): the test that needs the run is skipped, naming the
    DUT and the setting; a test that does not need the DUT still runs."""
    pytester.makepyfile(textwrap.dedent("""
        import dataclasses
        from hil.plan.experiments import EXPERIMENTS

        E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.02)

        def test_needs_the_dut(hil_session):
            hil_session.run(E1, ("aave",))

        def test_without_the_dut():
            pass
    """))
    for flags, reason in (("--version 1", "*DUT FAKE 9.9 cannot set controller*protocol "
                                          "version 1*"),
                          ("--refuse kp", "*DUT SIMD 2.0 cannot set kp = 300.0 1/s: it "
                                          "answered NACK UNSUPPORTED*")):
        bench = pytester.path / "b.toml"
        bench.write_text(f'[target]\nkind = "emulated"\n[dut]\ncommand = "{fake(flags)}"\n')
        result = pytester.runpytest_subprocess("--target", "emulated", "--bench", str(bench),
                                               "-rs", "--runs-dir",
                                               str(pytester.path / "runs"))
        result.assert_outcomes(passed=1, skipped=1)
        result.stdout.fnmatch_lines(["*hil: target external-sil, link serial*", reason])
