"""The emulated target end to end: a DSP process, real transports, lockstep and real time.

Lockstep must reproduce the ``model`` target bit for bit (same switching sequence).
Faults are injected by tests/fake_dut.py — the reference DSP plus one misbehaviour —
over the real pty: each must end as a counted event or a clear error, never a hang.
"""

import dataclasses
import os
import shlex
import subprocess
import sys
import time

import numpy as np
import pytest

from hil.dut.dut_process import DutOptions
from hil.targets.emulated import EmulatedOptions, run_emulated
from hil.plan.experiments import EXPERIMENTS
from hil.targets.model import run_once

from helpers import child_processes, fake_dut as fake, plant_1khz_unprotected, run_in_netns

E1, E7 = EXPERIMENTS["E1"], EXPERIMENTS["E7"]


def short(exp, seconds):
    return dataclasses.replace(exp, duration_s=seconds)


def run(exp, controller="aave", plant=None, **opts):
    dut = DutOptions(**{k: v for k, v in opts.items() if k in DutOptions.__dataclass_fields__})
    rest = {k: v for k, v in opts.items() if k not in DutOptions.__dataclass_fields__}
    return run_emulated(exp, exp.cases[0], exp.points()[0], controller, plant=plant,
                        options=EmulatedOptions(dut=dut, **rest))


SLOW_PLANT = plant_1khz_unprotected()


@pytest.fixture(scope="module")
def e1_model():
    return run_once(E1, E1.cases[0], E1.points()[0], "aave")


def test_e1_lockstep_over_serial_matches_model_exactly(e1_model):
    r = run(E1)
    assert r.complete, r.error
    assert r.dut == "SIMD 2.0"
    assert r.switching_digest == e1_model.switching_digest
    np.testing.assert_array_equal(r.data["theta_rad"], e1_model.data["theta_rad"])
    assert r.metrics["itae_pos"] == e1_model.metrics["itae_pos"]
    assert r.link_stats["crc_errors"] == 0 and r.link_stats["received"] >= 15_000


def test_e7_realistic_lockstep_over_serial_matches_model_exactly():
    exp = short(E7, 0.5)
    model = run_once(exp, exp.cases[0], exp.points()[0], "nmpsc")
    r = run(exp, "nmpsc")
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    # the DUT reports its loop time and the horizon it used
    assert np.all(r.data["horizon"] == 4)
    assert r.metrics["loop_time_dut_max_us"] > 0


CAN_SCRIPT = r"""
import json
from hil.plan.experiments import EXPERIMENTS
from hil.targets.model import run_once
from hil.targets.emulated import run_emulated, EmulatedOptions
from hil.dut.dut_process import DutOptions
E1 = EXPERIMENTS["E1"]
m = run_once(E1, E1.cases[0], E1.points()[0], "aave")
r = run_emulated(E1, E1.cases[0], E1.points()[0], "aave", options=EmulatedOptions(
    dut=DutOptions(link="can", can_channel="239.74.163.9", dut_cmd=%r)))
print(json.dumps({"model": m.switching_digest, "can": r.switching_digest, "error": r.error,
                  "complete": r.complete, "stats": r.link_stats}))
"""


def test_e1_lockstep_over_can_matches_model_exactly():
    res = run_in_netns(CAN_SCRIPT % None)
    assert res["complete"], res["error"]
    assert res["can"] == res["model"]


def test_unknown_can_ids_are_counted_and_the_run_still_matches():
    res = run_in_netns(CAN_SCRIPT.replace('E1 = EXPERIMENTS["E1"]',
                                          'import dataclasses; E1 = dataclasses.replace('
                                          'EXPERIMENTS["E1"], duration_s=0.05)')
                       % fake("--unknown-can-id"))
    assert res["complete"], res["error"]
    assert res["can"] == res["model"]
    assert res["stats"]["unknown_ids"] == 500


def test_corrupted_and_truncated_serial_frames_are_counted_not_fatal():
    exp = short(E1, 0.05)
    model = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = run(exp, dut_cmd=fake("--garbage-every 10"))
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    assert r.link_stats["crc_errors"] == 50
    assert r.link_stats["framing_errors"] >= 100


def test_duplicated_and_out_of_order_actuations_are_counted_as_stale():
    exp = short(E1, 0.05)
    model = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    for flag in ("--duplicate", "--stale-first"):
        r = run(exp, dut_cmd=fake(flag))
        assert r.complete, r.error
        assert r.switching_digest == model.switching_digest, flag
        assert r.link_stats["stale"] >= 499, flag


