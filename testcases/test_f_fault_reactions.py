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

from drivers.protocol import DUT_FAULTS
from hil.plan.fault_experiments import EXPECTED, FAULT_EXPERIMENTS, ONSET_S
from hil.run.capture import OnFaultOnset
from hil.run.fault_metrics import fault_name

CASES = [(eid, case) for (eid, case) in EXPECTED]
#: EXPECTED's short names → the DUT fault code (drivers.protocol)
EXPECTED_CODES = {"no motion": 2, "over-current": 1, "under-voltage": 3, "over-voltage": 4}
DETECTED = [c for c in CASES if EXPECTED[c]]
RIDING = [c for c in CASES if not EXPECTED[c]]


@pytest.fixture(scope="module")
def runs(hil_session):
    return {eid: hil_session.run(eid) for eid in FAULT_EXPERIMENTS}


def _run(runs, eid, case):
    r = runs[eid].get(controller="aave", case=case)
    assert r.error is None, r.error
    return r


@pytest.mark.parametrize("eid,case", CASES)
def test_fault_starts_in_its_planned_period(runs, eid, case):
    """The fault's onset (from the run's /plant_faults record) is the trigger's period."""
    r = _run(runs, eid, case)
    assert r.metrics["onset_period"] == round(ONSET_S / r.plant.ts_s), r.metrics


@pytest.mark.parametrize("eid,case", CASES)
def test_capture_around_the_fault(runs, capture, eid, case):
    """Every period from 2 ms before the onset to 15 ms after it, in the run's log and the
    report; the window starts exactly pre_s/Ts before the trigger period (lockstep)."""
    r = _run(runs, eid, case)
    w = capture(r, OnFaultOnset(0), pre_s=0.002, post_s=0.015, name="fault onset")
    assert w is not None and w.trigger_period == r.metrics["onset_period"]
    assert (w.k0, w.k1) == (w.trigger_period - 20, w.trigger_period + 151)
    assert len(w.data["i_q_a"]) == w.k1 - w.k0


@pytest.mark.parametrize("eid,case", CASES)
def test_plant_hard_protection_never_trips(runs, measure, eid, case):
    r = _run(runs, eid, case)
    m = measure(f"peak_current_after_fault_a[{case}]", r.metrics["peak_current_after_fault_a"],
                experiment=eid, controller="aave", run=r)
    assert r.trip is None, f"the plant's hard protection tripped: {r.trip}"
    assert m.passed, m.describe()


@pytest.mark.parametrize("eid,case", DETECTED)
def test_drive_reports_the_fault_in_time(runs, measure, eid, case):
    r = _run(runs, eid, case)
    want = [EXPECTED_CODES[name] for name in EXPECTED[(eid, case)]]
    m = measure(f"detection_periods[{case}]", r.metrics["detection_periods"], experiment=eid,
                controller="aave", run=r,
                note=f"DUT fault: {fault_name(r.metrics['dut_fault_code'])}")
    assert r.metrics["dut_fault_code"] in want, (
        f"the DUT reported {fault_name(r.metrics['dut_fault_code'])} (code "
        f"{r.metrics['dut_fault_code']:g}) at period {r.metrics['detection_period']:g}; "
        f"expected {' or '.join(fault_name(c) for c in want)} after the onset at "
        f"{r.metrics['onset_period']:g}")
    assert m.passed, m.describe()


@pytest.mark.parametrize("eid,case", RIDING)
def test_ride_through_never_trips_before_the_fault(runs, measure, eid, case):
    """A ride-through case: no DUT fault before the onset (a false trip); one after it
    is recorded, not required."""
    r = _run(runs, eid, case)
    det = r.metrics["detection_period"]
    measure(f"detection_periods[{case}]", r.metrics["detection_periods"], experiment=eid,
            controller="aave", run=r, info=True,
            note=f"ride through; DUT fault: {fault_name(r.metrics['dut_fault_code'])}")
    assert not det < r.metrics["onset_period"], f"a DUT fault at period {det:g}, before the onset"
