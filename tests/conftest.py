"""Shared fixtures: every test must leave no child process behind.

Every process the tests start (pytester sessions, DUT programs, the CLI) shares this
session's numba cache: pytester points ``HOME`` at a fresh directory per test, and the
default cache lives under ``~/.cache`` (plant_rt/numba_cache.py), so without
``NUMBA_CACHE_DIR`` each pytester session compiled every kernel again (9 s instead
of 0.7 s per session, minutes over the suite).
"""

pytest_plugins = ["pytester"]

import os
import time

import pytest

from helpers import child_processes
from parallel_suite import distribute, take_turns
from plant_rt.numba_cache import cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(cache_dir().parent))


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config):
    """The whole suite on pytest-xdist workers (tests/parallel_suite.py says when)."""
    distribute(config)


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "timing: the outcome depends on the host keeping time (real time, late "
                   "periods, CPU claims, a DUT's answer within a short time-out): under "
                   "pytest-xdist no other test runs meanwhile")
    take_turns(config)


#: ``HIL_SUITE_CPU_LOG=FILE``: one JSON line per test (node id, worker, wall seconds, CPU
#: seconds of the test process and of the children it reaped: DUTs, pytester sessions,
#: CLI runs); benchmarks/suite_cpu.py runs the suite with it and sums it up
CPU_LOG_ENV = "HIL_SUITE_CPU_LOG"


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    path = os.environ.get(CPU_LOG_ENV)
    if not path:
        return (yield)
    import json
    import resource

    def cpu(who):
        r = resource.getrusage(who)
        return r.ru_utime + r.ru_stime
    t0, own0, kids0 = time.monotonic(), cpu(resource.RUSAGE_SELF), \
        cpu(resource.RUSAGE_CHILDREN)
    try:
        return (yield)
    finally:
        line = json.dumps({"nodeid": item.nodeid,
                           "worker": os.environ.get("PYTEST_XDIST_WORKER", "-"),
                           "wall_s": time.monotonic() - t0,
                           "self_cpu_s": cpu(resource.RUSAGE_SELF) - own0,
                           "children_cpu_s": cpu(resource.RUSAGE_CHILDREN) - kids0})
        with open(path, "a", encoding="utf-8") as f:   # one short append per test
            f.write(line + "\n")


#: the pytest sessions the tests start hold no property-based test, and hypothesis's
#: pytest plugin costs each of them ≈ 1 s of CPU at start-up (a one-test session: 2.0 s
#: with it, 0.9 s without, measured 22 December); this process keeps it (test_fuzz.py)
NO_HYPOTHESIS = ("-p", "no:hypothesispytest")


@pytest.fixture(autouse=True, scope="session")
def child_pytest_sessions_without_hypothesis():
    """Sessions started as plain subprocesses (the printed default session) read
    ``PYTEST_ADDOPTS``; pytester clears it, so :func:`pytester` passes the option."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTEST_ADDOPTS", " ".join(NO_HYPOTHESIS), prepend=" ")
        yield


@pytest.fixture
def pytester(pytester):
    """pytester, whose subprocess sessions start without hypothesis's plugin."""
    run = pytester.runpytest_subprocess

    def runpytest_subprocess(*args, **kwargs):
        return run(*NO_HYPOTHESIS, *args, **kwargs)
    pytester.runpytest_subprocess = runpytest_subprocess
    return pytester


@pytest.fixture(autouse=True, scope="session")
def cli_sessions_out_of_the_checkout(tmp_path_factory):
    """Every ``hil run`` a test makes (in-process or as a child) writes its session under a
    temporary folder, not the checkout's runs/: a test must never move ``runs/latest``
    off the acceptance session of the same ``pytest``."""
    os.environ["HIL_RUNS_DIR"] = str(tmp_path_factory.mktemp("hil-run-sessions"))
    yield
    os.environ.pop("HIL_RUNS_DIR", None)


def child_pids() -> set[int]:
    return set(child_processes())


@pytest.fixture(autouse=True)
def no_leaked_children():
    before = child_pids()
    yield
    deadline = time.monotonic() + 2.0
    while (leaked := child_pids() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not leaked, f"test left child processes behind: {sorted(leaked)}"
