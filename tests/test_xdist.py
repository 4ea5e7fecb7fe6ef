"""Scale-out: pytest-xdist workers, two popen gateways, one bench per worker, one report.

Each worker gets its own pty and DSP process (and CAN group), logs go into one session
folder with worker-prefixed names, and the controller builds one report from the MCAP
files — the report never depends on which process ran what.
"""

import textwrap
from pathlib import Path

import pytest

from hil.plan.experiments import EXPERIMENTS
from hil.session.sweep import run_experiment
from runrecord import read_run

pytest.importorskip("xdist", reason="pytest-xdist is a dev dependency: pip install -e '.[dev]'")

MODULE = textwrap.dedent("""
    import dataclasses
    from hil.plan.experiments import EXPERIMENTS
    EXP = dataclasses.replace(EXPERIMENTS["{eid}"], duration_s=0.03)

    def test_{eid}(hil_session, measure):
        runs = hil_session.run(EXP, ("aave",))
        assert all(r.complete for r in runs), [r.error for r in runs]
        measure("mean_horizon", runs[0].metrics["mean_horizon"], experiment="{eid}",
                controller="aave", run=runs[0], unit="", info=True)
""")


THRESHOLDS = str(Path(__file__).resolve().parent.parent / "testcases" / "thresholds.toml")


def _write_modules(pytester):
    for eid in ("E1", "E2", "E7"):
        pytester.makepyfile(**{f"test_{eid.lower()}": MODULE.format(eid=eid)})


def _logs(runs_dir: Path):
    sessions = [d for d in runs_dir.iterdir() if d.is_dir() and not d.is_symlink()]
    assert len(sessions) == 1, sessions          # one shared folder for all workers
    return sorted(p for p in sessions[0].glob("*.mcap") if p.name != "session.mcap")


@pytest.mark.parametrize("dist_args", [["-n", "2"], ["-d", "--tx", "popen", "--tx", "popen"]],
                         ids=["n2", "two-popen-gateways"])
def test_workers_share_one_session_and_one_report(pytester, tmp_path, dist_args):
    _write_modules(pytester)
    runs = tmp_path / "runs"
    report = tmp_path / "report.html"
    result = pytester.runpytest_subprocess(*dist_args, "--runs-dir", str(runs), "--report",
                                           str(report), "-p", "no:cacheprovider",
                                           "--thresholds", THRESHOLDS)
    result.assert_outcomes(passed=3)
    logs = _logs(runs)
    assert len(logs) == 4                       # E1, E2 (+, −), E7 — each exactly once
    workers = {read_run(p).meta["worker"] for p in logs}
    assert workers == {"gw0", "gw1"}
    assert all(p.name.startswith(("gw0_", "gw1_")) for p in logs)
    duts = {read_run(p).meta["dut"] for p in logs}
    assert duts == {"SIMD 2.0"}                 # every worker talked to its own DSP process
    html = report.read_text()
    for eid in ("E1", "E2", "E7"):
        assert f'id="{eid}"' in html
    from runrecord.session_log import read_session      # the controller books every worker's
    session = read_session(next(runs.rglob("session.mcap")))
    assert session.counts() == {"passed": 3} and not session.truncated
    result.stdout.fnmatch_lines([f"*HTML report: {report}*"])


def test_one_bench_file_per_worker(pytester, tmp_path):
    _write_modules(pytester)
    benches = []
    for name in ("bench-a", "bench-b"):
        p = tmp_path / f"{name}.toml"
        p.write_text('[target]\nkind = "emulated"\n[dut]\nexpect_name = "SIMD"\n')
        benches += ["--bench", str(p)]
    runs = tmp_path / "runs"
    result = pytester.runpytest_subprocess("-n", "2", *benches, "--runs-dir", str(runs),
                                           "-p", "no:cacheprovider", "--thresholds", THRESHOLDS)
    result.assert_outcomes(passed=3)
    mapping = {read_run(p).meta["worker"]: read_run(p).meta["bench_file"] for p in _logs(runs)}
    assert mapping == {"gw0": benches[1], "gw1": benches[3]}


def test_several_benches_without_workers_is_a_usage_error(pytester, tmp_path):
    pytester.makepyfile("def test_x(): pass")
    result = pytester.runpytest_subprocess("--bench", "a.toml", "--bench", "b.toml")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*2 --bench files but no pytest-xdist workers*"])


def test_threaded_sweep_equals_serial_sweep():
    """In-process parallel sweep points (numba kernel without the GIL) change nothing."""
    exp = EXPERIMENTS["E6"]
    serial = run_experiment(exp)
    threaded = run_experiment(exp, workers=2)
    assert [(r.point, r.controller) for r in serial] == \
        [(r.point, r.controller) for r in threaded]
    for a, b in zip(serial, threaded):
        assert a.switching_digest == b.switching_digest
        assert a.metrics["servo_stiffness"] == b.metrics["servo_stiffness"]


