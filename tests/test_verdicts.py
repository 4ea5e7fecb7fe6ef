"""Verdicts you can sign: known deviations, strict measurements, unused limits,
INCONCLUSIVE, the session log and the report's per-test table against pytest's own
summary line. Real pytest sessions in subprocesses (pytester), real runs on the model
and emulated targets.
"""

import re
import textwrap
from pathlib import Path

import pytest

from runrecord.session_log import read_session

from helpers import fake_dut

ROOT = Path(__file__).resolve().parent.parent
THRESHOLDS = ROOT / "testcases" / "thresholds.toml"
#: a limit a 0.05 s E1 meets (its ITAE is ≈ 1e-3 rad·s²)
WIDE_ITAE = '[E1.itae_pos.aave]\nmax = 10\nunit = "rad·s²"\nwhy = "a wide test limit"\n'

#: a module of every outcome pytest knows, on a 0.05 s E1 (model target)
MIXED = textwrap.dedent("""
    import dataclasses
    import pytest
    from hil.plan.experiments import EXPERIMENTS

    EXP = "E1"
    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    @pytest.fixture(scope="module")
    def runs(hil_session):
        return hil_session.run(E1, ("aave",))

    @pytest.fixture
    def broken_bench():
        raise RuntimeError("the bench cable is unplugged")

    def test_passes(runs, measure):
        r = runs.get(controller="aave")
        m = measure("mean_horizon", r.metrics["mean_horizon"], experiment=EXP,
                    controller="aave", run=r, unit="", info=True)
        assert m.outcome == "INFO"

    def test_fails(runs):
        assert runs.get(controller="aave").metrics["itae_pos"] > 1e9, "far too good"

    @pytest.mark.skip(reason="no torque sensor on this bench")
    def test_skipped(runs):
        pass

    @pytest.mark.known_deviation("Table 2: ITAE within ±10 % of 0.7771 over 1.5 s")
    def test_known_deviation(runs, measure, claim):
        r = runs.get(controller="aave")
        m = measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="aave",
                    run=r)
        claim(m.passed, m.describe())

    @pytest.mark.known_deviation("a claim this run meets")
    def test_deviation_gone(runs, claim):
        claim(runs.get(controller="aave").complete, "complete")

    @pytest.mark.known_deviation("a setup error is never an expected failure")
    def test_deviation_with_setup_error(broken_bench, claim):
        claim(False, "never reached")

    @pytest.mark.known_deviation("a plain assert is not the claim")
    def test_deviation_with_plain_assert(runs, claim):
        assert runs.get(controller="aave").trip == "tripped", "not the claim"

    def test_errors_in_setup(broken_bench):
        pass
""")


#: one judged measurement of a 0.05 s E1 (limits from the session's thresholds file)
ITAE_TEST = textwrap.dedent("""
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS
    EXP = "E1"
    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    def test_itae(hil_session, measure):
        r = hil_session.run(E1, ("aave",)).get(controller="aave")
        m = measure("itae_pos", r.metrics["itae_pos"], experiment=EXP,
                    controller="aave", run=r)
        assert m.passed, m.describe()
""")


def _summary_counts(stdout: str) -> dict[str, int]:
    """pytest's final summary line ("== 1 failed, 2 passed in 3.1s ==") as counts."""
    line = [ln for ln in stdout.splitlines() if re.search(r" in [\d.]+s", ln)][-1]
    out = {}
    for n, word in re.findall(r"(\d+) (\w+)", line.split(" in ")[0]):
        out[{"errors": "error", "warnings": "warnings", "warning": "warnings"}.get(
            word, word)] = int(n)
    out.pop("warnings", None)
    return out


def _run(pytester, tmp_path, *args, thresholds=THRESHOLDS):
    runs = tmp_path / "runs"
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-rA", "--runs-dir",
                                           str(runs), "--thresholds", str(thresholds), *args)
    return result, runs


