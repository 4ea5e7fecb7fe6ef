"""E2 — ramps θ* = ±200·t rad with a 3 N·m load step at 0.3 s (paper Fig. 7, Table 3).

Measured: proposed position ITAE 0.216 (+) / 0.213 (−) vs the paper's 0.2241 / 0.2171.
The paper's speed ITAEs and "±95 rpm" do not follow from the docs/conventions.md
conventions; they are reported, not tested. The conventional NMPSC (0.300 / 0.263 here
vs 0.232 / 0.213) is recorded for the report.

After the 3 N·m load step θ stays in the paper's tracking band of θ* the whole time
(share in band 1.0 on both ramps): Fig. 7's text gives no band, so it is the proposed
controller's Table 2 accuracy (±1.1 rad, time tolerance ±4.4 ms).
"""

import pytest

from hil.plan.experiments import EXPERIMENTS, paper_value

EXP = "E2"
#: the band θ must keep around θ* after the load step: Fig. 7's text states none, so the
#: paper's own tracking accuracy of the proposed controller under the same ideal sensing,
#: Table 2 (the E1 paper table) + 10 % as the E1 limits: max static error ≈ 1 rad → ±1.1
#: rad, max delay ≈ 4 ms → the reference may be shifted by up to ±4.4 ms
BAND_RAD = 1.1 * paper_value("E1", "max_static_error_rad", "aave")
TIME_TOL_S = 1.1 * paper_value("E1", "max_delay_s", "aave")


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


@pytest.mark.parametrize("case", ["+", "-"])
def test_proposed_stays_in_the_papers_band_after_the_load_step(runs, signals, case):
    """θ in the band around θ* (BAND_RAD, TIME_TOL_S) from the load step to the end."""
    r = runs.get(controller="aave", case=case)
    assert r.complete, r.error or r.trip
    step_s = next(c for c in EXPERIMENTS[EXP].cases if c.label == case).load.times_s[-1]
    d = r.data
    m = signals.in_band(f"in_band_fraction[load step {case}]", d["time_s"], d["theta_rad"],
                        d["theta_ref_rad"], abs_tol=BAND_RAD, time_tol_s=TIME_TOL_S,
                        window=(step_s, d["time_s"][-1]), experiment=EXP,
                        controller="aave", run=r, label="θ", signal_unit="rad")
    assert m.passed, m.describe()


def test_load_step_is_rejected(runs):
    """After the 3 N·m step the position error settles back to the ramp lag θ̇*/Kp."""
    import numpy as np
    r = runs.get(controller="aave", case="+")
    d = r.data
    late = d["time_s"] > 0.6
    err = d["theta_ref_rad"][late] - d["theta_rad"][late]
    assert np.mean(np.abs(err)) == pytest.approx(200 / 300, rel=0.1)
