"""MCAP logging overhead: how much a run log costs, measured in one run.

    python benchmarks/logging_overhead.py [--quick]

Prints (1) the cost of writing a whole run's log per period (model target, after the
run), and (2) an emulated lockstep run with live logging against the same run without
a log — the ratio is the overhead the bench loop sees. Numbers only, no asserts.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

try:
    import hil  # noqa: F401
except ImportError:  # running from a checkout without pip install -e
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hil.plan.experiments import EXPERIMENTS
from hil.run.log_run import finish_run_log, start_run_log, write_run_log
from hil.run.recorder import RECORD_COLUMNS
from hil.plan.run_plan import plan_run
from hil.targets.emulated import EmulatedTarget
from hil.targets.model import run_once


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    e1 = EXPERIMENTS["E1"]
    exp = dataclasses.replace(e1, duration_s=0.5 if args.quick else 1.5)

    r = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    best = float("inf")
    for i in range(3):
        t0 = time.perf_counter()
        write_run_log(r, exp, tmp / f"m{i}.mcap").finish()
        best = min(best, time.perf_counter() - t0)
    size = (tmp / "m0.mcap").stat().st_size
    print(f"1. write a whole run log (model target, {r.periods_done:,} periods, "
          f"{len(RECORD_COLUMNS)} arrays): "
          f"{best * 1e3:.1f} ms = {best / r.periods_done * 1e6:.2f} µs/period, "
          f"{size / 1e6:.2f} MB ({size / r.periods_done:.0f} B/period, zstd)")
    print(f"   the run itself took {r.host_wall_s * 1e3:.1f} ms in numba")

    short = dataclasses.replace(e1, duration_s=0.3 if args.quick else 1.0)
    plan = plan_run(short, short.cases[0], short.points()[0], "aave")
    target = EmulatedTarget()
    rows = []
    for rep in range(2):
        for logged in (False, True):
            log = start_run_log(plan, target, tmp / f"live{rep}.mcap") if logged else None
            res = target.run(plan, log=log)
            if log is not None:
                finish_run_log(log, res).finish()
            rows.append((logged, res.host_wall_s, res.periods_done))
    plain = min(w for lg, w, _ in rows if not lg)
    live = min(w for lg, w, _ in rows if lg)
    n = rows[0][2]
    print(f"2. emulated lockstep, serial pty, {n:,} periods (best of 2): without log "
          f"{plain:.2f} s ({plain / n * 1e6:.0f} µs/period), with live log {live:.2f} s "
          f"({live / n * 1e6:.0f} µs/period): overhead {100 * (live / plain - 1):+.1f} %")
    print("   (live logging writes blocks every 1000 periods inside the loop; run-to-run "
          "noise on a shared 2-core machine is a few %)")
    for f in tmp.iterdir():
        f.unlink()
    os.rmdir(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