def test_report_and_session_log_count_what_pytest_counts(pytester, tmp_path):
    pytester.makepyfile(test_mixed=MIXED)
    result, runs = _run(pytester, tmp_path, "--target", "model")
    pytest_counts = _summary_counts(result.stdout.str())
    assert pytest_counts == {"failed": 3, "passed": 1, "skipped": 1, "xfailed": 1,
                             "error": 2}, result.stdout.str()
    session = read_session(next(runs.rglob("session.mcap")))
    assert not session.truncated and session.counts() == pytest_counts
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    shown = re.search(r'class="pytest-summary">([^<]*)<', page).group(1)
    assert shown == ", ".join(f"{n} {w}" for w, n in (
        ("failed", 3), ("passed", 1), ("skipped", 1), ("xfailed", 1), ("errors", 2)))
    for cat, n in pytest_counts.items():
        assert f'data-category="{cat}">{n}<' in page
    assert "no torque sensor on this bench" in page           # the skip, with its reason
    assert 'id="known-deviations"' in page
    assert result.ret == pytest.ExitCode.TESTS_FAILED


def test_known_deviation_xfails_only_on_the_claim_with_this_runs_numbers(pytester, tmp_path):
    pytester.makepyfile(test_mixed=MIXED)
    result, runs = _run(pytester, tmp_path, "--target", "model")
    out = result.stdout.str()
    outcomes = {o["nodeid"].split("::")[1]: (o["category"], o["reason"])
                for o in read_session(next(runs.rglob("session.mcap"))).outcomes
                if o["when"] in ("call", "setup") and o["category"] != "passed"
                or o["nodeid"].endswith("test_passes")}
    category, reason = outcomes["test_known_deviation"]
    assert category == "xfailed"
    # the reason is the claim and this run's measured value, not text from the source
    value = re.search(r"itae_pos\[aave\] = ([\d.e-]+)", reason).group(1)
    assert "Table 2" in reason and float(value) < 0.1, reason
    assert outcomes["test_deviation_gone"][0] == "failed"
    assert "known deviation did not occur" in out
    assert outcomes["test_deviation_with_setup_error"] == (
        "error", "RuntimeError: the bench cable is unplugged")
    assert outcomes["test_deviation_with_plain_assert"][0] == "failed"


def test_a_measurement_without_its_thresholds_entry_names_key_and_file(pytester, tmp_path):
    pytester.makepyfile(test_missing=MIXED.replace(
        'unit="", info=True)', 'unit="")'))
    result, _ = _run(pytester, tmp_path, "--target", "model", "-k", "test_passes")
    result.assert_outcomes(failed=1, deselected=7)
    result.stdout.fnmatch_lines([f"*no limit for [[]E1.\"mean_horizon\".aave[]] in "
                                 f"{THRESHOLDS}*"])


def test_a_thresholds_entry_no_test_uses_fails_the_session(pytester, tmp_path):
    pytester.makepyfile(test_one=ITAE_TEST)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE + '[E1.itae_ps.nmpsc]\nmax = 1\nunit = "rad·s²"\nwhy = "typo"\n')
    result, runs = _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    result.assert_outcomes(passed=1)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    result.stdout.fnmatch_lines(["*thresholds entries no test used*",
                                 "*[[]E1.\"itae_ps\".nmpsc[]]*"])
    assert "itae_ps" in (runs / "latest" / "report.html").read_text()
    # picked by -k or by file, the selection is partial: nothing is claimed unused
    for pick in (("-k", "itae"), ("test_one.py",)):
        result, _ = _run(pytester, tmp_path, "--target", "model", *pick, thresholds=limits)
        assert result.ret == pytest.ExitCode.OK, pick


#: a DUT late by 0.5 ms in every second period: late whatever the host's speed (the
#: simulated DSP itself now holds 10 kHz on an idle host, so it cannot stand in for one)
REALTIME_BENCH = """
[target]
kind = "emulated"
[dut]
command = '''{command}'''
[timing]
mode = "realtime"
late_fraction_max = {limit}
"""


