#!/usr/bin/env python
"""Plant and model-target benchmark: compile time, RK4 sub-step rate, E1 wall time.

Run from the repository root::

    python benchmarks/plant.py          # full run (≈ 30–60 s on 2 cores)
    python benchmarks/plant.py --quick  # shorter run, noisier numbers

It prints, from one run:

1. numba compile time of ``plant_rt.kernel.simulate_switching`` and of
   ``hil.targets.closed_loop.run_closed_loop``: the first call in a fresh subprocess whose
   ``NUMBA_CACHE_DIR`` is a new empty temporary directory (real compile), then the
   first call in a second subprocess on the same directory (cache load);
2. RK4 plant sub-steps per second: the numba kernel vs the plain-Python copy in
   ``benchmarks/plain_plant.py``, their ratio (target ≥ 50×), and the largest
   difference between their states (target < 1e-9);
3. wall time of E1 (15 000 periods, N2 = 100) on the model target for "aave" and
   "nmpsc", best of N, after compilation (target < 1 s each);
4. a one-line PASS/FAIL summary. Targets are reported, not asserted: the exit
   code is 0 unless something crashed.

Every numba cache this script uses lives in a temporary directory that is removed
at the end, so the repository's ``__pycache__`` folders are not touched.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if importlib.util.find_spec("plant_rt") is None:     # not pip-installed: use this checkout
    sys.path.insert(0, str(REPO))

from plain_plant import simulate_switching_plain  # noqa: E402  (benchmarks/ is sys.path[0])
from textout import rule as _rule, table as _table  # noqa: E402

TARGET_RATIO = 50.0
TARGET_E1_S = 1.0
TARGET_AGREE = 1e-9

# Child process for the compile-time measurements. It imports, then calls the
# function twice on tiny inputs (same argument types as the real runs below, so
# the cache entries it writes are the ones the main process loads).
_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy as np
kind = sys.argv[1]
if kind == "plant":
    from plant_rt.kernel import simulate_switching
    from plant_rt.params import PlantConfig
    t1 = time.perf_counter()
    prm = PlantConfig().as_array()
    x0 = np.zeros(4)
    seq = np.array([1, 0, 2, 7], dtype=np.int64)
    lt, lv = np.array([0.0, 1.0]), np.array([0.0, 1.0])
    rec = np.zeros((seq.size + 1, 4))
    def call():
        simulate_switching(prm, x0, seq, lt, lv, rec)
else:
    from hil.run.recorder import NR
    from hil.targets.closed_loop import run_closed_loop
    from hil.plan.experiments import EXPERIMENTS
    from hil.plan.run_plan import build_configs
    t1 = time.perf_counter()
    exp = EXPERIMENTS["E1"]
    plant, control = build_configs(exp, "aave", exp.points()[0], {"n2": 100})
    prm, c = plant.as_array(), control.as_array()
    theta_ref = exp.cases[0].reference.values(np.zeros(1))
    lt, lv = exp.cases[0].load.arrays()
    rec = np.zeros((1, NR))
    def call():
        run_closed_loop(prm, c, np.zeros(4), theta_ref, lt, lv, rec)
t2 = time.perf_counter()
call()
t3 = time.perf_counter()
call()
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_s": t3 - t2, "second_s": t4 - t3}))
"""


def _child(kind: str, cache_dir: Path) -> dict:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]]
                                                         if env.get("PYTHONPATH") else []))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _CHILD, kind], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"compile-time subprocess ({kind}) failed with code "
                           f"{proc.returncode}:\n{proc.stderr}")
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["process_s"] = total
    return out


