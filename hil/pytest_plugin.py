"""The bench's pytest plugin (entry point ``pytest11: hil``).

    pytest testcases                       # emulated DSP over a pty, lockstep (default)
    pytest testcases --target model        # in-process, fastest
    pytest testcases --hil --bench b.toml  # the real board

Settings are resolved once (CLI > ini > defaults) into a frozen
:class:`HilSettings` kept in ``config.stash``. Fixtures: ``hil_settings``,
``hil_session`` (runs experiments on the chosen target, logs every run to one
MCAP file, caches results across tests) and ``measure`` (records a measurement
with the threshold of ``testcases/thresholds.toml`` into the run's log and the
JUnit XML). At the end of the session the HTML report is built from the MCAP
files of the session and its path printed.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from drivers.registry import KINDS as LINK_KINDS
from plant_rt.errors import ConfigError, HilError

from .targets.kinds import TARGET_KINDS

TARGETS = tuple(TARGET_KINDS)
settings_key = pytest.StashKey["HilSettings"]()
session_key = pytest.StashKey["HilSession"]()


@dataclass(frozen=True)
class HilSettings:
    target: str
    link: str | None
    timing: str | None
    bench: str | None
    runs_dir: Path
    session_dir: Path
    report: Path
    full: bool
    thresholds: Path | None
    #: the target request, checked at configure time (targets.factory.CheckedRequest;
    #: a plain TargetRequest on the xdist controller of several benches, which runs none)
    request: object = None
    worker: str = ""             # pytest-xdist worker id ("" when not distributed)
    sweep_workers: int = 1
    sil_numeric: str = "float"

    def describe(self) -> str:
        """The request as given (the made target describes itself once it exists)."""
        if self.target == "model":
            return "target model (in-process)"
        return (f"target {self.target}, link {self.link or 'serial'}, timing "
                f"{self.timing or 'lockstep'}" + (f", bench {self.bench}" if self.bench else ""))


def pytest_addoption(parser):
    g = parser.getgroup("hil", "PMSM HIL bench")
    g.addoption("--hil", action="store_true", default=None,
                help="run against the real board (needs --bench)")
    g.addoption("--bench", action="append",
                help="bench file (TOML), see bench.example.toml; with pytest-xdist give one "
                     "per worker (repeat the option): worker gwN uses the N-th")
    g.addoption("--target", choices=TARGETS,
                help="where the controller runs (default: emulated): " + " | ".join(TARGETS))
    g.addoption("--sil-numeric", choices=("float", "fixed"), default="float",
                help="--target sil: the firmware's numeric type (default float)")
    g.addoption("--link", choices=LINK_KINDS, help="emulated/hil transport")
    g.addoption("--timing", choices=("lockstep", "realtime"), help="timing mode")
    g.addoption("--runs-dir", help="where MCAP run logs go (default: runs/ in the rootdir)")
    g.addoption("--report", help="HTML report path (default: RUNS_DIR/report.html)")
    g.addoption("--thresholds", help="thresholds TOML (default: ini hil_thresholds, else "
                                     "testcases/thresholds.toml in the rootdir)")
    g.addoption("--full", action="store_true", default=None,
                help="the paper's full sweep grids (slow)")
    g.addoption("--sweep-workers", type=int, default=1,
                help="model target: run sweep points on this many threads (default 1)")
    for name, default, help_ in (("hil_target", "emulated", "default target"),
                                 ("hil_runs_dir", "runs", "default MCAP folder"),
                                 ("hil_thresholds", "", "thresholds TOML (default: "
                                                        "testcases/thresholds.toml)")):
        parser.addini(name, help_, default=default)


def _resolve(config) -> HilSettings:
    opt = config.getoption
    hil = bool(opt("--hil"))
    default = config.getini("hil_target") or "emulated"
    if default not in TARGETS:
        raise pytest.UsageError(f"ini hil_target = {default!r}: choose one of {TARGETS}")
    explicit = opt("--target") or ("hil" if hil else None)
    target = explicit or default
    if hil and opt("--target") not in (None, "hil"):
        raise pytest.UsageError(f"--hil conflicts with --target {opt('--target')}")
    if target == "hil" and not opt("--bench"):
        raise pytest.UsageError("--hil needs --bench FILE: the board's port and settings "
                                "(copy bench.example.toml)")
    if target == "model" and (opt("--link") or opt("--timing")):
        raise pytest.UsageError("--link/--timing apply to the emulated and hil targets, "
                                "not to --target model")
    root = Path(config.rootpath)
    runs_dir = Path(opt("--runs-dir") or root / config.getini("hil_runs_dir"))
    worker_input = getattr(config, "workerinput", None)
    if worker_input is not None and "hil_session_dir" in worker_input:
        stamp = Path(worker_input["hil_session_dir"]).name   # one folder for all workers
    else:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}"
    distributed = bool(getattr(config.option, "numprocesses", None)
                       or getattr(config.option, "tx", None))
    bench = _bench_for_worker(opt("--bench"), worker_input, distributed)
    request = _target_request(explicit, default, bench, opt, worker_input)
    target = request.kind
    workers = opt("--sweep-workers")
    if workers < 1:
        raise pytest.UsageError(f"--sweep-workers {workers}: must be ≥ 1")
    if workers > 1 and target != "model":
        raise pytest.UsageError("--sweep-workers applies to --target model; the emulated and "
                                "hil targets parallelise with pytest-xdist (-n N)")
    thresholds = _thresholds_path(config, root)
    _check_runs_dir(runs_dir, "--runs-dir" if opt("--runs-dir") else "ini hil_runs_dir")
    return HilSettings(target=target, request=request, link=opt("--link"), timing=opt("--timing"),
                       bench=bench, runs_dir=runs_dir, worker=worker_input.get(
                           "workerid", "") if worker_input else "", sweep_workers=workers,
                       sil_numeric=opt("--sil-numeric"),
                       session_dir=runs_dir / stamp,
                       report=Path(opt("--report") or runs_dir / "report.html"),
                       full=bool(opt("--full")),
                       thresholds=thresholds)


def _thresholds_path(config, root: Path) -> Path | None:
    """The thresholds file, loaded once now so that a bad one is one usage error.

    Given (--thresholds or ini hil_thresholds) and missing: a usage error. Not given
    and the default (testcases/thresholds.toml) missing: None — a test that measures
    then fails with the reason (a pytest run of another project is not disturbed).
    """
    from .thresholds import load_thresholds
    given = config.getoption("--thresholds")
    where = "--thresholds" if given else "ini hil_thresholds"
    given = given or config.getini("hil_thresholds")
    path = Path(given) if given else root / "testcases" / "thresholds.toml"
    if not path.is_absolute():
        path = (Path.cwd() if config.getoption("--thresholds") else root) / path
    if not path.exists():
        if given:
            raise pytest.UsageError(f"{where} {given}: no such file (the acceptance "
                                    "thresholds: see testcases/thresholds.toml)")
        return None
    try:
        load_thresholds(path)
    except HilError as err:
        raise pytest.UsageError(str(err)) from None
    return path


def _check_runs_dir(runs_dir: Path, where: str) -> None:
    """The run logs must be writable there: say so before any test runs, once.

    Nothing is created here (the plugin is active in every pytest run of this
    environment): an existing path must be a writable folder, a missing one must have
    a writable folder above it.
    """
    existing = runs_dir
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise pytest.UsageError(f"{where} {runs_dir}: {existing} is not a folder; the run "
                                "logs (MCAP) need a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise pytest.UsageError(f"{where} {runs_dir}: {existing} is not writable; give "
                                "--runs-dir a folder you can write to")


def _target_request(explicit, default, bench, opt, worker_input):
    """The factory's request for this process, checked now: a bad bench file or a
    wrong combination is a usage error before any test runs, said once."""
    from .targets.factory import TargetRequest, check_request
    request = TargetRequest(kind=explicit, default_kind=default, bench=bench,
                            link=opt("--link"), timing=opt("--timing"),
                            sil_numeric=opt("--sil-numeric"),
                            worker_index=_worker_index(worker_input))
    if bench is None and opt("--bench"):
        # the xdist controller of several benches runs no test: each worker checks its own
        return replace(request, kind=explicit or default)
    try:
        return check_request(request)   # the session's target is made from this, unchecked
    except HilError as err:
        raise pytest.UsageError(str(err)) from None


def _worker_index(worker_input) -> int | None:
    """N of pytest-xdist worker gwN (None when not distributed)."""
    wid = (worker_input or {}).get("workerid", "")
    return int(wid[2:]) if wid.startswith("gw") and wid[2:].isdigit() else None


def _bench_for_worker(benches, worker_input, distributed=False) -> str | None:
    """The bench file of this process: the N-th --bench on xdist worker gwN."""
    if not benches:
        return None
    if len(benches) == 1:
        return benches[0]
    if worker_input is None and distributed:
        return None                 # the xdist controller runs no tests itself
    if worker_input is None:
        raise pytest.UsageError(f"{len(benches)} --bench files but no pytest-xdist workers: "
                                f"run with -n {len(benches)} (one bench per worker) or give "
                                "one --bench")
    wid = worker_input.get("workerid", "gw0")
    index = _worker_index(worker_input) or 0
    if index >= len(benches):
        raise pytest.UsageError(f"worker {wid} has no bench file: {len(benches)} --bench "
                                f"given for more workers; give one per worker (-n "
                                f"{len(benches)}) so two boards never share a port")
    return benches[index]


def _keep_files_together(config) -> None:
    """Under pytest-xdist keep each test file on one worker (``--dist loadfile``): the
    experiments are module-scoped fixtures, so splitting a file would run them twice.
    (The scheduler is chosen at session start, after every pytest_configure.)"""
    opt = config.option
    if getattr(opt, "dist", "no") == "load":
        opt.dist = "loadfile"


def pytest_configure_node(node):
    """xdist controller → worker: share one session folder for every worker's logs."""
    s = node.config.stash[settings_key]
    node.workerinput["hil_session_dir"] = str(s.session_dir)


