"""E6 — servo stiffness K = |T_L/Δθ| (paper Fig. 11, Table 4): hold θ* = 0, 2 N·m load
step at 0.05 s, stiffness from the settled deviation after 0.15 s, per λω/λi pair.

Measured (proposed, N·m/electrical rad): 233 at every λω = λi pair, 6.5 … 70 elsewhere;
conventional ≈ 2.4. The paper's levels (6.6 … 106) are in unstated units and load.
Under the load θ holds within the paper's deflection T_L/K = 0.0633 rad of its mean the
whole loaded window (share 1.0; peak to peak 0.028 rad).
"""

import numpy as np
import pytest

from hil.plan.experiments import EXPERIMENTS, paper_value

EXP = "E6"
#: the λω/λi pairs of the paper's Table 4 (its values: the experiment's paper table)
POINTS = tuple(p.label for p in EXPERIMENTS[EXP].points())
#: the one cell of Table 4 with a limit (thresholds.toml)
JUDGED_POINT = "lambda_omega=1,lambda_i=1"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


def _k(runs, controller, point):
    r = runs.get(controller=controller, point=point)
    assert r.complete, r.error or r.trip
    return r, r.metrics["servo_stiffness"]


def test_stiffness_at_equal_weights_at_least_the_papers(runs, measure):
    """Table 4's λω = λi = 1 cell has a limit; the other eight cells are reported (INFO)
    beside the paper's values: their levels are in unstated units and load."""
    judged = []
    for point in POINTS:
        r, k = _k(runs, "aave", point)
        m = measure(f"servo_stiffness[{point}]", k, experiment=EXP, controller="aave", run=r,
                    unit="N·m/rad", info=point != JUDGED_POINT)
        if point == JUDGED_POINT:
            judged.append(m)
    assert len(judged) == 1 and judged[0].passed, [m.describe() for m in judged]


def test_equal_weight_ratios_give_equal_stiffness(runs):
    """Table 4: λω/λi = 1 at (1, 1), (0.6, 0.6), (0.2, 0.2) → equal stiffness."""
    ks = [_k(runs, "aave", p)[1] for p in ("lambda_omega=1,lambda_i=1",
                                           "lambda_omega=0.6,lambda_i=0.6",
                                           "lambda_omega=0.2,lambda_i=0.2")]
    assert max(ks) == pytest.approx(min(ks), rel=0.01)


def test_proposed_stiffer_than_conventional(runs, measure):
    """Headline claim: servo stiffness +42.102 % at λω = λi = 1."""
    r, ka = _k(runs, "aave", "lambda_omega=1,lambda_i=1")
    rc, kc = _k(runs, "nmpsc", "lambda_omega=1,lambda_i=1")
    measure("servo_stiffness[lambda_omega=1,lambda_i=1]", kc, experiment=EXP,
            controller="nmpsc", run=rc, unit="N·m/rad", info=True)
    measure("stiffness_gain_pct", 100 * (ka / kc - 1), experiment=EXP, controller="aave",
            run=r, unit="%", info=True)
    assert ka > kc


def test_position_holds_under_the_load(runs, signals):
    """After the 2 N·m step settles (steady_after_s … end) θ stays within the deflection
    the paper's stiffness allows, T_L / K (Table 4, λω = λi = 1), of its mean."""
    r, _ = _k(runs, "aave", JUDGED_POINT)
    exp = EXPERIMENTS[EXP]
    load_nm = exp.cases[0].load.torques_nm[-1]          # 2 N·m, assumed for Fig. 11
    tol = load_nm / paper_value(EXP, f"servo_stiffness[{JUDGED_POINT}]", "aave")
    d = r.data
    m = signals.constant_within(f"constant_fraction[{JUDGED_POINT}]", d["time_s"],
                                d["theta_rad"], window=(exp.steady_after_s, d["time_s"][-1]),
                                tol=tol, experiment=EXP, controller="aave", run=r,
                                label="θ", signal_unit="rad")
    assert m.passed, m.describe()


@pytest.mark.known_deviation(
    "Table 4: stiffness grows with λω/λi up to 5 (1/0.2 → 105.8); here it falls")
def test_stiffness_grows_with_the_weight_ratio(runs, claim):
    k = [_k(runs, "aave", p)[1] for p in ("lambda_omega=1,lambda_i=1",
                                          "lambda_omega=1,lambda_i=0.6",
                                          "lambda_omega=1,lambda_i=0.2")]
    claim(bool(np.all(np.diff(k) > 0)), "stiffness at λω/λi = 1, 1.67, 5: "
          + ", ".join(f"{x:.1f}" for x in k) + " N·m/rad")
