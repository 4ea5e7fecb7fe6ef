"""The pytest plugin, tested with pytester: options, skips, measurements, logs, report.

Runs in subprocesses: an in-process pytester run unloads the modules it imported, and
numba cannot be imported twice into one process ("duplicate registration").
"""

import json
import textwrap
import xml.etree.ElementTree as ET

import pytest

from runrecord import read_run

SHORT_TEST = textwrap.dedent("""
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS

    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    def test_short_e1(hil_session, measure):
        runs = hil_session.run(E1, ("aave",))
        r = runs.get(controller="aave")
        m = measure("itae_pos", r.metrics["itae_pos"], experiment="E1", controller="aave",
                    run=r)
        assert m.limit is not None and m.paper == 0.7771
        # 0.05 s of E1 has a tiny ITAE: below the paper band, so this measurement FAILS
        assert m.outcome == "FAIL"
        again = hil_session.run(E1, ("aave",))
        assert again is runs                      # cached across tests
""")


def test_hil_without_bench_is_a_usage_error(pytester):
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--hil")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--hil needs --bench FILE*"])


def test_link_with_model_target_is_a_usage_error(pytester):
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--target", "model", "--link", "can")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--link/--timing/--dut-cmd apply to the targets with a DUT*"])


def test_hil_only_tests_skip_with_one_line_reason(pytester):
    pytester.makepyfile("""
        import pytest
        @pytest.mark.hil_only
        def test_board(): pass
    """)
    result = pytester.runpytest_subprocess("-rs")
    result.assert_outcomes(skipped=1)
    result.stdout.fnmatch_lines(["*needs the real board: run with --hil --bench BENCH.toml*"])


def test_measurements_reach_mcap_junit_and_report(pytester, tmp_path):
    pytester.makepyfile(SHORT_TEST)
    runs = tmp_path / "runs"
    junit = tmp_path / "junit.xml"
    report = tmp_path / "report.html"
    result = pytester.runpytest_subprocess("--target", "model", "--runs-dir", str(runs),
                                "--report", str(report), f"--junitxml={junit}",
                                "-o", f"hil_thresholds={_thresholds()}")
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines(["*[[]hil[]] E1 Sine tracking*", f"*HTML report: {report}*"])
    logs = run_logs(runs)
    assert len(logs) == 1
    rec = read_run(logs[0])
    assert rec.complete and rec.meta["experiment"] == "E1"
    assert rec.meta["target"] == "model" and rec.meta["test"]
    assert [m["name"] for m in rec.measurements] == ["itae_pos"]
    assert rec.measurements[0]["outcome"] == "FAIL"
    props = {p.get("name"): p.get("value") for p in ET.parse(junit).iter("property")}
    assert json.loads(props["E1.itae_pos.aave"])["limit_text"] == "0.6994 … 0.8548 rad·s²"
    assert report.exists() and "itae_pos" in report.read_text()


def test_hil_with_absent_board_is_one_error_for_the_session(pytester, tmp_path):
    bench = tmp_path / "board.toml"
    bench.write_text('[target]\nkind = "hil"\n[link]\ntype = "serial"\n'
                     'url = "/dev/ttyUSB_absent"\n[dut]\nstartup_timeout_s = 1\n')
    second = SHORT_TEST.replace("def test_short_e1", "def test_again")
    pytester.makepyfile(test_one=SHORT_TEST, test_two=second)
    result = pytester.runpytest_subprocess("--hil", "--bench", str(bench), "--runs-dir",
                                           str(tmp_path / "runs"))
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    out = result.stdout.str()
    assert out.count("cannot open serial port '/dev/ttyUSB_absent'") == 1, out
    assert "no test can run on target hil" in out and "Traceback" not in out


def run_logs(runs):
    """The run logs under ``runs`` (not the session logs of pytest's outcomes)."""
    return sorted(p for p in runs.rglob("*.mcap") if p.name != "session.mcap")


def _thresholds():
    from pathlib import Path
    return str(Path(__file__).resolve().parent.parent / "testcases" / "thresholds.toml")


INFEASIBLE_BENCH = textwrap.dedent("""
    [target]
    kind = "hil"
    [link]
    type = "can"
    interface = "virtual"
    channel = "nobody"
    bitrate = 1000000
    [timing]
    mode = "realtime"
    fs_hz = 10000
""")


@pytest.mark.timing
def test_an_infeasible_real_time_bench_is_refused_once_before_any_test(pytester):
    """The link budget is checked by the one target factory: pytest refuses as the CLI does."""
    pytester.makefile(".toml", board=INFEASIBLE_BENCH)
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--hil", "--bench", "board.toml")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    err = result.stderr.str()
    assert err.count("board.toml") == 1 and "CAN" in err and "Traceback" not in err


