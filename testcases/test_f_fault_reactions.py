"""F1–F5 — the drive's reaction to faults of the plant (docs/faults.md): an encoder, a
current sensor, the inverter or DC link, the mechanics, the sample timing broken at
0.1 s of a 100 rad/s ramp (hil/plan/fault_experiments.py: the setup and why).

Per case the test asks what a drive's acceptance asks: the DUT reports the expected
fault (ACT_FAULT with its code, docs/protocol.md "Drive protection") within the limit of
the thresholds file, never before the fault, and the current stays below the plant's
hard trip (150 A) — the controller's protection acts before the hardware's has to. A
"ride through" case needs no DUT fault (one is reported, not required), only that.

Measured (lockstep; the same periods on every target, tests/test_fault_targets.py): the
stuck and the lost encoder caught as over-current 36 and 44 periods after the onset (the
controller, seeing no motion, drives the current up before the 100-period no-motion
check ends), the locked rotor as no motion after 100, the direction flip as over-current
after 28, the DC link in the onset period; every case below 150 A.
"""

import pytest

from hil.plan.fault_experiments import EXPECTED, FAULT_EXPERIMENTS, ONSET_S
from hil.run.capture import OnFaultOnset
from hil.run.fault_metrics import fault_name

CASES = [(eid, case) for (eid, case) in EXPECTED]
#: EXPECTED's short names → the DUT fault code (drivers.protocol)
EXPECTED_CODES = {"no motion": 2, "over-current": 1, "under-voltage": 3, "over-voltage": 4}


@pytest.fixture(scope="module")
def runs(hil_session):
    return {eid: hil_session.run(eid) for eid in FAULT_EXPERIMENTS}


def _run(runs, eid, case):
    r = runs[eid].get(controller="aave", case=case)
    assert r.error is None, r.error
    return r


@pytest.mark.parametrize("eid", FAULT_EXPERIMENTS)
def test_peak_current_stays_below_the_hard_trip(runs, measure, eid):
    """The largest current after the fault in any case of the family."""
    worst = max(runs[eid], key=lambda r: r.metrics["peak_current_after_fault_a"])
    m = measure("peak_current_after_fault_a", worst.metrics["peak_current_after_fault_a"],
                experiment=eid, controller="aave", run=worst,
                note=f"the largest of the family's cases: {worst.case}")
    assert m.passed, m.describe()


@pytest.mark.parametrize("eid,case", CASES)
def test_drive_reacts_as_required(runs, measure, capture, eid, case):
    """The plant's own protection never acts (the drive's acts first), and: a fault to
    report gets the expected code within the limit, never before the onset; a fault to
    ride through gets no DUT fault before the onset (a false trip; one after it is
    recorded, not required). The periods around the fault (2 ms before to 15 ms after)
    are kept for the report."""
    r = _run(runs, eid, case)
    capture(r, OnFaultOnset(0), pre_s=0.002, post_s=0.015, name="fault onset")
    assert r.trip is None, f"the plant's hard protection tripped: {r.trip}"
    assert r.metrics["onset_period"] == round(ONSET_S / r.plant.ts_s), r.metrics
    code, det = r.metrics["dut_fault_code"], r.metrics["detection_period"]
    if not EXPECTED[(eid, case)]:
        assert not det < r.metrics["onset_period"], \
            f"a DUT fault at period {det:g}, before the onset"
        return
    want = [EXPECTED_CODES[name] for name in EXPECTED[(eid, case)]]
    m = measure(f"detection_periods[{case}]", r.metrics["detection_periods"], experiment=eid,
                controller="aave", run=r, note=f"DUT fault: {fault_name(code)}")
    assert code in want, (
        f"the DUT reported {fault_name(code)} (code {code:g}) at period {det:g}; expected "
        f"{' or '.join(fault_name(c) for c in want)} after the onset at "
        f"{r.metrics['onset_period']:g}")
    assert m.passed, m.describe()
