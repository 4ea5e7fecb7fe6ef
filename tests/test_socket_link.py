"""The local socket link (``--link socket``) and the polling waits of lockstep runs.

Both change only how fast the bytes move: the same COBS frames as over a pty, so a
lockstep run gives the same record over either link, with or without polling, with the
simulated DSP and with the C firmware.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from drivers.registry import open_child_link, open_link, parse_link_spec
from hil.targets.bench_config import parse_bench
from hil.dut import cpu_claim
from hil.dut.dut_process import DutOptions
from hil.plan.experiments import EXPERIMENTS
from hil.run.recorder import LINK_COLUMNS
from hil.targets.emulated import (LOCKSTEP_SPIN_US, EmulatedOptions, EmulatedTarget,
                                  run_emulated)
from plant_rt.errors import ConfigError


def test_a_socket_child_link_hands_the_dut_an_inherited_descriptor():
    child = open_child_link("socket")
    try:
        assert child.dut_spec.startswith("socket:fd:") and child.pass_fds
        dut = open_link(child.dut_spec, role="dut")       # what the DUT process does
        child.link.write_raw(b"\x01\x02\x00")
        assert dut.read_available(1.0) == b"\x01\x02\x00"
        dut.shutdown()
        child.dut_has_opened()
        assert child.pass_fds == ()
    finally:
        child.link.shutdown()
        child.close()


@pytest.mark.parametrize("text", ["socket:/tmp/dut.sock", "socket:fd:x", "socket:fd:5@9600"])
def test_a_bad_socket_spec_says_what_a_socket_link_is(text):
    with pytest.raises(ConfigError, match="socket:fd:N, the descriptor a DUT process inherits"):
        parse_link_spec(text)


def test_a_socket_link_on_a_descriptor_that_is_not_open_is_refused():
    with pytest.raises(ConfigError, match="descriptor 987 is not open here"):
        open_link("socket:fd:987", role="dut")


def test_a_bench_file_cannot_name_a_socket_link():
    with pytest.raises(ConfigError, match="connects only a DUT process the bench starts"):
        parse_bench({"target": {"kind": "hil"}, "link": {"type": "socket"}}, "b.toml")


def _sil_argv():
    from hil.targets import sil_build as sil
    if sil.compiler() is None:
        pytest.skip("no C compiler (cc/gcc) on PATH: the firmware's host build cannot be made")
    binary = sil.build("float")
    return lambda link, spin_us: sil.dut_argv(binary, link, spin_us)


@pytest.mark.parametrize("dut", ["dsp", "sil"])
@pytest.mark.parametrize("exp_id", ["E1", "E7"])
def test_lockstep_runs_are_the_same_over_pty_and_socket_polling_or_not(dut, exp_id):
    argv = _sil_argv() if dut == "sil" else None
    exp = dataclasses.replace(EXPERIMENTS[exp_id], duration_s=0.05)
    runs = {}
    for link, spin in (("serial", 0.0), ("serial", None), ("socket", 0.0), ("socket", None)):
        opts = EmulatedOptions(spin_us=spin, dut=DutOptions(link=link, dut_argv=argv))
        r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave", options=opts)
        assert r.complete, r.error
        runs[link, spin] = r
    ref = runs["serial", 0.0]
    for key, r in runs.items():
        for name, values in ref.data.items():
            if name not in LINK_COLUMNS:
                np.testing.assert_array_equal(values, r.data[name], err_msg=f"{key} {name}")


def test_lockstep_polls_and_real_time_does_not(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu_claim, "lock_dir", lambda: tmp_path)   # this host's claims
    lock = EmulatedTarget(EmulatedOptions(timing="lockstep"))
    rt = EmulatedTarget(EmulatedOptions(timing="realtime"))
    try:
        polls = len(os.sched_getaffinity(0)) >= 2
        assert lock.options.spin_us == lock.options.dut.spin_us == (LOCKSTEP_SPIN_US
                                                                     if polls else 0.0)
        assert rt.options.spin_us == rt.options.dut.spin_us == 0.0
    finally:
        lock.close()
        rt.close()
    with pytest.raises(ConfigError, match="spin_us = -1"):
        EmulatedOptions(spin_us=-1)


def test_lockstep_sessions_poll_only_while_they_hold_one_of_the_hosts_poll_slots(
        monkeypatch, tmp_path):
    """Two polling lockstep sessions on two cores took turns with each other's polls (E7
    15.5 s each instead of 2.9 s): one session per pair of CPUs polls, the others block at
    once, and a closed session gives its slot back."""
    monkeypatch.setattr(cpu_claim, "lock_dir", lambda: tmp_path)
    slots = len(os.sched_getaffinity(0)) // 2
    polling = [EmulatedTarget(EmulatedOptions(timing="lockstep")) for _ in range(slots)]
    extra = EmulatedTarget(EmulatedOptions(timing="lockstep"))
    try:
        assert [t.options.spin_us for t in polling] == [LOCKSTEP_SPIN_US] * slots
        assert extra.options.spin_us == extra.options.dut.spin_us == 0.0
        given = EmulatedTarget(EmulatedOptions(timing="lockstep", spin_us=50.0))
        assert given.options.spin_us == 50.0             # what a user sets is kept
        given.close()
        if polling:
            polling.pop().close()
            again = EmulatedTarget(EmulatedOptions(timing="lockstep"))
            assert again.options.spin_us == LOCKSTEP_SPIN_US
            polling.append(again)
    finally:
        for t in (*polling, extra):
            t.close()


@pytest.mark.timing
def test_a_real_time_run_over_a_socket_counts_its_late_periods():
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.05)
    opts = EmulatedOptions(timing="realtime", dut=DutOptions(link="socket"))
    r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave", options=opts)
    assert r.periods_done == 500 and r.error is None
    assert int(r.data["late"].sum()) == r.link_stats["late"]


@pytest.mark.parametrize("value", ["-1", "x", "2e6"])
def test_the_dut_programs_refuse_a_bad_spin_time(value):
    out = subprocess.run([sys.executable, "-m", "dsp_sim.process", "--link", "serial:loop://",
                          "--spin-us", value], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--spin-us" in out.stderr
    argv = _sil_argv()("serial:/dev/null", 0.0) + ["--spin-us", value]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and f"--spin-us {value}" in out.stderr, out.stderr


@pytest.mark.timing
def test_a_real_time_run_can_share_one_cpu_with_its_dut_and_gives_the_others_back():
    import os
    from hil.plan.run_plan import plan_run
    cpu = sorted(os.sched_getaffinity(0))[0]
    before = os.sched_getaffinity(0)
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.02)
    target = EmulatedTarget(EmulatedOptions(timing="realtime", cpu=cpu, keep_dut=True,
                                            dut=DutOptions(link="socket")))
    try:
        r = target.run(plan_run(exp, exp.cases[0], exp.points()[0], "aave"))
        assert r.error is None
        assert os.sched_getaffinity(target._dut.proc.pid) == {cpu}
        assert os.sched_getaffinity(0) == before           # the bench thread: restored
    finally:
        target.close()
    assert EmulatedTarget(EmulatedOptions(timing="lockstep", cpu=cpu)).options.dut.cpu is None


@pytest.mark.timing
def test_a_cpu_this_process_cannot_use_is_refused_naming_the_ones_it_can():
    with pytest.raises(ConfigError, match="cpu = 4096 is not a CPU this process may run on"):
        EmulatedOptions(cpu=4096)
    with pytest.raises(ConfigError, match=r"b.toml: \[timing\] cpu = 4096"):
        parse_bench({"timing": {"mode": "realtime", "cpu": 4096}}, "b.toml")


@pytest.mark.parametrize("dut", ["dsp", "sil"])
@pytest.mark.timing
def test_real_time_applies_what_lockstep_applies_until_a_period_is_late(dut):
    """Same plant, same DUT, same answers: the paced run differs from the lockstep run
    only from its first late period on (a held state). At 1 kHz late periods are rare,
    so the comparison covers most of the run; no time is asserted."""
    from plant_rt.params import PlantConfig
    argv = _sil_argv() if dut == "sil" else None
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.3)
    plant = PlantConfig(ts_s=1e-3)
    runs = {}
    for timing in ("lockstep", "realtime"):
        opts = EmulatedOptions(timing=timing, dut=DutOptions(link="socket", dut_argv=argv))
        runs[timing] = run_emulated(exp, exp.cases[0], exp.points()[0], "aave", plant=plant,
                                    options=opts)
    ls, rt = runs["lockstep"].data, runs["realtime"].data
    late = np.nonzero(rt["late"])[0]
    upto = int(late[0]) if late.size else rt["late"].size
    assert upto >= 10, f"period {upto} of a 1 kHz run was already late"
    np.testing.assert_array_equal(rt["applied_state"][:upto], ls["applied_state"][:upto])
    np.testing.assert_array_equal(rt["theta_rad"][:upto], ls["theta_rad"][:upto])


@pytest.mark.timing
def test_real_time_sessions_on_one_host_claim_different_cpus_and_give_them_back(tmp_path,
                                                                              monkeypatch):
    import os
    from hil.dut import cpu_claim
    monkeypatch.setattr(cpu_claim, "lock_dir", lambda: tmp_path)
    cpus = sorted(os.sched_getaffinity(0))
    first = EmulatedTarget(EmulatedOptions(timing="realtime"))
    assert first.options.cpu == first.options.dut.cpu == cpus[-1]
    assert "bench and DUT on CPU" in first.describe()
    second = EmulatedTarget(EmulatedOptions(timing="realtime"))
    if len(cpus) > 1:
        assert second.options.cpu == cpus[-2]
    others = [cpu_claim.claim_cpu(tmp_path) for _ in cpus]
    third = EmulatedTarget(EmulatedOptions(timing="realtime"))
    assert third.options.cpu is None            # every CPU held: the loop runs unpinned
    first.close()
    again = EmulatedTarget(EmulatedOptions(timing="realtime"))
    assert again.options.cpu == cpus[-1]        # given back at close
    for t in (second, third, again):
        t.close()
    for c in others:
        if c is not None:
            c.release()
    board = EmulatedTarget(EmulatedOptions(timing="realtime", dut=DutOptions(
        link_spec=parse_link_spec("serial:/dev/ttyUSB0"))))
    assert board.options.cpu is None            # no DUT process: nothing to share with


@pytest.mark.parametrize("value, expected", [("auto", "auto"), ("none", None), (0, 0)])
@pytest.mark.timing
def test_the_bench_file_cpu_setting(value, expected):
    cfg = parse_bench({"timing": {"mode": "realtime", "cpu": value}}, "b.toml")
    assert cfg.cpu == expected
    with pytest.raises(ConfigError, match=r'b.toml: \[timing\] cpu = .fast. is not allowed: '
                                          r'a CPU number, "auto" \(default\) or "none"'):
        parse_bench({"timing": {"cpu": "fast"}}, "b.toml")
