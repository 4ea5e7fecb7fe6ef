#!/usr/bin/env python
"""The per-period path at the paper's 10 kHz: what the bench sustains, before and after.

Run from the repository root::

    python benchmarks/realtime.py                  # ≈ 4 min on 2 cores
    python benchmarks/realtime.py --quick          # ≈ 1.5 min, noisier
    python benchmarks/realtime.py --realtime-s 60  # the 60 s real-time rows
    python benchmarks/realtime.py --cold-start     # + first run after install (≈ 1 min more)

Every figure is measured in this run, "before" and "after" side by side on the same
machine (before = ``codec="reference"``, no polling: the readable per-frame Python path,
as the bench had it; after = the compiled path, polling in lockstep):

1. **bench work per period**, the DUT's wait excluded: the real real-time loop with its
   wait for each deadline taken out, against a socket into which each period's answer
   (the model target's own choice) is written just before the period's frames go (that
   write counted in the bench's work); the reference path, the compiled path with the
   turn (step, next sample out) in four calls, and in one kernel call (the default);
2. **lockstep periods/s** with the simulated DSP and the C firmware (SIL), over a pty
   and over the local socket link: the reference path, the compiled path period by
   period, and the compiled path with lockstep's many-period kernel
   (``period_kernels.lockstep_periods``, the default);
3. **real time at 10 kHz** (E7): late periods, the bench's own lateness, round trip —
   over a pty, over a socket, and over a socket with bench and DUT on one CPU; then
   the simulated DSP with the link's descriptor read and written inside the kernels
   (``drivers/fd_kernels.py``) and from Python (``HIL_FD_KERNELS=0``), in this run;
4. the **highest control rate** that holds < 0.1 % late periods, per DUT;
5. real time against lockstep: the **same switching sequence** up to the first late
   period;
6. the plant at more **sub-steps per period** in real time (1 µs resolution = 100);
7. **CAN** (python-can udp_multicast, in a private network namespace): lockstep with
   and without polling, python-can's cost per frame, real time at the highest rate the
   classic-CAN 1 Mbit/s budget allows;
8. ``--cold-start``: the first ``hil run`` after install with an empty numba cache;
9. a summary against the goals of the performance issue.

Numbers only: nothing is asserted; the exit code is 0 unless something crashed.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import links  # noqa: E402  (benchmarks/)
from textout import rule, table  # noqa: E402

REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

GOAL_LATE = 0.001
RATES_HZ = (10_000, 5_000, 2_000, 1_000, 500)
SUBSTEPS = (10, 100, 400, 1000, 2000)


def _f(x, fmt=".0f"):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _pct(a, q):
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else math.nan


# ---------------------------------------------------------------------------------------
# 1. bench work per period
# ---------------------------------------------------------------------------------------

class _NoDut:
    """What the lockstep loop asks of a DUT session, for a link whose peer is a buffer."""

    def __init__(self, link):
        self.link = link
        self.proc = None

    def check_alive(self, where=""):
        pass

    def stderr_tail(self):
        return ""


#: reads its stdin without blocking until the end of file, throwing the bytes away
_POLLING_SINK = """
import os
os.set_blocking(0, False)
while True:
    try:
        if not os.read(0, 65536):
            break
    except BlockingIOError:
        pass
