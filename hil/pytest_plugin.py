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
    operator: str | None = None      # --operator, else the bench file's [station] operator
    station: str | None = None       # --station, else the bench file's [station] name
    #: --report given: the report goes there instead of SESSION/report.html
    report_given: bool = False

    @property
    def session_id(self) -> str:
        return self.session_dir.name

    def signing(self) -> dict:
        """What the report's sign-off block names: files with their hashes, who, where."""
        return {"operator": self.operator, "station": self.station,
                "bench_file": self.bench, "bench_sha256": _sha256(self.bench),
                "thresholds_file": str(self.thresholds) if self.thresholds else None,
                "thresholds_sha256": _sha256(self.thresholds)}

    def describe(self) -> str:
        """The request as given (the made target describes itself once it exists)."""
        if self.target == "model":
            return "target model (in-process)"
        bench = getattr(self.request, "bench", None)     # the checked, effective settings
        link = getattr(bench, "link_type", None) or self.link or "serial"
        timing = getattr(bench, "timing", None) or self.timing or "lockstep"
        rung = self.target     # a program of the user's as the DUT: the external-sil rung
        if rung in ("emulated", "sil") and getattr(bench, "dut_command", None):
            rung = "external-sil"
        return (f"target {rung}, link {link}, timing {timing}"
                + (f", bench {self.bench}" if self.bench else ""))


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
                help="--target sil / pil: the firmware's numeric type (default float)")
    g.addoption("--link", choices=LINK_KINDS,
                help="transport to the DUT (emulated/sil default: socket, a local socket "
                     "pair; serial: a pty; can; a --dut-cmd program and a board: serial)")
    g.addoption("--timing", choices=("lockstep", "realtime"), help="timing mode")
    g.addoption("--runs-dir", help="where MCAP run logs go (default: runs/ in the rootdir)")
    g.addoption("--report", help="HTML report path (default: RUNS_DIR/SESSION/report.html; "
                                 "RUNS_DIR/report.html always opens the latest)")
    g.addoption("--operator", help="who runs the session: named in the report's sign-off "
                                   "block (default: the bench file's [station] operator)")
    g.addoption("--station", help="which bench: named in the report's sign-off block "
                                  "(default: the bench file's [station] name)")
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
    session_dir = runs_dir / stamp
    bench_cfg = getattr(request, "bench", None)
    return HilSettings(target=target, request=request, link=opt("--link"), timing=opt("--timing"),
                       bench=bench, runs_dir=runs_dir, worker=worker_input.get(
                           "workerid", "") if worker_input else "", sweep_workers=workers,
                       sil_numeric=opt("--sil-numeric"),
                       session_dir=session_dir,
                       report=Path(opt("--report") or session_dir / "report.html"),
                       report_given=bool(opt("--report")),
                       full=bool(opt("--full")),
                       thresholds=thresholds,
                       operator=opt("--operator") or getattr(bench_cfg, "operator", None),
                       station=opt("--station") or getattr(bench_cfg, "station", None))


