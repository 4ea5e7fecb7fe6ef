"""The fault-reaction experiments on every rung of the target ladder: lockstep is
deterministic, so an injected fault starts in the same period and the DUT reports it in
the same period, with the same code, on the in-process model, the simulated DSP over a
link, the C firmware on the host (float and Q24) and on the emulated Cortex-M4F (PIL).

One case of each kind of reaction: an over-current (F1 direction flip), no motion (F4
locked rotor), the DC link (F3 sag), and a ride-through (F2 offset). The F runs are
0.2 s (2 000 periods); the PIL ones are skipped with the reason where its tools are
missing (tests/test_pil.py's rule: CI requires them).
"""

from __future__ import annotations

import pytest

from hil.plan.experiments import EXPERIMENTS
from hil.plan.run_plan import plan_run
from hil.targets import pil_build as pil
from hil.targets.factory import TargetRequest, open_target

CASES = (("F1", "direction flip"), ("F4", "locked rotor"), ("F3", "dc sag"), ("F2", "offset"))
KEYS = ("onset_period", "detection_period", "dut_fault_code")
RUNGS = [("emulated", None), ("sil", "float"), ("sil", "fixed"),
         pytest.param("pil", "float", marks=pytest.mark.skipif(
             bool(pil.unavailable_reason()), reason=str(pil.unavailable_reason()))),
         pytest.param("pil", "fixed", marks=pytest.mark.skipif(
             bool(pil.unavailable_reason()), reason=str(pil.unavailable_reason())))]


def _plans():
    out = []
    for eid, label in CASES:
        exp = EXPERIMENTS[eid]
        case = next(c for c in exp.cases if c.label == label)
        out.append(plan_run(exp, case, exp.points()[0], "aave"))
    return out


def _metrics(kind: str, numeric: str | None) -> list[dict]:
    target = open_target(TargetRequest(kind=kind, sil_numeric=numeric))
    try:
        runs = [target.run(p) for p in _plans()]
    finally:
        target.close()
    for r in runs:
        assert r.error is None and r.trip is None, (r.case, r.error or r.trip)
    return [{k: r.metrics[k] for k in KEYS} for r in runs]


@pytest.fixture(scope="module")
def on_model():
    return _metrics("model", None)


def test_the_model_target_reacts_as_the_suite_says(on_model):
    flip, jam, sag, offset = on_model
    assert flip["dut_fault_code"] == 1 and jam["dut_fault_code"] == 2
    assert sag["dut_fault_code"] == 3 and sag["detection_period"] == sag["onset_period"]
    assert offset["dut_fault_code"] == 0
    assert all(m["onset_period"] == 1000 for m in on_model)


@pytest.mark.parametrize("kind,numeric", RUNGS)
def test_every_rung_gives_the_same_onset_and_detection_periods(on_model, kind, numeric):
    got = _metrics(kind, numeric)
    for (eid, label), want, have in zip(CASES, on_model, got):
        assert have == pytest.approx(want, nan_ok=True), (eid, label, kind, numeric)
