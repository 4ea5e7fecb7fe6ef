#!/usr/bin/env python
"""Regenerate docs/reliability.md: the bench's figures under faults and bad input.

Run from the repository root (one command, about 3 minutes on 2 cores)::

    python benchmarks/reliability_report.py                  # soak 1 minute
    python benchmarks/reliability_report.py --soak-minutes 10
    python benchmarks/reliability_report.py -o /tmp/rel.md   # somewhere else

It runs, and takes every number from:

1. ``pytest tests/test_fuzz.py tests/test_fault_injection.py tests/test_process_faults.py``
   with a JUnit XML file: the tests record their figures with ``record_property``
   (inputs fuzzed per target and their outcomes; faults injected and what the bench did
   about each; process faults with their time to detection; plant trips), and the XML
   also holds every outcome (passed / failed / skipped with its reason / xfail = a bug
   still open, with its reason);
2. ``benchmarks/soak.py --minutes N --json …``: a real-time soak;

and writes the page with the date, the git revision and the machine (nproc, CPU, load).
If the page has the line ``MARKER``, what is above it is kept and the generated part goes
below it (docs/reliability.md keeps the fuzz benchmark's and the soak's figures there).
Exit status 0 when the page was written (whatever the figures say), 1 if a step crashed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
#: a page with this line keeps what is above it (the fuzz benchmark's and the lockstep
#: soak's figures, written by hand from their own commands); this script writes below it
MARKER = "<!-- everything below is written by benchmarks/reliability_report.py -->"
TESTS = ["tests/test_fuzz.py", "tests/test_fault_injection.py", "tests/test_process_faults.py"]


def git_revision() -> str:
    try:
        rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (rev or "unknown") + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "kernel": platform.release(), "load_avg": [round(x, 2) for x in os.getloadavg()]}


def run_tests(xml_path: Path) -> dict:
    cmd = [sys.executable, "-m", "pytest", *TESTS, "-q", "-s", "-p", "no:cacheprovider",
           f"--junitxml={xml_path}", "-o", "junit_family=xunit1"]
    print("$", " ".join(cmd[2:]), flush=True)
    t0 = time.monotonic()
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True)
    wall = time.monotonic() - t0
    tail = [ln for ln in out.stdout.splitlines() if ln.strip()][-1:] or ["(no output)"]
    print(f"  {tail[0]} ({wall:.0f} s)", flush=True)
    if not xml_path.exists():
        raise RuntimeError(f"pytest wrote no JUnit XML (exit {out.returncode}):\n"
                           f"{out.stdout[-2000:]}\n{out.stderr[-2000:]}")
    return {"wall_s": wall, "returncode": out.returncode, "summary": tail[0],
            "cases": parse_junit(xml_path)}


def parse_junit(path: Path) -> list[dict]:
    cases = []
    for tc in ET.parse(path).getroot().iter("testcase"):
        outcome, message = "passed", ""
        for child in tc:
            if child.tag in ("failure", "error"):
                outcome, message = child.tag, (child.get("message") or "")
            elif child.tag == "skipped":
                msg = child.get("message") or ""
                kind = child.get("type") or ""
                outcome = "xfail" if "xfail" in kind else "skipped"
                message = msg
        props = {}
        for p in tc.iter("property"):
            name, value = p.get("name"), p.get("value")
            try:
                value = json.loads(value)
            except (TypeError, ValueError):
                pass
            props.setdefault(name, []).append(value)
        cases.append({"name": tc.get("name"), "file": tc.get("file") or tc.get("classname"),
                      "time_s": float(tc.get("time") or 0), "outcome": outcome,
                      "message": message, "props": props})
    return cases


def run_soak(minutes: float, chunk_s: float, json_path: Path) -> dict:
    cmd = [sys.executable, "benchmarks/soak.py", "--timing", "realtime", "--minutes",
           str(minutes), "--chunk-s", str(chunk_s), "--json", str(json_path)]
    print("$", " ".join(cmd[1:]), flush=True)
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines = []
    for line in proc.stdout:
        lines.append(line.rstrip())
        print("  " + line.rstrip(), flush=True)
    proc.wait()
    if proc.returncode != 0 or not json_path.exists():
        raise RuntimeError("soak failed:\n" + "\n".join(lines[-30:]))
    return json.loads(json_path.read_text())


# ------------------------------------------------------------------ page

def _cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {w}" for k, w in v.items())
    if isinstance(v, (list, tuple)):
        return ", ".join(map(str, v)) if v else "—"
    return str(v).replace("|", "\\|").replace("\n", " ")


def _table(head: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _short(name: str) -> str:
    return name.replace("test_", "", 1)


def page(tests: dict, soak: dict, meta: dict, soak_minutes: float) -> str:
    cases = tests["cases"]
    counts = {}
    for c in cases:
        counts[c["outcome"]] = counts.get(c["outcome"], 0) + 1
    fuzz = [c for c in cases if "fuzz_inputs" in c["props"]]
    total_inputs = sum(c["props"]["fuzz_inputs"][0] for c in fuzz)
    faults = [(c, c["props"]["faults"][0]) for c in cases if "faults" in c["props"]]
    procs = [(c, c["props"]["process_fault"][0]) for c in cases
             if "process_fault" in c["props"]]
    open_bugs = [c for c in cases if c["outcome"] == "xfail"]
    found = [c for c in cases if c["name"].startswith("test_found_")]
    skipped = [c for c in cases if c["outcome"] == "skipped"]
    failed = [c for c in cases if c["outcome"] in ("failure", "error")]
    m = meta["machine"]
    L = []
    w = L.append
    w("# Reliability under faults and bad input")
    w("")
    w(f"Generated by `python benchmarks/reliability_report.py --soak-minutes {soak_minutes:g}`"
      f" (soak runs of {soak['chunk_s']:g} s) "
      f"on {meta['date']} at git revision `{meta['git']}`, on a machine with "
      f"**nproc {m['nproc']}** ({m['cpu']}, Python {m['python']}, Linux {m['kernel']}, load "
      f"average {m['load_avg'][0]} at the start). Every number below comes from that run: "
      "the tests record their figures with `record_property` (JUnit XML), the soak prints "
      "its own. Re-run the command to regenerate this page; nothing here is typed by hand.")
    w("")
    w(f"Tests: `pytest {' '.join(TESTS)}` — {tests['summary']} "
      f"({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}; {tests['wall_s']:.0f} s "
      "wall including pytest's start-up).")
    if failed:
        w("")
        w("**Failures in this run:** " + "; ".join(
            f"`{c['name']}`: {c['message'][:300]}" for c in failed))
    if skipped:
        w("")
        w("Skipped in this run: " + "; ".join(f"`{c['name']}` ({c['message'][:300]})"
                                             for c in skipped))
    w("")
    w("## 1. Fuzzing")
    w("")
    w("Hypothesis, deterministic (`derandomize=True`, no example database: the same inputs "
      "every run), each example under a SIGALRM hang guard. Property: a decoded result or "
      "the target's typed error (`FrameError`, `ConfigError`, `RunLogError`, all "
      "`HilError`), counted where the target counts; never another exception, never a hang, "
      "bounded memory (the deframer's buffer ≤ `MAX_PACKET` between feeds; tracemalloc "
      "peak of the MCAP reader < 64 MiB per input). `benchmarks/fuzz_atheris.py` runs the "
      "same targets coverage-guided with atheris (optional, not part of the suite).")
    w("")
    rows = []
    for c in fuzz:
        p = c["props"]
        outcomes = p.get("outcomes", p.get("counters", [{}]))[0]
        rows.append([p["fuzz_target"][0], f"`{_short(c['name'])}`", p["fuzz_inputs"][0],
                     outcomes, f"{c['time_s']:.1f} s", c["outcome"]])
    w(_table(["target", "test", "inputs", "outcomes", "time", "result"], rows))
    w("")
    w(f"**{total_inputs} inputs** in {len(fuzz)} targets.")
    w("")
    w("Bugs the fuzzing found, each fixed in the code and kept as a regression test "
      "(`tests/test_fuzz.py::FOUND` has the minimal inputs):")
    w("")
    for key, text in _found_texts().items():
        w(f"- **{key}**: {text}")
    w("")
    w("## 2. Fault injection (`drivers/faulty_link.py` on the real pty link)")
    w("")
    w("Lockstep (`retries=8`, `response_timeout_s=0.1`): the run must complete with the "
      "model target's switching sequence bit for bit; every attempt that lost a frame is "
      "retried; no retry happens without an injected fault; every extra answer is counted "
      "stale; the wall time is bounded by the retries' timeouts. *Undetected* lists "
      "periods where a lost frame went unnoticed (the test fails on any).")
    w("")
    rows = []
    for c, f in faults:
        if "attempts" not in f:
            continue
        rows.append([f["name"], f["periods"], f["injected"], sum(f["injected"].values()),
                     f["retries"], f["stale"], f.get("first_attempt_losses", "—"),
                     f.get("undetected_known_bug_periods") or "—",
                     "yes" if c["outcome"] == "passed" else c["outcome"],
                     f"{f['host_wall_s']:.2f} s"])
    w(_table(["run", "periods", "injected", "total", "retries", "stale",
              "first-attempt losses", "undetected", "exact", "wall"], rows))
    w("")
    rt = [(c, f) for c, f in faults if "late_in_mcap" in f]
    w("Real time at 1 kHz (E7, `PlantConfig(ts_s=1e-3)`, trip levels raised), ACTUATION "
      "dropped on receive at 2 %: the late periods read back from the MCAP log must be, "
      "period by period, the dropped answers plus the answers that arrived after their "
      "deadline on their own (both from the wire log of the recording FaultyLink).")
    w("")
    if rt:
        rows = [[f["name"], f["periods"], f["injected"]["rx_drop"], f["late_in_mcap"],
                 f["late_on_their_own"], f["of_which_dsp_startup"],
                 f["late_on_their_own_after_startup"], f["baseline_late_without_faults"],
                 "yes" if f["late_minus_startup_equals_injected"] else "no"]
                for c, f in rt]
        w(_table(["run", "periods", "drops injected", "late in MCAP", "late on their own",
                  "of which DSP start-up", "others (host load)", "late without faults (1 s)",
                  "late − start-up = injected"], rows))
    else:
        rtc = [c for c in cases if "realtime_dropped" in c["name"]]
        w(f"Not measured in this run: {rtc[0]['message'] if rtc else 'test not found'}")
    w("")
    w("## 3. Process faults")
    w("")
    w("Logged live as the pytest plugin logs emulated runs. Each must end within 5 s of "
      "the fault with an error naming it; the MCAP file reads back incomplete with that "
      "error; the HTML report shows INCOMPLETE and the error; no child process, pty or "
      "other file descriptor is left (`/proc/self/fd` before/after).")
    w("")
    rows = []
    for c, f in procs:
        if "trip" in f:
            continue
        rows.append([f["name"], f"{f['detected_after_s']:.3f} s", f["error"][:140],
                     f.get("periods_logged", "—"), f.get("events", "—"),
                     f"{f.get('fds_before')} → {f.get('fds_after')}",
                     f.get("ptys_open_after"),
                     "yes" if c["outcome"] == "passed" else c["outcome"]])
    w(_table(["fault", "detected after", "error (first line)", "periods in MCAP",
              "events logged", "fds", "ptys left", "passed"], rows))
    w("")
    w("Plant protection: a DUT that always applies one active vector (`tests/fake_dut.py "
      "--constant-state S`, a stuck gate driver).")
    w("")
    rows = [[f["name"], f["trip"], f"{f['periods_done']} of {f['periods_planned']}",
             f"{f['trip_time_s'] * 1e3:.2f} ms", f["max_current_logged_a"],
             f["max_speed_logged_rpm"], "yes" if c["outcome"] == "passed" else c["outcome"]]
            for c, f in procs if "trip" in f]
    w(_table(["case", "trip (logged as event)", "periods", "at", "max |i| logged (A)",
              "max speed logged (rpm)", "passed"], rows))
    w("")
    w(f"## 4. Soak ({soak['minutes']:.1f} min, real time at {soak['fs_hz']:g} Hz)")
    w("")
    w("`benchmarks/soak.py`: consecutive real-time runs of E7 (`aave`, realistic sensing) "
      f"against the real simulated DSP over a pty, {soak['chunk_s']:g} s each, every log "
      "written, read back and checked; RSS sampled from a separate process.")
    w("")
    rows = [["runs", soak["runs"]], ["periods run / planned", f"{soak['periods']} / "
                                                               f"{soak['planned']}"],
            ["late periods", f"{soak['late']} ({100 * soak['late_fraction']:.3f} %)"],
            ["answers late (stale)", soak["stale"]],
            ["frames lost (answers never received)", soak["answers_never_received"]],
            ["CRC / framing / unknown-id errors", soak["frame_errors"]],
            ["MCAP block records written / expected",
             f"{soak['block_records_written']} / {soak['block_records_expected']}"],
            ["periods / late periods in the logs", f"{soak['logged_periods']} / "
                                                   f"{soak['logged_late']}"],
            ["runs whose log did not match", soak["mcap_mismatches"]],
            ["bench RSS first / last / peak (MiB, after run 1)",
             f"{soak['bench_rss_mib']['first']} / {soak['bench_rss_mib']['last']} / "
             f"{soak['bench_rss_mib']['peak']}"],
            ["bench RSS after each run (MiB)", soak["bench_rss_after_each_run_mib"]],
            ["bench RSS growth", f"{soak['bench_rss_growth_mib']:+.2f} MiB "
                                 f"({'flat' if soak['flat'] else 'GROWING'})"],
            ["DUT RSS first / last / peak (MiB)",
             f"{soak['dut_rss_mib']['first']} / {soak['dut_rss_mib']['last']} / "
             f"{soak['dut_rss_mib']['peak']}"],
            ["errors / trips", f"{soak['errors'] or 'none'} / {soak['trips'] or 'none'}"]]
    w(_table(["", "value"], rows))
    w("")
    w("Late periods here are real-time misses of this host (2 cores shared with whatever "
      "else runs), not lost frames: every late answer arrived, after its deadline.")
    w("")
    w("## 5. Open bugs (strict xfail in the tests: they fail once fixed)")
    w("")
    if open_bugs:
        seen = {}
        for c in open_bugs:                       # parametrized cases share one reason
            seen.setdefault(c["message"], []).append(c["name"])
        for message, names in seen.items():
            w(f"- {', '.join(f'`{n}`' for n in names)}: {message}")
    else:
        w("None.")
    w("")
    if found:
        w(f"Regression tests of fixed bugs: {', '.join(sorted({c['name'].split('[')[0] for c in found}))}.")
        w("")
    return "\n".join(L)


def below_marker(text: str) -> str:
    """The generated page as one section of a longer page: its title becomes a level-2
    heading, its sections level 3."""
    lines = ["#" + ln if ln.startswith("## ") else ln for ln in text.splitlines()]
    lines[0] = "## Test-suite figures (generated)"
    return "\n".join(lines)


def _found_texts() -> dict:
    sys.path.insert(0, str(REPO / "tests"))
    sys.path.insert(0, str(REPO))
    try:
        import importlib
        mod = importlib.import_module("test_fuzz")
        return dict(mod.FOUND)
    except Exception as err:  # noqa: BLE001 — the page must still be written
        return {"(unavailable)": f"cannot import tests/test_fuzz.py: {err}"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--soak-minutes", type=float, default=1.0)
    ap.add_argument("--soak-chunk-s", type=float, default=15.0,
                    help="seconds per soak run (default 15: several runs even in 1 min)")
    ap.add_argument("-o", "--output", default=str(REPO / "docs" / "reliability.md"))
    a = ap.parse_args(argv)
    meta = {"date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "git": git_revision(), "machine": machine()}
    with tempfile.TemporaryDirectory(prefix="reliability-") as tmp:
        tests = run_tests(Path(tmp) / "junit.xml")
        soak = run_soak(a.soak_minutes, a.soak_chunk_s, Path(tmp) / "soak.json")
    text = page(tests, soak, meta, a.soak_minutes)
    out = Path(a.output)
    head = out.read_text().split(MARKER)[0] if out.exists() else ""
    if MARKER in (out.read_text() if out.exists() else ""):
        text = head + MARKER + "\n\n" + below_marker(text)
    out.write_text(text + "\n")
    print(f"wrote {a.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
