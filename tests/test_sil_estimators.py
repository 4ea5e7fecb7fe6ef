"""The speed estimators of the C firmware (issue 16, part 2), configured over the wire
(protocol v2 parameter ``speed_estimator`` and its settings), on a short E7 in closed
loop: the float build's switching sequence is the model target's, bit for bit, for each
estimator; the Q24 build stays within 2 % of the model's position ITAE."""

from __future__ import annotations

import dataclasses
import shlex

import pytest

from hil.targets import sil_build as sil

try:
    sil.build("float")
except sil.SilUnavailable as exc:            # no C compiler here
    pytest.skip(str(exc), allow_module_level=True)

from hil.dut.dut_process import DutOptions                                   # noqa: E402
from hil.plan.experiments import EXPERIMENTS, SweepPoint                      # noqa: E402
from hil.targets.emulated import EmulatedOptions, run_emulated           # noqa: E402
from hil.targets.model import run_once                                   # noqa: E402

ESTIMATORS = {
    "difference": (),
    "window": (("speed_window", 4),),
    "lowpass": (("speed_tau_s", 5e-4),),
    "observer": (("speed_bw_rad_s", 1500.0),),
}
SHORT_E7 = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.4)


def point(name):
    return SweepPoint(f"speed={name}", (("speed_estimator", name),) + ESTIMATORS[name])


@pytest.fixture(scope="module")
def binaries():
    return {numeric: sil.build(numeric) for numeric in sil.NUMERICS}


def run_dut(binary, pt, controller):
    cmd = shlex.join(sil.dut_argv(binary, "{link}"))
    return run_emulated(SHORT_E7, SHORT_E7.cases[0], pt, controller,
                        options=EmulatedOptions(dut=DutOptions(dut_cmd=cmd)))


@pytest.mark.parametrize("estimator", list(ESTIMATORS))
@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_float_build_matches_the_model_bit_for_bit(binaries, estimator, controller):
    pt = point(estimator)
    model = run_once(SHORT_E7, SHORT_E7.cases[0], pt, controller)
    r = run_dut(binaries["float"], pt, controller)
    assert r.complete, r.error or r.trip
    assert r.dut_settings["speed_estimator"] == estimator
    assert r.switching_digest == model.switching_digest
    assert r.metrics["itae_pos"] == model.metrics["itae_pos"]


@pytest.mark.parametrize("estimator", list(ESTIMATORS))
def test_fixed_build_is_close_to_the_model(binaries, estimator):
    pt = point(estimator)
    model = run_once(SHORT_E7, SHORT_E7.cases[0], pt, "nmpsc")
    r = run_dut(binaries["fixed"], pt, "nmpsc")
    assert r.complete, r.error or r.trip
    assert r.dut_settings["speed_estimator"] == estimator and r.dut_build == "c99-q24"
    rel = abs(r.metrics["itae_pos"] / model.metrics["itae_pos"] - 1)
    print(f"{estimator}: Q24 itae_pos {r.metrics['itae_pos']:.6f} vs model "
          f"{model.metrics['itae_pos']:.6f} (rel {rel:.2e})")
    assert rel < 0.02
