#!/usr/bin/env python
"""Link benchmark: what the emulated target sustains over serial (pty) and CAN.

Run from the repository root::

    python benchmarks/links.py                  # full run (≈ 40–60 s on 2 cores)
    python benchmarks/links.py --quick          # shorter runs, noisier numbers
    python benchmarks/links.py --realtime-s 3   # shorter real-time runs

Every number comes from :func:`hil.targets.emulated.run_emulated` with the real
simulated DSP process (``python -m dsp_sim.process``) on the other end of the link.
It prints, from one run:

1. lockstep over serial (a raw pty pair): per-period round-trip time
   (``data["response_us"]``: sample frames written → actuation decoded; median,
   p99, max) and the achieved periods per second (periods / ``host_wall_s``), for
   realistic sensing (E7: 3 frames down, 1 up) and ideal sensing (E1: 7 down, 1 up);
2. the same over CAN (python-can ``udp_multicast``), run in a subprocess inside a
   private network namespace (``unshare -n``; ``ip link set lo up``; ``ip route add
   239.0.0.0/8 dev lo``) like ``run_in_netns`` in tests/test_emulated_target.py;
   skipped, with the reason, where no namespace can be made;
3. real time at fs = 10 kHz (E7, realistic sensing) for ``--realtime-s`` seconds over
   serial, and a shorter run over CAN in the namespace: fraction and count of late
   periods, bench lateness (``data["bench_lateness_us"]``: p50, p99, max) and the
   response time of the on-time periods;
4. a one-line summary of what this machine sustains.

Numbers only: nothing is asserted, and the exit code is 0 unless something crashed.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from textout import rule as _rule, table as _table  # noqa: E402  (benchmarks/)

REPO = Path(__file__).resolve().parent.parent
if importlib.util.find_spec("plant_rt") is None:     # not pip-installed: use this checkout
    sys.path.insert(0, str(REPO))

CAN_GROUP = "239.74.163.21"      # IPv4 group (the default IPv6 group delivers nothing here)
CONTROLLER = "aave"
#: a trip level no late-period transient reaches: real-time runs measure timing, not the drive
NO_TRIP_CURRENT_A = 1e6


# ---------------------------------------------------------------------------------------
# measurement (runs in this process for serial, in the namespace child for CAN)
# ---------------------------------------------------------------------------------------

def _pct(a: np.ndarray, q: float) -> float:
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else math.nan


def _max(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    return float(a.max()) if a.size else math.nan


class period_by_period:
    """The compiled path without its chained kernels (period_kernels.lockstep_periods
    and end_and_begin): each period through the path's separate calls, as before them.
    Their "before", in the same run."""

    CHAINED = ("simple_periods", "apply_and_send_next")

    def __enter__(self):
        from hil.targets import emulated as em
        self.saved = [getattr(em._CompiledPath, name) for name in self.CHAINED]
        for name in self.CHAINED:
            setattr(em._CompiledPath, name, getattr(em._ReferencePath, name))

    def __exit__(self, *exc):
        from hil.targets import emulated as em
        for name, method in zip(self.CHAINED, self.saved):
            setattr(em._CompiledPath, name, method)


def _dut_options(link: str, codec: str = "compiled", dut: str = "dsp"):
    """``dut``: "dsp" (the simulated DSP process) or "sil" (the C firmware's host build)."""
    from hil.dut.dut_process import DutOptions
    argv = None
    if dut == "sil":
        from hil.targets import sil_build as sil
        binary = sil.build("float")
        argv = lambda spec, spin_us: sil.dut_argv(binary, spec, spin_us)   # noqa: E731
    if link == "can":
        return DutOptions(link="can", can_interface="udp_multicast", can_channel=CAN_GROUP,
                          dsp_codec=codec, dut_argv=argv)
    return DutOptions(link=link, dsp_codec=codec, dut_argv=argv)


def _options(link: str, timing: str, codec: str, dut: str, **kw):
    from hil.targets.emulated import EmulatedOptions
    return EmulatedOptions(dut=_dut_options(link, codec, dut), timing=timing, codec=codec, **kw)


def lockstep_row(link: str, exp_id: str, duration_s: float, codec: str = "compiled",
                 dut: str = "dsp", spin_us: float | None = None) -> dict:
    from hil.targets.emulated import run_emulated
    from hil.plan.experiments import EXPERIMENTS
    exp = dataclasses.replace(EXPERIMENTS[exp_id], duration_s=duration_s)
    t0 = time.perf_counter()
    r = run_emulated(exp, exp.cases[0], exp.points()[0], CONTROLLER,
                     options=_options(link, "lockstep", codec, dut, spin_us=spin_us))
    total_s = time.perf_counter() - t0
    rt = r.data.get("response_us", np.zeros(0))
    lt = r.data.get("loop_time_dut_us", np.zeros(0))
    stats = r.link_stats or {}
    return {"link": link, "codec": codec, "dut": dut, "exp": exp_id, "sensing": exp.sensing,
            "planned": r.periods_planned,
            "periods": r.periods_done, "wall_s": r.host_wall_s, "total_s": total_s,
            "rate": r.periods_done / r.host_wall_s if r.host_wall_s > 0 else math.nan,
            "rt_p50": _pct(rt, 50), "rt_p99": _pct(rt, 99), "rt_max": _max(rt),
            "dut_p50": _pct(lt, 50), "frames_down": 3 if exp.sensing == "realistic" else 7,
            "stale": stats.get("stale", 0), "crc": stats.get("crc_errors", 0),
            "error": r.error, "trip": r.trip}


def realtime_row(link: str, seconds: float, codec: str = "compiled", dut: str = "dsp",
                 fs_hz: float = 10_000.0, dut_spin_us: float = 0.0, cpu: int | None = None,
                 substeps: int | None = None, capture: bool = False) -> dict:
    """One real-time row. ``capture``: after the run, a triggered capture (the load step,
    5 ms before to 20 ms after: hil/run/capture.py) is cut from its record, timed, and its
    alignment checked (the window's first period − (trigger period − pre_s/Ts))."""
    from hil.targets.emulated import EmulatedOptions, run_emulated
    from hil.plan.experiments import EXPERIMENTS
    from plant_rt.params import PlantConfig, ProtectionParams
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=seconds)
    extra = {} if substeps is None else {"substeps": substeps}
    plant = PlantConfig(ts_s=1.0 / fs_hz,
                        protection=ProtectionParams(max_current_a=NO_TRIP_CURRENT_A), **extra)
    n = int(round(seconds / plant.ts_s))
    # never give up on a streak of late or unanswered periods: the point is to count them
    # (the option's name has changed over time: set whichever this checkout has)
    names = {f.name for f in dataclasses.fields(EmulatedOptions)}
    patience = {k: n + 1 for k in ("max_silent_periods", "max_consecutive_late") if k in names}
    opts = _options(link, "realtime", codec, dut, spin_us=dut_spin_us, cpu=cpu, **patience)
    t0 = time.perf_counter()
    r = run_emulated(exp, exp.cases[0], exp.points()[0], CONTROLLER, plant=plant, options=opts)
    total_s = time.perf_counter() - t0
    d = r.data
    late = d.get("late", np.zeros(0, dtype=bool))
    bl = d.get("bench_lateness_us", np.zeros(0))
    rt = d.get("response_us", np.zeros(0))[~late] if late.size else np.zeros(0)
    lt = d.get("loop_time_dut_us", np.zeros(0))
    from reports.timing_section import longest_streak
    longest = longest_streak(late)
    stats = r.link_stats or {}
    cap = {}
    if capture:
        from hil.run.capture import Capture, OnLevel, take_capture
        c = Capture("load step", OnLevel("load_nm", 1.0), pre_s=0.005, post_s=0.02)
        t1 = time.perf_counter()
        w = take_capture(r.data, plant.ts_s, c)
        cap = {"capture_ms": (time.perf_counter() - t1) * 1e3,
               "capture_align": (None if w is None else
                                 w.k0 - (w.trigger_period - round(c.pre_s / plant.ts_s)))}
    return {**cap, "link": link, "codec": codec, "dut": dut, "seconds": seconds,
            "fs_hz": fs_hz,
            "dut_spin_us": dut_spin_us, "cpu": cpu, "substeps": plant.substeps,
            "planned": r.periods_planned,
            "periods": r.periods_done, "wall_s": r.host_wall_s, "total_s": total_s,
            "late": int(late.sum()), "late_frac": float(late.mean()) if late.size else math.nan,
            "longest_late": longest,
            "bl_p50": _pct(bl, 50), "bl_p99": _pct(bl, 99), "bl_max": _max(bl),
            "bl_last": float(bl[-1]) if bl.size else math.nan,
            "rt_p50": _pct(rt, 50), "rt_p99": _pct(rt, 99), "rt_max": _max(rt),
            "dut_p50": _pct(lt, 50), "stale": stats.get("stale", 0),
            "error": r.error, "trip": r.trip}


