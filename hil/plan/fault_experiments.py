"""The fault-reaction experiments F1 … F5: one per fault family (docs/faults.md).

Each breaks one thing of the drive in mid-run — the encoder, a current sensor, the
inverter, the mechanics, the sample timing — and the test cases check what the DUT's
protection does: the right fault code (ACT_FAULT), soon enough, and the plant's own hard
protection never tripped. They are the lab's acceptance test of a firmware's protection;
the reference controller (simulated DSP, model target) and the C firmware (float and
Q24, host and PIL builds) implement docs/protocol.md's "Drive protection".

The setup (the same for all, and why):

* the E7 bench chain (realistic sensing, 2 500-line encoder, 12-bit ADC, 540 V bus, one
  period of computation delay) with the proposed controller (AAVE, N2 = 4);
* a constant speed demand θ* = 100·t rad (ω_m = 25 rad/s, 4 counts per period), so the
  encoder moves in every period before the fault and a stalled count means a fault,
  with a 1 N·m load from 50 ms; 0.2 s, the fault at 0.1 s;
* **the ADC range is ±250 A** instead of E7's ±50 A: a measured-current trip must lie
  between the controller's normal peaks (≈ 112 A: finite-control-set switching on
  0.835 mH at 540 V moves the current by tens of amperes per period) and the plant's hard
  trip (150 A, ProtectionParams), and ±50 A would clip below both. This is a modelling
  choice, stated here and in the report's chain line;
* the protection levels, wire parameters of the run like any other: over-current
  130 A, no motion above 20 A for 100 periods (10 ms), DC link 430 … 650 V (−20 % /
  +20 % of 540 V).
"""

from __future__ import annotations

from plant_rt import faults as F
from plant_rt.load import step_load

from hil.plan.experiments import Case, Experiment, register
from hil.plan.references import RampReference

ONSET_S = 0.1
_AT = F.AtTime(ONSET_S)
#: the drive protection of every F run (ControllerParams fields → wire parameters 23–27)
PROTECTION = (("protect_overcurrent_a", 130.0), ("protect_no_motion_a", 20.0),
              ("protect_no_motion_periods", 100), ("protect_vdc_min_v", 430.0),
              ("protect_vdc_max_v", 650.0))
CHAIN = (("adc_full_scale_a", 250.0),)
REFERENCE = RampReference(100.0)
LOAD = step_load(0.05, 1.0)

#: what the drive must do, per (experiment, case): the DUT faults of which it must report
#: one (a lost encoder may be caught as "no motion" or, when the controller drives the
#: current up first, as "over-current": either protects the drive), or () to ride
#: through (a DUT fault is allowed, not required). The plant's hard protection must not
#: trip either way. The test cases read it; docs/faults.md lists it
RIDE_THROUGH = ()
EXPECTED: dict[tuple[str, str], tuple] = {}


def _family(eid: str, title: str, summary: str, cases: tuple) -> None:
    """Register one family: its cases (label, fault, expected reaction)."""
    for label, _, expected in cases:
        EXPECTED[(eid, label)] = expected
    register(Experiment(
        id=eid, title=title, summary=summary, figure="not in the paper: drive protection",
        duration_s=0.2, sensing="realistic", steady_after_s=0.1, controllers=("aave",),
        settings=(("n2", 4),) + PROTECTION, chain=CHAIN, report_plot="time_series",
        report_metrics=("detection_periods",),
        cases=tuple(Case(label, REFERENCE, LOAD, faults=(fault,))
                    for label, fault, _ in cases)))


_family("F1", "Encoder faults", "encoder stuck, lost, offset jump, noise burst, direction "
        "flip at 0.1 s of a 100 rad/s ramp: the drive's reaction", (
            ("stuck", F.EncoderStuck(_AT), ("no motion", "over-current")),
            ("lost", F.EncoderLost(_AT), ("no motion", "over-current")),
            ("offset jump", F.EncoderOffsetJump(_AT, offset_counts=500), RIDE_THROUGH),
            ("noise burst", F.EncoderNoiseBurst(_AT, 0.02, std_counts=20.0), RIDE_THROUGH),
            ("direction flip", F.EncoderDirectionFlip(_AT), ("over-current",))))
_family("F2", "Current-sensor faults", "phase-current sensor offset, gain, stuck, "
        "saturation, lost at 0.1 s: the drive's reaction", (
            ("offset", F.CurrentOffset(_AT, phase="a", offset_a=20.0), RIDE_THROUGH),
            ("gain", F.CurrentGain(_AT, phase="a", gain=2.0), RIDE_THROUGH),
            ("stuck", F.CurrentStuck(_AT, phase="both"), RIDE_THROUGH),
            ("saturation", F.CurrentSaturation(_AT, phase="both", limit_a=10.0),
             RIDE_THROUGH),
            ("phase lost", F.CurrentPhaseLost(_AT, phase="a"), RIDE_THROUGH)))
_family("F3", "Inverter and DC-link faults", "an open switch, a DC-link sag and swell, "
        "ripple at 0.1 s: the drive's reaction", (
            ("switch open", F.SwitchOpen(_AT, leg="a", switch="upper"), RIDE_THROUGH),
            ("dc sag", F.DcLinkSag(_AT, fraction=0.3), ("under-voltage",)),
            ("dc swell", F.DcLinkSag(_AT, fraction=-0.3), ("over-voltage",)),
            ("dc ripple", F.DcLinkRipple(_AT, fraction=0.1, frequency_hz=100.0),
             RIDE_THROUGH)))
_family("F4", "Mechanical faults", "a 3 N·m load impulse of 20 ms, a locked rotor, a "
        "friction step at 0.1 s: the drive's reaction", (
            ("load impulse", F.LoadImpulse(_AT, 0.02, torque_nm=3.0), RIDE_THROUGH),
            ("locked rotor", F.LockedRotor(_AT), ("no motion",)),
            ("friction step", F.FrictionStep(_AT, b_nms=0.02), RIDE_THROUGH)))
_family("F5", "Sample-timing faults", "the DUT gets samples two periods late from "
        "0.15 s: the drive's reaction", (
            ("late sample", F.LateSample(_AT, periods=2), RIDE_THROUGH),))

FAULT_EXPERIMENTS = ("F1", "F2", "F3", "F4", "F5")