@pytest.mark.parametrize("limit, inconclusive", [(0.0, True), (1.0, False)])
@pytest.mark.timing
def test_a_realtime_run_late_beyond_the_bench_limit_is_inconclusive(pytester, tmp_path,
                                                                    limit, inconclusive):
    """A DUT late in every second 100 µs period: above [timing] late_fraction_max the
    test is INCONCLUSIVE in pytest's summary and the report, the session exits non-zero;
    with the limit at 100 % the same run is judged."""
    pytester.makepyfile(test_rt="""
        import dataclasses
        from hil.plan.experiments import EXPERIMENTS
        EXP = "E1"
        E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.2)

        def test_itae(hil_session, measure):
            r = hil_session.run(E1, ("aave",)).get(controller="aave")
            m = measure("itae_pos", r.metrics["itae_pos"], experiment=EXP,
                        controller="aave", run=r)
            assert m.passed or not m.passed      # judged either way: PASS or FAIL
    """)
    bench = tmp_path / "rt.toml"
    bench.write_text(REALTIME_BENCH.format(
        limit=limit, command=fake_dut("--late-every 2 --late-s 0.0005")))
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    result, runs = _run(pytester, tmp_path, "--bench", str(bench), thresholds=limits)
    counts = _summary_counts(result.stdout.str())
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    session = read_session(next(runs.rglob("session.mcap")))
    if inconclusive:
        assert counts == {"inconclusive": 1}, result.stdout.str()
        assert result.ret == pytest.ExitCode.TESTS_FAILED
        result.stdout.fnmatch_lines(["*INCONCLUSIVE *test_rt.py::test_itae - *"
                                     "periods late*late_fraction_max*"])
        assert session.counts() == {"inconclusive": 1}
        assert 'class="verdict inconclusive">Overall: INCONCLUSIVE' in page
    else:
        assert counts == {"passed": 1}, result.stdout.str()
        assert "Overall: INCONCLUSIVE" not in page


def test_every_session_keeps_its_report_and_latest_points_to_the_newest(pytester, tmp_path):
    pytester.makepyfile(test_one="""
        import dataclasses
        from hil.plan.experiments import EXPERIMENTS
        EXP = "E1"
        E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

        def test_run(hil_session):
            assert hil_session.run(E1, ("aave",)).get(controller="aave").complete
    """)
    _run(pytester, tmp_path, "--target", "model")
    _, runs = _run(pytester, tmp_path, "--target", "model", "--operator", "A. Tester",
                   "--station", "bench <3>")
    sessions = sorted(p for p in runs.iterdir() if p.is_dir() and not p.is_symlink())
    assert len(sessions) == 2 and all((s / "report.html").is_file() for s in sessions)
    signed = (sessions[-1] / "report.html").read_text(encoding="utf-8")
    assert "A. Tester" in signed and "bench &lt;3&gt;" in signed      # the sign-off block
    assert "A. Tester" not in (sessions[0] / "report.html").read_text(encoding="utf-8")
    assert (runs / "latest").resolve() == sessions[-1].resolve()
    assert f"{sessions[-1].name}/report.html" in (runs / "report.html").read_text()


