"""The clauses checked by whole short runs: each claimed controller, each speed
estimator the DUT accepts, ideal sensing — against the model target.

A run goes through the bench's real path (HELLO, configuration with readback, RESET,
lockstep periods), so what is checked is what a test case would see. Equal means equal
switching digests (every period's state, bit for bit). A fixed-point build cannot be
equal: with ``itae_tolerance`` > 0 it passes when its position ITAE is within that
relative distance of the model's, and the outcome says which of the two held.
"""

from __future__ import annotations

import dataclasses

from dsp_sim.controllers.registry import CONTROLLERS
from hil.conformance import clauses as C
from hil.conformance.clauses import FAIL, NOT_CLAIMED, PASS, Outcome
from hil.errors import DutCannotConfigure, DutConfigMismatch
from hil.plan.experiments import EXPERIMENTS, SweepPoint
from hil.plan.run_plan import plan_run
from hil.targets.model import ModelTarget

#: the short runs: long enough for every controller to choose differently from another
#: (E7 at 10 kHz: 1000 periods; E1 with N2 = 100: 300)
SHORT_E7 = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.1)
SHORT_E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.03)
#: each estimator with its own setting at a non-default value (docs/controllers.md)
ESTIMATORS = {
    "difference": (),
    "window": (("speed_window", 3),),
    "lowpass": (("speed_tau_s", 5e-4),),
    "observer": (("speed_bw_rad_s", 1500.0),),
}


def _compare(clause, subject, target, exp, point, controller, tolerance) -> Outcome:
    plan = plan_run(exp, exp.cases[0], point, controller)
    model = ModelTarget().run(plan)
    try:
        r = target.run(plan)
    except DutCannotConfigure as err:
        # a controller in controller_mask is claimed: refusing it is a fault; an estimator
        # has no mask, so a refused one is simply not claimed
        return Outcome(clause, FAIL if clause is C.CONTROLLER else NOT_CLAIMED,
                       f"{err}" + (" although IDENT_CAPS controller_mask claims it"
                                   if clause is C.CONTROLLER else ""), subject)
    except DutConfigMismatch as err:
        return Outcome(clause, FAIL, str(err), subject)
    if r.error or r.trip or r.periods_done != plan.periods:
        return Outcome(clause, FAIL, f"{exp.id} {controller}: the run ended after "
                       f"{r.periods_done}/{plan.periods} periods: {r.error or r.trip}", subject)
    if r.inconclusive:
        return Outcome(clause, FAIL, f"{exp.id} {controller}: the bench could not stand behind "
                       f"the run: {'; '.join(r.inconclusive)}", subject)
    if r.switching_digest == model.switching_digest:
        return Outcome(clause, PASS, f"{exp.id} {plan.periods} periods, {controller}: switching "
                       "digest equal to the model target's", subject)
    itae, ref = r.metrics["itae_pos"], model.metrics["itae_pos"]
    rel = abs(itae / ref - 1) if ref else float("inf")
    what = (f"{exp.id} {plan.periods} periods, {controller}: digest differs; itae_pos "
            f"{itae:.6g} vs model {ref:.6g} (rel {rel:.2e}")
    if tolerance > 0 and rel <= tolerance:
        return Outcome(clause, PASS, f"{what} ≤ the stated tolerance {tolerance:g})", subject)
    limit = f", tolerance {tolerance:g})" if tolerance > 0 else "; exact required: " \
        "--itae-tolerance for a fixed-point build)"
    return Outcome(clause, FAIL, what + limit, subject)


def check_controllers(target, caps, tolerance: float) -> list[Outcome]:
    out = []
    for name, spec in CONTROLLERS.items():
        if caps is None or not caps.controller_mask >> spec.code & 1:
            out.append(Outcome(C.CONTROLLER, NOT_CLAIMED, "not in IDENT_CAPS controller_mask",
                               name))
            continue
        out.append(_compare(C.CONTROLLER, name, target, SHORT_E7, SHORT_E7.points()[0], name,
                            tolerance))
    return out


