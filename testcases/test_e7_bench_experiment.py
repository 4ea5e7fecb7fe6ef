"""E7 — the bench experiment, 3 cycles (paper Figs 13–16, Table 5), with *realistic*
sensing: encoder counts, speed from count differences, 12-bit ADC codes and a
one-period computation delay — what the DSP sees. The chain, stated by
``test_sensing_chain_is_stated`` and in the report's section: 2 500-line encoder, speed
by the count difference over one period, 12-bit ADC ±50 A, 540 V bus, compute delay one
period — why each, from the paper's text, above ``E7_CHAIN``; E9 maps the others.

Reference assumed (not given in the paper): θ* = 10·sin(2π·1t) rad, 3 s, N2 = 4,
2 N·m load step at 1.5 s. Measured (model/emulated, identical): position ITAE
0.652 (literal AAVE) vs 0.642 (conventional NMPSC, N = 4) — the literal law settles at
P = 1 and does *worse* than the conventional controller, as docs/controllers.md explains;
the rising-horizon variant gets 0.633 with mean P 3.46.
"""

import pytest

from hil.run.run_metrics import METRIC_UNITS
from hil.plan.sensing_chain import describe_chain

EXP = "E7"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP, ("aave", "nmpsc", "aave-rising"))


#: E7's sensing chain (docs/experiments.md, "E7's sensing chain, and why"): bus 540 V, the
#: paper's simulation value (for the bench it gives only the 800 V rating); a 2 500-line
#: encoder, as the paper gives no resolution and blames the bench's speed ripple on "the
#: limited encoder accuracy"; speed by the plain count difference, as the paper describes
#: no speed filter or observer; the F2812's 12-bit ADC; one period of computation delay.
#: E9 maps the other chains
E7_CHAIN = ("encoder 2500 lines (10000 counts/rev), speed: count difference over one "
            "period, 12-bit ADC ±50 A, bus 540 V, delays sample 0 / compute 1 periods")


def test_sensing_chain_is_stated(runs):
    for r in runs:
        assert describe_chain(r.plant, r.control) == E7_CHAIN
        assert r.control.speed_estimator == "difference" and r.plant.adc.noise_std_a == 0


def test_sensing_is_realistic(runs):
    r = runs.get(controller="aave")
    assert r.sensing == "realistic" and r.control.sensing == "codes"
    assert r.plant.timing.compute_delay_periods == 1


@pytest.mark.parametrize("metric", ["itae_pos", "max_static_error_rad"])
def test_proposed_within_paper_bounds(runs, measure, metric):
    r = runs.get(controller="aave")
    assert r.complete, r.error or r.trip
    m = measure(metric, r.metrics[metric], experiment=EXP, controller="aave", run=r)
    assert m.passed, m.describe()


def test_all_metrics_recorded(runs, measure):
    for ctrl, metrics in (("aave", ("mean_horizon", "max_speed_rpm", "max_delay_s")),
                          ("nmpsc", ("itae_pos", "max_static_error_rad", "mean_horizon",
                                     "max_speed_rpm", "max_delay_s")),
                          ("aave-rising", ("itae_pos", "mean_horizon"))):
        r = runs.get(controller=ctrl)
        assert r.complete, r.error or r.trip
        for metric in metrics:
            measure(metric, r.metrics[metric], experiment=EXP, controller=ctrl, run=r,
                    unit=METRIC_UNITS[metric], info=True)


@pytest.mark.known_deviation(
    "Table 5: the proposed controller 15.033 % better in position ITAE on the bench; with "
    "realistic sensing the literal law (eqs 15–22 only lower P) runs as MPSC (P = 1) for "
    "most of the run")
def test_proposed_beats_conventional_on_the_bench(runs, measure, claim):
    a, c = runs.get(controller="aave"), runs.get(controller="nmpsc")
    gain = 100 * (1 - a.metrics["itae_pos"] / c.metrics["itae_pos"])
    measure("itae_pos_improvement_pct", gain, experiment=EXP, controller="aave", run=a,
            unit="%", note="known deviation from the paper", info=True)
    claim(a.metrics["itae_pos"] < c.metrics["itae_pos"],
          f"position ITAE literal AAVE {a.metrics['itae_pos']:.4f} vs conventional NMPSC "
          f"{c.metrics['itae_pos']:.4f} rad·s² ({-gain:+.1f} %)")


def test_rising_variant_recovers_the_claim(runs, measure):
    """Our documented variant (P rises while |e| grows) beats the conventional NMPSC."""
    v, c = runs.get(controller="aave-rising"), runs.get(controller="nmpsc")
    gain = 100 * (1 - v.metrics["itae_pos"] / c.metrics["itae_pos"])
    measure("itae_pos_improvement_pct", gain, experiment=EXP, controller="aave-rising", run=v,
            unit="%", info=True)
    assert v.metrics["itae_pos"] < c.metrics["itae_pos"]
    assert 1 < v.metrics["mean_horizon"] < 4
