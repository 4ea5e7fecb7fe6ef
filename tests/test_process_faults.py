"""Process faults: the DUT killed, its serial port closed, the CAN bus gone silent, and
plant protection trips.

Each run is logged live, as the pytest plugin logs emulated runs
(``start_run_log(plan, target, path)``, ``target.run(plan, log=log)``, then
``finish_run_log``). For every fault: the run ends within a bounded time with an error
that says what happened, the MCAP file reads back marked incomplete with that error, the
HTML report shows it (INCOMPLETE + the error text), and no process, pty or other file
descriptor is left behind. Times to detection are recorded (``record_property``) for
``benchmarks/reliability_report.py``.
"""

from __future__ import annotations

import dataclasses
import html
import json
import os
import re
import signal
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import helpers
from hil.dut.dut_process import DutOptions
from hil.plan.run_plan import plan_run
from hil.targets.emulated import EmulatedOptions, EmulatedTarget
from hil.plan.experiments import EXPERIMENTS
from hil.run.log_run import finish_run_log, start_run_log
from runrecord import read_run
from plant_rt.params import PlantConfig, ProtectionParams
from reports import build_report

from helpers import child_processes, fake_dut as fake

REPO = Path(__file__).resolve().parent.parent
E1, E7 = EXPERIMENTS["E1"], EXPERIMENTS["E7"]
#: a fault must end the run within this many seconds of happening
DETECT_BOUND_S = 5.0


def short(exp, seconds):
    return dataclasses.replace(exp, duration_s=seconds)


def children() -> dict[int, str]:
    """Live (non-zombie) child processes of this process: pid → command line."""
    return child_processes()


def open_fds() -> dict[int, str]:
    out = {}
    for fd in os.listdir("/proc/self/fd"):
        try:
            out[int(fd)] = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            pass
    return out


def is_pty(target: str) -> bool:
    return target == "/dev/ptmx" or target.startswith("/dev/pts/")


