"""One recorder: E1, E2 and E7 give the same record and every metric alike on the model
target, the emulated DSP over a pty and over CAN, and the C firmware's SIL build.

Host-timing fields (the host's own loop time, the DUT's reported loop time, bench
lateness) measure the machine and are left out; everything else — ITAE of position
and speed, delays, static error, horizon statistics, speed, currents, stiffness — must
be bit-for-bit equal, because every target records with the same kernels
(hil/run/recorder.py) and computes metrics with one function (hil/run/run_metrics.py).

The experiments are shortened to keep the suite fast, keeping what makes each one
itself: E1's sine, E2's ramps with their load step, E7's realistic sensing (encoder
counts, ADC codes, delays) with its load step moved into the shortened window.
"""

import dataclasses
import json
import math
from pathlib import Path

import pytest

from hil.plan.experiments import EXPERIMENTS, Case
from hil.run.recorder import LINK_COLUMNS, RECORD_COLUMNS
from hil.run.run_metrics import closed_loop_metrics
from hil.plan.run_plan import plan_experiment
from hil.targets.model import ModelTarget
from plant_rt.load import step_load

from helpers import run_in_netns

HERE = Path(__file__).resolve().parent


def experiments():
    e1, e2, e7 = (EXPERIMENTS[k] for k in ("E1", "E2", "E7"))
    e7_case = e7.cases[0]
    return (dataclasses.replace(e1, duration_s=0.3),
            dataclasses.replace(e2, duration_s=0.45),
            dataclasses.replace(e7, duration_s=0.4, cases=(
                Case(e7_case.label, e7_case.reference, step_load(0.3, 2.0)),)))


def run_all(target) -> dict:
    """Every run of the three experiments on ``target``: metrics and record, as JSON."""
    out = {}
    for exp in experiments():
        for plan in plan_experiment(exp):
            r = target.run(plan)
            assert r.complete, f"{plan.label} on {target.name}: {r.error or r.trip}"
            out[plan.label] = {
                "metrics": closed_loop_metrics(r.metrics),
                "record": {k: r.data[k].tolist() for k in RECORD_COLUMNS
                           if k not in LINK_COLUMNS}}
    return out


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def assert_identical(model: dict, other: dict, name: str) -> None:
    assert model.keys() == other.keys()
    for label in model:
        m, o = model[label], other[label]
        assert m["metrics"].keys() == o["metrics"].keys(), label
        for key in m["metrics"]:
            assert _same(m["metrics"][key], o["metrics"][key]), \
                f"{label} {key}: model {m['metrics'][key]!r}, {name} {o['metrics'][key]!r}"
        for column in m["record"]:
            assert _same(m["record"][column], o["record"][column]), f"{label} {column}"


@pytest.fixture(scope="module")
def model_runs():
    return run_all(ModelTarget())


def test_the_model_target_fills_every_recorded_column(model_runs):
    for label, run in model_runs.items():
        for column, values in run["record"].items():
            assert not any(math.isnan(v) for v in values), f"{label}: {column} has NaN"


def test_emulated_over_serial_records_exactly_what_the_model_records(model_runs):
    from hil.targets.factory import TargetRequest, open_target
    target = open_target(TargetRequest(kind="emulated", link="serial"))
    assert_identical(model_runs, json.loads(json.dumps(run_all(target))), "emulated/serial")


def test_sil_float_build_records_exactly_what_the_model_records(model_runs):
    from hil.targets.sil_build import SilUnavailable
    from hil.targets.factory import TargetRequest, open_target
    try:
        target = open_target(TargetRequest(kind="sil", sil_numeric="float"))
    except SilUnavailable as err:
        pytest.skip(f"--target sil: {err}")
    assert target.name == "sil"
    assert_identical(model_runs, json.loads(json.dumps(run_all(target))), "sil")


CAN_SCRIPT = f"""
import json, sys
sys.path.insert(0, {str(HERE)!r})
from test_one_recorder import run_all
from hil.targets.factory import TargetRequest, open_target
print(json.dumps(run_all(open_target(TargetRequest(kind="emulated", link="can")))))
"""


def test_emulated_over_can_records_exactly_what_the_model_records(model_runs):
    assert_identical(model_runs, run_in_netns(CAN_SCRIPT), "emulated/can")