def _can_child(spec: dict) -> int:
    """Inside the namespace: every CAN measurement, one JSON line on stdout."""
    out = {"lockstep": [lockstep_row("can", e, s) for e, s in spec["lockstep"]],
           "realtime": realtime_row("can", spec["realtime_s"]) if spec["realtime_s"] else None}
    print(json.dumps(out))
    return 0


def run_can_in_netns(spec: dict, script: str | None = None
                     ) -> tuple[dict | None, str | None, bool]:
    """Run the CAN part in a private network namespace with a multicast route on lo:
    ``script --can-child SPEC`` (default this file) prints its result as JSON.

    Returns (result, reason, crashed): result None with a reason where it was skipped
    (no namespace possible) or failed (crashed = True).
    """
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return None, ("CAN over udp_multicast needs `unshare` and `ip` (util-linux, "
                      "iproute2) to make a private network namespace with a multicast "
                      "route"), False
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    if probe.returncode != 0:
        return None, (f"cannot create a network namespace (unshare -n): "
                      f"{probe.stderr.decode().strip()} — needs root or CAP_SYS_ADMIN"), False
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]]
                                                         if env.get("PYTHONPATH") else []))
    child = " ".join(shlex.quote(a) for a in
                     [sys.executable, script or str(Path(__file__).resolve()), "--can-child",
                      json.dumps(spec)])
    shell = f"ip link set lo up && ip route add 239.0.0.0/8 dev lo && exec {child}"
    try:
        out = subprocess.run(["unshare", "-n", "sh", "-c", shell], capture_output=True,
                             text=True, timeout=600, cwd=REPO, env=env)
    except subprocess.TimeoutExpired:
        return None, "the CAN namespace child did not finish within 600 s", True
    if out.returncode != 0:
        return None, (f"the CAN namespace child exited with code {out.returncode}:\n"
                      f"{out.stderr[-2000:]}"), True
    try:
        return json.loads(out.stdout.strip().splitlines()[-1]), None, False
    except (IndexError, json.JSONDecodeError):
        return None, f"the CAN namespace child printed no result:\n{out.stderr[-2000:]}", True


