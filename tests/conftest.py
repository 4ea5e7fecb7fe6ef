"""Shared fixtures: every test must leave no child process behind."""

pytest_plugins = ["pytester"]

import os
import time

import pytest


def child_pids() -> set[int]:
    me = os.getpid()
    out = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == me and fields[0] != "Z":
            out.add(int(entry))
    return out


@pytest.fixture(autouse=True)
def no_leaked_children():
    before = child_pids()
    yield
    deadline = time.monotonic() + 2.0
    while (leaked := child_pids() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not leaked, f"test left child processes behind: {sorted(leaked)}"