def test_the_cli_refuses_the_same_bench_with_the_same_words(tmp_path, capsys):
    from hil.cli import EXIT_USAGE, main
    bench = tmp_path / "board.toml"
    bench.write_text(INFEASIBLE_BENCH)
    assert main(["run", "E1", "--bench", str(bench)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert str(bench) in err and "CAN" in err


@pytest.mark.parametrize("args, words", [
    (["--thresholds", "nope.toml"], "--thresholds nope.toml: no such file"),
    (["-o", "hil_thresholds=also-nope.toml"], "ini hil_thresholds also-nope.toml: no such file"),
])
def test_a_thresholds_file_that_does_not_exist_is_one_usage_error(pytester, args, words):
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--target", "model", *args)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    err = result.stderr.str()
    assert words in err and err.count("no such file") == 1 and "Traceback" not in err


def test_a_bad_thresholds_file_is_one_usage_error_naming_the_file(pytester):
    pytester.makefile(".toml", bad='[E1.itae_pos.aave]\nmax = "0.8"\nunit = "x"\nwhy = "y"\n')
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--target", "model", "--thresholds", "bad.toml")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*bad.toml*max = '0.8' must be a number*"])


def test_a_runs_dir_below_a_file_is_one_usage_error(pytester, tmp_path):
    (tmp_path / "a-file").write_text("")
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--target", "model", "--runs-dir",
                                           str(tmp_path / "a-file" / "runs"))
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--runs-dir*a-file is not a folder*"])


def test_asserting_on_a_measurement_without_a_limit_is_an_error_not_a_pass(pytester, tmp_path):
    source = SHORT_TEST.replace(
        "    assert m.limit is not None", "    info = measure('itae_speed', 1.0, "
        "experiment='E1', controller='aave', run=r, info=True)\n    assert info.outcome == 'INFO'\n"
        "    info.passed\n    assert m.limit is not None")
    assert source != SHORT_TEST
    pytester.makepyfile(source)
    result = pytester.runpytest_subprocess("--target", "model", "--runs-dir",
                                           str(tmp_path / "runs"),
                                           "--thresholds", _thresholds())
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*UnjudgedMeasurement: E1 itae_speed[[]aave[]] has no limit*"])


def test_measuring_without_a_thresholds_file_says_how_to_give_one(pytester, tmp_path):
    pytester.makepyfile(SHORT_TEST)
    result = pytester.runpytest_subprocess("--target", "model", "--runs-dir",
                                           str(tmp_path / "runs"))
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*no thresholds file*give --thresholds FILE*"])


KILLED_SESSION_A = textwrap.dedent("""
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS

    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    def test_a(hil_session, measure):
        r = hil_session.run(E1, ("aave",)).get(controller="aave")
        measure("itae_pos", r.metrics["itae_pos"], experiment="E1", controller="aave", run=r)
""")
KILLED_SESSION_B = textwrap.dedent("""
    import dataclasses, pathlib, time
    from hil.plan.experiments import EXPERIMENTS

    E2 = dataclasses.replace(EXPERIMENTS["E2"], duration_s=0.05)

    def test_b(hil_session):
        hil_session.run(E2, ("aave",))
        pathlib.Path("in-test-b").write_text("")
        time.sleep(120)               # the session is killed here
""")


def test_a_session_killed_with_sigkill_keeps_every_finished_file_complete(pytester, tmp_path):
    """test_a.py's run is finished (measurement, result, summary) once test_a.py is done:
    a SIGKILL during test_b.py loses at most test_b.py's own runs."""
    import os
    import signal
    import subprocess
    import sys
    import time
    pytester.makepyfile(test_a=KILLED_SESSION_A, test_b=KILLED_SESSION_B)
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                             "--target", "model", "--runs-dir", str(runs), "--thresholds",
                             _thresholds()], cwd=pytester.path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (pytester.path / "in-test-b").exists():
            assert proc.poll() is None and time.monotonic() < deadline, "test_b never started"
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    by_experiment = {read_run(p).meta["experiment"]: read_run(p) for p in run_logs(runs)}
    done = by_experiment["E1"]
    assert done.complete and not done.truncated
    assert [m["name"] for m in done.measurements] == ["itae_pos"]
    # test_b's run had ended (its result written, its chunk on disk) before the kill: it
    # is whole, only the file's summary is missing
    cut = by_experiment["E2"]
    assert cut.truncated and cut.cut_after_result and cut.complete
    from runrecord.session_log import read_session
    session = read_session(next(runs.rglob("session.mcap")))
    assert session.truncated                      # killed: no summary record
    assert [(o["nodeid"], o["category"]) for o in session.outcomes] == [
        ("test_a.py::test_a", "passed")]          # decided before the kill: kept