def _sha256(path) -> str | None:
    """SHA-256 of a file the verdict depends on (None: no such file given)."""
    if not path:
        return None
    import hashlib
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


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
        entries = load_thresholds(path)
    except HilError as err:
        raise pytest.UsageError(str(err)) from None
    from .experiments import EXPERIMENTS
    unknown = sorted({e for e, _, _ in entries if e not in EXPERIMENTS})
    if unknown:     # a typo in an id would never be judged, nor reported unused
        raise pytest.UsageError(f"{path}: experiment(s) {', '.join(unknown)} unknown; the "
                                f"experiments are {', '.join(EXPERIMENTS)}")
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
    config.addinivalue_line("markers", "known_deviation(claim): a paper claim this bench "
                                       "measurably does not reproduce (strict: XFAIL with "
                                       "this run's numbers, FAIL once it holds)")
    from . import pytest_verdicts
    if not config.pluginmanager.is_registered(pytest_verdicts):
        config.pluginmanager.register(pytest_verdicts, "hil-verdicts")
    config.pluginmanager.register(pytest_verdicts.Booker(config))
    from . import pytest_signals
    if not config.pluginmanager.is_registered(pytest_signals):
        config.pluginmanager.register(pytest_signals, "hil-signals")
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
    """The runs of one experiment, with lookup by controller/case/point.

    Every run a test reads (by :meth:`get`, iteration or index) is noted for that test,
    so that a test that used an INCONCLUSIVE run is reported INCONCLUSIVE.
    """

    def __init__(self, runs=(), on_use=None):
        super().__init__(runs)
        self._on_use = on_use

    def _used(self, runs):
        if self._on_use is not None:
            self._on_use(runs)
        return runs

    def __iter__(self):
        return iter(self._used(list(super().__iter__())))

    def __getitem__(self, index):
        got = super().__getitem__(index)
        self._used(got if isinstance(index, slice) else [got])
        return got

    def get(self, controller=None, case=None, point=None):
        everything = list(super().__iter__())
        found = [r for r in everything if (controller is None or r.controller == controller)
                 and (case is None or r.case == case) and (point is None or r.point == point)]
        if len(found) != 1:
            raise LookupError(f"{len(found)} runs match controller={controller} case={case} "
                              f"point={point} (have: "
                              f"{[(r.controller, r.case, r.point) for r in everything]})")
        return self._used(found)[0]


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
        #: test node id → the reasons of the INCONCLUSIVE runs it used
        self._inconclusive: dict[str, dict] = {}
        #: test file → the reasons of the INCONCLUSIVE runs its tests asked for
        self._inconclusive_files: dict[str, dict] = {}
        #: test node id → the runs it read (id → RunResult)
        self._used: dict[str, dict] = {}
        #: test node id → thresholds keys its measurements were judged against
        self.thresholds_used: dict[str, set] = {}
        from .pytest_verdicts import OutcomeBook
        self.book = OutcomeBook(settings.session_dir, self.session_meta)

    def session_meta(self) -> dict:
        """The session log's first record: who, what, where, against which limits."""
        from runrecord import git_revision
        s = self.settings
        return {"session": s.session_id, "target": s.describe(),
                "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(
                    timespec="seconds"),
                "git_revision": git_revision(), "full": s.full, **s.signing()}

    def note_use(self, runs) -> None:
        """The current test read these runs: remember them, and the inconclusive ones'
        reasons."""
        for r in runs:
            self._used.setdefault(self.current_test, {})[id(r)] = r
            if getattr(r, "inconclusive", ()):
                self._inconclusive.setdefault(self.current_test, {}).update(
                    dict.fromkeys(r.inconclusive))

    def _note_file(self, results, test: str) -> None:
        """Runs a test file asked for (run or from the cache): any inconclusive one makes
        every test of the file that uses the bench INCONCLUSIVE. Coarse on purpose — a
        run reached through a fixture, a copy or a NumPy array is not seen by
        ResultSet's bookkeeping, and a false PASS is worse than a wider INCONCLUSIVE."""
        for r in results:
            if getattr(r, "inconclusive", ()):
                self._inconclusive_files.setdefault(_test_file(test), {}).update(
                    dict.fromkeys(r.inconclusive))

    def inconclusive_reasons(self, nodeid: str) -> list[str]:
        return list({**self._inconclusive_files.get(_test_file(nodeid), {}),
                     **self._inconclusive.get(nodeid, {})})

    def used_complete_runs(self, nodeid: str) -> bool:
        """The test read at least one run, and every run it read is complete and
        conclusive (a known deviation must rest on a measurement that really ran)."""
        used = list(self._used.get(nodeid, {}).values())
        return bool(used) and all(r.complete and not r.inconclusive for r in used)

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
            except SilUnavailable as err:     # (hil.pil.PilUnavailable is one too)
                pytest.skip(f"--target {self.settings.target}: {err}")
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
        from .errors import BenchSetupError, DutCannotConfigure
        from .experiments import Experiment, get_experiment, paper_value
        from .log_run import finish_run_log, start_run_log, write_run_log
        from .run_plan import plan_experiment
        from .sweep import run_plans
        exp = experiment if isinstance(experiment, Experiment) else get_experiment(experiment)
        full = self.settings.full if full is None else full
        key = (exp, tuple(controllers or ()), tuple(sorted((overrides or {}).items())), full)
        test = test or self.current_test
        if key in self._cache:
            self._note_file(self._cache[key], test)
            return self._cache[key]
        t0 = time.monotonic()
        target = self.target
        self.progress(f"{exp.id} {exp.title}: {len(exp.points(full)) * len(exp.cases)} "
                      f"point(s) on {target.describe()}")
        extra = {"test": test, "session": self.settings.session_dir.name,
                 "worker": self.settings.worker or "main",
                 **self.settings.signing(), "thresholds": {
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
        except DutCannotConfigure as err:     # protocol v2: a setting this DUT cannot take
            pytest.skip(str(err))
        results = ResultSet((r for _, _, r in outcomes), on_use=self.note_use)
        self.progress(f"{exp.id} done in {time.monotonic() - t0:.1f} s")
        self._note_file([r for _, _, r in outcomes], test)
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

    def finish_logs_of(self, test_file: str) -> None:
        """The tests of ``test_file`` are done: finish the logs of the runs it made, so
        they are complete on disk (a later SIGKILL of the session cannot touch them)."""
        _finish_all(self._logs_by_file.pop(test_file, []))

    def finish(self) -> None:
        _finish_all(self.logs.values())
        if self._target is not None:      # the session's DUT: CONTROL STOP, process ended
            self._target.close()


@pytest.fixture(scope="session")
def hil_settings(request) -> HilSettings:
    return request.config.stash[settings_key]


@pytest.fixture(scope="session")
def hil_session(request) -> HilSession:
    return request.config.stash[session_key]


@pytest.fixture
def measure(request, hil_session):
    """``measure(name, value, experiment=…, controller=…, run=RunResult, unit=…, note=…,
    info=False)``.

    The limit and unit come from the thresholds file's entry
    [experiment."name".controller]; a measurement without one is an error naming the
    key and the file, unless ``info=True`` says nothing is asserted on it (it is then
    reported as INFO beside the paper's value, and asking whether it passed is an
    error). The paper's value comes from the experiment's paper table
    (:func:`hil.experiments.paper_value`, the one source). The measurement is written
    to ``run``'s MCAP log and to the JUnit XML properties; a run the bench cannot stand
    behind makes it INCONCLUSIVE. ``attachment`` (plain JSON, e.g. a signal and its
    band) goes with it into the log, for the report to draw. The test asserts on
    ``.passed``.
    """
    from runrecord.measurements import Measurement

    from .experiments import paper_value

    def _measure(name, value, *, experiment, controller="", run=None, unit="", note="",
                 info=False, attachment=None):
        path = hil_session.settings.thresholds
        if path is None:
            raise ConfigError(
                f"measure({name!r}): no thresholds file — testcases/thresholds.toml is not in "
                f"the rootdir {request.config.rootpath}; give --thresholds FILE")
        key = f'[{experiment}."{name}".{controller or "…"}]'
        thr = hil_session.thresholds.get((experiment, name, controller))
        if thr is None and not info:
            raise ConfigError(f"measure({name!r}): no limit for {key} in {path}: add the "
                              "entry (min and/or max, unit, why), or pass info=True if the "
                              "test asserts nothing on it")
        if thr is not None and info:
            raise ConfigError(f"measure({name!r}, info=True): {key} has a limit in {path} "
                              "— a limited measurement is judged: drop info=True")
        if thr is not None:
            hil_session.thresholds_used.setdefault(request.node.nodeid, set()).add(
                f"{experiment}.{name}.{controller}")
        if run is not None:
            hil_session.note_use([run])
        log = hil_session.logs.get(id(run)) if run is not None else None
        if log is not None and log.finished:
            raise ConfigError(
                f"measure({name!r}): the log of run {run.experiment} {run.case} {run.point} "
                f"{run.controller} was finished when the tests of the file that ran it were "
                "done, so this measurement could not be kept; measure a run in a test of the "
                "file that runs it (its runs are cached, not re-run, for other files)")
        # a value may come from any run the test read, not only ``run``
        reasons = list(dict.fromkeys([*getattr(run, "inconclusive", ()),
                                      *hil_session.inconclusive_reasons(request.node.nodeid)]))
        m = Measurement(name=name, value=float(value), unit=thr.unit if thr else unit,
                        limit=thr.limit if thr else None,
                        paper=paper_value(experiment, name, controller),
                        experiment=experiment, controller=controller,
                        why=thr.why if thr else "", note=note,
                        expected_fail=request.node.get_closest_marker("known_deviation")
                        is not None,
                        inconclusive="; ".join(reasons),
                        attachment=attachment)
        if log is not None:
            log.measurement(m)
        junit = {k: v for k, v in m.to_dict().items() if k != "attachment"}  # plots: log only
        request.node.user_properties.append((f"{experiment}.{name}.{controller}",
                                             json.dumps(junit)))
        return m

    return _measure


@pytest.fixture
def claim():
    """``claim(holds, measured)``: state a paper claim in a test marked
    ``@pytest.mark.known_deviation("…")``; ``measured`` is this run's numbers, which
    become the XFAIL reason when the claim is not met (hil.pytest_verdicts)."""
    from .pytest_verdicts import check_claim
    return check_claim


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
    unused = _unused_thresholds(config, hs)
    if unused and session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    config.stash[unused_key] = unused
    hs.book.finish({"exitstatus": int(session.exitstatus), "unused_thresholds": unused,
                    "thresholds_file": str(s.thresholds) if s.thresholds else None})
    if not s.session_dir.is_dir() or not any(s.session_dir.glob("*.mcap")):
        return
    try:
        from reports.report_page import write_report
        page = write_report([s.session_dir], s.report, title="PMSM HIL acceptance report")
        config.stash[report_key] = str(s.report)
        config.stash[verdict_key] = page.verdict
        from reports.latest import point_to_latest
        point_to_latest(s.runs_dir, s.session_dir, s.report)
    except (ImportError, HilError, OSError, ConfigError) as err:
        config.stash[report_key] = f"NOT written: {err}"


def _unused_thresholds(config, hs) -> list[str]:
    """Thresholds entries no test of this session used, where that means something.

    An entry counts as unused only for an experiment whose tests all ran and passed (or
    met their known deviation): a skipped, deselected, failed or errored test may be
    the one that uses it. When tests were picked by file, node id, -k, -m, --lf or
    --deselect, the selection is partial (another file may hold the test that uses an
    entry) and nothing is checked.
    """
    if hs.settings.thresholds is None or not hs.book.entries:
        return []
    opt = config.option
    picked_files = any(Path(str(a).split("::")[0]).is_file() for a in config.args)
    if picked_files or any("::" in str(a) for a in config.args) or \
            getattr(opt, "keyword", "") or \
            getattr(opt, "markexpr", "") or getattr(opt, "lf", False) or \
            getattr(opt, "deselect", None):
        return []
    complete = {e for e, cats in hs.book.categories_by_experiment.items()
                if cats <= {"passed", "xfailed"} and e not in hs.book.partial_experiments}
    return sorted(f"[{e}.\"{m}\".{c}]" for (e, m, c) in hs.thresholds
                  if e in complete and f"{e}.{m}.{c}" not in hs.book.thresholds_used)


report_key = pytest.StashKey[str]()
verdict_key = pytest.StashKey[str]()
unused_key = pytest.StashKey[list]()


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    hs = config.stash.get(session_key, None)
    if hs is None or hasattr(config, "workerinput"):
        return
    tr = terminalreporter
    inconclusive = tr.stats.get("inconclusive", [])
    if inconclusive:
        tr.write_sep("=", "INCONCLUSIVE (the bench broke its own contract: neither PASS "
                          "nor FAIL)", yellow=True)
        from .pytest_verdicts import reason_of
        for rep in inconclusive:
            tr.write_line(f"INCONCLUSIVE {rep.nodeid} - {reason_of(rep)}")
    unused = config.stash.get(unused_key, [])
    if unused:
        tr.write_sep("=", "thresholds entries no test used", red=True)
        tr.write_line(f"{hs.settings.thresholds}: {len(unused)} entr(y/ies) no test of "
                      "this session judged a measurement against — a typo in a key, or a "
                      "limit nobody checks; fix or remove them:")
        for key in unused:
            tr.write_line(f"  {key}")
    if report_key not in config.stash:
        return
    tr.write_sep("-", "HIL acceptance")
    tr.write_line(f"run logs (MCAP): {hs.settings.session_dir}")
    verdict = config.stash.get(verdict_key, "")
    tr.write_line(f"HTML report: {config.stash[report_key]}"
                  + (f" (verdict {verdict}; {hs.settings.runs_dir / 'report.html'} opens "
                     "the latest)" if verdict else ""))
