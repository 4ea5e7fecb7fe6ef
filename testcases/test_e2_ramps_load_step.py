"""E2 — ramps θ* = ±200·t rad with a 3 N·m load step at 0.3 s (paper Fig. 7, Table 3).

Bar: proposed position ITAE within ±10 % of the paper's 0.2241 (+) / 0.2171 (−).
Measured here: 0.216 / 0.213. The conventional NMPSC (0.300 / 0.263 here vs the
paper's 0.232 / 0.213) is not held to the paper: the issue sets the bar on the
proposed controller, and the report shows both.
"""

import pytest

from hil.experiments import EXPERIMENTS
from hil.model_target import run_experiment

TOL = 0.10


@pytest.fixture(scope="module")
def e2_aave():
    exp = EXPERIMENTS["E2"]
    return {r.case: r for r in run_experiment(exp, ("aave",))}


@pytest.mark.parametrize("case, paper", [("+", 0.2241), ("-", 0.2171)])
def test_e2_proposed_position_itae_within_10_percent_of_paper(e2_aave, case, paper):
    r = e2_aave[case]
    assert r.complete, r.trip
    assert r.metrics["itae_pos"] == pytest.approx(paper, rel=TOL)


def test_e2_load_step_is_applied(e2_aave):
    d = e2_aave["+"].data
    assert d["load_nm"][d["time_s"] < 0.3].max() == 0.0
    assert d["load_nm"][d["time_s"] >= 0.3].min() == 3.0