def test_hil_report_defaults_to_latest_merges_only_when_asked_and_exits_on_verdict(
        pytester, tmp_path):
    import subprocess
    import sys
    pytester.makepyfile(test_mixed=MIXED)
    _, runs = _run(pytester, tmp_path, "--target", "model")
    _, runs = _run(pytester, tmp_path, "--target", "model", "-k", "test_passes")

    def hil(*args):
        return subprocess.run([sys.executable, "-m", "hil.cli", *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)
    latest = hil("report")                   # the latest session: one passed test, no limit
    assert latest.returncode == 1 and "NO VERDICT" in latest.stdout, latest
    mixed = hil("report", "runs")
    assert mixed.returncode == 2 and "2 session folders" in mixed.stderr and \
        "--merge" in mixed.stderr
    merged = hil("report", "runs", "--merge", "-o", "merged.html")
    assert merged.returncode == 1 and "FAIL" in merged.stdout
    assert (tmp_path / "merged.html").is_file()


def test_hil_judge_rejudges_from_the_logs_and_says_so(pytester, tmp_path):
    import hashlib
    import subprocess
    import sys
    pytester.makepyfile(test_one=ITAE_TEST)
    old = tmp_path / "old.toml"
    old.write_text(WIDE_ITAE)
    _run(pytester, tmp_path, "--target", "model", thresholds=old)
    new = tmp_path / "new.toml"
    new.write_text(WIDE_ITAE.replace("max = 10", "max = 1e-9"))

    def judge(limits):
        return subprocess.run([sys.executable, "-m", "hil.cli", "judge", "--thresholds",
                               str(limits)], cwd=tmp_path, capture_output=True, text=True,
                              timeout=300)
    same = judge(old)
    assert same.returncode == 0 and same.stdout.strip().endswith("PASS"), same
    tighter = judge(new)
    assert tighter.returncode == 1 and tighter.stdout.strip().endswith("FAIL"), tighter
    digest = hashlib.sha256(new.read_bytes()).hexdigest()
    page = (tmp_path / "runs" / "latest" / f"rejudged-{digest[:12]}.html").read_text()
    assert "RE-JUDGEMENT" in page and digest in page
    assert hashlib.sha256(old.read_bytes()).hexdigest() in page
    dropped = tmp_path / "dropped.toml"
    dropped.write_text('[E1.itae_pos.nmpsc]\nmax = 1\nunit = "rad·s²"\nwhy = "other"\n')
    lost = judge(dropped)
    assert lost.returncode == 1 and "now INFO" in lost.stderr
    broken = tmp_path / "broken.toml"
    broken.write_text("[E1\n")
    assert judge(broken).returncode == 2


def test_a_thresholds_entry_of_an_unknown_experiment_is_a_usage_error(pytester, tmp_path):
    pytester.makepyfile(test_one=ITAE_TEST)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE + '[x1.overshoot.nmpsc]\nmax = 1\nunit = "%"\nwhy = "typo"\n')
    result, _ = _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*experiment(s) x1 unknown; the experiments are E1*"])


def test_a_misspelt_controller_or_metric_in_the_thresholds_is_never_silent(tmp_path):
    """A limit under a controller that does not exist would be judged by nothing, one in
    another unit than its metric's against the wrong numbers: a usage error naming the
    file and the entry, before anything runs. A metric no run has
    (a test case's own measurement, or a typo) is listed by ``hil run`` as not judged."""
    import subprocess
    import sys
    bad_controller = tmp_path / "controller.toml"
    bad_controller.write_text(WIDE_ITAE.replace(".aave]", ".aaev]"))
    bad_metric = tmp_path / "metric.toml"
    bad_metric.write_text(WIDE_ITAE + WIDE_ITAE.replace("itae_pos", "itae_poss"))

    def hil_run(limits):
        return subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", "--target",
                               "model", "--controller", "aave", "--runs-dir",
                               str(tmp_path / "runs"), "--thresholds", str(limits)],
                              cwd=tmp_path, capture_output=True, text=True, timeout=300)
    refused = hil_run(bad_controller)
    assert refused.returncode == 2 and not (tmp_path / "runs").exists(), refused
    assert f'{bad_controller}: [E1."itae_pos".aaev] name(s) no controller' in refused.stderr
    bad_unit = tmp_path / "unit.toml"
    bad_unit.write_text(WIDE_ITAE.replace('unit = "rad·s²"', 'unit = "mrad·s²"'))
    refused = hil_run(bad_unit)
    assert refused.returncode == 2 and not (tmp_path / "runs").exists(), refused
    assert f"[E1.\"itae_pos\".aave] in {bad_unit} has unit = 'mrad·s²', but the " \
           "measurement is in 'rad·s²'" in refused.stderr
    listed = hil_run(bad_metric)
    assert listed.returncode == 0, listed.stderr[-2000:]
    assert 'not judged here' in listed.stdout and \
        '[E1."itae_poss".aave]: no metric of the run has that name' in listed.stdout