def _suite_config(args_source="TESTPATHS", **options):
    """A stand-in for pytest's Config, as far as parallel_suite.suite_workers reads it."""
    import types
    defaults = dict(numprocesses=None, tx=None, dist="no", hil=None, bench=None,
                    usepdb=False)
    return types.SimpleNamespace(
        pluginmanager=types.SimpleNamespace(hasplugin=lambda name: name == "xdist"),
        option=types.SimpleNamespace(**{**defaults, **options}),
        args_source=getattr(pytest.Config.ArgsSource, args_source))


def test_the_whole_suite_alone_gets_workers_and_a_lab_run_never_does(monkeypatch):
    """A plain `pytest` spreads over the CPUs; paths, -n, --hil or --bench (a lab's own
    board must never be opened by two workers), --pdb or HIL_SUITE_WORKERS=0 do not."""
    from parallel_suite import MAX_WORKERS, WORKERS_ENV, suite_workers
    monkeypatch.delenv(WORKERS_ENV, raising=False)
    monkeypatch.setattr("parallel_suite._cpus", lambda: 2)
    assert suite_workers(_suite_config()) == 2
    monkeypatch.setattr("parallel_suite._cpus", lambda: 64)
    assert suite_workers(_suite_config()) == MAX_WORKERS
    monkeypatch.setattr("parallel_suite._cpus", lambda: 1)
    assert suite_workers(_suite_config()) == 0
    monkeypatch.setattr("parallel_suite._cpus", lambda: 2)
    for config in (_suite_config("ARGS"), _suite_config(numprocesses=3),
                   _suite_config(hil=True), _suite_config(bench=["board.toml"]),
                   _suite_config(usepdb=True), _suite_config(dist="loadfile")):
        assert suite_workers(config) == 0
    monkeypatch.setenv(WORKERS_ENV, "0")
    assert suite_workers(_suite_config()) == 0
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert suite_workers(_suite_config()) == 3
    monkeypatch.setenv(WORKERS_ENV, "many")
    with pytest.raises(pytest.UsageError, match="HIL_SUITE_WORKERS='many'"):
        suite_workers(_suite_config())


#: a pytester project that runs as the whole suite does: tests/parallel_suite.py on two
#: workers; every test logs when it starts and ends, on which worker
SUITE_CONFTEST = textwrap.dedent("""
    import os, sys, time
    import pytest
    sys.path.insert(0, {tests!r})
    from parallel_suite import distribute, take_turns

    @pytest.hookimpl(tryfirst=True)
    def pytest_cmdline_main(config):
        distribute(config)

    def pytest_configure(config):
        config.addinivalue_line("markers", "timing: alone")
        take_turns(config)

    @pytest.fixture(autouse=True)
    def log_the_turn(request):
        worker = os.environ.get("PYTEST_XDIST_WORKER", "-")
        t0 = time.monotonic()
        yield
        with open({log!r}, "a") as f:
            f.write(f"{{request.node.nodeid}} {{worker}} {{t0}} {{time.monotonic()}}\\n")
""")
SUITE_FILE = textwrap.dedent("""
    import time
    import pytest

    def test_{name}_first():
        time.sleep({slow_s})

    @pytest.mark.timing
    def test_{name}_timed():
        time.sleep(0.2)

    def test_{name}_between():
        time.sleep(0.2)

    @pytest.mark.timing
    def test_{name}_timed_again():
        time.sleep(0.2)
""")


def test_timing_tests_run_back_to_back_alone_on_one_worker(pytester, tmp_path, monkeypatch):
    """The timing tests of every file are one work unit, handed out first, and hold the
    exclusive turn from the first to the last: no other test runs meanwhile, and the
    timing tests wait once, not once each."""
    log = tmp_path / "turns.log"
    pytester.makeconftest(SUITE_CONFTEST.format(tests=str(Path(__file__).parent),
                                                log=str(log)))
    pytester.makeini("[pytest]\ntestpaths = .\n")
    for name, slow_s in (("a", 1.0), ("b", 0.2), ("c", 0.2)):
        pytester.makepyfile(**{f"test_{name}": SUITE_FILE.format(name=name, slow_s=slow_s)})
    monkeypatch.setenv("HIL_SUITE_WORKERS", "2")
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=12)
    rows = [line.split() for line in log.read_text().splitlines()]
    ran = {nodeid: (worker, float(t0), float(t1)) for nodeid, worker, t0, t1 in rows}
    timed = [n for n in ran if "timed" in n]
    assert len(timed) == 6 and len({ran[n][0] for n in timed}) == 1, ran
    start = min(ran[n][1] for n in timed)
    end = max(ran[n][2] for n in timed)
    assert end - start < 6 * 0.2 + 1.0, "the timing tests did not follow each other"
    overlapping = [n for n in ran if n not in timed and ran[n][1] < end and ran[n][2] > start]
    assert not overlapping, overlapping