def pytest_configure(config):
    _keep_files_together(config)
    config.addinivalue_line("markers", "hil_only: needs the real board (--hil)")
    config.addinivalue_line("markers", "experiment(id): the paper experiment a test checks")
    config.stash[settings_key] = _resolve(config)


def pytest_report_header(config):
    s = config.stash[settings_key]
    return [f"hil: {s.describe()}; run logs in {s.session_dir}"]


def pytest_collection_modifyitems(config, items):
    s = config.stash[settings_key]
    if s.target == "hil":
        return
    skip = pytest.mark.skip(reason="needs the real board: run with --hil --bench BENCH.toml")
    for item in items:
        if item.get_closest_marker("hil_only"):
            item.add_marker(skip)


class ResultSet(list):
    """The runs of one experiment, with lookup by controller/case/point."""

    def get(self, controller=None, case=None, point=None):
        found = [r for r in self if (controller is None or r.controller == controller)
                 and (case is None or r.case == case) and (point is None or r.point == point)]
        if len(found) != 1:
            raise LookupError(f"{len(found)} runs match controller={controller} case={case} "
                              f"point={point} (have: "
                              f"{[(r.controller, r.case, r.point) for r in self]})")
        return found[0]


class HilSession:
    """Runs experiments on the configured target, logs each run, caches results."""

    def __init__(self, settings: HilSettings, reporter=None, capture=None):
        self.settings = settings
        self.reporter = reporter
        self.capture = capture
        self._cache: dict = {}
        self.logs: dict[int, object] = {}       # id(RunResult) → its RunLog
        self._logs_by_file: dict[str, list] = {}  # test file → logs of the runs it made
        self._thresholds = None
        self._target = None
        self.current_test = ""

    # --- thresholds
    @property
    def thresholds(self) -> dict:
        if self._thresholds is None:
            from .thresholds import load_thresholds
            self._thresholds = (load_thresholds(self.settings.thresholds)
                                if self.settings.thresholds else {})
        return self._thresholds

    # --- running
    @property
    def target(self):
        """The session's target, made once by the one factory (checks happen there)."""
        if self._target is None:
            from .sil import SilUnavailable
            from .targets.factory import open_target
            try:
                self._target = open_target(self.settings.request)
            except SilUnavailable as err:
                pytest.skip(f"--target sil: {err}")
        return self._target

    def progress(self, line: str) -> None:
        """One line on the terminal even while pytest captures output (long runs)."""
        if self.reporter is None:
            return
        if self.capture is not None:
            with self.capture.global_and_fixture_disabled():
                self.reporter.ensure_newline()
                self.reporter.write_line(f"[hil] {line}")
        else:
            self.reporter.write_line(f"[hil] {line}")

    def run(self, experiment, controllers=None, overrides=None, *, full=None,
            test: str = "") -> ResultSet:
        from .errors import BenchSetupError
        from .experiments import Experiment, get_experiment, paper_value
        from .log_run import finish_run_log, start_run_log, write_run_log
        from .run_plan import plan_experiment
        from .sweep import run_plans
        exp = experiment if isinstance(experiment, Experiment) else get_experiment(experiment)
        full = self.settings.full if full is None else full
        key = (exp, tuple(controllers or ()), tuple(sorted((overrides or {}).items())), full)
        if key in self._cache:
            return self._cache[key]
        test = test or self.current_test
        t0 = time.monotonic()
        target = self.target
        self.progress(f"{exp.id} {exp.title}: {len(exp.points(full)) * len(exp.cases)} "
                      f"point(s) on {target.describe()}")
        extra = {"test": test, "session": self.settings.session_dir.name,
                 "worker": self.settings.worker or "main",
                 "bench_file": self.settings.bench, "thresholds": {
                     f"{e}.{m}.{c}": {"limit": str(t.limit), "unit": t.unit,
                                      "paper": paper_value(e, m, c), "why": t.why}
                     for (e, m, c), t in self.thresholds.items() if e == exp.id}}
        plans = plan_experiment(exp, tuple(controllers) if controllers else None, full=full,
                                overrides=overrides)
        def log_result(plan, log, r):
            """Right after each run: its result record, before the next run starts."""
            self.logs[id(r)] = (finish_run_log(log, r) if log is not None
                                else write_run_log(r, exp, self._log_path(r), extra))
            self._logs_by_file.setdefault(_test_file(test), []).append(self.logs[id(r)])

        try:
            outcomes = run_plans(
                target, plans, progress=self.progress, workers=self.settings.sweep_workers,
                open_log=lambda plan: start_run_log(plan, target, self._log_path(plan), extra),
                on_result=log_result)
        except BenchSetupError as err:
            pytest.exit(f"hil: no test can run on {target.describe()}: {err}",
                        returncode=pytest.ExitCode.USAGE_ERROR)
        results = ResultSet(r for _, _, r in outcomes)
        self.progress(f"{exp.id} done in {time.monotonic() - t0:.1f} s")
        self._cache[key] = results
        return results

    def _log_path(self, r) -> Path:
        from .log_run import log_name
        prefix = f"{self.settings.worker}_" if self.settings.worker else ""
        path = self.settings.session_dir / log_name(r, prefix)
        n = 1
        while path.exists():
            n += 1
            path = path.with_name(path.stem.rsplit("__", 1)[0] + f"__{n}.mcap")
        return path

    def log_of(self, result):
        """The open log of a run (None once its tests are done and it is finished)."""
        log = self.logs.get(id(result))
        return None if log is None or log.finished else log

    def finish_logs_of(self, test_file: str) -> None:
        """The tests of ``test_file`` are done: finish the logs of the runs it made, so
        they are complete on disk (a later SIGKILL of the session cannot touch them)."""
        _finish_all(self._logs_by_file.pop(test_file, []))

    def finish(self) -> None:
        _finish_all(self.logs.values())


