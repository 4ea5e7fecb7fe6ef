"""E8 — controller loop time (paper Sec. 5.2) on the E7 setup.

On the emulated DSP the F2812 loop-time model (5 µs + 20 µs·P, docs/controllers.md) must
give 25 / 65 / 85 µs for MPSC / NMPSC (N = 3) / AAVE (N2 = 4). The DUT's own measured
loop time is recorded (host time for the simulated DSP) and held to ≤ 90 µs only on
the real board (--hil): a Python process on a time-shared host sees OS preemption that
says nothing about the firmware.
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
    if "loop_time_dut_max_us" in m:
        for name, key in (("loop_time_dut_p99_us", "loop_time_dut_p99_us"),
                          ("loop_time_dut_max_us_host", "loop_time_dut_max_us")):
            measure(name, m[key], experiment=EXP, controller="aave", run=r, unit="µs",
                    note="host time of the simulated DSP: reference only", info=True)


@pytest.mark.hil_only
def test_board_loop_time_never_overruns(runs, measure):
    r = runs.get(point="aave N2=4")
    m = measure("loop_time_dut_max_us", r.metrics["loop_time_dut_max_us"], experiment=EXP,
                controller="aave", run=r)
    assert m.passed, m.describe()
