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
core is as idle as in a serial run. Every test takes a turn
on one lock shared by the workers: shared for ordinary tests, exclusive for timing tests
(``flock``). A gate lock taken first gives a waiting timing test priority, so it is never
starved by the other worker's stream of ordinary tests.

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

MAX_WORKERS = 4
#: the modules whose fixtures take minutes (a whole default session printed; both PIL
#: builds under QEMU): handed out first, so they run side by side at the start instead
#: of one of them alone at the end
LONGEST_FIRST = ("tests/test_report_print.py", "tests/test_pil.py")
WORKERS_ENV = "HIL_SUITE_WORKERS"
LOCK_DIR_KEY = "hil_suite_lock_dir"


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
    config.pluginmanager.register(TurnController(), "hil-suite-turns-controller")


class TurnController:
    """On the xdist controller: one lock folder for the session, named to every worker."""

    def __init__(self) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="hil-suite-turns-"))

    def pytest_configure_node(self, node) -> None:
        node.workerinput[LOCK_DIR_KEY] = str(self.folder)

    def pytest_unconfigure(self, config) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)    # the workers have ended


class Turns:
    """On a worker: a shared turn for every test, an exclusive one for timing tests."""

    def __init__(self, folder: Path) -> None:
        self.gate = open(folder / "gate", "a+")
        self.turn = open(folder / "turn", "a+")

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items) -> None:
        items.sort(key=lambda item: item.nodeid.split("::")[0] not in LONGEST_FIRST)

    @pytest.hookimpl(wrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        alone = item.get_closest_marker("timing") is not None
        fcntl.flock(self.gate, fcntl.LOCK_EX)
        try:
            fcntl.flock(self.turn, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        finally:
            fcntl.flock(self.gate, fcntl.LOCK_UN)
        try:
            return (yield)
        finally:
            fcntl.flock(self.turn, fcntl.LOCK_UN)

    def pytest_unconfigure(self, config) -> None:
        self.gate.close()
        self.turn.close()


def take_turns(config) -> None:
    folder = getattr(config, "workerinput", {}).get(LOCK_DIR_KEY)
    if folder:
        config.pluginmanager.register(Turns(Path(folder)), "hil-suite-turns")
