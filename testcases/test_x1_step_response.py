"""X1 — step response (not a figure of the paper): θ* steps 0 → 1 rad at 10 ms, 0.2 s,
N2 = 4, ideal sensing (hil/plan/experiments.py).

The paper publishes no step response. What it claims of the proposed controller against
the conventional NMPSC is Table 2: faster tracking (max delay ≈ 4 vs 4.2 ms, position
ITAE 0.7771 vs 0.9499) with a smaller error (max static error ≈ 1 vs 1.2 rad). Asked of
a position step, those claims read: the proposed controller settles into the 2 % band
no later, and overshoots no more. The figures themselves (overshoot, 2 % settling time,
10–90 % rise time of θ) are recorded as INFO: the paper has no value to hold them to.

Measured (model target): proposed overshoot 0.41 %, settling 12.6 ms, rise 7.09 ms;
conventional overshoot 5.90 %, never within 2 % (it stops at 1.059 rad: at so small an
error every active vector held over N2 = 4 periods overshoots ω*, so V0 wins), rise
5.12 ms. For scale: an ideal inner loop under the P position loop (Kp = 300) is a first
order lag of τ = 1/Kp: rise 2.197 τ = 7.3 ms, settling 3.912 τ = 13.0 ms, no overshoot.

Why N2 = 4 (the paper's bench horizon, E7/E8) and not the simulation's N2 = 100: with
N2 = 100 neither controller leaves standstill on a position step (θ stays 0).
"""

import math

import pytest

from hil.plan.experiments import EXPERIMENTS
from hil.run.signals import step_info

EXP = "X1"
STEP = EXPERIMENTS[EXP].cases[0]
REF = STEP.reference
NAME = "{figure}[" + STEP.label + "]"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


def _record(runs, signals, controller, figure):
    """One step figure of θ of one controller, recorded as INFO with the step plot."""
    r = runs.get(controller=controller)
    assert r.complete, r.error or r.trip
    d = r.data
    return signals.step(NAME.format(figure=figure), d["time_s"], d["theta_rad"],
                        figure=figure, initial=REF.initial_rad, final=REF.final_rad,
                        t_step=REF.t_step_s, experiment=EXP, controller=controller, run=r,
                        label="θ", signal_unit="rad", info=True)


def _never_is_longest(v: float) -> float:
    """A settling time that never came (NaN) is longer than any that did."""
    return math.inf if math.isnan(v) else v


def test_proposed_settles_no_later_than_conventional(runs, signals):
    """Table 2's faster tracking, on a step: the 2 % settling time of the proposed
    controller is at most the conventional one's (one that never settles is slowest)."""
    a = _record(runs, signals, "aave", "settling_time_s")
    c = _record(runs, signals, "nmpsc", "settling_time_s")
    assert math.isfinite(a.value), f"the proposed controller never settles: {a.note}"
    assert a.value <= _never_is_longest(c.value), (a.describe(), c.describe())


def test_proposed_overshoots_no_more_than_conventional(runs, signals):
    """Table 2's smaller tracking error, on a step: the proposed controller's overshoot is
    at most the conventional one's."""
    a = _record(runs, signals, "aave", "overshoot_pct")
    c = _record(runs, signals, "nmpsc", "overshoot_pct")
    assert a.value <= c.value, (a.describe(), c.describe())


@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_rise_time_recorded(runs, signals, controller):
    m = _record(runs, signals, controller, "rise_time_s")
    assert math.isfinite(m.value) and m.value > 0, m.describe()


def test_step_is_the_one_the_figures_are_computed_for(runs):
    """The reference the runs logged is the experiment's step (the figures' initial,
    final and step time come from it)."""
    r = runs.get(controller="aave")
    t, ref = r.data["time_s"], r.data["theta_ref_rad"]
    assert ref[t < REF.t_step_s].max() == REF.initial_rad
    assert ref[t >= REF.t_step_s].min() == REF.final_rad
    s = step_info(t, ref, REF.initial_rad, REF.final_rad, REF.t_step_s)
    assert s.overshoot_pct == 0 and s.settling_time_s == pytest.approx(0, abs=1e-4)
