"""Protocol conformance of the session's DUT: every clause of docs/protocol.md, one test
per clause and subject (a parameter, a controller, an estimator).

It checks the DUT the session runs the experiments on, as ``hil conformance --quick``
does (hil/conformance/): with your bench file (``--bench my.toml``), your program
(``--dut-cmd "./fw --link {link}"``), the C firmware (``--target sil``/``pil``) or the
simulated DSP (the default). A clause the DUT does not claim, or one its link cannot
show, is skipped with the reason — never passed. The idle time-out clause (30 s) is only
in ``hil conformance`` without ``--quick``. Runs in lockstep; on the model target (no
DUT on a wire) the module is skipped.
"""

from __future__ import annotations

import pytest

from hil.conformance import clauses as C
from hil.conformance.clauses import FAIL, PASS
from hil.targets.kinds import TARGET_KINDS

#: the subjects a clause is checked for (one test each); "" = the clause itself
_SUBJECTS = {
    C.READBACK.key: "parameters", C.REFUSED.key: "parameters",
    C.CONTROLLER.key: "controllers", C.ESTIMATOR.key: "estimators",
    C.PROTECTION.key: "protection checks",
}


def _cases():
    from dsp_sim.controllers.registry import CONTROLLERS
    from dsp_sim.controllers.wire_parameters import PARAMETERS
    from hil.conformance.run_checks import ESTIMATORS, PROTECTION_RUNS
    names = {"parameters": [p.name for p in PARAMETERS], "controllers": list(CONTROLLERS),
             "estimators": list(ESTIMATORS),
             "protection checks": [check for _, _, check in PROTECTION_RUNS]}
    for clause in C.CLAUSES:
        for subject in names.get(_SUBJECTS.get(clause.key), [""]):
            yield pytest.param(clause.key, subject,
                               id=clause.key + (f"[{subject}]" if subject else ""))


@pytest.fixture(scope="module")
def conformance(hil_settings, hil_session):
    if not TARGET_KINDS[hil_settings.target].has_dut:
        pytest.skip(f"target {hil_settings.target} has no DUT on a wire to check")
    target = hil_session.target
    if target.timing != "lockstep":
        pytest.skip("conformance is checked in lockstep: run with --timing lockstep")
    from hil.conformance.kit import check_conformance
    # a DUT process of its own (the power-on clause needs one no earlier run configured;
    # a board is only closed and opened again); later runs start the next one
    target.forget_dut()
    fixed = hil_settings.sil_numeric == "fixed" and hil_settings.target in ("sil", "pil")
    return check_conformance(target, quick=True, itae_tolerance=0.02 if fixed else 0.0)


@pytest.mark.parametrize("clause, subject", list(_cases()))
def test_clause(conformance, record_property, clause, subject):
    found = [o for o in conformance.outcomes if o.clause.key == clause
             and o.subject == subject]
    assert found, f"{clause}[{subject}] was not checked"
    o = found[0]
    record_property("conformance", f"{o.verdict}: {o.detail}")
    if o.verdict == FAIL:
        pytest.fail(f"{conformance.dut} (build {conformance.build}) does not keep "
                    f"{o.clause.section}: {o.detail}", pytrace=False)
    if o.verdict != PASS:
        pytest.skip(f"{o.verdict}: {o.detail}")
