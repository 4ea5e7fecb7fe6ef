"""The ``model`` target as a mechanism: configuration, determinism, delays, trips, errors.

The paper's figures themselves are checked in testcases/ (acceptance tests).
"""

import numpy as np
import pytest

from hil.plan.experiments import EXPERIMENTS, get_experiment
from hil.plan.run_plan import build_configs
from hil.targets.model import run_once
from plant_rt.errors import ConfigError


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
