"""Scale-out speed-ups on this machine, measured in one run (numbers, no asserts).

    python benchmarks/parallel.py [--quick]

1. E6 (Table 4 grid: 9 λ pairs × 2 controllers) on the model target: serial vs
   in-process threads (the closed-loop kernel runs without the GIL).
2. The same E6 grid as a pytest session: `pytest testcases/test_e6… -n 0` vs `-n 2`.
   xdist distributes test *files* (``--dist loadfile``, set by the plugin, because an
   experiment is a module-scoped fixture), so one sweep file cannot speed up: printed
   to show it, not hidden.
3. The whole `pytest testcases` session on the emulated target: `-n 0` vs `-n 2` (files
   spread over two workers, each with its own pty and DSP process). Skipped with --quick.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
try:
    import hil  # noqa: F401
except ImportError:
    sys.path.insert(0, str(ROOT))

from hil.plan.experiments import EXPERIMENTS
from hil.session.sweep import run_experiment


def best_of(fn, n=3):
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def pytest_wall(args) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "pytest", *args, "-q", "-p",
                              "no:cacheprovider", "--runs-dir", tmp], cwd=ROOT,
                             capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if out.returncode not in (0,):
        print(out.stdout[-2000:], out.stderr[-2000:])
    return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    print(f"parallel benchmark: {os.cpu_count()} CPUs, python {sys.version.split()[0]}")
    e6 = EXPERIMENTS["E6"]
    run_experiment(e6, workers=2)          # compile / load the kernels first
    serial = best_of(lambda: run_experiment(e6))
    threaded = best_of(lambda: run_experiment(e6, workers=os.cpu_count() or 2))
    print(f"1. E6 grid, model target, in-process: serial {serial:.3f} s, "
          f"{os.cpu_count()} threads {threaded:.3f} s → speed-up {serial / threaded:.2f}×")
    e6_file = "testcases/test_e6_servo_stiffness.py"
    n0 = pytest_wall([e6_file, "--target", "model"])
    n2 = pytest_wall([e6_file, "--target", "model", "-n", "2"])
    print(f"2. E6 as a pytest session, model target: -n 0 {n0:.1f} s, -n 2 {n2:.1f} s → "
          f"{n0 / n2:.2f}× (one file stays on one worker; the start-up of two workers costs)")
    if not args.quick:
        s0 = pytest_wall(["testcases"])
        s2 = pytest_wall(["testcases", "-n", "2"])
        print(f"3. pytest testcases, emulated target (pty, lockstep): -n 0 {s0:.0f} s, "
              f"-n 2 {s2:.0f} s → speed-up {s0 / s2:.2f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())
