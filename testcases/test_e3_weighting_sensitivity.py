"""E3 — weighting-factor sensitivity (paper Fig. 8): E1 over a λω × λi grid.

Coarse grid {0.2, 0.6, 1}² by default, 0.1 … 1 with --full. The spread of the
position ITAE across the grid is (max − min)/min. Paper: 35.876 % (proposed) vs
63.456 % (conventional); measured on the coarse grid: ≈ 4 % vs ≈ 48 %. The paper's
mean ITAE (0.0902 / 0.1112) comes from an unstated window and is reported only.
"""

import numpy as np
import pytest

from hil.run.metrics import variation_pct

EXP = "E3"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


def _itae(runs, controller):
    rs = [r for r in runs if r.controller == controller]
    assert rs and all(r.complete for r in rs), [r.error or r.trip for r in rs if not r.complete]
    return rs, np.array([r.metrics["itae_pos"] for r in rs])


def test_proposed_spread_at_most_the_papers(runs, measure):
    rs, itae = _itae(runs, "aave")
    m = measure("itae_pos_variation_pct", variation_pct(itae), experiment=EXP,
                controller="aave", run=rs[0])
    measure("itae_pos_mean", float(itae.mean()), experiment=EXP, controller="aave", run=rs[0],
            unit="rad·s²", note="paper window unknown: reference only", info=True)
    assert m.passed, m.describe()


def test_proposed_less_sensitive_than_conventional(runs, measure):
    ra, a = _itae(runs, "aave")
    rc, c = _itae(runs, "nmpsc")
    measure("itae_pos_variation_pct", variation_pct(c), experiment=EXP, controller="nmpsc",
            run=rc[0], unit="%", info=True)
    measure("itae_pos_mean", float(c.mean()), experiment=EXP, controller="nmpsc", run=rc[0],
            unit="rad·s²", note="paper window unknown: reference only", info=True)
    assert variation_pct(a) < variation_pct(c)
    assert a.mean() < c.mean()
