"""E4 — position-gain sweep (paper Fig. 9): ITAE and max delay fall as Kp rises.

Kp ∈ {150, 250, 300, 400} by default, 150 … 400 step 25 with --full.
"""

import numpy as np
import pytest

EXP = "E4"


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP)


@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_itae_and_delay_fall_as_kp_rises(runs, measure, controller):
    rs = sorted((r for r in runs if r.controller == controller),
                key=lambda r: r.control.kp)
    assert len(rs) >= 3 and all(r.complete for r in rs)
    kp = np.array([r.control.kp for r in rs])
    itae = np.array([r.metrics["itae_pos"] for r in rs])
    delay = np.array([r.metrics["max_delay_s"] for r in rs])
    for r in rs:
        measure(f"itae_pos[kp={r.control.kp:g}]", r.metrics["itae_pos"], experiment=EXP,
                controller=controller, run=r, unit="rad·s²", info=True)
        measure(f"max_delay_s[kp={r.control.kp:g}]", r.metrics["max_delay_s"], experiment=EXP,
                controller=controller, run=r, unit="s", info=True)
    assert np.all(np.diff(kp) > 0)
    assert np.all(np.diff(itae) < 0), f"ITAE over Kp {kp}: {itae}"
    assert np.all(np.diff(delay) < 0), f"max delay over Kp {kp}: {delay}"
