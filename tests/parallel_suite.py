"""The whole suite on every core, with the tests that depend on the host's timing alone.

``pytest`` with no paths (the README's second command) runs ``tests/`` and ``testcases/``
on pytest-xdist workers, one per CPU (at most ``MAX_WORKERS``), each test file on one
worker (``--dist loadfile``: a module's fixtures, such as a firmware build or a whole
default session, are made once). The gain is small on two cores (750 s serial, 687 s
on two workers, docs/performance.md): most tests are a bench and a DUT process handing
each period to each other, and two such pairs get in each other's way.

A test whose outcome depends on the host keeping time (a real-time run, a late-period
count, a CPU claim, a DUT that must answer within a short response time-out) is marked
``@pytest.mark.timing``: it runs while no other test runs on any worker, so the other
core is as idle as in a serial run. Every test takes a turn on one lock shared by the
workers: shared for ordinary tests, exclusive for timing tests (``flock``). A gate lock
taken first gives a waiting timing test priority, so it is never starved by the other
worker's stream of ordinary tests.

The timing tests of every file form one work unit of their own, handed out first
(:class:`TimingApartScheduling`), and the exclusive turn is held from the first of them
to the last. Spread over their files, each timing test waited for whatever the other
worker was running to end — up to the four minutes of the printed default session — and
that worker stood still meanwhile: 211 s of waiting in one 915 s run. Together, the wait
happens once, at the start, behind one short test.

Not distributed when paths, ``-n``, ``--hil`` or ``--bench`` are given (a lab's own
board must never be opened by two workers), nor with ``HIL_SUITE_WORKERS=0``.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from xdist.scheduler import LoadScopeScheduling

MAX_WORKERS = 4
#: the modules that take longest (seconds under two workers, 22 December: the printed
#: default session 255, E9 45, test_one_recorder 37, test_campaign 100, test_conformance
#: 125, E5 40, E3 30, test_pil 40), handed out right after the timing tests, longest
#: first: what is left for the end are short files, and the two workers finish together
LONGEST_FIRST = ("tests/test_report_print.py", "tests/test_conformance.py",
                 "tests/test_campaign.py", "testcases/test_e9_sensing_map.py",
                 "testcases/test_e5_parameter_mismatch.py", "tests/test_pil.py",
                 "tests/test_one_recorder.py", "testcases/test_e3_weighting_sensitivity.py")
WORKERS_ENV = "HIL_SUITE_WORKERS"
LOCK_DIR_KEY = "hil_suite_lock_dir"
#: the work unit of all timing tests (:class:`TimingApartScheduling`)
TIMING_UNIT = "timing tests"
#: in the lock folder: the timing tests' node ids, one per line, as the workers collected
#: them (the controller collects nothing itself)
TIMING_IDS_FILE = "timing-tests"


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:                      # not Linux
        return os.cpu_count() or 1


def suite_workers(config) -> int:
    """How many xdist workers the whole suite gets (0: run it in this process)."""
    if not config.pluginmanager.hasplugin("xdist") or hasattr(config, "workerinput"):
        return 0
    o = config.option
    if o.numprocesses is not None or o.tx or getattr(o, "dist", "no") != "no":
        return 0                                # the user chose
    if config.args_source != pytest.Config.ArgsSource.TESTPATHS:
        return 0                                # a file or folder of the user's choice
    if getattr(o, "hil", False) or getattr(o, "bench", None) or o.usepdb:
        return 0
    if (given := os.environ.get(WORKERS_ENV)) is not None:
        try:
            n = int(given)
        except ValueError:
            raise pytest.UsageError(f"{WORKERS_ENV}={given!r}: give a number of workers "
                                    "(0 runs the suite in one process)") from None
        return n if n >= 2 else 0
    n = min(_cpus(), MAX_WORKERS)
    return n if n >= 2 else 0


def distribute(config) -> None:
    """Turn the suite's own run into an xdist run (before xdist reads its options)."""
    n = suite_workers(config)
    if not n:
        return
    config.option.numprocesses = n
    config.option.dist = "loadfile"
    # in the order of the collection (suite_order), not xdist's default of the files
    # with most tests first, which had put the longest files anywhere
    config.option.loadscopereorder = False
    config.pluginmanager.register(TurnController(), "hil-suite-turns-controller")


def is_timing(item) -> bool:
    return item.get_closest_marker("timing") is not None


def suite_order(item) -> tuple[int, int]:
    """Timing tests first, then the longest files (:data:`LONGEST_FIRST`), then the rest;
    a stable sort keeps each file's own order within its place."""
    if is_timing(item):
        return (0, 0)
    path = item.nodeid.split("::")[0]
    if path in LONGEST_FIRST:
        return (1, LONGEST_FIRST.index(path))
    return (2, 0)


class TimingApartScheduling(LoadScopeScheduling):
    """``--dist loadfile`` (a file's tests on one worker, its module fixtures made once),
    except that every timing test, whatever its file, belongs to one work unit: the timing
    tests run back to back on one worker while it holds the exclusive turn."""

    def __init__(self, config, log, folder: Path) -> None:
        super().__init__(config, log)
        self.folder = folder
        self._timing: frozenset[str] | None = None

    def timing_ids(self) -> frozenset[str]:
        if self._timing is None:        # read once, when the workers have all collected
            try:
                text = (self.folder / TIMING_IDS_FILE).read_text(encoding="utf-8")
            except FileNotFoundError:   # no worker wrote it: plain loadfile
                text = ""
            self._timing = frozenset(text.split("\n")) - {""}
        return self._timing

    def _split_scope(self, nodeid: str) -> str:
        if nodeid in self.timing_ids():
            return TIMING_UNIT
        return nodeid.split("::", 1)[0]


class TurnController:
    """On the xdist controller: one lock folder for the session, named to every worker,
    and the scheduler that keeps the timing tests together."""

    def __init__(self) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="hil-suite-turns-"))

    def pytest_configure_node(self, node) -> None:
        node.workerinput[LOCK_DIR_KEY] = str(self.folder)

    @pytest.hookimpl(tryfirst=True)      # before xdist's own, which would answer loadfile
    def pytest_xdist_make_scheduler(self, config, log):
        return TimingApartScheduling(config, log, self.folder)

    def pytest_unconfigure(self, config) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)    # the workers have ended


class Turns:
    """On a worker: a shared turn for every test, an exclusive one for timing tests, kept
    from one timing test to the next when they follow each other."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.gate = open(folder / "gate", "a+")
        self.turn = open(folder / "turn", "a+")
        self.held_alone = False

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items) -> None:
        items.sort(key=suite_order)
        ids = "".join(f"{item.nodeid}\n" for item in items if is_timing(item))
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".timing-")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(ids)
        os.replace(tmp, self.folder / TIMING_IDS_FILE)   # every worker writes the same

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        alone = is_timing(item)
        if not (alone and self.held_alone):
            fcntl.flock(self.gate, fcntl.LOCK_EX)
            try:
                fcntl.flock(self.turn, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
            finally:
                fcntl.flock(self.gate, fcntl.LOCK_UN)
        self.held_alone = alone
        try:
            return (yield)
        finally:
            if not (alone and nextitem is not None and is_timing(nextitem)):
                fcntl.flock(self.turn, fcntl.LOCK_UN)
                self.held_alone = False

    def pytest_unconfigure(self, config) -> None:
        self.gate.close()
        self.turn.close()


def take_turns(config) -> None:
    folder = getattr(config, "workerinput", {}).get(LOCK_DIR_KEY)
    if folder:
        config.pluginmanager.register(Turns(Path(folder)), "hil-suite-turns")
