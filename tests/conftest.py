"""Shared fixtures: every test must leave no child process behind."""

pytest_plugins = ["pytester"]

import time

import pytest

from helpers import child_processes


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