class Leaks:
    """Snapshot of children and fds; ``check()`` after the run (the fd of the listing
    itself and of pytest's capture come and go, so compare sets, not counts alone)."""

    def __init__(self):
        self.fds = open_fds()
        self.children = children()

    def check(self) -> dict:
        deadline = time.monotonic() + 2.0
        while (new := set(children()) - set(self.children)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not new, f"processes left behind: {new}"
        after = open_fds()
        leaked = {fd: t for fd, t in after.items()
                  if fd not in self.fds or self.fds[fd] != t}
        leaked = {fd: t for fd, t in leaked.items() if not t.startswith("/proc/")}
        assert not leaked, f"file descriptors left open: {leaked}"
        assert not any(is_pty(t) for t in after.values() if t not in self.fds.values()), after
        return {"fds_before": len(self.fds), "fds_after": len(after),
                "ptys_open_after": sum(is_pty(t) for t in after.values())}


def live_run(exp, path: Path, controller="aave", plant=None, on_flush=None, **opts):
    """A run logged live to ``path``, finished as the plugin finishes it.

    ``on_flush(periods)`` is called after each live flush of the log (every 1000
    periods in lockstep): a hook that acts on the DUT at a known period."""
    dut = DutOptions(**{k: v for k, v in opts.items() if k in DutOptions.__dataclass_fields__})
    rest = {k: v for k, v in opts.items() if k not in DutOptions.__dataclass_fields__}

    plan = plan_run(exp, exp.cases[0], exp.points()[0], controller, plant=plant)
    target = EmulatedTarget(EmulatedOptions(dut=dut, **rest))
    log = start_run_log(plan, target, path)
    if on_flush is not None:
        write = log.write_blocks

        def write_blocks(data, upto, ts_s):
            write(data, upto, ts_s)
            on_flush(upto)
        log.write_blocks = write_blocks

    t0 = time.monotonic()
    r = target.run(plan, log=log)
    t_end = time.monotonic()
    finish_run_log(log, r).finish()
    return r, t0, t_end


def check_log_and_report(path: Path, r, tmp_path: Path, must_say: str) -> dict:
    rec = read_run(path)
    assert not rec.complete
    assert must_say in (rec.incomplete_reason or ""), rec.incomplete_reason
    assert rec.result["periods"] == r.periods_done < rec.result["periods_planned"]
    n_logged = rec.data["theta_rad"].size if "theta_rad" in rec.data else 0
    assert n_logged == r.periods_done
    np.testing.assert_array_equal(rec.data["theta_rad"], r.data["theta_rad"])
    kinds = [e["kind"] for e in rec.events]
    page = tmp_path / "report.html"
    build_report([path], page)
    text = page.read_text()
    assert "INCOMPLETE" in text
    assert html.escape(must_say, quote=True) in text or must_say in text
    return {"periods_logged": n_logged, "events": sorted(set(kinds)),
            "incomplete_reason": (rec.incomplete_reason or "").splitlines()[0][:200]}


def record(record_property, name: str, figures: dict) -> None:
    record_property("process_fault", json.dumps({"name": name, **figures}))
    print(f"\n{name}: {json.dumps(figures)}")


# ------------------------------------------------------------------ serial

@pytest.mark.timing
def test_dut_killed_mid_run(tmp_path, record_property):
    """SIGKILL to the simulated DSP right after the log's first live flush (period 1000)."""
    leaks = Leaks()
    killed = {}

    def kill(upto):
        if killed:
            return
        # this run's DSP: not one a session of this process keeps between its tests
        (pid,) = [p for p, cmd in children().items()
                  if "dsp_sim.process" in cmd and p not in leaks.children]
        os.kill(pid, signal.SIGKILL)
        killed.update(pid=pid, at=time.monotonic(), period=upto)
        deadline = time.monotonic() + 2.0           # dead (a zombie until reaped) before
        while time.monotonic() < deadline:         # the bench sends the next period
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                    break
            time.sleep(0.001)

    exp = short(E1, 1.0)
    path = tmp_path / "killed.mcap"
    r, t0, t_end = live_run(exp, path, on_flush=kill, response_timeout_s=0.5)
    detect = t_end - killed["at"]
    assert killed["period"] == 1000
    assert detect < DETECT_BOUND_S
    assert not r.complete and r.trip is None
    assert "lost at period 1000" in r.error and "last good seq 999" in r.error
    assert "exited with code -9" in r.error            # -SIGKILL
    assert r.periods_done == 1000
    figures = check_log_and_report(path, r, tmp_path, "lost at period 1000")
    figures.update(leaks.check())
    record(record_property, "DUT process killed (SIGKILL) mid-run, serial lockstep",
           {"detected_after_s": round(detect, 3), "error": r.error.splitlines()[0][:200],
            "periods_done": r.periods_done, "periods_planned": r.periods_planned, **figures})


@pytest.mark.timing
def test_serial_port_closed_under_the_bench(tmp_path, record_property):
    """The DUT closes its end of the pty after 300 answers and stays alive."""
    leaks = Leaks()
    exp = short(E1, 0.2)
    path = tmp_path / "closed.mcap"
    r, t0, t_end = live_run(exp, path, dut_cmd=fake("--close-port-after 300"),
                            response_timeout_s=0.5)
    assert not r.complete
    assert "lost at period 300" in r.error and "read failed" in r.error, r.error
    assert "exited with code" not in r.error           # it was alive: only the port went
    closed_at = float(re.search(r"fake_dut: closed \S+ at ([\d.]+)", r.error).group(1))
    detect = time.time() - (time.monotonic() - t_end) - closed_at
    assert 0 <= detect < DETECT_BOUND_S
    figures = check_log_and_report(path, r, tmp_path, "lost at period 300")
    figures.update(leaks.check())
    record(record_property, "serial port closed by the DUT (process alive), serial lockstep",
           {"detected_after_s": round(detect, 3), "error": r.error.splitlines()[0][:200],
            "periods_done": r.periods_done, **figures})


@pytest.mark.timing
def test_serial_port_closed_in_realtime(tmp_path, record_property):
    """The same in real time (1 kHz): the read fails at once, no waiting for silence."""
    leaks = Leaks()
    exp = short(E7, 1.0)
    path = tmp_path / "closed-rt.mcap"
    plant = PlantConfig(ts_s=1e-3, protection=ProtectionParams(max_current_a=1e6))
    r, t0, t_end = live_run(exp, path, plant=plant, timing="realtime",
                            dut_cmd=fake("--close-port-after 200"))
    assert not r.complete and "lost at period" in r.error and "read failed" in r.error
    closed_at = float(re.search(r"fake_dut: closed \S+ at ([\d.]+)", r.error).group(1))
    detect = time.time() - (time.monotonic() - t_end) - closed_at
    assert 0 <= detect < DETECT_BOUND_S
    figures = check_log_and_report(path, r, tmp_path, "lost at period")
    figures.update(leaks.check())
    record(record_property, "serial port closed by the DUT, real time 1 kHz",
           {"detected_after_s": round(detect, 3), "error": r.error.splitlines()[0][:200],
            "periods_done": r.periods_done, **figures})


# ------------------------------------------------------------------ CAN

CAN_SCRIPT = textwrap.dedent(r"""
    import dataclasses, json, os, sys, time
    sys.path.insert(0, {tests!r})
    from test_process_faults import Leaks, live_run, check_log_and_report
    from pathlib import Path
    from hil.plan.experiments import EXPERIMENTS
    tmp = Path({tmp!r})
    leaks = Leaks()
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.2)
    r, t0, t_end = live_run(exp, tmp / "can-silent.mcap", link="can",
                            can_channel="239.74.163.31", dut_cmd={cmd!r},
                            response_timeout_s=0.1, retries=2)
    out = {{"error": r.error, "complete": r.complete, "periods": r.periods_done,
            "stats": r.link_stats, "t_end_wall": time.time() - (time.monotonic() - t_end)}}
    out.update(check_log_and_report(tmp / "can-silent.mcap", r, tmp, "stopped answering"))
    out.update(leaks.check())
    print(json.dumps(out))
""")


def run_in_netns(script: str) -> dict:
    return helpers.run_in_netns(script, cwd=REPO, timeout_s=120)


def test_can_bus_goes_silent(tmp_path, record_property):
    """Over CAN (udp_multicast, in a network namespace) the DUT shuts its CAN socket
    after 200 answers and stays alive: nothing more arrives on the bus."""
    res = run_in_netns(CAN_SCRIPT.format(tests=str(Path(__file__).parent), tmp=str(tmp_path),
                                         cmd=fake("--close-port-after 200")))
    assert not res["complete"]
    err = res["error"]
    assert "stopped answering on can:udp_multicast" in err and "period 200" in err, err
    assert "after 3 attempts of 0.1 s" in err
    closed_at = float(re.search(r"fake_dut: closed \S+ at ([\d.]+)", err).group(1))
    detect = res["t_end_wall"] - closed_at
    assert 0.3 <= detect < DETECT_BOUND_S           # 3 attempts × 0.1 s, then the error
    assert res["periods"] == 200 and res["stats"]["timeouts"] >= 3
    record(record_property, "CAN bus silent (DUT closed its socket), CAN lockstep",
           {"detected_after_s": round(detect, 3), "error": err.splitlines()[0][:200],
            **{k: res[k] for k in ("periods", "periods_logged", "events",
                                   "incomplete_reason", "fds_before", "fds_after",
                                   "ptys_open_after")}})


# ------------------------------------------------------------------ plant protection

@pytest.mark.parametrize("state, protection, reason", [
    (1, ProtectionParams(max_current_a=100.0), "over-current"),
    (2, ProtectionParams(max_current_a=1e6, max_speed_rpm=100.0), "over-speed"),
], ids=["over-current", "over-speed"])
def test_stuck_vector_trips_the_drive(tmp_path, record_property, state, protection, reason):
    """A DUT that always applies one active vector (a stuck gate driver): V1 drives the
    current up to Vdc·2/3 / Rs ≈ 125 A (trip at 100 A); V2 pulls the rotor round (trip
    at 100 rpm). The drive trips, as a real one would, and the run stops at once."""
    leaks = Leaks()
    exp = short(E1, 0.1)
    path = tmp_path / f"trip-{reason}.mcap"
    t0 = time.monotonic()
    r, _, t_end = live_run(exp, path, plant=PlantConfig(protection=protection),
                           dut_cmd=fake(f"--constant-state {state}"))
    assert r.error is None, r.error
    assert r.trip is not None and r.trip.startswith(reason), r.trip
    assert not r.complete and r.periods_done < r.periods_planned
    assert np.all(r.data["applied_state"][1:] == state)   # the stuck vector was applied
    assert np.isfinite(r.data["i_d_a"]).all() and np.isfinite(r.data["omega_rad_s"]).all()
    assert t_end - t0 < 30
    rec = read_run(path)
    trips = [e for e in rec.events if e["kind"] == "trip"]
    assert len(trips) == 1 and trips[0]["detail"].startswith(reason)
    assert rec.result["trip"] == r.trip and not rec.complete
    page = tmp_path / "report.html"
    build_report([path], page)
    text = page.read_text()
    assert "INCOMPLETE" in text and reason in text
    figures = leaks.check()
    i_max = float(np.max(np.hypot(r.data["i_d_a"], r.data["i_q_a"])))
    n_max = float(np.max(np.abs(r.data["omega_rad_s"]))) / 4 * 60 / (2 * np.pi)
    record(record_property, f"stuck vector V{state}: {reason} trip",
           {"trip": r.trip, "periods_done": r.periods_done,
            "periods_planned": r.periods_planned, "trip_time_s": r.periods_done * 1e-4,
            "max_current_logged_a": round(i_max, 2), "max_speed_logged_rpm": round(n_max, 2),
            **figures})