#: tests that must not pass for what they did not measure
HONEST = textwrap.dedent("""
    import dataclasses
    import pytest
    from hil.plan.experiments import EXPERIMENTS
    EXP = "E1"
    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    @pytest.fixture
    def broken():
        raise RuntimeError("no limit, no bench")

    @pytest.mark.xfail(reason="flaky bench")
    def test_plain_xfail_hides_nothing(hil_session, broken):
        pass

    @pytest.mark.known_deviation("a claim with no measurement behind it")
    def test_claim_without_a_run(hil_session, claim):
        claim(False, "nothing measured")

    def test_first_file_measures(hil_session, measure):
        r = hil_session.run(E1, ("aave",)).get(controller="aave")
        assert measure("itae_pos", r.metrics["itae_pos"], experiment=EXP,
                       controller="aave", run=r).passed
""")
LATER = textwrap.dedent("""
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS
    EXP = "E1"
    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    def test_later_file_measures_a_cached_run(hil_session, measure):
        r = hil_session.run(E1, ("aave",)).get(controller="aave")
        measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="aave", run=r)
""")


READS_ONLY = textwrap.dedent("""
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS
    E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)

    def test_reads_a_bound(hil_session):
        assert hil_session.run(E1, ("aave",)).get(controller="aave").complete
""")


def test_a_run_read_by_one_file_can_be_measured_by_a_later_one(pytester, tmp_path):
    """E5 runs E1 for its bound before test_e1 measures E1, wherever the files' order puts
    them (xdist, or the user's): the first file only read the run, so its log stays open
    for the later file's measurement, which is in the log and the report."""
    pytester.makepyfile(test_a=READS_ONLY, test_b=LATER)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    result, runs = _run(pytester, tmp_path, "--target", "model", "test_a.py", "test_b.py",
                        thresholds=limits)
    assert _summary_counts(result.stdout.str()) == {"passed": 2}, result.stdout.str()
    session = (runs / "latest").resolve()
    logs = [p for p in session.glob("*.mcap") if p.name != "session.mcap"]
    assert len(logs) == 1
    from runrecord import read_run
    log = read_run(logs[0])
    assert [m["name"] for m in log.measurements] == ["itae_pos"] and log.complete
    page = (session / "report.html").read_text(encoding="utf-8")
    assert "Overall: PASS" in page


def test_no_pass_for_what_was_not_measured(pytester, tmp_path):
    """A plain xfail on a bench test is a failure (it cannot tell a deviation from a
    setup error); a claim not met without a run behind it is a failure, not a known
    deviation; a measurement of a run whose log is already finished is an error, never
    silently dropped."""
    pytester.makepyfile(test_a=HONEST, test_b=LATER)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    result, runs = _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    counts = _summary_counts(result.stdout.str())
    assert counts == {"failed": 2, "passed": 1, "error": 1} or \
        counts == {"failed": 3, "passed": 1}, result.stdout.str()
    out = result.stdout.str()
    assert "may not be a plain xfail" in out or "no limit, no bench" in out
    assert "measured no complete run, so it is no known deviation" in out
    assert "could not be kept; measure a run in the tests of one file" in out
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    assert "Overall: FAIL" in page and "Overall: PASS" not in page


def test_an_interrupted_session_gets_no_pass(pytester, tmp_path):
    pytester.makepyfile(test_one=ITAE_TEST, test_two="""
        import pytest
        def test_stop(hil_session):
            pytest.exit("the bench lost power", returncode=4)
    """)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    result, runs = _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    assert result.ret == 4
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    # an interrupted bench is not a failing DUT: no verdict at all (issue 22 item 4)
    assert "Overall: INCOMPLETE" in page and "Overall: PASS" not in page
    assert "exit status 4" in page