@pytest.fixture(scope="session")
def hil_settings(request) -> HilSettings:
    return request.config.stash[settings_key]


@pytest.fixture(scope="session")
def hil_session(request) -> HilSession:
    return request.config.stash[session_key]


@pytest.fixture
def measure(request, hil_session):
    """``measure(name, value, experiment=…, controller=…, run=RunResult, unit=…, note=…)``.

    The limit and unit come from thresholds.toml entry [experiment.name.controller]
    (no entry: an INFO measurement); the paper's value from the experiment's paper
    table (:func:`hil.experiments.paper_value`, the one source). The measurement is
    written to ``run``'s MCAP log and to the JUnit XML properties; the test asserts on
    ``.passed``.
    """
    from runrecord.measurements import Measurement

    from .experiments import paper_value

    def _measure(name, value, *, experiment, controller="", run=None, unit="", note=""):
        if hil_session.settings.thresholds is None:
            raise ConfigError(
                f"measure({name!r}): no thresholds file — testcases/thresholds.toml is not in "
                f"the rootdir {request.config.rootpath}; give --thresholds FILE")
        thr = hil_session.thresholds.get((experiment, name, controller))
        m = Measurement(name=name, value=float(value), unit=thr.unit if thr else unit,
                        limit=thr.limit if thr else None,
                        paper=paper_value(experiment, name, controller),
                        experiment=experiment, controller=controller,
                        why=thr.why if thr else "", note=note,
                        expected_fail=_is_strict_xfail(request.node))
        log = hil_session.log_of(run) if run is not None else None
        if log is not None:
            log.measurement(m)
        request.node.user_properties.append((f"{experiment}.{name}.{controller}",
                                             json.dumps(m.to_dict())))
        return m

    return _measure


