"""One DUT process per session, CONTROL RESET between runs (as a board would be): the
targets the factory makes (CLI, pytest) keep their DUT, and RESET really resets — the
same run twice in one session, with other runs between, gives the same digest."""

import dataclasses

import pytest

from hil.targets import sil_build as sil
from hil.dut.dut_process import DutOptions
from hil.plan.experiments import EXPERIMENTS
from hil.plan.run_plan import plan_run
from hil.targets.emulated import EmulatedOptions, EmulatedTarget
from hil.targets.factory import TargetRequest, open_target
from hil.targets.model import run_once

E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.15)
E7 = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.15)


def _plans():
    a = plan_run(E1, E1.cases[0], E1.points()[0], "aave")
    b = plan_run(E7, E7.cases[0], E7.points()[0], "nmpsc", {"n2": 5})   # codes, other flags
    c = plan_run(E1, E1.cases[0], E1.points()[0], "mpsc", {"kp": 200.0})
    return a, b, c


def _one_session(target):
    a, b, c = _plans()
    try:
        first = target.run(a)
        pid = target._dut.proc.pid
        others = [target.run(b), target.run(c)]
        again = target.run(a)
        assert target._dut.proc.pid == pid, "a new DUT process was started between runs"
    finally:
        target.close()
    assert target._dut is None
    for r in (first, *others, again):
        assert r.complete, r.error
    assert again.switching_digest == first.switching_digest
    assert again.metrics["itae_pos"] == first.metrics["itae_pos"]
    for r, (exp, controller, overrides) in zip(
            (first, *others), ((E1, "aave", None), (E7, "nmpsc", {"n2": 5}),
                               (E1, "mpsc", {"kp": 200.0}))):
        model = run_once(exp, exp.cases[0], exp.points()[0], controller, overrides)
        assert r.switching_digest == model.switching_digest, (exp.id, controller)
    assert others[1].dut_settings["kp"] == 200.0 and others[0].dut_settings["n2"] == 5
    return first, again


def test_simulated_dsp_one_process_reset_between_runs():
    first, again = _one_session(EmulatedTarget(EmulatedOptions(keep_dut=True)))
    assert first.dut == "SIMD 2.0"
    # the run's counters are the run's own, not the session's
    assert again.link_stats["received"] == first.link_stats["received"]


@pytest.mark.skipif(sil.compiler() is None, reason="no C compiler: the SIL build needs one")
@pytest.mark.parametrize("numeric", sil.NUMERICS)
def test_sil_firmware_one_process_reset_between_runs(numeric):
    binary = sil.build(numeric)
    options = EmulatedOptions(keep_dut=True, dut=DutOptions(
        dut_argv=lambda link, spin_us: sil.dut_argv(binary, link, spin_us)))
    if numeric == "float":
        _one_session(EmulatedTarget(options))
    else:          # Q24: not bit-exact to the model, but RESET must still reset exactly
        target = EmulatedTarget(options)
        a, b, _ = _plans()
        try:
            first, _, again = target.run(a), target.run(b), target.run(a)
        finally:
            target.close()
        assert first.complete and again.complete
        assert again.switching_digest == first.switching_digest


def test_the_factory_target_keeps_its_dut_and_closes_it():
    target = open_target(TargetRequest(kind="emulated"))
    a, _, c = _plans()
    try:
        r1 = target.run(a)
        pid = target._dut.proc.pid
        r2 = target.run(c)
        assert target._dut.proc.pid == pid and r1.complete and r2.complete
    finally:
        target.close()
    assert target._dut is None


@pytest.mark.timing
def test_a_failed_run_ends_the_session_and_the_next_run_starts_a_new_dut():
    from helpers import fake_dut
    target = EmulatedTarget(EmulatedOptions(keep_dut=True, response_timeout_s=0.2, dut=DutOptions(
        dut_cmd=fake_dut("--die-after 300"))))
    a, _, _ = _plans()
    try:
        r1 = target.run(a)
        assert not r1.complete and target._dut is None
        r2 = target.run(a)                 # a fresh process: dies at the same period again
        assert r2.periods_done == r1.periods_done == 300
    finally:
        target.close()
