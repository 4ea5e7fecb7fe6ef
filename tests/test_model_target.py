"""Closed loop on the ``model`` target with ideal sensing (SPEC section 7 conventions).

The bar of issue 2: the paper's position ITAEs within ±10 % — E1 0.7771 (proposed)
and 0.9499 (conventional), E2 proposed 0.2241 (+) / 0.2171 (−) — and the proposed
controller better than the conventional one on E1.
"""

import numpy as np
import pytest

from hil.experiments import EXPERIMENTS, get_experiment
from hil.model_target import build_configs, run_experiment, run_once
from plant_rt.errors import ConfigError

TOL = 0.10


@pytest.fixture(scope="module")
def e1():
    exp = EXPERIMENTS["E1"]
    return {r.controller: r for r in run_experiment(exp)}


@pytest.fixture(scope="module")
def e2_aave():
    exp = EXPERIMENTS["E2"]
    return {r.case: r for r in run_experiment(exp, ("aave",))}


@pytest.mark.parametrize("controller, paper", [("aave", 0.7771), ("nmpsc", 0.9499)])
def test_e1_position_itae_within_10_percent_of_paper(e1, controller, paper):
    r = e1[controller]
    assert r.complete, r.trip
    assert r.metrics["itae_pos"] == pytest.approx(paper, rel=TOL)


def test_e1_proposed_beats_conventional(e1):
    assert e1["aave"].metrics["itae_pos"] < e1["nmpsc"].metrics["itae_pos"]
    assert e1["aave"].metrics["max_static_error_rad"] < e1["nmpsc"].metrics["max_static_error_rad"]


def test_e1_static_error_matches_p_loop_theory(e1):
    """SPEC section 7: steady lag ≈ θ̇*/Kp = 10·2π·5/300 ≈ 1.05 rad at the sine's peak speed."""
    assert e1["aave"].metrics["max_static_error_rad"] == pytest.approx(10 * 2 * np.pi * 5 / 300,
                                                                        rel=0.05)


def test_e1_literal_aave_settles_at_p_equal_one(e1):
    """Read literally, eqs 15–22 only lower P: it starts at N2 = 100 and ends at 1."""
    p = e1["aave"].data["horizon"]
    assert p[0] == 100 and p[-1] == 1
    assert np.all(np.diff(p) <= 0)
    assert e1["aave"].metrics["horizon_convergence_s"] < 0.05


@pytest.mark.parametrize("case, paper", [("+", 0.2241), ("-", 0.2171)])
def test_e2_proposed_position_itae_within_10_percent_of_paper(e2_aave, case, paper):
    r = e2_aave[case]
    assert r.complete, r.trip
    assert r.metrics["itae_pos"] == pytest.approx(paper, rel=TOL)


def test_e2_load_step_is_applied(e2_aave):
    d = e2_aave["+"].data
    assert d["load_nm"][d["time_s"] < 0.3].max() == 0.0
    assert d["load_nm"][d["time_s"] >= 0.3].min() == 3.0


def test_model_run_is_deterministic():
    exp = EXPERIMENTS["E7"]
    a = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    b = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    np.testing.assert_array_equal(a.data["applied_state"], b.data["applied_state"])
    np.testing.assert_array_equal(a.data["theta_rad"], b.data["theta_rad"])


def test_realistic_sensing_uses_codes_and_compute_delay():
    exp = EXPERIMENTS["E7"]
    plant, control = build_configs(exp, "aave", exp.points()[0])
    assert control.sensing == "codes" and plant.timing.compute_delay_periods == 1
    r = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    d = r.data
    # the applied state lags the chosen one by exactly one period
    np.testing.assert_array_equal(d["applied_state"][1:], d["chosen_state"][:-1])
    # measured angle is quantised to encoder counts (electrical step p·2π/CPR)
    step = 4 * 2 * np.pi / 10_000
    q = d["theta_meas_rad"] / step
    np.testing.assert_allclose(q, np.round(q), atol=1e-6)


def test_mismatch_point_changes_only_the_controller_model():
    exp = EXPERIMENTS["E5"]
    point = next(p for p in exp.points() if p.label == "ls_model/true=10")
    plant, control = build_configs(exp, "aave", point)
    assert control.model.ls_h == pytest.approx(10 * plant.motor.ls_h)
    assert control.model.rs_ohm == plant.motor.rs_ohm


def test_trip_stops_the_run_with_a_reason():
    from plant_rt import PlantConfig, ProtectionParams
    exp = EXPERIMENTS["E1"]
    r = run_once(exp, exp.cases[0], exp.points()[0], "nmpsc",
                 plant=PlantConfig(protection=ProtectionParams(max_current_a=30.0)))
    assert not r.complete
    assert "over-current" in r.trip
    assert 0 < r.periods_done < r.periods_planned
    assert len(r.data["time_s"]) == r.periods_done


def test_unknown_names_are_config_errors():
    with pytest.raises(ConfigError, match="unknown experiment 'E42'.*E1, E2"):
        get_experiment("E42")
    exp = EXPERIMENTS["E1"]
    with pytest.raises(ConfigError, match="unknown controller 'fuzzy'"):
        build_configs(exp, "fuzzy", exp.points()[0])
    with pytest.raises(ConfigError, match="invalid controller setting"):
        build_configs(exp, "aave", exp.points()[0], overrides={"n3": 4})
