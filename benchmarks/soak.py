#!/usr/bin/env python
"""Soak: the emulated bench for a long time, checking that nothing drifts or leaks.

Run from the repository root::

    python benchmarks/soak.py                    # 10 minutes of lockstep runs (default)
    python benchmarks/soak.py --minutes 1        # a short soak
    python benchmarks/soak.py --json soak.json   # the figures as JSON too
    python benchmarks/soak.py --timing realtime  # 10 minutes of real-time runs at 1 kHz
    python benchmarks/soak.py --timing realtime --fs-hz 10000   # the bench's 10 kHz

**Lockstep** (the default): E1 (ideal sensing) and E7 (realistic sensing) at their full
length, each with ``aave`` and ``nmpsc``, back to back against the real simulated DSP
process over a pty — a fresh DUT per run, one ``EmulatedTarget`` for the whole soak, as a
pytest session uses it — each logged live to MCAP (``hil/run/log_run.py``, as the pytest
plugin logs) and read back, until ``--minutes`` have passed. It reports:

* runs done, periods, periods/s (periods over the runs' ``host_wall_s``, and over the
  soak's wall time including DUT start-up and logging);
* every run that is not complete (error, trip, periods short of plan);
* determinism: every run's switching digest against the first run of the same
  (experiment, controller) and against the same run on the model target (in-process,
  no link: lockstep must equal it bit for bit), and the digest of the switching sequence read back from the
  MCAP log against the run's own (a lockstep run is exact: any difference is a finding);
* RSS of this process after each run, and its growth from the end of the first round
  (every experiment and controller once: imports, numba cache loads) to the end;
* open file descriptors (``/proc/self/fd``) and live child processes after each run, and
  their growth (a leaked pty or DUT shows here);
* the link's error counters summed over the runs (CRC, framing, unknown ids, wrong
  direction, stale answers, retries, receive timeouts, dropped events).

**Real time** (``--timing realtime``): consecutive real-time runs (``--chunk-s`` seconds
each, 30 by default) of E7 (realistic sensing, ``aave``) against the real simulated DSP
process over a pty, each exactly as a test would run it (fresh DUT, handshake, run, MCAP
log), until ``--minutes`` have passed. The plant's trip levels are raised (1e6 A, 1e6 rpm)
and the give-up-on-silence limit set above the run length, so that late periods are
counted instead of ending a run. After each run its MCAP log is written, read back and
checked:

* periods run, late periods (no actuation by the deadline: the previous state held),
  answers that arrived after their deadline (stale), frames lost (late periods whose
  answer never arrived + CRC/framing/unknown-id errors);
* MCAP records written vs expected: one block message per ``BLOCK`` periods on every
  block channel, every period present in the read-back arrays, the logged late periods
  equal to the bench's count; the soak reports a mismatch (it must be 0);
* memory: a separate monitor process samples the RSS of this bench process and of its
  DUT every ``--sample-s`` seconds (sampling from inside would take the GIL from the
  real-time loop); first / last / peak are printed, and the growth of the bench's RSS
  between the end of the first run and the end of the last (the first run includes
  numba's cache loads) must stay small.

A progress line is printed after every run. Numbers only: the exit code is 0 unless
something crashed; the verdict is in the SUMMARY line.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if importlib.util.find_spec("plant_rt") is None:     # not pip-installed: use this checkout
    sys.path.insert(0, str(REPO))

#: bench RSS may grow by this much over the soak and still count as flat
FLAT_MIB = 8.0


def rss_kib(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def children_of(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(entry))
    return out


def monitor(pid: int, interval: float, out_path: str) -> int:
    """The sampler (a separate process): one JSON line per sample until ``pid`` exits."""
    me = os.getpid()
    with open(out_path, "a") as out:
        while os.path.exists(f"/proc/{pid}"):
            sample = {"t": time.time(), "bench_kib": rss_kib(pid),
                      "dut": {str(c): rss_kib(c) for c in children_of(pid) if c != me}}
            out.write(json.dumps(sample) + "\n")
            out.flush()
            time.sleep(interval)
    return 0


def count_blocks(path: Path) -> dict:
    """Block messages per topic in an MCAP file (read independently of runrecord)."""
    from mcap.reader import make_reader
    counts: dict[str, int] = {}
    with open(path, "rb") as fh:
        for _schema, channel, _msg in make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def realtime_run(i: int, seconds: float, fs_hz: float, workdir: Path, keep: bool) -> dict:
    import numpy as np

    from hil.targets.emulated import EmulatedOptions, run_emulated
    from hil.plan.experiments import EXPERIMENTS
    from hil.run.log_run import write_run_log
    from runrecord import BLOCK, BLOCK_CHANNELS, read_run
    from plant_rt.params import PlantConfig, ProtectionParams

    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=seconds)
    plant = PlantConfig(ts_s=1.0 / fs_hz,
                        protection=ProtectionParams(max_current_a=1e6, max_speed_rpm=1e6))
    n = int(round(seconds * fs_hz))
    opts = EmulatedOptions(timing="realtime", max_silent_periods=n + 1)
    t0 = time.perf_counter()
    r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave", plant=plant, options=opts)
    run_s = time.perf_counter() - t0
    path = workdir / f"soak-{i:03d}.mcap"
    t1 = time.perf_counter()
    log = write_run_log(r, exp, path)
    log.finish()
    log_s = time.perf_counter() - t1
    rec = read_run(path)
    blocks = count_blocks(path)
    per_topic = math.ceil(r.periods_done / BLOCK)
    expected = {t: per_topic for t in BLOCK_CHANNELS}
    written = {t: blocks.get(t, 0) for t in BLOCK_CHANNELS}
    logged_periods = int(rec.data["theta_rad"].size) if "theta_rad" in rec.data else 0
    late = r.data["late"]
    logged_late = int(np.nansum(rec.data.get("late", np.zeros(0))))
    s = r.link_stats or {}
    lost = int(late.sum()) - s.get("stale", 0)
    result = {
        "run": i, "periods": r.periods_done, "planned": r.periods_planned,
        "error": r.error, "trip": r.trip, "complete": r.complete,
        "late": int(late.sum()), "stale": s.get("stale", 0),
        "answers_never_received": max(0, lost),
        "frame_errors": s.get("crc_errors", 0) + s.get("framing_errors", 0)
        + s.get("unknown_ids", 0),
        "block_records_written": sum(written.values()),
        "block_records_expected": sum(expected.values()),
        "logged_periods": logged_periods, "logged_late": logged_late,
        "log_complete": rec.complete,
        "bench_lateness_p99_us": float(np.nanpercentile(r.data["bench_lateness_us"], 99)),
        "run_s": run_s, "log_s": log_s, "log_bytes": path.stat().st_size,
    }
    result["mcap_ok"] = (written == expected and logged_periods == r.periods_done
                         and logged_late == result["late"] and rec.complete == r.complete)
    if not keep:
        path.unlink()
    return result


# ------------------------------------------------------------------ lockstep

#: link counters that are errors (summed over the runs); the rest are traffic
LINK_ERRORS = ("crc_errors", "framing_errors", "unknown_ids", "wrong_direction", "stale",
               "late", "timeouts", "events_dropped")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def _digest(states) -> str:
    """The digest RunResult.switching_digest computes, from any array of states."""
    import hashlib

    import numpy as np
    return hashlib.sha256(np.asarray(states, dtype=np.uint8).tobytes()).hexdigest()[:16]


def lockstep_run(i: int, target, eid: str, controller: str, duration_s, workdir: Path,
                 keep: bool) -> dict:
    """One lockstep run, logged live to MCAP as the pytest plugin logs it, read back."""
    import numpy as np

    from hil.plan.experiments import EXPERIMENTS
    from hil.run.log_run import finish_run_log, start_run_log
    from hil.plan.run_plan import plan_run
    from runrecord import read_run

    exp = EXPERIMENTS[eid]
    if duration_s:
        exp = dataclasses.replace(exp, duration_s=duration_s)
    plan = plan_run(exp, exp.cases[0], exp.points()[0], controller)
    path = workdir / f"soak-{i:04d}-{eid}-{controller}.mcap"
    t0 = time.perf_counter()
    log = start_run_log(plan, target, path)
    try:
        r = target.run(plan, log=log)
        finish_run_log(log, r)
    finally:
        log.finish()
    wall_s = time.perf_counter() - t0
    rec = read_run(path)
    states = rec.data.get("applied_state", np.zeros(0))
    logged = _digest(states) if states.size and np.isfinite(states).all() else None
    s = r.link_stats or {}
    res = {
        "run": i, "experiment": eid, "controller": controller,
        "periods": r.periods_done, "planned": r.periods_planned, "complete": r.complete,
        "error": r.error, "trip": r.trip, "digest": r.switching_digest,
        "logged_digest": logged, "log_complete": rec.complete,
        "logged_periods": int(states.size),
        "host_wall_s": r.host_wall_s, "wall_s": wall_s,
        "link": {k: s.get(k, 0) for k in LINK_ERRORS},
        "retries": dict(s.get("events_by_kind") or {}).get("retry", 0),
        "sent": s.get("sent", 0), "received": s.get("received", 0),
    }
    res["log_ok"] = (logged == r.switching_digest and rec.complete == r.complete
                     and res["logged_periods"] == r.periods_done)
    if not keep:
        path.unlink()
    return res


def model_digest(eid: str, controller: str, duration_s) -> str:
    """The same run on the model target (in-process): lockstep must equal it bit for bit."""
    from hil.plan.experiments import EXPERIMENTS
    from hil.targets.model import run_once
    exp = EXPERIMENTS[eid]
    if duration_s:
        exp = dataclasses.replace(exp, duration_s=duration_s)
    return run_once(exp, exp.cases[0], exp.points()[0], controller).switching_digest


def lockstep_soak(a) -> dict:
    from hil.targets.emulated import EmulatedOptions, EmulatedTarget

    pairs = [(e, c) for e in a.experiments.split(",") for c in a.controllers.split(",")]
    workdir = Path(a.keep_logs) if a.keep_logs else Path(tempfile.mkdtemp(prefix="soak-"))
    workdir.mkdir(parents=True, exist_ok=True)
    print(f"soak: {a.minutes:g} min of lockstep runs over a pty, "
          f"{', '.join(f'{e}/{c}' for e, c in pairs)} in turn"
          f"{f', {a.duration_s:g} s of plant time each' if a.duration_s else ''}; "
          f"nproc {os.cpu_count()}, Python {platform.python_version()}", flush=True)
    target = EmulatedTarget(EmulatedOptions(timing="lockstep"))
    me = os.getpid()
    base = {"rss_kib": rss_kib(me), "fds": open_fds(), "children": len(children_of(me))}
    runs, first, model, after = [], {}, {}, []
    t_start = time.monotonic()
    try:
        while not runs or time.monotonic() - t_start < a.minutes * 60:
            i = len(runs)
            eid, ctrl = pairs[i % len(pairs)]
            res = lockstep_run(i, target, eid, ctrl, a.duration_s, workdir,
                               bool(a.keep_logs))
            if (eid, ctrl) not in first:
                first[(eid, ctrl)] = res["digest"]
                model[(eid, ctrl)] = model_digest(eid, ctrl, a.duration_s)
            res["same_digest"] = res["digest"] == first[(eid, ctrl)]
            res["model_digest"] = model[(eid, ctrl)]
            runs.append(res)
            after.append({"rss_kib": rss_kib(me), "fds": open_fds(),
                          "children": len(children_of(me))})
            done = sum(r["periods"] for r in runs)
            print(f"[{(time.monotonic() - t_start) / 60:5.1f} min] run {i} {eid}/{ctrl}: "
                  f"{res['periods']}/{res['planned']} periods "
                  f"{'complete' if res['complete'] else 'INCOMPLETE: ' + str(res['error'] or res['trip'])}, "
                  f"{res['periods'] / res['host_wall_s']:.0f} periods/s, digest "
                  f"{res['digest']} {'=' if res['same_digest'] else 'DIFFERS from'} first, "
                  f"log {'ok' if res['log_ok'] else 'MISMATCH'} | total {done} periods, "
                  f"RSS {after[-1]['rss_kib'] / 1024:.1f} MiB, fds {after[-1]['fds']}, "
                  f"children {after[-1]['children']}", flush=True)
    finally:
        target.close()
    if not a.keep_logs:
        try:
            workdir.rmdir()
        except OSError:
            pass
    wall = time.monotonic() - t_start
    return lockstep_figures(runs, base, after, wall, len(pairs), a)


def lockstep_figures(runs, base, after, wall_s, round_len, a) -> dict:
    warm = after[min(round_len, len(after)) - 1]      # end of the first round
    last = after[-1]
    periods = sum(r["periods"] for r in runs)
    host = sum(r["host_wall_s"] for r in runs)
    per_key: dict = {}
    for r in runs:
        k = f"{r['experiment']}/{r['controller']}"
        d = per_key.setdefault(k, {"runs": 0, "periods": 0, "digests": [],
                                   "model_digest": r["model_digest"]})
        d["runs"] += 1
        d["periods"] += r["periods"]
        if r["digest"] not in d["digests"]:
            d["digests"].append(r["digest"])
    growth = (last["rss_kib"] - warm["rss_kib"]) / 1024
    return {
        "timing": "lockstep", "minutes": wall_s / 60, "runs": len(runs),
        "nproc": os.cpu_count(), "python": platform.python_version(),
        "periods": periods, "planned": sum(r["planned"] for r in runs),
        "periods_per_s_run": periods / host if host else 0.0,
        "periods_per_s_wall": periods / wall_s if wall_s else 0.0,
        "incomplete": [{k: r[k] for k in ("run", "experiment", "controller", "periods",
                                          "planned", "error", "trip")}
                       for r in runs if not r["complete"]],
        "digest_differs": [{k: r[k] for k in ("run", "experiment", "controller", "digest")}
                           for r in runs if not r["same_digest"]],
        "log_mismatches": [r["run"] for r in runs if not r["log_ok"]],
        "model_differs": sorted({f"{r['experiment']}/{r['controller']}" for r in runs
                                 if r["digest"] != r["model_digest"]}),
        "per_experiment": per_key,
        "rss_mib": {"start": round(base["rss_kib"] / 1024, 1),
                    "after_first_round": round(warm["rss_kib"] / 1024, 1),
                    "end": round(last["rss_kib"] / 1024, 1),
                    "peak_after_run": round(max(x["rss_kib"] for x in after) / 1024, 1)},
        "rss_after_each_run_mib": [round(x["rss_kib"] / 1024, 1) for x in after],
        "rss_growth_mib": round(growth, 2), "flat": growth < FLAT_MIB,
        "fds": {"start": base["fds"], "after_first_round": warm["fds"], "end": last["fds"],
                "max": max(x["fds"] for x in after)},
        "fd_growth": last["fds"] - warm["fds"],
        "children": {"start": base["children"], "max_after_run": max(x["children"]
                                                                     for x in after),
                     "end": last["children"]},
        "link_errors": {k: sum(r["link"][k] for r in runs) for k in LINK_ERRORS},
        "retries": sum(r["retries"] for r in runs),
        "frames_sent": sum(r["sent"] for r in runs),
        "frames_received": sum(r["received"] for r in runs),
    }


def print_lockstep(f: dict) -> None:
    print("-" * 78)
    print(f"runs {f['runs']} in {f['minutes']:.1f} min, lockstep over a pty "
          f"(nproc {f['nproc']}, Python {f['python']})")
    for k, d in f["per_experiment"].items():
        print(f"  {k:12s} {d['runs']:4d} runs  {d['periods']:9d} periods  digests "
              f"{', '.join(d['digests'])} (model target "
              f"{'same' if d['digests'] == [d['model_digest']] else d['model_digest']})")
    print(f"periods run            {f['periods']} of {f['planned']} planned; "
          f"{f['periods_per_s_run']:.0f} periods/s in the runs, "
          f"{f['periods_per_s_wall']:.0f} periods/s overall (DUT start-up and logs too)")
    print(f"runs not complete      {len(f['incomplete'])} {f['incomplete'] or ''}")
    print(f"digest ≠ first run     {len(f['digest_differs'])} {f['digest_differs'] or ''}")
    print(f"digest ≠ model target  {len(f['model_differs'])} {f['model_differs'] or ''}")
    print(f"MCAP logs not matching {len(f['log_mismatches'])} {f['log_mismatches'] or ''}")
    r = f["rss_mib"]
    print(f"RSS (MiB)              start {r['start']}  after first round "
          f"{r['after_first_round']}  end {r['end']}  peak {r['peak_after_run']}  "
          f"(growth {f['rss_growth_mib']:+.2f} MiB: {'flat' if f['flat'] else 'GROWING'})")
    fd, ch = f["fds"], f["children"]
    print(f"open fds               start {fd['start']}  after first round "
          f"{fd['after_first_round']}  end {fd['end']}  max {fd['max']}  "
          f"(growth {f['fd_growth']:+d}); child processes after a run: max "
          f"{ch['max_after_run']}, end {ch['end']}")
    print(f"link counters          {f['link_errors']}, retries {f['retries']} "
          f"(frames sent {f['frames_sent']}, received {f['frames_received']})")
    errors = sum(v for k, v in f["link_errors"].items() if k != "timeouts")
    ok = (not f["incomplete"] and not f["digest_differs"] and not f["log_mismatches"]
          and not f["model_differs"]
          and f["flat"] and f["fd_growth"] <= 0 and f["children"]["end"] == 0
          and errors == 0 and f["retries"] == 0)
    print(f"SUMMARY: {'PASS' if ok else 'FAIL'} — {f['runs']} runs, {f['periods']} periods, "
          f"{f['periods_per_s_run']:.0f} periods/s, {len(f['incomplete'])} incomplete, "
          f"{len(f['digest_differs'])} digests differ, RSS {f['rss_growth_mib']:+.2f} MiB, "
          f"fds {f['fd_growth']:+d}, link errors {errors}, retries {f['retries']}")


# ------------------------------------------------------------------ command

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="soak length (default 10)")
    ap.add_argument("--timing", choices=("lockstep", "realtime"), default="lockstep",
                    help="lockstep: E1/E7 runs back to back (default); realtime: paced E7")
    ap.add_argument("--experiments", default="E1,E7",
                    help="lockstep: experiments in turn (default E1,E7)")
    ap.add_argument("--controllers", default="aave,nmpsc",
                    help="lockstep: controllers in turn for each experiment "
                         "(default aave,nmpsc)")
    ap.add_argument("--duration-s", type=float, default=None,
                    help="lockstep: plant seconds per run (default: each experiment's own)")
    ap.add_argument("--chunk-s", type=float, default=30.0,
                    help="realtime: plant seconds per run (default 30; a progress line per run)")
    ap.add_argument("--fs-hz", type=float, default=1000.0,
                    help="realtime: control rate (default 1000: what this host keeps)")
    ap.add_argument("--sample-s", type=float, default=3.0,
                    help="realtime: RSS sampling interval")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--keep-logs", help="keep the MCAP files in this folder")
    ap.add_argument("--_monitor", nargs=3, metavar=("PID", "INTERVAL", "OUT"),
                    help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._monitor:
        return monitor(int(a._monitor[0]), float(a._monitor[1]), a._monitor[2])
    if a.timing == "lockstep":
        figures = lockstep_soak(a)
        print_lockstep(figures)
        if a.json:
            Path(a.json).write_text(json.dumps(figures, indent=1))
        return 0
    return realtime_soak(a)


def realtime_soak(a) -> int:
    workdir = Path(a.keep_logs) if a.keep_logs else Path(tempfile.mkdtemp(prefix="soak-"))
    workdir.mkdir(parents=True, exist_ok=True)
    samples_path = workdir / "rss.jsonl"
    samples_path.write_text("")
    mon = subprocess.Popen([sys.executable, __file__, "--_monitor", str(os.getpid()),
                            str(a.sample_s), str(samples_path)],
                           stdin=subprocess.DEVNULL)
    print(f"soak: {a.minutes:g} min of real-time runs, E7 aave over a pty at "
          f"{a.fs_hz:g} Hz, {a.chunk_s:g} s per run; RSS every {a.sample_s:g} s "
          f"(monitor pid {mon.pid}); nproc {os.cpu_count()}", flush=True)
    t_start = time.monotonic()
    runs = []
    bench_after_run = []
    t_warm = time.time()
    try:
        i = 0
        while not runs or time.monotonic() - t_start < a.minutes * 60:
            left = a.minutes * 60 - (time.monotonic() - t_start)
            seconds = max(1.0, min(a.chunk_s, left)) if runs else min(a.chunk_s,
                                                                       a.minutes * 60)
            res = realtime_run(i, seconds, a.fs_hz, workdir, bool(a.keep_logs))
            runs.append(res)
            bench_after_run.append(rss_kib(os.getpid()))
            if i == 0:
                t_warm = time.time()      # the first run includes numba's cache loads
            tot = _totals(runs)
            print(f"[{(time.monotonic() - t_start) / 60:5.1f} min] run {i}: "
                  f"{res['periods']} periods, {res['late']} late, "
                  f"{res['answers_never_received']} lost, MCAP "
                  f"{res['block_records_written']}/{res['block_records_expected']} blocks "
                  f"{'ok' if res['mcap_ok'] else 'MISMATCH'}"
                  f"{', error: ' + res['error'].splitlines()[0] if res['error'] else ''}"
                  f" | total {tot['periods']} periods, {tot['late']} late "
                  f"({100 * tot['late'] / max(1, tot['periods']):.2f} %), bench RSS "
                  f"{bench_after_run[-1] / 1024:.1f} MiB", flush=True)
            i += 1
    finally:
        mon.terminate()
        mon.wait(timeout=5)
    samples = [json.loads(x) for x in samples_path.read_text().splitlines() if x.strip()]
    if not a.keep_logs:
        samples_path.unlink()
        try:
            workdir.rmdir()
        except OSError:
            pass
    figures = _figures(runs, samples, bench_after_run, time.monotonic() - t_start, a, t_warm)
    _print(figures)
    if a.json:
        Path(a.json).write_text(json.dumps(figures, indent=1))
    return 0


def _totals(runs: list[dict]) -> dict:
    keys = ("periods", "planned", "late", "stale", "answers_never_received", "frame_errors",
            "block_records_written", "block_records_expected", "logged_periods",
            "logged_late")
    return {k: sum(r[k] for r in runs) for k in keys}


def _figures(runs, samples, bench_after_run, wall_s, a, t_warm) -> dict:
    # the bench from the end of its first run on (before: imports, numba cache loads)
    bench = [s["bench_kib"] for s in samples if s.get("bench_kib") and s["t"] >= t_warm]
    dut = [v for s in samples for v in s["dut"].values() if v]
    tot = _totals(runs)
    growth = (bench_after_run[-1] - bench_after_run[0]) / 1024 if bench_after_run else 0.0
    return {
        "minutes": wall_s / 60, "fs_hz": a.fs_hz, "chunk_s": a.chunk_s, "runs": len(runs),
        "nproc": os.cpu_count(), **tot,
        "late_fraction": tot["late"] / max(1, tot["periods"]),
        "errors": [r["error"] for r in runs if r["error"]],
        "trips": [r["trip"] for r in runs if r["trip"]],
        "mcap_mismatches": sum(not r["mcap_ok"] for r in runs),
        "bench_rss_mib": _first_last_peak(bench),
        "dut_rss_mib": _first_last_peak(dut),
        "bench_rss_after_each_run_mib": [round(x / 1024, 1) for x in bench_after_run],
        "bench_rss_growth_mib": round(growth, 2), "rss_samples": len(samples),
        "flat": growth < FLAT_MIB,
        "bench_lateness_p99_us_max": max(r["bench_lateness_p99_us"] for r in runs),
    }


def _first_last_peak(kib: list) -> dict:
    if not kib:
        return {"first": None, "last": None, "peak": None}
    return {"first": round(kib[0] / 1024, 1), "last": round(kib[-1] / 1024, 1),
            "peak": round(max(kib) / 1024, 1)}


def _print(f: dict) -> None:
    print("-" * 78)
    print(f"runs {f['runs']} in {f['minutes']:.1f} min at {f['fs_hz']:g} Hz "
          f"(nproc {f['nproc']})")
    print(f"periods run            {f['periods']} of {f['planned']} planned")
    print(f"late periods           {f['late']} ({100 * f['late_fraction']:.3f} %); answers "
          f"late (stale) {f['stale']}")
    print(f"frames lost            {f['answers_never_received']} answers never received, "
          f"{f['frame_errors']} CRC/framing/unknown-id errors")
    print(f"MCAP records           {f['block_records_written']} block messages written, "
          f"{f['block_records_expected']} expected; periods logged {f['logged_periods']}, "
          f"late logged {f['logged_late']}; mismatching runs {f['mcap_mismatches']}")
    for who, when in (("bench", "after its first run"), ("dut", "every DUT process")):
        m = f[f"{who}_rss_mib"]
        print(f"{who:5s} RSS (MiB)        first {m['first']}  last {m['last']}  "
              f"peak {m['peak']}  ({when}; {f['rss_samples']} samples)")
    print(f"bench RSS after each run: {f['bench_rss_after_each_run_mib']} "
          f"(growth {f['bench_rss_growth_mib']:+.2f} MiB)")
    if f["errors"] or f["trips"]:
        print(f"errors {f['errors']}  trips {f['trips']}")
    ok = (f["mcap_mismatches"] == 0 and f["flat"] and not f["errors"] and not f["trips"]
          and f["periods"] == f["planned"])
    print(f"SUMMARY: {'PASS' if ok else 'FAIL'} — {f['periods']} periods, "
          f"{100 * f['late_fraction']:.3f} % late, {f['answers_never_received']} answers "
          f"lost, MCAP {f['block_records_written']}/{f['block_records_expected']}, bench RSS "
          f"growth {f['bench_rss_growth_mib']:+.2f} MiB ({'flat' if f['flat'] else 'GROWING'})")


if __name__ == "__main__":
    sys.exit(main())
