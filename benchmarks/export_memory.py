#!/usr/bin/env python
"""Memory and time of ``hil export``: peak RSS per format, against ``read_run``.

Run from the repository root::

    python benchmarks/export_memory.py                     # E7 (30 000 periods) and a
                                                           # 2 000 000-period log (≈ 6 min)
    python benchmarks/export_memory.py --periods 200000 --formats mf4 csv

Two logs: the longest run of the suite, E7 (3 s = 30 000 periods, model target,
``aave``, 18 columns), and a synthetic log of ``--periods`` periods with every
per-period field (19 columns, link fields too), written block by block with
:meth:`runrecord.RunLog.write_blocks` from columns computed on demand, so that making
it takes no memory either. Every measurement runs in a fresh subprocess: *base* is
its RSS (``VmRSS``) after importing ``runrecord.export`` and the format's library,
where the peak is reset (``5`` into ``/proc/self/clear_refs``, so the imports' own
transient peak does not count), *peak* its peak RSS (``VmHWM``) at the end, *growth* =
peak − base is what the export itself took (Linux only); ``read_run`` is the same for reading the log into arrays (what a non-streaming
exporter would start from). Numbers only; exit 0 unless something crashes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

MEASURE = r"""
import json, sys, time
kind, log, out, fmt = sys.argv[1:5]
import numpy, runrecord, runrecord.export
from runrecord.export import FORMATS, export_run
lib = FORMATS[fmt].library if fmt in FORMATS else None
if lib and lib != "csv":
    __import__(lib)
    if lib == "pyarrow":
        import pyarrow.parquet
def status(key):
    with open("/proc/self/status") as fh:
        return int(fh.read().split(key + ":")[1].split()[0]) * 1024
with open("/proc/self/clear_refs", "w") as fh:   # peak RSS from here on (Linux >= 4.0)
    fh.write("5")
base = status("VmRSS")
t = time.perf_counter()
if kind == "read_run":
    rec = runrecord.read_run(log)
    periods, size = len(rec.data.get("time_s", ())), 0
else:
    done = export_run(log, fmt, out)
    periods, size = done.periods, done.path.stat().st_size
print(json.dumps({"base": base, "peak": status("VmHWM"), "wall_s": time.perf_counter() - t,
                  "periods": periods, "bytes": size}))
"""


class _Lazy:
    """A column computed from the period index on demand (``[k]`` and ``[k0:k1]``)."""

    def __init__(self, fn):
        self.fn = fn

    def __getitem__(self, key):
        import numpy as np
        if isinstance(key, slice):
            return self.fn(np.arange(key.start or 0, key.stop))
        return float(self.fn(np.array([key]))[0])


def synthetic_log(path: Path, periods: int) -> float:
    import numpy as np

    from runrecord import BLOCK_CHANNELS, RunLog
    ts = 1e-4
    data = {"time_s": _Lazy(lambda k: k * ts)}
    for i, name in enumerate(n for names in BLOCK_CHANNELS.values() for n in names):
        def fn(k, i=i):
            v = np.sin(k * ts * (i + 1) * 7.0) * 10.0 ** (i % 5 - 2)
            return np.where(k % 997 == i, np.nan, v)
        data[name] = _Lazy(fn)
    t = time.perf_counter()
    log = RunLog(path, {"experiment": "SYN", "controller": "none", "target": "synthetic",
                        "git_revision": "benchmark"})
    step = 100_000
    for upto in range(step, periods + step, step):
        log.write_blocks(data, min(upto, periods), ts)
    log.finish({"complete": True, "periods": periods})
    return time.perf_counter() - t


def e7_log(path: Path) -> float:
    from hil.plan.experiments import EXPERIMENTS
    from hil.run.log_run import write_run_log
    from hil.targets.model import run_once
    exp = EXPERIMENTS["E7"]
    t = time.perf_counter()
    r = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    write_run_log(r, exp, path).finish()
    return time.perf_counter() - t


def measure(kind: str, log: Path, out: Path, fmt: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", MEASURE, kind, str(log), str(out), fmt],
                          capture_output=True, text=True, cwd=ROOT)
    if proc.returncode:
        return {"error": proc.stderr.strip().splitlines()[-1]}
    return json.loads(proc.stdout)


def main(argv=None) -> int:
    from runrecord.export import FORMATS, missing_library
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--periods", type=int, default=2_000_000,
                   help="length of the synthetic log (default 2 000 000)")
    p.add_argument("--formats", nargs="+", choices=tuple(FORMATS), default=list(FORMATS))
    p.add_argument("--no-e7", action="store_true", help="only the synthetic log")
    p.add_argument("--read-run-max", type=int, default=100_000, metavar="PERIODS",
                   help="compare with read_run only for logs up to this long (default "
                        "100 000; 2 000 000 periods took 1.8 GB and 590 s here)")
    args = p.parse_args(argv)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, load {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory(prefix="export-bench-") as tmp:
        tmp = Path(tmp)
        logs = []
        if not args.no_e7:
            path = tmp / "E7_sine_nominal_aave.mcap"
            s = e7_log(path)
            logs.append(("E7", path))
            print(f"E7 log: {path.stat().st_size / 1e6:.1f} MB, made in {s:.1f} s")
        path = tmp / "synthetic.mcap"
        s = synthetic_log(path, args.periods)
        logs.append((f"synthetic {args.periods}", path))
        print(f"synthetic log: {args.periods} periods, {path.stat().st_size / 1e6:.1f} MB, "
              f"made in {s:.1f} s")
        print(f"{'log':<20} {'what':<9} {'periods':>9} {'base MiB':>9} {'peak MiB':>9} "
              f"{'growth':>8} {'wall s':>7} {'periods/s':>10} {'file MB':>8}")
        for (name, log), periods in zip(logs, [30_000] * (not args.no_e7) + [args.periods]):
            kinds = [("export", f) for f in args.formats]
            if periods <= args.read_run_max:
                kinds.append(("read_run", "-"))
            for kind, fmt in kinds:
                if kind == "export" and missing_library(fmt):
                    print(f"{name:<20} {fmt:<9} skipped: {missing_library(fmt)}")
                    continue
                out = tmp / f"out{FORMATS[fmt].suffix if fmt in FORMATS else ''}"
                r = measure(kind, log, out, fmt)
                what = fmt if kind == "export" else "read_run"
                if "error" in r:
                    print(f"{name:<20} {what:<9} error: {r['error']}")
                    continue
                mib = 2**20
                print(f"{name:<20} {what:<9} {r['periods']:>9} {r['base'] / mib:>9.1f} "
                      f"{r['peak'] / mib:>9.1f} {(r['peak'] - r['base']) / mib:>8.1f} "
                      f"{r['wall_s']:>7.1f} {r['periods'] / r['wall_s']:>10.0f} "
                      f"{r['bytes'] / 1e6:>8.1f}", flush=True)
                if out.exists():
                    out.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