# ---------------------------------------------------------------------------------------
# printing
# ---------------------------------------------------------------------------------------


def _f(v: float, spec: str = ".0f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def _problems(rows: list[dict]) -> None:
    for r in rows:
        if r.get("error") or r.get("trip"):
            what = r.get("exp", f"realtime {r.get('seconds', '')} s")
            print(f"  NOTE {r['link']} {what}: ended early after {r['periods']:,}/"
                  f"{r['planned']:,} periods: {r.get('error') or 'trip: ' + str(r['trip'])}")


def _print_lockstep(rows: list[dict]) -> None:
    table = [[f"{r['exp']} {r['sensing']}", f"{r['frames_down']}+1", f"{r['periods']:,}",
              f"{r['wall_s']:.2f}", _f(r["rt_p50"]), _f(r["rt_p99"]), _f(r["rt_max"]),
              _f(r["dut_p50"], ".1f"), _f(r["rate"], ",.0f"),
              _f(r["rate"] * 1e-4, ".2f")] for r in rows]
    _table(["experiment", "frames", "periods", "wall s", "RTT p50 µs", "p99 µs", "max µs",
            "DUT ctrl µs", "periods/s", "× 10 kHz"], table, "lrrrrrrrrr")
    _problems(rows)


def _print_realtime(rows: list[dict]) -> None:
    table = [[r["link"], f"{r['periods']:,}", f"{r['late']:,}", f"{100 * r['late_frac']:.3f}",
              f"{r['longest_late']:,}", _f(r["bl_p50"], ".2f"), _f(r["bl_p99"], ".1f"),
              _f(r["bl_max"], ".0f"), _f(r["bl_last"], ".0f"), _f(r["rt_p50"]),
              _f(r["rt_p99"]), _f(r["rt_max"])] for r in rows]
    _table(["link", "periods", "late", "late %", "longest", "lateness p50 µs", "p99 µs",
            "max µs", "last µs", "on-time RTT p50 µs", "p99 µs", "max µs"], table,
           "lrrrrrrrrrrr")
    _problems(rows)
    for r in rows:
        if r["bl_last"] > 1000:
            print(f"  NOTE {r['link']}: the bench loop itself fell behind the 10 kHz clock "
                  f"({r['bl_last'] / 1e3:.1f} ms late at the last period): its own work per "
                  f"period on this link exceeds 100 µs, so every reply is stale.")


# ---------------------------------------------------------------------------------------

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="shorter runs (lockstep 0.2 s of plant time, real time 2 s unless "
                         "--realtime-s is given); noisier numbers")
    ap.add_argument("--realtime-s", type=float, default=None,
                    help="seconds of real-time running at 10 kHz over serial (default 10; "
                         "2 with --quick); CAN runs min(this, 3) s")
    ap.add_argument("--can-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.can_child is not None:
        return _can_child(json.loads(args.can_child))
    if args.realtime_s is None:
        args.realtime_s = 2.0 if args.quick else 10.0
    if args.realtime_s < 0:
        ap.error("--realtime-s must be ≥ 0")
    lock_serial_s = 0.2 if args.quick else 1.0
    lock_can_s = 0.1 if args.quick else 0.5
    rt_can_s = min(args.realtime_s, 1.0 if args.quick else 3.0)

    t_start = time.perf_counter()
    import can  # noqa: F401  (version line only)
    import serial
    print(f"link benchmark{' (--quick)' if args.quick else ''}: python "
          f"{platform.python_version()}, numpy {np.__version__}, pyserial {serial.VERSION}, "
          f"python-can {can.__version__}, {os.cpu_count()} CPUs, {platform.machine()}; "
          f"controller {CONTROLLER}, fs = 10 kHz")
    crashed = False

    # ---- 1. lockstep over serial ---------------------------------------------------------
    _rule()
    print(f"1. lockstep over serial (pty pair, simulated DSP process), {lock_serial_s:g} s of "
          f"plant time per row")
    ser = [lockstep_row("serial", e, lock_serial_s) for e in ("E7", "E1")]
    _print_lockstep(ser)
    print("  RTT = data['response_us']: bench writes the period's frames → its actuation is "
          "decoded;\n  frames = down + up per period; DUT ctrl = the DSP's own "
          "controller_step time (p50);\n  periods/s = periods / host_wall_s (plant, record and "
          "link, both processes).")

    # ---- 2. lockstep over CAN (udp_multicast in a private network namespace) -------------
    _rule()
    print(f"2. lockstep over CAN (python-can udp_multicast {CAN_GROUP}, private network "
          f"namespace), {lock_can_s:g} s per row")
    spec = {"lockstep": [["E7", lock_can_s], ["E1", lock_can_s]],
            "realtime_s": rt_can_s}
    can_res, reason, can_crashed = run_can_in_netns(spec)
    crashed |= can_crashed
    if can_res is None:
        print(f"  {'FAILED' if can_crashed else 'SKIPPED'}: {reason}")
    else:
        _print_lockstep(can_res["lockstep"])
        print("  one protocol message = one classic CAN frame = one UDP datagram (msgpack).")

    # ---- 3. real time at 10 kHz --------------------------------------------------------
    _rule()
    print(f"3. real time at 10 kHz (E7 realistic, busy-wait pacing, DUT blocks on the link): "
          f"serial {args.realtime_s:g} s, CAN {rt_can_s:g} s")
    rt_rows = []
    if args.realtime_s > 0:
        rt_rows.append(realtime_row("serial", args.realtime_s))
    if can_res is not None and can_res.get("realtime"):
        rt_rows.append({**can_res["realtime"]})
    if rt_rows:
        _print_realtime(rt_rows)
        print("  late = no actuation by the end of its 100 µs period (state held); longest = "
              "most late\n  periods in a row; lateness = data['bench_lateness_us'] over all "
              "periods (bench loop\n  past the deadline; last = at the final period); RTT over on-time periods "
              "only. "
              f"Over-current trip set to {NO_TRIP_CURRENT_A:g} A.")
    if can_res is None:
        print(f"  CAN row skipped: {reason.splitlines()[0]}")

    # ---- 4. summary --------------------------------------------------------------------
    _rule()
    parts = []
    for r in ser:
        parts.append(f"lockstep serial {r['exp']} {_f(r['rate'], ',.0f')} periods/s "
                     f"(RTT p50 {_f(r['rt_p50'])} µs)")
    if can_res is not None:
        for r in can_res["lockstep"]:
            parts.append(f"CAN {r['exp']} {_f(r['rate'], ',.0f')}/s")
    for r in rt_rows:
        parts.append(f"10 kHz real time over {r['link']}: {100 * r['late_frac']:.3g} % late "
                     f"({r['late']:,}/{r['periods']:,})")
    print("SUMMARY: this machine sustains " + "; ".join(parts))
    print(f"(benchmark took {time.perf_counter() - t_start:.1f} s)")
    return 1 if crashed else 0


if __name__ == "__main__":
    sys.exit(main())