def _switching_sequence(n: int, ts: float, f_hz: float = 20.0, every: int = 4) -> np.ndarray:
    """A deterministic open-loop drive: six-step field rotating at ``f_hz`` electrical.

    The active vector nearest the rotating reference angle is applied one period in
    ``every``; the other periods alternate V0 and V7, so all 8 states occur.
    """
    k = np.arange(n)
    sector = np.floor(2 * np.pi * f_hz * k * ts / (np.pi / 3) + 0.5).astype(np.int64) % 6
    zero = np.where(k % 2 == 0, 0, 7)
    return np.where(k % every == 0, sector + 1, zero).astype(np.int64)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="shorter run: fewer periods and repeats (numbers are noisier)")
    args = ap.parse_args(argv)
    if args.quick:
        n_numba, n_plain, repeats, e1_repeats = 5_000, 100, 2, 1
    else:
        n_numba, n_plain, repeats, e1_repeats = 20_000, 300, 3, 3

    t_start = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="plant-bench-numba-"))
    try:
        return _run(args, tmp, n_numba, n_plain, repeats, e1_repeats, t_start)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run(args, tmp: Path, n_numba: int, n_plain: int, repeats: int, e1_repeats: int,
         t_start: float) -> int:
    print(f"plant benchmark{' (--quick)' if args.quick else ''}: python "
          f"{platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs, "
          f"{platform.machine()}")

    # ---- 1. compile time (subprocesses, fresh cache dir, then the same dir again) --------
    _rule()
    print("1. numba compile time (first call in a fresh process; NUMBA_CACHE_DIR = new temp dir)")
    rows = []
    dirs = {}
    for kind, name in (("plant", "plant_rt.kernel.simulate_switching"),
                       ("loop", "hil.targets.closed_loop.run_closed_loop")):
        d = tmp / kind
        d.mkdir()
        dirs[kind] = d
        cold = _child(kind, d)
        warm = _child(kind, d)
        rows.append([name, f"{cold['first_s']:.2f}", f"{warm['first_s']:.3f}",
                     f"{cold['second_s'] * 1e6:.0f}", f"{cold['import_s']:.2f}"])
    _table(["function", "compile s", "cache load s", "2nd call µs", "import s"], rows, "lrrrr")
    print("  compile = first call, empty cache dir (includes the jitted callees); cache load = "
          "first call\n  in a second process on that dir; import = numpy + package "
          "import (numba compiles lazily).")

    # The main process loads what the children compiled: both cache dirs merged.
    main_cache = tmp / "main"
    shutil.copytree(dirs["plant"], main_cache)
    shutil.copytree(dirs["loop"], main_cache, dirs_exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = str(main_cache)

    import numba  # noqa: F401  (after NUMBA_CACHE_DIR is set)

    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.model import run_once
    from plant_rt.kernel import simulate_switching
    from plant_rt.load import LoadTable
    from plant_rt.params import PlantConfig

    # ---- 2. sub-steps per second: numba kernel vs plain Python -------------------------
    _rule()
    cfg = PlantConfig()
    prm = cfg.as_array()
    sub = cfg.substeps
    load = LoadTable((0.0, 0.01, 0.0153, 0.0153, 0.6), (0.0, 0.5, 0.5, 1.2, -0.4))
    load_t, load_v = load.arrays()
    x0 = np.zeros(4)
    seq = _switching_sequence(n_numba, cfg.ts_s)
    print(f"2. RK4 plant sub-steps per second (Ts = {cfg.ts_s * 1e6:g} µs, {sub} sub-steps/"
          f"period, six-step drive, ramp + step load)")

    rec = np.zeros((n_numba + 1, 4))
    simulate_switching(prm, x0, seq[:4], load_t, load_v, rec[:5])     # load from cache
    best_n = math.inf
    done = 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        done = simulate_switching(prm, x0, seq, load_t, load_v, rec)
        best_n = min(best_n, time.perf_counter() - t0)
    rate_n = done * sub / best_n

    seq_p = seq[:n_plain]
    best_p = math.inf
    rec_p, done_p = None, 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        rec_p, done_p = simulate_switching_plain(prm, x0, seq_p, load_t, load_v)
        best_p = min(best_p, time.perf_counter() - t0)
    rate_p = done_p * sub / best_p
    ratio = rate_n / rate_p

    rows = [["numba kernel", f"{done:,}", f"{done * sub:,}", f"{best_n * 1e3:.2f}",
             f"{1e9 / rate_n:,.0f}", f"{rate_n / 1e6:.2f} M"],
            ["plain Python", f"{done_p:,}", f"{done_p * sub:,}", f"{best_p * 1e3:.2f}",
             f"{1e9 / rate_p:,.0f}", f"{rate_p / 1e3:.1f} k"]]
    _table(["implementation", "periods", "sub-steps", f"best of {repeats} ms", "ns/sub-step",
            "sub-steps/s"], rows, "lrrrrr")
    print(f"  speed-up numba / plain: {ratio:,.0f}×  (target ≥ {TARGET_RATIO:g}×)")
    if done < n_numba or done_p < n_plain:
        print(f"  WARNING: a protection trip ended a run early (numba {done}/{n_numba}, "
              f"plain {done_p}/{n_plain})")

    rec_c = np.zeros((n_plain + 1, 4))
    done_c = simulate_switching(prm, x0, seq_p, load_t, load_v, rec_c)
    m = min(done_c, done_p)
    final_diff = np.abs(rec_c[m] - rec_p[m])
    traj_diff = float(np.max(np.abs(rec_c[: m + 1] - rec_p[: m + 1])))
    agree = bool(done_c == done_p and float(np.max(final_diff)) < TARGET_AGREE)
    print(f"  cross-check over {m} periods (numba vs plain): max |Δ| of final "
          f"[i_d, i_q, ω_e, θ_e] = {np.max(final_diff):.3g}\n"
          f"    per state: " + ", ".join(f"{v:.2g}" for v in final_diff)
          + f"; over the whole trajectory {traj_diff:.3g}  (target < {TARGET_AGREE:g})"
          + ("" if done_c == done_p else f"  PERIODS DIFFER: {done_c} vs {done_p}"))
    print(f"    final state: i_d = {rec_c[m, 0]:.4f} A, i_q = {rec_c[m, 1]:.4f} A, "
          f"ω_e = {rec_c[m, 2]:.3f} rad/s, θ_e = {rec_c[m, 3]:.4f} rad")

    # ---- 3. E1 on the model target --------------------------------------------------------
    _rule()
    exp = EXPERIMENTS["E1"]
    case, point = exp.cases[0], exp.points()[0]
    print(f"3. E1 wall time on the model target ({exp.duration_s:g} s = "
          f"{round(exp.duration_s / cfg.ts_s):,} periods, N2 = 100, best of {e1_repeats}, "
          f"after compilation)")
    e1 = {}
    rows = []
    for ctrl in ("aave", "nmpsc"):
        run_once(exp, case, point, ctrl, overrides={"n2": 100})        # load / compile
        walls, r = [], None
        for _ in range(e1_repeats):
            r = run_once(exp, case, point, ctrl, overrides={"n2": 100})
            walls.append(r.host_wall_s)
        best = min(walls)
        e1[ctrl] = best
        status = "ok" if r.complete else f"INCOMPLETE: {r.trip}"
        rows.append([ctrl, f"{r.periods_done:,}", f"{r.metrics.get('mean_horizon', math.nan):.2f}",
                     f"{best:.3f}", f"{best / max(r.periods_done, 1) * 1e6:.2f}",
                     f"{r.metrics.get('itae_pos', math.nan):.4f}", status])
    _table(["controller", "periods", "mean P", "wall s", "µs/period", "itae_pos", "run"],
           rows, "lrrrrrl")
    print(f"  wall = RunResult.host_wall_s (the closed-loop call only, metrics excluded); "
          f"mean P = mean\n  prediction horizon (AAVE shortens it, NMPSC keeps N2). "
          f"Target < {TARGET_E1_S:g} s each.")

    # ---- 4. summary ---------------------------------------------------------------------
    _rule()
    ok_ratio = ratio >= TARGET_RATIO
    ok_e1 = all(v < TARGET_E1_S for v in e1.values())
    verdict = "PASS" if (ok_ratio and ok_e1 and agree) else "FAIL"
    print(f"SUMMARY {verdict}: speed-up {ratio:,.0f}× (≥ {TARGET_RATIO:g}×: "
          f"{'PASS' if ok_ratio else 'FAIL'}); E1 N2=100 aave {e1['aave']:.3f} s, nmpsc "
          f"{e1['nmpsc']:.3f} s (< {TARGET_E1_S:g} s: {'PASS' if ok_e1 else 'FAIL'}); "
          f"numba = plain within {np.max(final_diff):.2g} "
          f"(< {TARGET_AGREE:g}: {'PASS' if agree else 'FAIL'})")
    print(f"(benchmark took {time.perf_counter() - t_start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