def test_rejudging_cannot_pass_a_failed_test(pytester, tmp_path):
    import subprocess
    import sys
    pytester.makepyfile(test_one=ITAE_TEST, test_two="""
        def test_plain_failure(hil_session):
            assert False, "the DUT faulted"
    """)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    judged = subprocess.run([sys.executable, "-m", "hil.cli", "judge", "--thresholds",
                             str(limits)], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    assert judged.returncode == 1 and judged.stdout.strip().endswith("FAIL"), judged


def test_a_failing_framework_self_test_never_decides_the_acceptance_verdict(pytester, tmp_path):
    """`pytest` runs tests/ and testcases/ in one session: a framework self-test (no
    bench, no experiment) that fails makes pytest exit non-zero, but the acceptance
    report counts only the acceptance tests: PASS, with the self-tests said apart."""
    pytester.makepyfile(test_itae=ITAE_TEST, test_framework="""
        def test_a_parser_detail():
            assert 1 + 1 == 3, "a framework bug"

        def test_another_detail():
            pass
    """)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    result, runs = _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    result.assert_outcomes(passed=2, failed=1)
    assert result.ret == pytest.ExitCode.TESTS_FAILED
    session = read_session(next(runs.rglob("session.mcap")))
    assert [(o["nodeid"].rsplit("/", 1)[-1], o["category"]) for o in session.outcomes] == [
        ("test_itae.py::test_itae", "passed")]
    assert session.summary["framework"] == {"failed": 1, "passed": 1}
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    assert "Overall: PASS" in page
    assert "test_a_parser_detail" not in page
    assert "not part of this page's verdict" in page and "1 failed, 1 passed" in page
    result.stdout.fnmatch_lines(["*HTML report:*(verdict PASS;*"])


def test_a_run_log_lost_or_cut_after_the_session_gets_no_pass(pytester, tmp_path, capsys):
    """What the record lacks cannot pass. A passed session's run log deleted, cut to its
    first bytes or overwritten: ``hil report`` and ``hil judge`` say INCOMPLETE (exit 3)
    and name the measurement the session log says its test took, for a pytest session
    and for a ``hil run`` alike; the whole record still passes."""
    import shutil
    import subprocess
    import sys
    from hil.cli import main as hil
    pytester.makepyfile(test_one=ITAE_TEST)
    limits = tmp_path / "limits.toml"
    limits.write_text(WIDE_ITAE)
    _, runs = _run(pytester, tmp_path, "--target", "model", thresholds=limits)
    by_pytest = (runs / "latest").resolve()
    by_hil_run = tmp_path / "hil-run"
    ran = subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", "--target", "model",
                          "--controller", "aave", "--runs-dir", str(by_hil_run),
                          "--thresholds", str(limits)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert ran.returncode == 0, ran.stderr[-2000:]
    by_hil_run = (by_hil_run / "latest").resolve()
    for name, session, damages in (("pytest", by_pytest, ("deleted", "cut", "garbage")),
                                   ("hil-run", by_hil_run, ("deleted",))):
        capsys.readouterr()
        assert hil(["report", str(session), "-o", str(tmp_path / f"{name}.html")]) == 0
        assert "PASS" in capsys.readouterr().out
        run_log = next(p for p in session.glob("*.mcap") if p.name != "session.mcap")
        for damage in damages:
            copy = tmp_path / f"{name}-{damage}"
            shutil.copytree(session, copy)
            lost = copy / run_log.name
            if damage == "deleted":
                lost.unlink()
            elif damage == "cut":
                lost.write_bytes(run_log.read_bytes()[:100])
            else:
                lost.write_bytes(b"not a log" * 100)
            page = tmp_path / f"{name}-{damage}.html"
            assert hil(["report", str(copy), "-o", str(page)]) == 3, (name, damage)
            assert "INCOMPLETE" in capsys.readouterr().out
            text = page.read_text(encoding="utf-8")
            assert "Overall: INCOMPLETE" in text and "Overall: PASS" not in text
            if damage == "deleted":
                assert "[E1.itae_pos.aave] of" in text, (name, damage)
                assert hil(["judge", str(copy), "--thresholds", str(limits)]) == 3
                assert "PASS" not in capsys.readouterr().out
