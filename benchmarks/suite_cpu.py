#!/usr/bin/env python
"""Where the whole suite's time goes: CPU seconds per test file, from one run.

Run from the repository root::

    python benchmarks/suite_cpu.py              # the whole `pytest`, ≈ 13–15 min on 2 cores
    python benchmarks/suite_cpu.py tests/test_cli.py   # the same for the paths given

The suite runs as the README's second command runs it (pytest-xdist workers,
tests/parallel_suite.py) with ``HIL_SUITE_CPU_LOG`` set: tests/conftest.py writes, per
test, its wall time and the CPU seconds of the worker and of the children it reaped (the
DUT processes, pytester sessions and CLI runs it started). Printed: the run's wall time,
the total CPU and the floor it sets on this many cores (CPU / cores: no schedule can
finish sooner), the share of the timing tests (run alone), and the files by CPU. Wall
times under two workers are inflated by each other's load; CPU seconds are not, which is
why the files are ranked by CPU.

Numbers only: nothing is asserted.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str]) -> int:
    log = Path(tempfile.mkdtemp(prefix="suite-cpu-")) / "cpu.jsonl"
    env = {**os.environ, "HIL_SUITE_CPU_LOG": str(log)}
    env.setdefault("NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / "numba-cache"))
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *argv], cwd=ROOT, env=env, capture_output=True, text=True)
    wall_s = time.monotonic() - t0
    summary = [ln for ln in proc.stdout.splitlines() if " in " in ln and "passed" in ln]
    rows = [json.loads(ln) for ln in log.read_text(encoding="utf-8").splitlines()] \
        if log.exists() else []
    if not rows:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        return 1
    timing = timing_ids(argv, env)
    cores = len(os.sched_getaffinity(0))
    cpu = sum(r["self_cpu_s"] + r["children_cpu_s"] for r in rows)
    print(f"pytest {' '.join(argv) or '(the whole suite)'}: {summary[-1] if summary else '?'}")
    print(f"wall {wall_s:.0f} s; CPU of the tests {cpu:.0f} s (workers "
          f"{sum(r['self_cpu_s'] for r in rows):.0f} s, their children "
          f"{sum(r['children_cpu_s'] for r in rows):.0f} s) → floor on {cores} cores "
          f"{cpu / cores:.0f} s; wall / floor {wall_s / (cpu / cores):.2f}")
    alone = [r for r in rows if r["nodeid"] in timing]
    print(f"timing tests (run alone): {len(alone)}, wall {sum(r['wall_s'] for r in alone):.0f}"
          f" s, CPU {sum(r['self_cpu_s'] + r['children_cpu_s'] for r in alone):.0f} s")
    by_file: dict[str, list] = collections.defaultdict(lambda: [0, 0.0, 0.0])
    for r in rows:
        f = by_file[r["nodeid"].split("::")[0]]
        f[0] += 1
        f[1] += r["self_cpu_s"] + r["children_cpu_s"]
        f[2] += r["wall_s"]
    print(f"\n{'CPU s':>7} {'share':>6} {'wall s':>7} {'tests':>5}  file")
    for name, (n, c, w) in sorted(by_file.items(), key=lambda kv: -kv[1][1])[:25]:
        print(f"{c:7.1f} {c / cpu:6.1%} {w:7.1f} {n:5d}  {name}")
    return 0


def timing_ids(argv, env) -> set[str]:
    """The node ids of the timing tests, as collected (``-m timing``)."""
    out = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m",
                          "timing", "-p", "no:cacheprovider", *argv], cwd=ROOT,
                         env={**env, "HIL_SUITE_WORKERS": "0"}, capture_output=True,
                         text=True).stdout
    return {ln.strip() for ln in out.splitlines() if "::" in ln}


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
