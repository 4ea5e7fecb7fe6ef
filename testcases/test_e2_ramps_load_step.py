"""E2 — ramps θ* = ±200·t rad with a 3 N·m load step at 0.3 s (paper Fig. 7, Table 3).

Measured: proposed position ITAE 0.216 (+) / 0.213 (−) vs the paper's 0.2241 / 0.2171.
The paper's speed ITAEs and "±95 rpm" do not follow from the docs/conventions.md
conventions; they are reported, not tested. The conventional NMPSC (0.300 / 0.263 here
vs 0.232 / 0.213) is recorded for the report.
"""

import pytest

EXP = "E2"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


@pytest.mark.parametrize("case", ["+", "-"])
def test_proposed_position_itae_within_10_percent_of_paper(runs, measure, case):
    r = runs.get(controller="aave", case=case)
    assert r.complete, r.error or r.trip
    m = measure(f"itae_pos[{case}]", r.metrics["itae_pos"], experiment=EXP, controller="aave",
                run=r)
    assert m.passed, m.describe()


@pytest.mark.parametrize("case", ["+", "-"])
def test_conventional_position_itae_recorded(runs, measure, case):
    r = runs.get(controller="nmpsc", case=case)
    assert r.complete, r.error or r.trip
    measure(f"itae_pos[{case}]", r.metrics["itae_pos"], experiment=EXP, controller="nmpsc",
            run=r, unit="rad·s²", info=True)


def test_proposed_beats_conventional_on_the_positive_ramp(runs):
    """Table 3: 0.2241 (proposed) < 0.232 (conventional) on the + ramp."""
    assert runs.get(controller="aave", case="+").metrics["itae_pos"] < \
        runs.get(controller="nmpsc", case="+").metrics["itae_pos"]


def test_load_step_is_rejected(runs):
    """After the 3 N·m step the position error settles back to the ramp lag θ̇*/Kp."""
    import numpy as np
    r = runs.get(controller="aave", case="+")
    d = r.data
    late = d["time_s"] > 0.6
    err = d["theta_ref_rad"][late] - d["theta_rad"][late]
    assert np.mean(np.abs(err)) == pytest.approx(200 / 300, rel=0.1)
