"""The page a manager signs says only what is so: bad limits files and unusable folders are
one usage error before anything runs, and a re-judgement refuses a limit that matches no
experiment, as pytest does."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from hil.cli import main as hil_main

ROOT = Path(__file__).resolve().parent.parent
THRESHOLDS = ROOT / "testcases" / "thresholds.toml"


def _pytest(*args, cwd=ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def e1_session(tmp_path_factory):
    """A finished `hil run E1 --controller aave` session (model target)."""
    runs = tmp_path_factory.mktemp("judged") / "runs"
    assert hil_main(["run", "E1", "--controller", "aave", "--runs-dir", str(runs)]) == 0
    return (runs / "latest").resolve()


def test_hil_judge_refuses_a_limit_of_an_experiment_the_bench_does_not_know(e1_session,
                                                                          tmp_path):
    """Item 1: a thresholds copy with a typo'd id ([E42.itae_pos.aave]) is one usage
    error (exit 2), not a PASS with a note."""
    typo = tmp_path / "typo.toml"
    typo.write_text(THRESHOLDS.read_text() + '\n[E42.itae_pos.aave]\nmax = 0.5\n'
                    'unit = "rad·s²"\nwhy = "tighter"\n')
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "judge", str(e1_session),
                           "--thresholds", str(typo)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "experiment(s) E42 unknown" in proc.stderr and "E1, E2" in proc.stderr
    assert not list(e1_session.glob("rejudged-*.html"))       # no page written
    ok = subprocess.run([sys.executable, "-m", "hil.cli", "judge", str(e1_session),
                         "--thresholds", str(THRESHOLDS)], capture_output=True, text=True,
                        timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr


def test_an_empty_thresholds_file_is_one_usage_error(e1_session, tmp_path):
    """Item 8: `pytest --thresholds empty.toml` exits 4 before any test runs;
    `hil judge … --thresholds empty.toml` exits 2 without a page."""
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing yet\n")
    proc = _pytest("testcases", "--thresholds", str(empty), "--runs-dir",
                   str(tmp_path / "runs"))
    assert proc.returncode == pytest.ExitCode.USAGE_ERROR, proc.stdout[-2000:]
    assert f"{empty}: no thresholds entries" in proc.stderr
    assert not (tmp_path / "runs").exists()
    before = sorted(e1_session.iterdir())
    judge = subprocess.run([sys.executable, "-m", "hil.cli", "judge", str(e1_session),
                            "--thresholds", str(empty)], capture_output=True, text=True,
                           timeout=300)
    assert judge.returncode == 2 and "no thresholds entries" in judge.stderr
    assert sorted(e1_session.iterdir()) == before                  # no page written


@pytest.mark.parametrize("runs_dir", ["/proc/nope", "/proc/self/nope/deeper"])
def test_a_runs_dir_nobody_can_write_is_one_usage_error_even_for_root(runs_dir):
    """Item 9: `pytest testcases --runs-dir /proc/nope`: os.access says yes to root, so the
    check tries a folder and a file; one line, exit 4, before E1 starts."""
    proc = _pytest("testcases", "--runs-dir", runs_dir)
    assert proc.returncode == pytest.ExitCode.USAGE_ERROR, proc.stdout[-2000:]
    assert f"--runs-dir {runs_dir}: cannot write the run logs there" in proc.stderr
    assert "INTERNALERROR" not in proc.stdout + proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_writable_runs_dir_is_left_as_it_was(tmp_path):
    """The check makes and removes what it tries: a missing folder stays missing."""
    from hil.session.settings import check_runs_dir
    target = tmp_path / "a" / "b" / "runs"
    check_runs_dir(target, "--runs-dir")
    assert not (tmp_path / "a").exists()
    (tmp_path / "ro").mkdir()
    check_runs_dir(tmp_path / "ro", "--runs-dir")
    assert list((tmp_path / "ro").iterdir()) == []


def _signoff(page: str) -> str:
    """The sign-off block of a page (as tests/test_report.py cuts it)."""
    block = page.split('<div class="signoff"', 1)[1].split("</header>", 1)[0]
    return block.split('<dl class="kv"><dt>generated', 1)[0]


def test_a_rejudged_page_signs_for_the_thresholds_it_was_judged_against(e1_session,
                                                                        tmp_path):
    """Item 2: the sign-off of `hil judge … --thresholds new.toml` names new.toml with its
    SHA-256 (the verdict's limits), and the session's own file as what it ran against."""
    import hashlib
    new = tmp_path / "new.toml"
    new.write_text(THRESHOLDS.read_text().replace("max = 0.8548", "max = 0.8"))
    out = tmp_path / "rejudged.html"
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "judge", str(e1_session),
                           "--thresholds", str(new), "-o", str(out)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    block = _signoff(out.read_text(encoding="utf-8"))
    new_sha = hashlib.sha256(new.read_bytes()).hexdigest()
    old_sha = hashlib.sha256(THRESHOLDS.read_bytes()).hexdigest()
    thresholds = block[block.index("<dt>thresholds file</dt>"):]
    thresholds = thresholds[:thresholds.index("</dd>")]
    assert str(new) in thresholds and new_sha[:12] in thresholds
    assert "re-judged against this file" in thresholds
    assert "the session ran against: " in thresholds and old_sha[:12] in thresholds
    assert thresholds.index(new_sha[:12]) < thresholds.index(old_sha[:12])


EDITED_MID_SESSION = """
import dataclasses, pathlib
from hil.plan.experiments import EXPERIMENTS
EXP = "E1"
E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)
LIMITS = pathlib.Path({limits!r})