def _is_strict_xfail(node) -> bool:
    marker = node.get_closest_marker("xfail")
    return bool(marker and marker.kwargs.get("strict", node.config.getini("xfail_strict")))


def pytest_sessionstart(session):
    config = session.config
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    capture = config.pluginmanager.get_plugin("capturemanager")
    config.stash[session_key] = HilSession(config.stash[settings_key], reporter, capture)


def _finish_all(logs) -> None:
    for log in list(logs):
        try:
            log.finish()
        except Exception:  # noqa: BLE001 — never lose the other logs over one
            pass


def pytest_runtest_setup(item):
    hs = item.config.stash.get(session_key, None)
    if hs is not None:
        hs.current_test = item.nodeid


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item, nextitem):
    """After the last test of a file, finish the run logs that file's experiments made."""
    hs = item.config.stash.get(session_key, None)
    done = _test_file(item.nodeid)
    if hs is not None and (nextitem is None or _test_file(nextitem.nodeid) != done):
        hs.finish_logs_of(done)


def _test_file(nodeid: str) -> str:
    return nodeid.split("::")[0]


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    hs = config.stash.get(session_key, None)
    if hs is None:
        return
    hs.finish()
    s = hs.settings
    if hasattr(config, "workerinput"):
        return                    # a worker: the controller builds one report for all
    if not any(s.session_dir.glob("*.mcap")):
        return
    try:
        from reports.html_report import build_report
        build_report([s.session_dir], s.report, title="PMSM HIL acceptance report")
        config.stash[report_key] = str(s.report)
    except (ImportError, HilError, OSError, ConfigError) as err:
        config.stash[report_key] = f"NOT written: {err}"


report_key = pytest.StashKey[str]()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    hs = config.stash.get(session_key, None)
    if hs is None or report_key not in config.stash:
        return
    where = config.stash[report_key]
    terminalreporter.write_sep("-", "HIL acceptance")
    terminalreporter.write_line(f"run logs (MCAP): {hs.settings.session_dir}")
    terminalreporter.write_line(f"HTML report: {where}")
