"""The conformance kit (issue 24): ``hil conformance`` against the reference DUTs on every
link, against porting bugs (each caught by its clause, and only that one), a first-v2
DUT without COMMIT, its CLI (text, JSON, HTML, exit statuses) and its pytest module."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import fake_dut
from hil.conformance.clauses import PASS, SKIPPED
from hil.conformance.kit import check_conformance
from hil.targets import sil_build as sil
from hil.targets.factory import TargetRequest, open_target

HIL = str(Path(sys.executable).with_name("hil"))
REPO = Path(__file__).resolve().parent.parent


def conformance(tolerance=None, **request):
    target = open_target(TargetRequest(timing="lockstep", **request))
    if tolerance is None:
        tolerance = 0.02 if request.get("sil_numeric") == "fixed" else 0.0
    try:
        return check_conformance(target, quick=True, itae_tolerance=tolerance)
    finally:
        target.close()


def failed(result) -> set:
    return {(o.clause.key, o.subject) for o in result.failed}


@pytest.mark.parametrize("link", ["socket", "can"])      # serial: the CLI test below
def test_the_simulated_dsp_conforms_on_every_link(link):
    r = conformance(kind="emulated", link=link)
    assert r.passed, [o.line for o in r.failed]
    assert r.dut == "SIMD 2.0" and r.build == "py-ref"
    n = r.counts()
    assert n[PASS] >= 68 and n[SKIPPED] == 1                 # the idle time-out (--quick)
    bad_crc = next(o for o in r.outcomes if o.clause.key == "frames.bad_crc")
    assert bad_crc.verdict == (PASS if link != "can" else "NOT APPLICABLE")


@pytest.mark.parametrize("numeric, link", [("float", "socket"), ("float", "serial"),
                                           ("fixed", "socket")])   # CAN: the base_id test
def test_the_c_firmware_conforms(numeric, link):
    try:
        sil.build(numeric)
    except sil.SilUnavailable as exc:
        pytest.skip(str(exc))
    r = conformance(kind="sil", link=link, sil_numeric=numeric)
    assert r.passed, [o.line for o in r.failed]
    assert r.build == {"float": "c99-f64", "fixed": "c99-q24"}[numeric]


@pytest.mark.parametrize("flaw, caught", [
    ("--no-crc-check", {("frames.bad_crc", "")}),
    ("--no-resend-cache", {("periods.resend", "")}),
    ("--float32 kp", {("params.readback", "kp")}),
    ("--window-late", {("estimators.run", "window")}),
], ids=["wrong-crc", "no-cached-answer", "readback-differs", "estimator-late"])
def test_each_porting_bug_is_caught_by_its_clause_only(flaw, caught):
    r = conformance(kind="emulated", dut_cmd=fake_dut(*flaw.split()))
    assert not r.passed
    assert failed(r) == caught, [o.line for o in r.failed]


def test_a_controller_left_out_is_not_claimed_and_one_claimed_but_refused_fails():
    right = conformance(kind="emulated", dut_cmd=fake_dut("--build-without", "mpsc"))
    assert right.passed, [o.line for o in right.failed]
    mpsc = next(o for o in right.outcomes if o.subject == "mpsc")
    assert mpsc.verdict == "NOT CLAIMED" and "controller_mask" in mpsc.detail
    wrong = conformance(kind="emulated", dut_cmd=fake_dut("--without-controller", "mpsc"))
    assert failed(wrong) == {("controllers.run", "mpsc")}
    assert "NACK UNSUPPORTED although IDENT_CAPS controller_mask claims it" in \
        wrong.failed[0].detail


def test_a_stated_tolerance_passes_a_run_whose_digest_differs_and_says_so():
    """A fixed-point build's runs may differ from the model's: with --itae-tolerance the
    run passes when itae_pos is within it, and the line says the digest differed."""
    r = conformance(tolerance=0.06, kind="emulated", dut_cmd=fake_dut("--window-late"))
    assert r.passed, [o.line for o in r.failed]
    window = next(o for o in r.outcomes if o.subject == "window")
    assert "digest differs" in window.detail and "≤ the stated tolerance 0.06" in window.detail


def test_a_wrong_nack_reason_fails_only_the_refusal_clause():
    r = conformance(kind="emulated", dut_cmd=fake_dut("--wrong-nack"))
    assert {key for key, _ in failed(r)} == {"params.refused"}
    kp = next(o for o in r.failed if o.subject == "kp")
    assert "kp = -1.0: NACK BAD_VALUE (expected NACK OUT_OF_RANGE)" in kp.detail


def test_a_first_v2_dut_without_commit_conforms():
    """IDENT_CAPS features 0 (today's v2 before COMMIT): each write applied at once; the
    bench orders the lambdas so that (1, 0) → (0, 1) needs no NACK."""
    r = conformance(kind="emulated", dut_cmd=fake_dut("--first-v2"))
    assert r.passed, [o.line for o in r.failed]
    rule = next(o for o in r.outcomes if o.clause.key == "config.lambda_rule")
    assert "first v2" in rule.detail and "NACK BAD_VALUE" in rule.detail


def test_the_idle_timeout_clause(tmp_path):
    cmd = shlex.join([sys.executable, "-m", "dsp_sim.process", "--link", "{link}",
                      "--idle-timeout", "1"])
    target = open_target(TargetRequest(kind="emulated", timing="lockstep", dut_cmd=cmd))
    try:
        r = check_conformance(target, idle_timeout_s=1.0)
    finally:
        target.close()
    idle = next(o for o in r.outcomes if o.clause.key == "session.idle_timeout")
    assert idle.verdict == PASS and "status 4" in idle.detail, idle.line
    assert r.passed


def _hil(*args, tmp_path):
    return subprocess.run([HIL, "conformance", "--runs-dir", str(tmp_path), *args],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(REPO / "tests")})


def test_cli_json_html_and_exit_statuses(tmp_path):
    ok = _hil("--quick", "--json", "--link", "serial", tmp_path=tmp_path)
    assert ok.returncode == 0, ok.stderr
    doc = json.loads(ok.stdout)
    assert doc["passed"] and doc["dut"] == "SIMD 2.0" and doc["link"] == "serial"
    assert doc["bench"].startswith("pmsm-hil ") and "code " in doc["bench"]
    assert {o["verdict"] for o in doc["outcomes"]} == {PASS, SKIPPED}
    assert "PASS           params.readback[kp]" in ok.stderr      # the lines, on stderr
    page = Path(ok.stderr.split("conformance report: ")[1].split()[0])
    html = page.read_text()
    assert "CONFORMS" in html and "SIMD 2.0" in html and "py-ref" in html
    assert json.loads((page.parent / "conformance.json").read_text()) == doc

    bad = _hil("--quick", "--dut-cmd", fake_dut("--no-resend-cache"), tmp_path=tmp_path)
    assert bad.returncode == 1, bad.stderr
    assert "FAIL           periods.resend" in bad.stdout and "DOES NOT CONFORM" in bad.stdout

    usage = _hil("--itae-tolerance", "2", tmp_path=tmp_path)
    assert usage.returncode == 2 and "--itae-tolerance 2: must be 0 … < 1" in usage.stderr
    model = _hil("--target", "model", tmp_path=tmp_path)
    assert model.returncode == 2 and "invalid choice: 'model'" in model.stderr

    gone = _hil("--quick", "--dut-cmd", f"{shlex.quote(sys.executable)} -c 'raise SystemExit(7)'",
                tmp_path=tmp_path)
    assert gone.returncode == 3 and "exited with code 7" in gone.stderr, gone.stderr


def test_the_pytest_module_checks_the_sessions_dut(tmp_path):
    """testcases/test_protocol_conformance.py with --dut-cmd: a porting bug fails its test, the
    other clauses pass, the idle clause is skipped with its reason."""
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        str(REPO / "testcases" / "test_protocol_conformance.py"),
                        "--runs-dir", str(tmp_path), "--dut-cmd", fake_dut("--float32 kp")],
                       capture_output=True, text=True, timeout=300, cwd=REPO,
                       env={**os.environ, "PYTHONPATH": str(REPO / "tests")})
    assert r.returncode == 1, r.stdout[-2000:]
    assert "FAILED testcases/test_protocol_conformance.py::test_clause[params.readback[kp]]" in r.stdout
    assert "1 failed, 82 passed, 1 skipped" in r.stdout, r.stdout[-1500:]
    assert "--quick: waits up to 30 s" in r.stdout


def test_the_link_spec_sentence_is_the_same_everywhere():
    """README, docs/protocol.md section 3, hil run / hil conformance / pytest --help."""
    from drivers.registry import DUT_LINK_SPECS
    flat = " ".join(DUT_LINK_SPECS.split())
    for doc in ("README.md", "docs/protocol.md"):
        assert flat in " ".join((REPO / doc).read_text().split()), doc
    for argv in ([HIL, "run", "--help"], [HIL, "conformance", "--help"],
                 [sys.executable, "-m", "pytest", "--help", "-p", "no:cacheprovider"]):
        out = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=REPO).stdout
        assert flat in " ".join(out.split()), argv


def test_a_dut_started_on_can_learns_a_base_id_other_than_the_default(tmp_path):
    """[link] base_id = 0x300: the DUT program's spec ends in ,base_id=0x300 and every
    frame of the session carries 0x300 + id (the simulated DSP and the C host build)."""
    p = tmp_path / "bench.toml"
    p.write_text('[target]\nkind = "emulated"\n[link]\ntype = "can"\nbase_id = 0x300\n')
    target = open_target(TargetRequest(bench=str(p), timing="lockstep"))
    try:
        dut = target.dut_session(1e-4, 1)
        assert dut._child.dut_spec.endswith(",base_id=0x300")
        assert dut.link.base_id == 0x300 and dut.firmware == "SIMD 2.0"
    finally:
        target.close()
    try:
        binary = sil.build("float")
    except sil.SilUnavailable as exc:
        pytest.skip(str(exc))
    p.write_text('[target]\nkind = "sil"\n[link]\ntype = "can"\nbase_id = 0x300\n'
                 f'[dut]\ncommand = "{binary} --link {{link}}"\n')
    r = conformance(bench=str(p))
    assert r.passed and r.dut == "CFW0 2.0", [o.line for o in r.failed]


def test_a_dut_that_earlier_runs_configured_is_not_checked_for_power_on():
    """The session's DUT after a run: its settings are the run's, not the power-on ones;
    the clause says so instead of failing (testcases/ starts a DUT of its own instead)."""
    target = open_target(TargetRequest(kind="emulated", timing="lockstep"))
    try:
        from hil.plan.experiments import EXPERIMENTS
        from hil.plan.run_plan import plan_run
        from hil.conformance.run_checks import SHORT_E7
        assert target.run(plan_run(SHORT_E7, SHORT_E7.cases[0], SHORT_E7.points()[0],
                                   "nmpsc")).complete
        r = check_conformance(target, quick=True)
    finally:
        target.close()
    power_on = next(o for o in r.outcomes if o.clause.key == "params.power_on")
    assert power_on.verdict == "NOT APPLICABLE" and "earlier runs" in power_on.detail
    assert r.passed, [o.line for o in r.failed]
    assert EXPERIMENTS["E7"].duration_s > SHORT_E7.duration_s
