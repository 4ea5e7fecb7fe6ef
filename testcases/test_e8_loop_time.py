"""E8 — controller loop time (paper Sec. 5.2) on the E7 setup.

On the emulated DSP the F2812 loop-time model (5 µs + 20 µs·P, docs/controllers.md) must
give 25 / 65 / 85 µs for MPSC / NMPSC (N = 3) / AAVE (N2 = 4). The DUT's own measured
loop time is recorded (host time for the simulated DSP) and held to ≤ 90 µs only on
the real board (--hil): a Python process on a time-shared host sees OS preemption that
says nothing about the firmware. On --target pil (the C firmware bare metal on an
emulated Cortex-M4F) the DUT's loop time counts instructions, and the instructions per
controller step are recorded beside the F2812 model (INFO).
"""

import pytest

EXP = "E8"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


@pytest.mark.parametrize("point, controller", [("mpsc", "mpsc"), ("nmpsc N=3", "nmpsc"),
                                               ("aave N2=4", "aave")])
def test_f2812_model_loop_time(runs, measure, point, controller):
    r = runs.get(point=point)
    assert r.complete, r.error or r.trip
    m = measure(f"loop_time_f2812_max_us[{point}]",
                r.metrics["loop_time_f2812_max_us"], experiment=EXP,
                controller=controller, run=r)
    assert m.passed, m.describe()


def test_proposed_mean_loop_time_recorded(runs, measure):
    """Paper: mean 64.415 µs (mean P ≈ 2.97); the literal law's mean P ≈ 1 gives ≈ 25 µs."""
    r = runs.get(point="aave N2=4")
    measure("loop_time_f2812_mean_us[aave N2=4]", r.metrics["loop_time_f2812_mean_us"],
            experiment=EXP, controller="aave", run=r, unit="µs", info=True)
    m = r.metrics
    if r.target == "pil":
        _record_pil_instructions(runs, measure)
    elif "loop_time_dut_max_us" in m:
        for name, key in (("loop_time_dut_p99_us", "loop_time_dut_p99_us"),
                          ("loop_time_dut_max_us_host", "loop_time_dut_max_us")):
            measure(name, m[key], experiment=EXP, controller="aave", run=r, unit="µs",
                    note="host time of the simulated DSP: reference only", info=True)


def _record_pil_instructions(runs, measure):
    """--target pil: the firmware bare metal on an emulated Cortex-M4F reports its loop
    time as instructions / 170 MHz (QEMU -icount, firmware/pil/main.c): per point, the
    instructions per controller step (mean, max) and the worst step's time at 170 MHz
    with the assumed CPI, beside the F2812 model (docs/firmware.md, "Loop time on the
    Cortex-M4F")."""
    from hil.targets.pil_build import CPI_ASSUMED, MCU_HZ, instructions_per_step, mcu_time_us
    for point, controller in (("mpsc", "mpsc"), ("nmpsc N=3", "nmpsc"),
                              ("aave N2=4", "aave")):
        r = runs.get(point=point)
        m = r.metrics
        note = (f"Cortex-M4F (QEMU -icount, {r.dut}); loop time reported as instructions "
                f"/ {MCU_HZ / 1e6:g} MHz")
        mean = instructions_per_step(m["loop_time_dut_mean_us"])
        worst = instructions_per_step(m["loop_time_dut_max_us"])
        measure(f"pil_instructions_mean[{point}]", mean, experiment=EXP,
                controller=controller, run=r, unit="instructions", note=note, info=True)
        measure(f"pil_instructions_max[{point}]", worst, experiment=EXP,
                controller=controller, run=r, unit="instructions", note=note, info=True)
        measure(f"pil_loop_time_max_us[{point}]", mcu_time_us(worst), experiment=EXP,
                controller=controller, run=r, unit="µs", info=True,
                note=f"worst step at {MCU_HZ / 1e6:g} MHz, CPI {CPI_ASSUMED:g} (assumed); "
                     f"F2812 model {m['loop_time_f2812_max_us']:.1f} µs; period 100 µs")


@pytest.mark.hil_only
def test_board_loop_time_never_overruns(runs, measure):
    r = runs.get(point="aave N2=4")
    m = measure("loop_time_dut_max_us", r.metrics["loop_time_dut_max_us"], experiment=EXP,
                controller="aave", run=r)
    assert m.passed, m.describe()
