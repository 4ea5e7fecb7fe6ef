"""E1 as a campaign: do the sine-tracking verdicts survive changes that must not matter?

The same experiment as test_e1_sine_tracking.py, run over draws of the perturbations
declared in ``[campaign]`` of the thresholds file (plant tolerances, ADC noise seed,
load-step jitter, RK4 sub-steps; docs/scale-out.md). Each limit is judged as a pass
rate with its Clopper–Pearson bound, the paper's claim (AAVE beats NMPSC on position
ITAE) on the paired gain's interval: HOLDS, FAILS, or INCONCLUSIVE within the noise.
``pytest testcases --campaign 64`` runs more draws; ``--scheduler tcp://HOST:8786``
sends them to a Dask cluster. Runs already made are taken from the result cache
(``runs/cache``), so a second session on the same code costs seconds.
"""

import pytest

EXP = "E1"
RUNS = 22       # the fewest whose all-pass 90 % bound reaches 90 % (reports.campaign_stats)


@pytest.mark.campaign(runs=RUNS)
@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_position_itae_within_limits_across_draws(campaign, controller):
    m = campaign(EXP).get("itae_pos pass rate", controller)
    assert m.passed, f"{m.describe()} — {m.note}"


@pytest.mark.campaign(runs=RUNS)
def test_proposed_beats_conventional_beyond_noise(campaign):
    m = campaign(EXP).get("itae_pos gain over nmpsc", "aave")
    assert m.passed, f"{m.describe()} — {m.note}"


@pytest.mark.campaign(runs=RUNS)
def test_proposed_static_error_within_limit_across_draws(campaign):
    m = campaign(EXP).get("max_static_error_rad pass rate", "aave")
    assert m.passed, f"{m.describe()} — {m.note}"
