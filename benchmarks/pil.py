"""PIL lockstep speed: ms per period over QEMU's USART1, the semihosting link, and the
Cortex-M7 board; and the paper's suite on ``--target pil``.

    python benchmarks/pil.py [--seconds 0.5]
    python benchmarks/pil.py --suite          # + pytest testcases --target pil -n 2:
                                              #   fixed on both boards, float on the M7
                                              #   (≈ 10 min)

For each numeric (fixed, float) it runs the same E7 plan (AAVE, realistic sensing) on
``--target pil`` with each of the STM32F405 (Cortex-M4F) build's two bench links
(``PMSM_PIL_LINK``: ``usart``, the one-byte UART QEMU feeds a byte per main-loop turn,
and ``semihosting``, a whole period per SYS_READ), on the MPS2 AN500 board
(``PMSM_PIL_BOARD=mps2-an500``: a Cortex-M7 whose double-precision FPU runs the float
build's binary64, semihosting link), and on ``--target sil`` (the host build) for scale,
in one run, on this machine. It prints ms per lockstep period, the speed-up, the ratio
to SIL, whether the switching digests are equal, and the firmware's own per-step
instruction counts (max and min over the run, from its counters line at STOP), which
must not depend on the link (the M7's differ: another instruction set and FPU; its
SysTick counts 40 instructions a tick). ``--suite`` then times ``pytest testcases
--target pil --sil-numeric <numeric> -n 2`` (every experiment, E3 and E5 included): the
fixed build on both boards and the float build on the M7 (on the M4F it takes over an
hour), and prints pytest's summary line. Exit 0 whatever the numbers (non-zero only
on a crash).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
try:
    import plant_rt  # noqa: F401
except ImportError:             # a plain checkout: the repository root on the path
    sys.path.insert(0, str(ROOT))

from drivers.protocol import Command, Control                          # noqa: E402
from hil.plan.experiments import EXPERIMENTS                           # noqa: E402
from hil.plan.run_plan import plan_run                                 # noqa: E402
from hil.targets import pil_build                                      # noqa: E402
from hil.targets.factory import TargetRequest, open_target             # noqa: E402

#: the goal of the speed issue: a PIL period at most this many times a SIL one
GOAL_RATIO_TO_SIL = 2.8


def run_once(kind: str, numeric: str, plan, warm_plan, link: str | None = None,
             board: str | None = None) -> dict:
    """One timed run (after a short warm-up run on the same DUT); the counters line."""
    if link:
        os.environ[pil_build.LINK_ENV] = link
    if board:
        os.environ[pil_build.BOARD_ENV] = board
    target = open_target(TargetRequest(kind=kind, sil_numeric=numeric, timing="lockstep"))
    counters = ""
    try:
        target.run(warm_plan)
        t0 = time.perf_counter()
        r = target.run(plan)
        wall = time.perf_counter() - t0
        dut = target.kept_dut
        if kind == "pil" and dut is not None:
            dut.link.send(Control(command=Command.STOP))
            dut.proc.wait(timeout=30)
            lines = [s for s in dut.stderr_tail(4000).splitlines() if "step_insns" in s]
            counters = lines[-1] if lines else ""
    finally:
        target.close()
        os.environ.pop(pil_build.LINK_ENV, None)
        os.environ.pop(pil_build.BOARD_ENV, None)
    words = dict(w.split("=", 1) for w in counters.split() if "=" in w)
    return {"ms": 1e3 * wall / max(r.periods_done, 1), "digest": r.switching_digest,
            "complete": r.complete, "max": words.get("step_insns_max"),
            "min": words.get("step_insns_min")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=0.5,
                    help="E7 run length in seconds of plant time (default 0.5: 5000 periods)")
    ap.add_argument("--suite", action="store_true",
                    help="also time pytest testcases --target pil -n 2 (fixed on both "
                         "boards, float on the M7)")
    args = ap.parse_args(argv)
    why = pil_build.unavailable_reason()
    if why:
        print(f"benchmarks/pil.py: {why}")
        return 0
    e7 = dataclasses.replace(EXPERIMENTS["E7"], duration_s=args.seconds)
    plan = plan_run(e7, e7.cases[0], e7.points()[0], "aave")
    warm = plan_run(dataclasses.replace(e7, duration_s=0.01), e7.cases[0], e7.points()[0],
                    "aave")
    print(f"E7 aave, {plan.periods} lockstep periods per run, this machine "
          f"({os.cpu_count()} CPUs)\n")
    print(f"{'numeric':8} {'board, link':28} {'ms/period':>10} {'vs usart':>9} {'vs sil':>8} "
          f"{'digest = sil':>13} {'step insns max/min':>20}")
    for numeric in ("fixed", "float"):
        sil = run_once("sil", numeric, plan, warm)
        usart = run_once("pil", numeric, plan, warm, "usart")
        semi = run_once("pil", numeric, plan, warm, "semihosting")
        m7 = run_once("pil", numeric, plan, warm, "semihosting", M7)
        for name, row in (("sil (host)", sil), ("M4F, usart", usart),
                          ("M4F, semihosting", semi), ("M7 (mps2-an500), semihosting", m7)):
            same = "—" if row is sil else ("yes" if row["digest"] == sil["digest"] else "NO")
            insns = f"{row['max']}/{row['min']}" if row["max"] else "—"
            print(f"{numeric:8} {name:28} {row['ms']:10.3f} {usart['ms'] / row['ms']:8.1f}x "
                  f"{row['ms'] / sil['ms']:7.2f}x {same:>13} {insns:>20}")
        for name, row in (("M4F semihosting", semi), ("M7", m7)):
            verdict = "PASS" if row["ms"] / sil["ms"] <= GOAL_RATIO_TO_SIL and \
                row["digest"] == sil["digest"] else "FAIL"
            print(f"{numeric}: {name} {usart['ms'] / row['ms']:.1f}x faster than usart, "
                  f"{row['ms'] / sil['ms']:.2f}x SIL (goal ≤ {GOAL_RATIO_TO_SIL}x, equal "
                  f"digests): {verdict}")
        print()
    if args.suite:
        print("pytest testcases --target pil --sil-numeric <numeric> -n 2 (every experiment):")
        for board, numeric in ((None, "fixed"), (M7, "float"), (M7, "fixed")):
            wall, line = suite_time(numeric, board)
            print(f"  {board or pil_build.MACHINE:14} {numeric:6} {wall / 60:5.1f} min  "
                  f"{line}", flush=True)
        print(f"  {pil_build.MACHINE:14} float  not run: software double at N2 = 100 takes "
              "4-8 ms a period there (over an hour; docs/firmware.md)")
    return 0


#: the second board's QEMU machine
M7 = "mps2-an500"


def suite_time(numeric: str, board: str | None) -> tuple[float, str]:
    """``pytest testcases --target pil`` on two workers, in a runs folder of its own:
    the wall time and pytest's summary line."""
    env = {**os.environ, **({pil_build.BOARD_ENV: board} if board else {})}
    env.pop(pil_build.LINK_ENV, None)
    with tempfile.TemporaryDirectory(prefix="pil-suite-") as runs:
        env["HIL_RUNS_DIR"] = runs
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "pytest", "testcases", "--target", "pil",
                               "--sil-numeric", numeric, "-n", "2", "-q",
                               "-p", "no:cacheprovider", "--runs-dir", runs],
                              cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    lines = [ln for ln in proc.stdout.splitlines() if " in " in ln and "passed" in ln]
    return wall, (lines[-1].strip("= ") if lines else f"exit {proc.returncode}: "
                  + proc.stdout[-300:])


if __name__ == "__main__":
    sys.exit(main())
