"""PIL lockstep speed: ms per period over QEMU's USART1 against the semihosting link.

    python benchmarks/pil.py [--seconds 0.5]

For each numeric (fixed, float) it runs the same E7 plan (AAVE, realistic sensing) on
``--target pil`` with each of the PIL build's two bench links (``PMSM_PIL_LINK``:
``usart``, the one-byte UART QEMU feeds a byte per main-loop turn, and ``semihosting``,
a whole period per SYS_READ), and on ``--target sil`` (the host build) for scale, in one
run, on this machine. It prints ms per lockstep period, the speed-up, the ratio to SIL,
whether the switching digests are equal, and the firmware's own per-step instruction
counts (max and min over the run, from its counters line at STOP), which must not
depend on the link. Exit 0 whatever the numbers (non-zero only on a crash).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

try:
    import plant_rt  # noqa: F401
except ImportError:             # a plain checkout: the repository root on the path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drivers.protocol import Command, Control                          # noqa: E402
from hil.plan.experiments import EXPERIMENTS                           # noqa: E402
from hil.plan.run_plan import plan_run                                 # noqa: E402
from hil.targets import pil_build                                      # noqa: E402
from hil.targets.factory import TargetRequest, open_target             # noqa: E402

#: the goal of the speed issue: a PIL period at most this many times a SIL one
GOAL_RATIO_TO_SIL = 2.8


def run_once(kind: str, numeric: str, plan, warm_plan, link: str | None = None) -> dict:
    """One timed run (after a short warm-up run on the same DUT); the counters line."""
    if link:
        os.environ[pil_build.LINK_ENV] = link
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
    words = dict(w.split("=", 1) for w in counters.split() if "=" in w)
    return {"ms": 1e3 * wall / max(r.periods_done, 1), "digest": r.switching_digest,
            "complete": r.complete, "max": words.get("step_insns_max"),
            "min": words.get("step_insns_min")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=0.5,
                    help="E7 run length in seconds of plant time (default 0.5: 5000 periods)")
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
    print(f"{'numeric':8} {'link':12} {'ms/period':>10} {'vs usart':>9} {'vs sil':>8} "
          f"{'digest = usart':>15} {'step insns max/min':>20}")
    for numeric in ("fixed", "float"):
        sil = run_once("sil", numeric, plan, warm)
        usart = run_once("pil", numeric, plan, warm, "usart")
        semi = run_once("pil", numeric, plan, warm, "semihosting")
        for name, row in (("sil (host)", sil), ("usart", usart), ("semihosting", semi)):
            same = "—" if name == "sil (host)" else (
                "yes" if row["digest"] == usart["digest"] == sil["digest"] else "NO")
            insns = f"{row['max']}/{row['min']}" if row["max"] else "—"
            print(f"{numeric:8} {name:12} {row['ms']:10.3f} {usart['ms'] / row['ms']:8.1f}x "
                  f"{row['ms'] / sil['ms']:7.2f}x {same:>15} {insns:>20}")
        verdict = "PASS" if semi["ms"] / sil["ms"] <= GOAL_RATIO_TO_SIL and \
            semi["digest"] == usart["digest"] else "FAIL"
        print(f"{numeric}: semihosting {usart['ms'] / semi['ms']:.1f}x faster than usart, "
              f"{semi['ms'] / sil['ms']:.2f}x SIL (goal ≤ {GOAL_RATIO_TO_SIL}x, equal "
              f"digests): {verdict}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
