"""One 64-run campaign four ways, measured in one run (numbers, no asserts).

    python benchmarks/campaign.py [--draws 32] [--experiment E1]

The campaign is ``hil run E1 --campaign 32 --target model`` (32 draws × 2 controllers =
64 runs, each with its MCAP log), made

1. serially, in the hil process (``--campaign-workers 0``);
2. on a local Dask cluster of 1 worker process (``--campaign-workers 1``);
3. on a local Dask cluster of 2 worker processes (``--campaign-workers 2``);
4. through a ``dask scheduler`` and two ``dask worker`` processes started from the
   command line on localhost (``--scheduler tcp://127.0.0.1:PORT``).

Each in its own empty runs folder, so nothing comes from the result cache. Printed: the
campaign's own time (from its first plan to its last log, as ``hil run`` reports it),
the whole command's wall time (start-up, cluster start, report included), runs/s,
the scaling efficiency against the serial campaign (runs/s ÷ (serial runs/s × workers)),
and whether all four gave the same digests, run for run, and the same statistics.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def campaign(tmp: Path, name: str, draws: int, exp: str, *extra: str) -> dict:
    runs = tmp / name
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "hil.cli", "run", exp, "--target", "model",
                        "--campaign", str(draws), "--runs-dir", str(runs), "--json", *extra],
                       capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1, 4):
        sys.exit(f"{name}: hil run exited {p.returncode}:\n{p.stderr[-3000:]}")
    doc = json.loads(p.stdout)
    c = doc["campaign"]
    return {"name": name, "wall_s": wall, "campaign_s": c["elapsed_s"],
            "first_s": c["first_result_s"],
            "runs": len(doc["runs"]), "ran": doc["campaign"]["ran"],
            "digests": [(r["draw"], r["controller"], r["switching_digest"])
                        for r in doc["runs"]],
            "stats": (doc["statistics"], doc["gains"])}


def dask_cli() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    if not exe.is_file():
        sys.exit(f"no `dask` command beside {sys.executable}: pip install -e .")
    return [str(exe)]


def with_cli_cluster(tmp: Path, fn):
    """A `dask scheduler` and two `dask worker` processes on localhost around ``fn``."""
    from distributed import Client
    sched = tmp / "scheduler.json"
    procs = [subprocess.Popen(dask_cli() + ["scheduler", "--host", "127.0.0.1", "--port", "0",
                                            "--no-dashboard", "--scheduler-file", str(sched)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp)]
    try:
        deadline = time.monotonic() + 60
        while not sched.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(sched.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen(
                dask_cli() + ["worker", address, "--nthreads", "1", "--no-dashboard",
                              "--local-directory", str(tmp)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp))
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=120)
        return fn(address)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=30)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=32, help="draws (runs = draws × 2)")
    ap.add_argument("--experiment", default="E1")
    args = ap.parse_args(argv)
    os.environ.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".venv" / "numba-cache"))
    print(f"campaign: hil run {args.experiment} --campaign {args.draws} --target model; "
          f"{os.cpu_count()} CPU(s)", flush=True)
    with tempfile.TemporaryDirectory(prefix="hil-bench-campaign-") as t:
        tmp = Path(t)
        rows = [campaign(tmp, "serial (in process)", args.draws, args.experiment,
                         "--campaign-workers", "0")]
        for w in (1, 2):
            rows.append(campaign(tmp, f"local cluster, {w} worker(s)", args.draws,
                                 args.experiment, "--campaign-workers", str(w)))
        rows.append(with_cli_cluster(tmp, lambda a: campaign(
            tmp, "dask scheduler + 2 dask workers", args.draws, args.experiment,
            "--scheduler", a)))
    base = rows[0]["runs"] / rows[0]["campaign_s"]
    steady0 = (rows[0]["runs"] - 1) / (rows[0]["campaign_s"] - rows[0]["first_s"])
    print(f"{'how':34} {'campaign s':>10} {'1st run s':>9} {'wall s':>7} {'runs/s':>7} "
          f"{'× serial':>8} {'efficiency':>10} {'steady eff.':>11}")
    for r, workers in zip(rows, (1, 1, 2, 2)):
        rate = r["runs"] / r["campaign_s"]
        steady = (r["runs"] - 1) / (r["campaign_s"] - r["first_s"])
        print(f"{r['name']:34} {r['campaign_s']:10.1f} {r['first_s']:9.1f} "
              f"{r['wall_s']:7.1f} {rate:7.2f} {rate / base:8.2f} "
              f"{rate / base / workers:10.0%} {steady / steady0 / workers:11.0%}")
    print("campaign s: first plan to last log (hil run's own figure); 1st run s: to the "
          "first result (cluster start, worker imports, numba cache loads); steady "
          "efficiency: runs/s after the first result, against the serial campaign's")
    same_d = all(r["digests"] == rows[0]["digests"] for r in rows)
    same_s = all(r["stats"] == rows[0]["stats"] for r in rows)
    print(f"identical digests, run for run: {'yes' if same_d else 'NO'}; identical "
          f"statistics: {'yes' if same_s else 'NO'}; runs made: "
          f"{', '.join(str(r['ran']) for r in rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
