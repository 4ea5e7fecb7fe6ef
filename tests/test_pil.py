"""Processor in the loop (issue 14): the C firmware bare metal on an emulated Cortex-M4F.

``firmware/pil/`` cross-compiled with arm-none-eabi-gcc (both numerics), run by
``qemu-system-arm -machine netduinoplus2 -icount shift=0`` with its USART1 on the
bench's pty (``--target pil``). Proven here:

(a) both ELFs build for the M4F (ARM, hard-float ABI), and ``hil pil build`` prints them;
(b) lockstep E1, E2 and E7 (the proposed controller, each case) give the same switching
    sequence (``switching_digest``) on ``pil`` as on the host SIL build of the same
    numeric, and the same metrics;
(c) the loop time on that ISA: the E7 run (= E8's AAVE N2 = 4 setup) reports it, and
    instructions per controller step come back from it (hil.targets.pil_build.instructions_per_step);
    the fixed build's worst step fits the 100 µs period at 170 MHz with CPI 1.25;
(d) a STOP ends QEMU with status 0 and the counters line on the semihosting console;
(e) the bench link through semihosting (the default, ``PMSM_PIL_LINK``) and through
    USART1 give the same switching sequence;
(f) the second board (``PMSM_PIL_BOARD=mps2-an500``, a Cortex-M7 with a double-precision
    FPU) gives the host build's switching sequence for both numerics, says its own build
    (``m7-f64`` / ``m7-q24``), and runs the float step in a small fraction of the M4F's
    instructions (binary64 on the FPU rather than in libgcc's software routines).

Without the cross compiler, newlib or QEMU the module is skipped with the reason; CI
installs them and sets ``PMSM_PIL_REQUIRED=1``, which turns that skip into an error
(.ci/run).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from hil.targets import pil_build as pil

REASON = pil.unavailable_reason()
if REASON and os.environ.get("PMSM_PIL_REQUIRED"):
    raise RuntimeError(f"PMSM_PIL_REQUIRED is set but the PIL target cannot run: {REASON}")
if REASON:
    pytest.skip(REASON, allow_module_level=True)

from drivers.protocol import Command, Control, Hello, Ident, IdentBuild   # noqa: E402
from drivers.serial_link import PtyPair                                 # noqa: E402
from hil.plan.experiments import EXPERIMENTS                                 # noqa: E402
from hil.plan.run_plan import plan_experiment                                 # noqa: E402
from hil.targets.factory import TargetRequest, open_target             # noqa: E402

#: the proposed controller on E1 (ideal, N2 = 100), E2 (both ramps) and E7 (realistic).
#: E1 and E2 take 3–5 min each through QEMU's one-byte UART on 2 cores (17 min in all in
#: CI), so by default only E7 (the bench experiment, realistic sensing) is compared;
#: PMSM_PIL_FULL=1 compares all three (their digests are in docs/firmware.md)
EXPERIMENT_IDS = ("E1", "E2", "E7") if os.environ.get("PMSM_PIL_FULL") else ("E7",)
NUMERICS = ("float", "fixed")


def _run(kind: str, numeric: str, plans) -> list:
    """The plans on a fresh target of that kind (one DUT process), closed at once: no
    process outlives a test (tests/conftest.py)."""
    target = open_target(TargetRequest(kind=kind, sil_numeric=numeric))
    try:
        return [target.run(plan) for plan in plans]
    finally:
        target.close()


def _plans(exp_id: str):
    return plan_experiment(EXPERIMENTS[exp_id], ("aave",))


@pytest.fixture(scope="module")
def e7_pil():
    """E7 (= E8's AAVE N2 = 4 setup) on both PIL builds, numeric → runs; shared by the
    tests. The two QEMUs run at once, one bench thread each (a lockstep period over the
    semihosting link: 0.1 ms fixed, 0.2 ms float; over USART1 it was ≈ 2 ms, and the
    pair took ≈ 75 s)."""
    for numeric in NUMERICS:            # build first: one make at a time in firmware/pil
        pil.build(numeric)
    with ThreadPoolExecutor(max_workers=len(NUMERICS)) as pool:
        runs = {n: pool.submit(_run, "pil", n, _plans("E7")) for n in NUMERICS}
        return {n: f.result() for n, f in runs.items()}


def test_both_numerics_build_for_the_m4f():
    for numeric in NUMERICS:
        elf = pil.build(numeric)
        head = elf.read_bytes()[:52]
        assert head[:4] == b"\x7fELF" and head[4] == 1          # ELF32
        assert int.from_bytes(head[18:20], "little") == 40      # EM_ARM
        flags = int.from_bytes(head[36:40], "little")
        assert flags & 0x400, "not the hard-float ABI"          # EF_ARM_ABI_FLOAT_HARD
    out = subprocess.run([sys.executable, "-m", "hil.cli", "pil", "build"], capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == [str(pil.elf_path(n)) for n in NUMERICS]


@pytest.mark.parametrize("numeric", NUMERICS)
def test_ident_and_stop_exit_status(numeric):
    pair = PtyPair()
    proc = subprocess.Popen(pil.qemu_argv(pil.build(numeric), f"serial:{pair.slave_path}"),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    link = pair.master_link()
    try:
        ident = build = None
        deadline = time.monotonic() + 30
        while build is None and time.monotonic() < deadline:
            if ident is None:
                link.send(Hello(ts_ns=100_000, flags=1))
            msg = link.recv(0.25)
            ident = msg if isinstance(msg, Ident) else ident
            build = msg if isinstance(msg, IdentBuild) else build
        assert ident is not None and ident.version == 2
        assert ident.firmware == {"float": "CFW0 2.0", "fixed": "CFWQ 2.0"}[numeric]
        assert build.text == {"float": "c99-f64", "fixed": "c99-q24"}[numeric]
        link.send(Control(command=Command.STOP))
        assert proc.wait(timeout=20) == 0
        err = proc.stderr.read().decode()
        assert "CONTROL STOP;" in err and "hellos=" in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        link.shutdown()
        pair.close()


@pytest.mark.parametrize("numeric", NUMERICS)
@pytest.mark.parametrize("exp_id", EXPERIMENT_IDS)
def test_lockstep_switching_equals_sil(e7_pil, numeric, exp_id):
    plans = _plans(exp_id)
    pil_runs = e7_pil[numeric] if exp_id == "E7" else _run("pil", numeric, plans)
    for plan, on_pil, on_sil in zip(plans, pil_runs, _run("sil", numeric, plans)):
        assert on_pil.complete and on_sil.complete, on_pil.error or on_sil.error
        assert on_pil.target == "pil" and on_sil.target == "sil"
        assert on_pil.dut == on_sil.dut
        assert on_pil.switching_digest == on_sil.switching_digest, (exp_id, plan.case.label)
        for key in ("itae_pos", "max_static_error_rad", "mean_horizon"):
            if key in on_sil.metrics:
                assert on_pil.metrics[key] == on_sil.metrics[key], key


@pytest.mark.parametrize("numeric", NUMERICS)
def test_the_semihosting_link_gives_the_usart_links_switching(numeric, monkeypatch):
    """The default link (semihosting host-file I/O, a period per call) against USART1 (a
    byte per QEMU main-loop turn) on the first 0.3 s of E7: the same switching, period for
    period, and the same loop-time figures within 1 µs (the step's instructions do not
    depend on the link, but where the tick counter's rollover lands in a step does: the
    links spend different instruction counts between steps, and a read that straddles a
    rollover is retried — 345.1 against 345.0 µs p99 measured for the float build; the
    figures were equal until the bench wrote five more parameters before the run, which
    moved that phase. benchmarks/pil.py times both)."""
    plans = plan_experiment(dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.3),
                            ("aave",))
    runs = {}
    for link in pil.LINKS:
        monkeypatch.setenv(pil.LINK_ENV, link)
        runs[link] = _run("pil", numeric, plans)[0]
    semi, usart = runs["semihosting"], runs["usart"]
    assert semi.complete and usart.complete, semi.error or usart.error
    assert semi.switching_digest == usart.switching_digest
    for key in ("loop_time_dut_max_us", "loop_time_dut_p99_us"):
        assert semi.metrics[key] == pytest.approx(usart.metrics[key], abs=1.0), key


def test_a_bad_pil_link_is_an_error_naming_the_variable(monkeypatch):
    from plant_rt.errors import HilError
    monkeypatch.setenv(pil.LINK_ENV, "dma")
    with pytest.raises(HilError, match="PMSM_PIL_LINK='dma': the PIL build's link is one of "
                                       "semihosting, usart"):
        open_target(TargetRequest(kind="pil"))


def test_a_bad_pil_board_or_a_link_it_lacks_is_an_error_naming_the_variables(monkeypatch):
    from plant_rt.errors import HilError
    monkeypatch.setenv(pil.BOARD_ENV, "stm32h7")
    with pytest.raises(HilError, match=r"PMSM_PIL_BOARD='stm32h7': the PIL build's board is "
                                       r"one of netduinoplus2 \(STM32F405, .*\); mps2-an500 "
                                       r"\(MPS2 AN500, Cortex-M7, double-precision FPU"):
        open_target(TargetRequest(kind="pil"))
    monkeypatch.setenv(pil.BOARD_ENV, "mps2-an500")
    monkeypatch.setenv(pil.LINK_ENV, "usart")
    with pytest.raises(HilError, match="PMSM_PIL_LINK='usart': the mps2-an500 PIL build has "
                                       "no such link .it has semihosting; PMSM_PIL_BOARD"):
        open_target(TargetRequest(kind="pil"))


def test_the_m7_board_switches_as_sil_with_the_float_step_on_its_fpu(e7_pil, monkeypatch):
    """The first 0.3 s of E7 on QEMU's mps2-an500 (Cortex-M7, FPv5 double precision): the
    host build's switching, period for period, for both numerics; the DUT names the
    board's build; the float step's worst case in under a tenth of the M4F's
    instructions (measured: 2 720 against 114 577)."""
    plans = plan_experiment(dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.3),
                            ("aave",))
    monkeypatch.setenv(pil.BOARD_ENV, "mps2-an500")
    for numeric in NUMERICS:
        on_m7, = _run("pil", numeric, plans)
        monkeypatch.delenv(pil.BOARD_ENV)
        on_sil, = _run("sil", numeric, plans)
        monkeypatch.setenv(pil.BOARD_ENV, "mps2-an500")
        assert on_m7.complete and on_sil.complete, on_m7.error or on_sil.error
        assert on_m7.switching_digest == on_sil.switching_digest, numeric
        assert on_m7.dut_build == {"float": "m7-f64", "fixed": "m7-q24"}[numeric]
        if numeric == "float":
            m7 = pil.instructions_per_step(on_m7.metrics["loop_time_dut_max_us"])
            m4 = pil.instructions_per_step(e7_pil["float"][0].metrics["loop_time_dut_max_us"])
            assert 100 < m7 < m4 / 10, (m7, m4)


def test_loop_time_in_instructions(e7_pil):
    """AAVE N2 = 4 (E7 = E8's setup), fixed build: the loop time the firmware reports is
    instructions / 170 MHz; instructions per step come back from it."""
    m = e7_pil["fixed"][0].metrics
    mean = pil.instructions_per_step(m["loop_time_dut_mean_us"])
    worst = pil.instructions_per_step(m["loop_time_dut_max_us"])
    assert 500 < mean < worst < 100_000, (mean, worst)
    assert pil.mcu_time_us(worst) < 100.0, f"{worst:.0f} instructions do not fit 100 µs"


def test_missing_tools_give_the_exact_reason(monkeypatch):
    which = pil.shutil.which
    monkeypatch.setattr(pil.shutil, "which",
                        lambda name: None if name == "arm-none-eabi-gcc" else which(name))
    assert pil.unavailable_reason() == pil.NO_CROSS
    with pytest.raises(pil.PilUnavailable, match="install gcc-arm-none-eabi"):
        pil.build("fixed")
    monkeypatch.setattr(pil.shutil, "which",
                        lambda name: None if name == "qemu-system-arm" else which(name))
    assert pil.unavailable_reason() == pil.NO_QEMU
    assert pil.unavailable_reason(need_qemu=False) is None
    with pytest.raises(pil.PilUnavailable, match="apt-get install qemu-system-arm"):
        pil.qemu_argv(pil.elf_path("fixed"), "serial:/dev/pts/0")


def test_pil_refuses_a_dut_command_and_can():
    from plant_rt.errors import ConfigError
    with pytest.raises(ConfigError, match="--target pil runs the reference firmware"):
        open_target(TargetRequest(kind="pil", dut_cmd="my-fw --link {link}"))
    with pytest.raises(ConfigError, match="use --link serial"):
        open_target(TargetRequest(kind="pil", link="can"))