def main_controller(caps) -> str:
    """The controller the estimator and period clauses run: aave if claimed."""
    for name in ("aave", "nmpsc", "aave-rising", "mpsc"):
        if caps is not None and caps.controller_mask >> CONTROLLERS[name].code & 1:
            return name
    return "aave"


def check_estimators(target, caps, tolerance: float) -> list[Outcome]:
    controller = main_controller(caps)
    out = []
    for name, settings in ESTIMATORS.items():
        point = SweepPoint(f"speed={name}", (("speed_estimator", name),) + settings)
        out.append(_compare(C.ESTIMATOR, name, target, SHORT_E7, point, controller, tolerance))
    return out


#: the fault runs of the protection clause: one per check, (experiment, case, the check)
PROTECTION_RUNS = (("F1", "direction flip", "over-current"),
                   ("F4", "locked rotor", "no motion"),
                   ("F3", "dc sag", "under-voltage"), ("F3", "dc swell", "over-voltage"))
#: the wire parameters of the drive protection (docs/protocol.md, "Drive protection")
PROTECTION_PARAMETERS = ("oc_trip", "still_current", "still_periods", "vdc_min", "vdc_max")


def check_protection(target, caps) -> list[Outcome]:
    """The drive protection: the same detection period and fault code as the model target
    in one fault run per check. Its decisions are integer comparisons on the wire's
    values, so a fixed-point build must be exact too (no tolerance)."""
    from drivers.protocol import DUT_FAULTS
    from dsp_sim.controllers.wire_parameters import BY_NAME
    missing = [n for n in PROTECTION_PARAMETERS if not caps.param_mask >> BY_NAME[n].pid & 1]
    if missing:
        return [Outcome(C.PROTECTION, NOT_CLAIMED, f"IDENT_CAPS does not claim "
                        f"{', '.join(missing)}", check) for _, _, check in PROTECTION_RUNS]
    out = []
    for eid, label, check in PROTECTION_RUNS:
        exp = EXPERIMENTS[eid]
        case = next(c for c in exp.cases if c.label == label)
        plan = plan_run(exp, case, exp.points()[0], main_controller(caps))
        model = ModelTarget().run(plan)
        try:
            r = target.run(plan)
        except (DutCannotConfigure, DutConfigMismatch) as err:
            out.append(Outcome(C.PROTECTION, FAIL, f"{eid} {label}: {err}", check))
            continue
        keys = ("onset_period", "detection_period", "dut_fault_code")
        want = tuple(model.metrics.get(k) for k in keys)
        got = tuple(r.metrics.get(k) for k in keys)
        if r.error or r.periods_done != plan.periods:
            out.append(Outcome(C.PROTECTION, FAIL, f"{eid} {label}: the run ended after "
                               f"{r.periods_done}/{plan.periods} periods: {r.error or r.trip}",
                               check))
        elif got == want:
            out.append(Outcome(C.PROTECTION, PASS, f"{eid} {label}: fault at period "
                               f"{want[0]:g}, {DUT_FAULTS[int(want[2])]} reported at period "
                               f"{want[1]:g}, as the model target", check))
        else:
            def said(m):
                return (f"{DUT_FAULTS.get(int(m[2]), 'no fault')} at period {m[1]:g}"
                        if m[2] else "no fault")
            out.append(Outcome(C.PROTECTION, FAIL, f"{eid} {label}: the DUT reported "
                               f"{said(got)}; the model target {said(want)} (docs/protocol.md"
                               ", Drive protection)", check))
    return out


def check_ideal(target, caps, tolerance: float) -> list[Outcome]:
    return [_compare(C.IDEAL, "", target, SHORT_E1, SHORT_E1.points()[0], main_controller(caps),
                     tolerance)]
