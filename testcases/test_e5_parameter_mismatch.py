"""E5 — parameter mismatch (paper Fig. 10): the controller's model scaled against the
true motor, Rs 0.1…50, Ls 0.1…1000, ψm 0.1…25 (one at a time).

"Stable" here: the run completes without a protection trip and keeps tracking —
position ITAE at most twice the matched-model E1 value (a motor that does not move
at all scores 7.16 rad·s², the ITAE of θ* itself).
"""

import pytest

from hil.plan.experiments import EXPERIMENTS

EXP = "E5"
STILL_ITAE = 7.16        # ∫ t·|θ*| dt over E1: the motor never moved


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


@pytest.fixture(scope="module")
def nominal(hil_session):
    return hil_session.run("E1")


def _unstable(runs, nominal, controller, measure):
    bound = 2 * nominal.get(controller=controller).metrics["itae_pos"]
    bad = []
    for r in (r for r in runs if r.controller == controller):
        measure(f"itae_pos[{r.point}]", r.metrics.get("itae_pos", float("nan")),
                experiment=EXP, controller=controller, run=r, unit="rad·s²", info=True)
        if not r.complete or not r.metrics["itae_pos"] <= bound:
            bad.append(f"{r.point}: itae {r.metrics.get('itae_pos', float('nan')):.3f}"
                       f"{' ' + (r.trip or r.error) if not r.complete else ''}")
    return bound, bad


@pytest.mark.known_deviation(
    "Fig. 10: the proposed controller is stable over the whole ranges. Here, with the "
    "controller's Rs ×10 or ×50, Ls ×0.1 or ψm ×25 it never leaves the zero vector (ITAE "
    "7.16 = the motor never moves): with Ts·Rs/Ls > 2 the explicit Heun prediction (eq. 9) "
    "diverges over N2 = 100 steps, every active vector's cost is inf and V0 wins; P cannot "
    "fall while ω = 0")
def test_proposed_stable_over_the_papers_ranges(runs, nominal, measure, claim):
    bound, bad = _unstable(runs, nominal, "aave", measure)
    claim(not bad, f"not tracking (ITAE > {bound:.3f}): {'; '.join(bad)}")


def test_proposed_stable_where_the_model_overestimates_ls_or_underestimates_rs(runs, nominal,
                                                                              measure):
    """The part of the ranges that holds here: Rs ×0.1, Ls ×10 … ×1000, ψm ×0.1 … ×5."""
    bound = 2 * nominal.get(controller="aave").metrics["itae_pos"]
    ok_points = {"rs_model/true=0.1", "ls_model/true=10", "ls_model/true=1000",
                 "psi_m_model/true=0.1", "psi_m_model/true=5"}
    for r in runs:
        if r.controller == "aave" and r.point in ok_points:
            assert r.complete and r.metrics["itae_pos"] <= bound, r.point


def test_conventional_recorded(runs, nominal, measure):
    bound, bad = _unstable(runs, nominal, "nmpsc", measure)
    assert len([r for r in runs if r.controller == "nmpsc"]) == len(EXPERIMENTS[EXP].points())