def test_first(hil_session, measure):
    r = hil_session.run(E1, ("aave",)).get(controller="aave")
    assert measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="aave",
                   run=r).passed

def test_second_after_someone_edits_the_limits(hil_session, measure):
    LIMITS.write_text(LIMITS.read_text().replace("max = 10", "max = 1e-9"))
    r = hil_session.run(E1, ("nmpsc",)).get(controller="nmpsc")
    assert measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="nmpsc",
                   run=r).passed
"""


def test_thresholds_edited_during_a_session_change_nothing_it_signs(pytester, tmp_path):
    """Item 7: the limits are read, hashed and kept once, at load: an edit mid-session
    neither changes a later judgement nor adds a second hash to the sign-off; the
    session log keeps the applied limits."""
    import hashlib
    from runrecord.session_log import read_session
    limits = tmp_path / "limits.toml"
    text = "".join(f'[E1.itae_pos.{c}]\nmax = 10\nunit = "rad·s²"\nwhy = "wide"\n\n'
                   for c in ("aave", "nmpsc"))
    limits.write_text(text)
    sha = hashlib.sha256(text.encode()).hexdigest()
    pytester.makepyfile(test_edit=EDITED_MID_SESSION.format(limits=str(limits)))
    runs = tmp_path / "runs"
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--target", "model",
                                           "--runs-dir", str(runs), "--thresholds",
                                           str(limits))
    result.assert_outcomes(passed=2)                  # judged against max = 10, as loaded
    assert limits.read_text() != text                 # (the file was edited)
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    block = _signoff(page)
    assert sha[:12] in block and block.count("SHA-256") == 1
    assert hashlib.sha256(limits.read_bytes()).hexdigest()[:12] not in page
    session = read_session(next(runs.rglob("session.mcap")))
    assert session.meta["thresholds_sha256"] == sha
    assert session.meta["thresholds_toml"] == text


COUNTED = """
import dataclasses, time
import pytest
from hil.plan.experiments import EXPERIMENTS
EXP = "E1"
E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.2)

@pytest.fixture(scope="module")
def runs(hil_session):
    time.sleep(0.5)                      # the module's runs: time spent in setup
    return hil_session.run(E1, ("aave",))

def test_reads_the_run(runs, measure):
    r = runs.get(controller="aave")
    measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="aave", run=r)

def test_reads_nothing(runs):
    pass
"""


def test_counts_durations_and_inherited_reasons_say_what_they_are(pytester, tmp_path):
    """Item 10: a test's duration is its whole time (its setup ran the experiment); an
    INCONCLUSIVE a test inherits from a run of its file names that run and says so; the
    header counts the nodes that started runs, under that name."""
    from helpers import fake_dut
    from runrecord.session_log import read_session
    from test_verdicts import REALTIME_BENCH
    bench = tmp_path / "late.toml"
    bench.write_text(REALTIME_BENCH.format(limit=0.0,
                                           command=fake_dut("--late-every 2 --late-s 0.0005")))
    limits = tmp_path / "limits.toml"
    limits.write_text('[E1.itae_pos.aave]\nmax = 10\nunit = "rad·s²"\nwhy = "wide"\n')
    pytester.makepyfile(test_counted=COUNTED)
    runs = tmp_path / "runs"
    pytester.runpytest_subprocess("-p", "no:cacheprovider", "--bench", str(bench),
                                  "--runs-dir", str(runs), "--thresholds", str(limits))
    outcomes = {o["nodeid"].rsplit("::", 1)[1]: o
                for o in read_session(next(runs.rglob("session.mcap"))).outcomes}
    first, second = outcomes["test_reads_the_run"], outcomes["test_reads_nothing"]
    assert first["category"] == second["category"] == "inconclusive"
    assert first["duration_s"] >= 0.5                   # setup (the run) + call
    assert first["reason"].startswith("run E1 sine/nominal/aave: ")
    assert second["reason"].startswith(
        "run E1 sine/nominal/aave, a run of this test file this test did not read: ")
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    assert "<dt>runs started by</dt><dd>1 pytest node(s)</dd>" in page


def test_the_expected_failures_count_says_what_it_counts():
    """Item 10: "1 expected failure(s)" beside "6 xfailed" read as a contradiction: the
    summary says it counts measurements, and how many tests xfailed."""
    from reports.tests_section import TestsSection
    from reports.verdict import verdict
    tests = TestsSection(totals={"xfailed": 6, "passed": 3})
    v = verdict([{"outcome": "FAIL", "expected_fail": True}, {"outcome": "PASS"}], [], [],
                tests)
    assert v.key == "PASS"
    assert "1 measurement(s) failed as expected (known deviations; 6 xfailed test(s) in " \
           "Tests) shown, not counted against the verdict" in v.why


def test_smaller_things_a_new_user_met(tmp_path, capsys):
    """Item 12: a controller named twice runs once; no "None" for a missing paper value;
    the report's help merges with --merge; a check that never settled says so; a
    measurement's repr (a failure's reason) carries no plot data; the docs name the
    socket as the default link."""
    from reports.attachments import _caption
    from reports.cli import build_parser
    from runrecord.measurements import Measurement
    runs = tmp_path / "runs"
    assert hil_main(["run", "E1", "--controller", "aave", "--controller", "aave",
                     "--runs-dir", str(runs)]) == 0
    out = capsys.readouterr().out
    assert out.count("sine  nominal  aave") == 1 and "None" not in out
    assert len(list((runs / "latest").glob("E1_*.mcap"))) == 1
    epilog = build_parser("hil report").epilog
    assert "runs/host1 runs/host2 --merge" in epilog
    caption = _caption({"name": "settling_time_s", "value": None, "unit": "s"},
                       {"kind": "step"}, type("R", (), {"meta": {}, "result": {}})())
    assert "measured never settled" in caption and "— s" not in caption
    m = Measurement("settling_time_s", float("nan"), "s", attachment={"signal": [0.5] * 999})
    assert "0.5" not in repr(m)
    guide = (ROOT / "docs" / "writing-test-cases.md").read_text()
    assert "over a pty (the default)" not in guide and "local socket (the default)" in guide


OWN_EXPERIMENT = """
import dataclasses
from hil.plan.experiments import EXPERIMENTS, Case, register
from plant_rt.load import step_load

