"""E1 — sine tracking (paper Fig. 6, Table 2) on the model target, ideal sensing.

θ* = 10·sin(2π·5t) rad (electrical), 1.5 s, N2 = 100, λω = 1, λi = 0.5, Kp = 300,
SPEC section 7 conventions. Bar: position ITAE within ±10 % of the paper's
0.7771 (proposed) and 0.9499 (conventional); proposed better than conventional.
Measured here: 0.748 and 0.965.
"""

import numpy as np
import pytest

from hil.experiments import EXPERIMENTS
from hil.model_target import run_experiment

TOL = 0.10


@pytest.fixture(scope="module")
def e1():
    exp = EXPERIMENTS["E1"]
    return {r.controller: r for r in run_experiment(exp)}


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
