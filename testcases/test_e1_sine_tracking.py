"""E1 — sine tracking (paper Fig. 6, Table 2), ideal sensing as in the paper's simulation.

θ* = 10·sin(2π·5t) rad (electrical), 1.5 s, N2 = 100, λω = 1, λi = 0.5, Kp = 300.
Runs on the configured target (emulated DSP by default). Measured on the model and
emulated targets (bit-identical): position ITAE 0.748 (proposed) / 0.965 (conventional)
vs the paper's 0.7771 / 0.9499.
"""

import pytest

EXP = "E1"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_position_itae_within_10_percent_of_paper(runs, measure, controller):
    r = runs.get(controller=controller)
    assert r.complete, r.error or r.trip
    m = measure("itae_pos", r.metrics["itae_pos"], experiment=EXP, controller=controller, run=r)
    assert m.passed, m.describe()


def test_proposed_beats_conventional(runs, measure):
    a, c = runs.get(controller="aave"), runs.get(controller="nmpsc")
    gain = 100 * (1 - a.metrics["itae_pos"] / c.metrics["itae_pos"])
    measure("itae_pos_improvement_pct", gain, experiment=EXP, controller="aave", run=a,
            unit="%", info=True)
    assert a.metrics["itae_pos"] < c.metrics["itae_pos"]


@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_max_static_error(runs, measure, controller):
    r = runs.get(controller=controller)
    m = measure("max_static_error_rad", r.metrics["max_static_error_rad"], experiment=EXP,
                controller=controller, run=r)
    assert m.passed, m.describe()


def test_proposed_tracking_delay(runs, measure):
    r = runs.get(controller="aave")
    m = measure("max_delay_s", r.metrics["max_delay_s"], experiment=EXP, controller="aave", run=r)
    assert m.passed, m.describe()


@pytest.mark.known_deviation(
    "Table 2: the conventional NMPSC's max delay ≈ 4.2 ms (+10 % = 4.62 ms); with N2 = 100 "
    "it lags more here (level-crossing delay; the paper does not define its delay measure)")
def test_conventional_tracking_delay(runs, measure, claim):
    r = runs.get(controller="nmpsc")
    m = measure("max_delay_s", r.metrics["max_delay_s"], experiment=EXP, controller="nmpsc",
                run=r, note="known deviation from the paper")
    claim(m.passed, m.describe())


def test_horizon_converges_to_one(runs, measure):
    """Fig. 6: P falls from N2 = 100 to 1 (at ≈ 22 ms in the paper; 7 ms here)."""
    r = runs.get(controller="aave")
    p = r.data["horizon"]
    assert p[0] == 100 and p[-1] == 1
    m = measure("horizon_convergence_s", r.metrics["horizon_convergence_s"], experiment=EXP,
                controller="aave", run=r)
    assert m.passed, m.describe()