"""


def bench_work(exp_id: str, codec: str, periods: int, turn: str = "one kernel") -> dict:
    """The real ``_realtime`` loop, its wait for each deadline taken out, against a
    socket whose answer for a period is in before the period's frames go (a DUT with no
    work and no delay); ``turn``: the compiled path's step-and-send in one kernel call,
    or in the four calls it was (record, write, …: ``"four calls"``)."""
    from drivers.framing import encode_frame
    from drivers.protocol import Actuation
    from drivers.serial_link import SerialLink, _FdPort
    from hil.plan.experiments import EXPERIMENTS
    from hil.run.recorder import R_CHOSEN, R_LATE, new_record
    from hil.plan.run_plan import plan_run
    from hil.targets import emulated as em
    from hil.targets.model import ModelTarget
    from plant_rt.emulator import PlantEmulator

    exp = dataclasses.replace(EXPERIMENTS[exp_id], duration_s=periods * 1e-4)
    plan = plan_run(exp, exp.cases[0], exp.points()[0], links.CONTROLLER)
    model = ModelTarget().run(plan)                       # the DUT's answers, in advance
    chosen = model.data["chosen_state"].astype(int)
    horizon = model.data["horizon"]
    n = chosen.size
    answers = [encode_frame(Actuation(seq=k % 65536, state=int(chosen[k]),
                                      horizon=int(horizon[k]))) for k in range(n)]
    ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    # the bench's frames go to a sink that throws them away: another process, so that
    # reading them takes nothing from this one (a thread would hold the GIL), polling as
    # a DUT polls (a sink asleep in read() would make each of the bench's writes pay for
    # waking it, which no polling DUT costs)
    sink = subprocess.Popen([sys.executable, "-c", _POLLING_SINK], stdin=theirs.fileno(),
                            stdout=subprocess.DEVNULL)
    cpus = sorted(os.sched_getaffinity(0))
    before = os.sched_getaffinity(0)
    if len(cpus) > 1:                      # the bench on one CPU, the sink on another
        os.sched_setaffinity(sink.pid, {cpus[-1]})
        os.sched_setaffinity(0, {cpus[0]})
    fd = ours.detach()
    os.set_blocking(fd, False)
    link = SerialLink(f"socket:fd:{fd}", port=_FdPort(fd))
    load_t, load_v = plan.load.arrays()
    run = em._Run(plan=plan, options=em.EmulatedOptions(codec=codec, spin_us=0.0,
                                                        timing="realtime", cpu=None),
                  theta_ref=plan.theta_ref(), rec=new_record(n), c=plan.control.as_array(),
                  load_t=load_t, load_v=load_v)
    run.emu = PlantEmulator(plan.plant, plan.load)
    run.dut = _NoDut(link)
    run.path = em._period_path(run, link, plan.control.sensing == "ideal")
    stamps = np.zeros(n + 1, dtype=np.int64)
    path, path_type, their_fd = run.path, type(run.path), theirs.fileno()

    # one stamp a period, at its turn; period k+1's answer goes into the socket just
    # before its frames (this process's write, ≈ 2 µs, counted in the bench's work: an
    # upper bound), so the bench reads one answer a period as in a real run. The turn is
    # looked up on the class at each call: period_by_period() swaps it there
    def stamped(k, act, state, more):
        stamps[k] = time.perf_counter_ns()
        if more:
            os.write(their_fd, answers[k + 1])
        return path_type.apply_and_send_next(path, k, act, state, more)
    run.path.apply_and_send_next = stamped
    spin_until = em._spin_until
    em._spin_until = lambda t_ns, give_way=None: None     # no deadline to wait for
    try:
        os.write(their_fd, answers[0])
        with links.period_by_period() if turn == "four calls" else contextlib.nullcontext():
            done = em._realtime(run)
        stamps[done] = time.perf_counter_ns()
    finally:
        em._spin_until = spin_until
        os.sched_setaffinity(0, before)
    link.shutdown()
    theirs.close()
    sink.wait(timeout=10)
    per = np.diff(stamps[:done]) / 1e3
    same = bool(np.array_equal(run.rec[:done, R_CHOSEN], chosen[:done]))
    return {"exp": exp_id, "codec": codec if codec == "reference" else f"{codec}, {turn}",
            "periods": done, "p50": _pct(per[1:], 50), "p99": _pct(per[1:], 99),
            "max": float(per[1:].max()), "path": type(run.path).__name__,
            "late": int(run.rec[:done, R_LATE].sum()), "same_run_as_model": same}


# ---------------------------------------------------------------------------------------
# sections 2–6 reuse benchmarks/links.py's rows
# ---------------------------------------------------------------------------------------

def lockstep_rows(duration_s: float) -> list[dict]:
    rows = []
    for dut in ("dsp", "sil"):
        for link in ("serial", "socket"):
            for codec, spin in (("reference", 0.0), ("per period", None),
                                ("compiled", None)):
                if codec == "per period":      # compiled, without the many-period kernel
                    with links.period_by_period():
                        r = links.lockstep_row(link, "E7", duration_s, "compiled", dut, spin)
                    r["codec"] = codec
                else:
                    r = links.lockstep_row(link, "E7", duration_s, codec, dut, spin)
                r["spin"] = "none" if spin == 0.0 else "lockstep default"
                rows.append(r)
    return rows


def realtime_rows(seconds: float, cpu: int) -> list[dict]:
    rows = []
    for dut in ("sil", "dsp"):
        for link, pin in (("serial", None), ("socket", None), ("socket", cpu)):
            rows.append(links.realtime_row(link, seconds, "compiled", dut, cpu=pin))
        rows.append(links.realtime_row("serial", seconds, "reference", dut))
    return rows


def highest_rate(dut: str, seconds: float, cpu: int) -> tuple[float | None, list[dict]]:
    tried = []
    for fs in RATES_HZ:
        r = links.realtime_row("socket", seconds, "compiled", dut, fs_hz=fs, cpu=cpu)
        tried.append(r)
        if r["late_frac"] < GOAL_LATE:
            return fs, tried
    return None, tried


def same_as_lockstep(dut: str, fs_hz: float, seconds: float, cpu: int) -> dict:
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.emulated import run_emulated
    from plant_rt.params import PlantConfig
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=seconds)
    plant = PlantConfig(ts_s=1.0 / fs_hz)
    out = {}
    for timing in ("lockstep", "realtime"):
        opts = links._options("socket", timing, "compiled", dut,
                              cpu=cpu if timing == "realtime" else None)
        r = run_emulated(exp, exp.cases[0], exp.points()[0], links.CONTROLLER, plant=plant,
                         options=opts)
        out[timing] = r
    rt, ls = out["realtime"].data, out["lockstep"].data
    late = np.nonzero(rt["late"])[0]
    first_late = int(late[0]) if late.size else None
    upto = first_late if first_late is not None else min(rt["applied_state"].size,
                                                         ls["applied_state"].size)
    same = bool(np.array_equal(rt["applied_state"][:upto], ls["applied_state"][:upto]))
    return {"dut": dut, "fs_hz": fs_hz, "periods": int(rt["late"].size),
            "late": int(late.size), "compared": upto, "same": same,
            "first_late": first_late}


# ---------------------------------------------------------------------------------------
# 7. CAN
# ---------------------------------------------------------------------------------------

def _can_child(spec: dict) -> int:
    """Inside the namespace: lockstep with/without polling, cost per frame, real time."""
    from drivers.link_budget import link_budget
    from drivers.protocol import Reference
    from drivers.can_link import CanLink
    out = {"lockstep": [], "per_frame_us": None, "realtime": None}
    for codec, spin in (("reference", 0.0), ("reference", None)):
        r = links.lockstep_row("can", "E7", spec["lockstep_s"], codec, "dsp", spin)
        r["spin"] = "none" if spin == 0.0 else "lockstep default"
        out["lockstep"].append(r)
    bus = CanLink("udp_multicast", links.CAN_GROUP)
    try:
        msg = Reference(1.0)
        for _ in range(200):
            bus.send(msg)
        t0 = time.perf_counter()
        for _ in range(2000):
            bus.send(msg)
        out["per_frame_us"] = (time.perf_counter() - t0) / 2000 * 1e6
    finally:
        bus.shutdown()
    budget = link_budget("can", 1_000_000, 10_000, "codes")
    fs = min(10_000.0, math.floor(budget.max_fs_hz / 100) * 100)
    out["budget_max_fs_hz"] = budget.max_fs_hz
    out["realtime"] = links.realtime_row("can", spec["realtime_s"], "reference", "dsp",
                                         fs_hz=fs, cpu=spec["cpu"])
    print(json.dumps(out))
    return 0


def can_section(lockstep_s: float, realtime_s: float, cpu: int):
    spec = {"lockstep_s": lockstep_s, "realtime_s": realtime_s, "cpu": cpu}
    return links.run_can_in_netns(spec, script=str(Path(__file__).resolve()))


# ---------------------------------------------------------------------------------------
# 8. cold start
# ---------------------------------------------------------------------------------------

def cold_start() -> list[dict]:
    """``hil run E1`` on the model and the emulated target, each with its own empty
    numba cache, then again with the cache filled."""
    rows = []
    for target in ("model", "emulated"):
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            for label in ("first run, empty numba cache", "second run, cache filled"):
                cmd = [sys.executable, "-c", "import sys; from hil.cli import main; "
                       f"sys.exit(main(['run', 'E1', '--target', '{target}']))"]
                t0 = time.perf_counter()
                p = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
                rows.append({"what": f"{target}: {label}", "s": time.perf_counter() - t0,
                             "rc": p.returncode, "tail": (p.stdout + p.stderr)[-300:]})
    return rows


# ---------------------------------------------------------------------------------------

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter rows, noisier numbers")
    ap.add_argument("--realtime-s", type=float, default=None,
                    help="seconds per 10 kHz real-time row (default 10; 3 with --quick)")
    ap.add_argument("--cpu", type=int, default=None,
                    help="the CPU pinned rows share (default: this process's first)")
    ap.add_argument("--cold-start", action="store_true",
                    help="also time the first `hil run` with an empty numba cache")
    ap.add_argument("--can-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.can_child is not None:
        return _can_child(json.loads(args.can_child))
    rt_s = args.realtime_s or (3.0 if args.quick else 10.0)
    cpu = args.cpu if args.cpu is not None else sorted(os.sched_getaffinity(0))[0]
    t_start = time.perf_counter()
    from hil.targets import sil_build as sil
    sil.build("float")
    print(f"real-time benchmark{' (--quick)' if args.quick else ''}: {os.cpu_count()} CPUs, "
          f"controller {links.CONTROLLER}, E7 (3 frames down, 1 up) unless noted; pinned "
          f"rows use CPU {cpu}")
    summary = {}

    rule()
    n = 3000 if args.quick else 10_000
    print(f"1. bench work per period, the DUT's wait excluded ({n:,} periods of the "
          "real-time loop with no deadline to wait for, each answer in the socket before "
          "its period's frames go)")
    rows = [bench_work(e, c, n, t) for e in ("E7", "E1")
            for c, t in (("reference", "four calls"), ("compiled", "four calls"),
                         ("compiled", "one kernel"))]
    table(["exp", "codec, turn", "periods", "p50 µs", "p99 µs", "max µs", "late",
           "same run as model"],
          [[r["exp"], r["codec"], f"{r['periods']:,}", _f(r["p50"], ".1f"),
            _f(r["p99"], ".1f"), _f(r["max"]), str(r["late"]), str(r["same_run_as_model"])]
           for r in rows], "llrrrrrl")
    for e in ("E7", "E1"):
        ref, calls, one = [r for r in rows if r["exp"] == e]
        print(f"  {e}: p50 {ref['p50'] / one['p50']:.1f}× less work than the reference, "
              f"{calls['p50'] / one['p50']:.2f}× less than four calls a turn; p99 "
              f"{calls['p99']:.1f} → {one['p99']:.1f} µs")
    summary["work"] = {r["exp"] + r["codec"]: r for r in rows}

    rule()
    lock_s = 0.5 if args.quick else 1.0
    print(f"2. lockstep, {lock_s:g} s of E7 per row (periods / host_wall_s; the DUT's exit "
          "included)")
    rows = lockstep_rows(lock_s)
    table(["DUT", "link", "codec", "polling", "periods/s", "RTT p50 µs", "p99 µs"],
          [[r["dut"], r["link"], r["codec"], r["spin"], _f(r["rate"], ",.0f"),
            _f(r["rt_p50"]), _f(r["rt_p99"])] for r in rows], "llllrrr")
    for dut in ("dsp", "sil"):
        for link in ("serial", "socket"):
            a, b, c = [r for r in rows if r["dut"] == dut and r["link"] == link]
            print(f"  {dut} over {link}: {c['rate'] / a['rate']:.1f}× the periods/s of the "
                  f"reference, {c['rate'] / b['rate']:.2f}× of period by period")
    summary["lockstep"] = rows

    rule()
    print(f"3. real time at 10 kHz, {rt_s:g} s of E7 per row (DUT blocks on its link)")
    rows = realtime_rows(rt_s, cpu)
    table(["DUT", "link", "codec", "CPU", "late %", "longest", "lateness p50 µs", "p99",
           "max", "RTT p50 µs", "p99"],
          [[r["dut"], r["link"], r["codec"], "shared " + str(r["cpu"]) if r["cpu"] is not None
            else "any", f"{100 * r['late_frac']:.3f}", f"{r['longest_late']:,}",
            _f(r["bl_p50"], ".1f"), _f(r["bl_p99"]), _f(r["bl_max"]), _f(r["rt_p50"]),
            _f(r["rt_p99"])] for r in rows], "llllrrrrrrr")
    print("  late = no actuation by the end of its period (state held); lateness = the "
          "bench loop past\n  a deadline (data['bench_lateness_us']); RTT over on-time "
          "periods.")
    summary["realtime"] = rows
    print(f"  with a triggered capture (the load step, 5 ms before to 20 ms after; socket, "
          f"CPU {cpu}):")
    caps = [links.realtime_row("socket", rt_s, "compiled", dut, cpu=cpu, capture=True)
            for dut in ("sil", "dsp")]
    table(["DUT", "late %", "capture ms", "window start − (trigger − pre) periods"],
          [[r["dut"], f"{100 * r['late_frac']:.3f}", _f(r["capture_ms"], ".2f"),
            str(r["capture_align"])] for r in caps], "lrrr")
    print("  the window is cut from the run's full-rate record after the run: the timing "
          "loop is the\n  one above, so the late share is that row's again, within the "
          "host's noise.")
    summary["realtime_capture"] = caps

    rule()
    print("3b. the descriptor read and written inside the kernels (drivers/fd_kernels.py) "
          "against from Python\n    (HIL_FD_KERNELS=0), simulated DSP over the socket, "
          "in this run")
    rows = []
    for inside in (False, True):
        with _fd_kernels(inside):
            lock = links.lockstep_row("socket", "E7", lock_s, "compiled", "dsp")
            rt = links.realtime_row("socket", rt_s, "compiled", "dsp", cpu=cpu)
        rows.append({"inside": inside, "lock": lock, "rt": rt})
    table(["reads and writes", "lockstep periods/s", "RTT p50 µs", f"{rt_s:g} s at 10 kHz, "
           f"CPU {cpu}: late %", "RTT p50 µs", "p99"],
          [["in the kernels" if r["inside"] else "from Python", _f(r["lock"]["rate"], ",.0f"),
            _f(r["lock"]["rt_p50"]), f"{100 * r['rt']['late_frac']:.3f}",
            _f(r["rt"]["rt_p50"]), _f(r["rt"]["rt_p99"])] for r in rows], "lrrrrr")
    summary["fd_kernels"] = rows

    rule()
    rate_s = 1.0 if args.quick else 3.0
    print(f"4. highest control rate with < {100 * GOAL_LATE:g} % late periods (socket, "
          f"bench and DUT on CPU {cpu}, {rate_s:g} s per rate)")
    best = {}
    for dut in ("sil", "dsp"):
        fs, tried = highest_rate(dut, rate_s, cpu)
        best[dut] = fs
        print(f"  {dut}: " + ", ".join(f"{r['fs_hz'] / 1e3:g} kHz {100 * r['late_frac']:.3f} %"
                                       for r in tried)
              + f" → {'%g kHz' % (fs / 1e3) if fs else 'none of ' + str(RATES_HZ)}")
    summary["best"] = best

    rule()
    print("5. real time against lockstep: the applied switching states up to the first late "
          "period")
    for dut in ("sil", "dsp"):
        fs = best.get(dut) or 1_000
        r = same_as_lockstep(dut, fs, 1.0 if args.quick else 2.0, cpu)
        print(f"  {dut} at {fs / 1e3:g} kHz: {r['late']} late of {r['periods']:,}; first "
              f"{r['compared']:,} periods {'identical' if r['same'] else 'DIFFERENT'} "
              f"(first late period: {r['first_late']})")
        summary.setdefault("same", []).append(r)

    rule()
    print(f"6. plant sub-steps per period in real time at 10 kHz (C firmware, socket, CPU "
          f"{cpu}, {rate_s:g} s each; 100 = 1 µs resolution)")
    rows = [links.realtime_row("socket", rate_s, "compiled", "sil", cpu=cpu, substeps=s)
            for s in SUBSTEPS]
    table(["sub-steps", "late %", "lateness p50 µs", "p99", "RTT p50 µs"],
          [[str(r["substeps"]), f"{100 * r['late_frac']:.3f}", _f(r["bl_p50"], ".1f"),
            _f(r["bl_p99"]), _f(r["rt_p50"])] for r in rows], "rrrrr")
    summary["substeps"] = rows

    rule()
    print("7. CAN: python-can udp_multicast in a private network namespace")
    res, reason, crashed = can_section(0.3 if args.quick else 1.0, min(rt_s, 3.0), cpu)
    if res is None:
        print(f"  {'FAILED' if crashed else 'SKIPPED'}: {reason}")
    else:
        table(["codec", "polling", "periods/s", "RTT p50 µs", "p99 µs"],
              [[r["codec"], r["spin"], _f(r["rate"], ",.0f"), _f(r["rt_p50"]),
                _f(r["rt_p99"])] for r in res["lockstep"]], "llrrr")
        a, b = res["lockstep"]
        print(f"  polling: {b['rate'] / a['rate']:.1f}× the periods/s; python-can "
              f"Message + bus.send: {res['per_frame_us']:.1f} µs per frame")
        r = res["realtime"]
        print(f"  classic CAN 1 Mbit/s budget allows ≤ {res['budget_max_fs_hz']:,.0f} Hz; "
              f"real time at {r['fs_hz']:,.0f} Hz ({r['seconds']:g} s): "
              f"{100 * r['late_frac']:.3f} % late, RTT p50 {_f(r['rt_p50'])} µs")
    summary["can"] = res

    if args.cold_start:
        rule()
        print("8. cold start: `hil run E1` in a fresh process (the E1 runs included)")
        for r in cold_start():
            print(f"  {r['what']}: {r['s']:.1f} s (exit {r['rc']})")

    rule()
    print("SUMMARY against the goals (this machine, this run):")
    work = summary["work"]
    lk = {(r["dut"], r["link"], r["codec"]): r for r in summary["lockstep"]}
    rtr = {(r["dut"], r["link"], r["cpu"], r["codec"]): r for r in summary["realtime"]}
    e7 = work["E7compiled, one kernel"]
    goals = [
        ("bench work p99 < 40 µs (E7, the real-time loop)", f"{e7['p99']:.1f} µs",
         e7["p99"] < 40),
        ("bench work p50 ≤ 15 µs (E7, the real-time loop)", f"{e7['p50']:.1f} µs",
         e7["p50"] <= 15),
        ("lockstep ≥ 20 000/s, C firmware", _pair(lk, "sil"),
         lk["sil", "socket", "compiled"]["rate"] >= 20_000),
        ("lockstep ≥ 10 000/s, simulated DSP", _pair(lk, "dsp"),
         lk["dsp", "socket", "compiled"]["rate"] >= 10_000),
    ]
    for dut in ("sil", "dsp"):
        best_rt = min((r for k, r in rtr.items() if k[0] == dut and k[3] == "compiled"),
                      key=lambda r: r["late_frac"])
        where = f"{best_rt['link']}{', CPU shared' if best_rt['cpu'] is not None else ''}"
        goals.append((f"10 kHz real time < 0.1 % late, {dut}",
                      f"best {100 * best_rt['late_frac']:.2f} % ({where}); pty "
                      f"{100 * rtr[dut, 'serial', None, 'compiled']['late_frac']:.1f} %",
                      best_rt["late_frac"] < GOAL_LATE))
    for what, got, met in goals:
        print(f"  {'met    ' if met else 'NOT met'}  {what}: {got}")
    print(f"(benchmark took {time.perf_counter() - t_start:.0f} s)")
    return 0


class _fd_kernels:
    """Both ends with (True) or without (False) the descriptor kernels: the bench's
    module flag, and the environment the DUT processes it starts inherit."""

    def __init__(self, inside: bool):
        self.inside = inside

    def __enter__(self):
        from drivers import fd_kernels
        self.saved = fd_kernels.AVAILABLE, os.environ.get(fd_kernels.ENV)
        fd_kernels.AVAILABLE = self.saved[0] and self.inside
        os.environ[fd_kernels.ENV] = "1" if self.inside else "0"

    def __exit__(self, *exc):
        from drivers import fd_kernels
        fd_kernels.AVAILABLE, env = self.saved
        if env is None:
            os.environ.pop(fd_kernels.ENV, None)
        else:
            os.environ[fd_kernels.ENV] = env


def _pair(lk: dict, dut: str) -> str:
    return (f"socket {lk[dut, 'socket', 'compiled']['rate']:,.0f}/s, pty "
            f"{lk[dut, 'serial', 'compiled']['rate']:,.0f}/s (before: "
            f"{lk[dut, 'serial', 'reference']['rate']:,.0f}/s)")


if __name__ == "__main__":
    sys.exit(main())