_E1 = EXPERIMENTS["E1"]
X2 = register(dataclasses.replace(
    _E1, id="X2", title="Sine with a load step", figure="lab test 7",
    summary="E1's sine, 0.5 N·m from 0.1 s, 0.2 s", duration_s=0.2,
    cases=(Case("sine+load", _E1.cases[0].reference, step_load(0.1, 0.5)),), paper=()))
"""

OWN_TEST = """
EXP = "X2"

def test_tracks_under_load(hil_session, measure):
    r = hil_session.run(EXP, ("aave",)).get(controller="aave")
    m = measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller="aave", run=r)
    assert m.passed, m.describe()
"""

OWN_LIMITS = '[X2.itae_pos.aave]\nmax = 10\nunit = "rad·s²"\nwhy = "lab limit"\n'


def test_an_experiment_of_ones_own_is_declared_next_to_its_test(pytester, tmp_path):
    """Item 11: X2 is declared in the test cases' conftest.py (not in the installed
    package), its limit is in the user's thresholds file, and it runs, is judged and
    gets its report section as ours do — from pytest and from `hil run --experiments`."""
    pytester.makeconftest(OWN_EXPERIMENT)
    pytester.makepyfile(test_x2=OWN_TEST)
    limits = tmp_path / "lab.toml"
    limits.write_text(OWN_LIMITS)
    runs = tmp_path / "runs"
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--target", "model",
                                           "--runs-dir", str(runs), "--thresholds",
                                           str(limits))
    result.assert_outcomes(passed=1)
    page = (runs / "latest" / "report.html").read_text(encoding="utf-8")
    assert 'id="X2"' in page and "Sine with a load step" in page and "Overall: PASS" in page
    conftest = pytester.path / "conftest.py"
    cli = tmp_path / "cli-runs"
    help_text = subprocess.run([sys.executable, "-m", "hil.cli", "run", "--experiments",
                                str(conftest), "--help"], capture_output=True, text=True,
                               timeout=120).stdout
    assert "X2  Sine with a load step" in help_text
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", "X2", "--experiments",
                           str(conftest), "--controller", "aave", "--thresholds", str(limits),
                           "--runs-dir", str(cli)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "X2 itae_pos[aave]" in proc.stdout and "verdict PASS" in proc.stderr
    bad = subprocess.run([sys.executable, "-m", "hil.cli", "run", "X2", "--experiments",
                          str(tmp_path / "absent.py")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip() == f"hil: error: --experiments {tmp_path / 'absent.py'}: " \
                                 "no such file"


def test_an_own_experiment_may_not_take_an_id_that_is_taken():
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS, register
    from plant_rt.errors import ConfigError
    with pytest.raises(ConfigError, match="experiment id E1 is taken"):
        register(dataclasses.replace(EXPERIMENTS["E1"], title="mine"))
    with pytest.raises(ConfigError, match="a capital letter"):
        register(dataclasses.replace(EXPERIMENTS["E1"], id="x 2"))
    assert register(EXPERIMENTS["E1"]) is EXPERIMENTS["E1"]        # again: harmless