@pytest.mark.timing
def test_late_dut_in_lockstep_is_retried_and_the_run_completes():
    exp = short(E1, 0.02)
    model = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    r = run(exp, dut_cmd=fake("--late-every 50 --late-s 0.15"), response_timeout_s=0.1)
    assert r.complete, r.error
    assert r.switching_digest == model.switching_digest
    assert r.link_stats["stale"] >= 1     # the late answer arrives after the retry


@pytest.mark.timing
def test_dut_that_dies_mid_run_gives_a_clear_error_and_keeps_the_data():
    t0 = time.monotonic()
    r = run(short(E1, 0.2), dut_cmd=fake("--die-after 300"), response_timeout_s=0.2)
    assert time.monotonic() - t0 < 20
    assert not r.complete
    assert "the DUT link serial:" in r.error and "lost at period 300" in r.error
    assert "last good seq 299" in r.error and "exited with code 3" in r.error
    assert r.periods_done == 300
    assert r.metrics["itae_pos"] >= 0     # what was logged up to the failure is kept


@pytest.mark.timing
def test_dut_that_stops_answering_names_link_sequence_and_time():
    t0 = time.monotonic()
    r = run(short(E1, 0.2), dut_cmd=fake("--silent-after 100"), response_timeout_s=0.1,
            retries=1)
    assert time.monotonic() - t0 < 20
    assert not r.complete
    assert "stopped answering on serial:" in r.error
    assert "period 100" in r.error and "last good seq 99" in r.error
    assert "0.0100 s of the run done" in r.error


def test_protocol_version_mismatch_is_refused():
    r = run(short(E1, 0.01), dut_cmd=fake("--version 7"))
    assert not r.complete
    assert "protocol version mismatch" in r.error and "version 7" in r.error


def test_dut_that_cannot_start_is_reported_with_its_stderr():
    r = run(short(E1, 0.01), dut_cmd=f"{shlex.quote(sys.executable)} -c "
                                     "'import sys; sys.exit(\"firmware image not found\")'")
    assert not r.complete
    assert "exited with code 1" in r.error and "firmware image not found" in r.error


def test_wrong_firmware_name_is_refused():
    r = run(short(E1, 0.01), expect_name="AAVE")
    assert "wrong DUT: expected firmware 'AAVE'" in r.error


@pytest.mark.timing
def test_realtime_mode_counts_late_periods_and_holds_the_state():
    """Paced at 10 kHz against a DUT late by 0.3 ms every third period (the simulated
    DSP alone is on time on an idle host): late periods hold the previous state, and
    every one is counted."""
    exp = short(E7, 0.2)
    r = run(exp, "aave", timing="realtime", dut_cmd=fake("--late-every 3 --late-s 0.0003"))
    assert r.error is None
    d = r.data
    late = d["late"]
    assert late.sum() >= r.periods_done // 10, int(late.sum())
    assert r.metrics["late_periods"] == int(late.sum()) == r.link_stats["late"]
    k = np.nonzero(late)[0]
    k = k[k > 0]
    np.testing.assert_array_equal(d["chosen_state"][k], d["chosen_state"][k - 1])
    on_time = np.nonzero(~late)[0]
    assert np.all(d["response_us"][on_time] > 0)
    assert np.isfinite(d["bench_lateness_us"]).all()


def test_ctrl_c_leaves_no_dsp_process_behind():
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", "E1", "--target",
                             "emulated", "--controller", "nmpsc"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        dsp = None
        deadline = time.monotonic() + 60
        while dsp is None and time.monotonic() < deadline:
            dsp = next(iter(child_processes(proc.pid)), None)
            time.sleep(0.1)
        assert dsp is not None, "the DSP process never started"
        time.sleep(1.0)
        proc.send_signal(2)   # SIGINT = Ctrl-C
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    time.sleep(0.5)
    assert not os.path.exists(f"/proc/{dsp}") or \
        open(f"/proc/{dsp}/stat").read().rsplit(")", 1)[1].split()[0] == "Z"


@pytest.mark.timing
def test_realtime_detects_a_dut_that_goes_silent():
    """At 1 kHz (protections off), so that a Python DUT sharing its CPU with the bench
    answers its 50 periods early on any host: at 10 kHz a slow one can trickle those
    answers out over the whole run, each resetting the silence count."""
    exp = short(E7, 2.0)
    t0 = time.monotonic()
    r = run(exp, "aave", plant=SLOW_PLANT, timing="realtime", max_silent_periods=500,
            dut_cmd=fake("--silent-after 50"))
    assert time.monotonic() - t0 < 20
    assert r.error is not None and "no actuation at all for 500 periods" in r.error, \
        (r.error, r.trip, r.periods_done, r.link_stats)
    assert r.periods_done < exp.duration_s / SLOW_PLANT.ts_s
