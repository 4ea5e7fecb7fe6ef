"""The C firmware's drive protection (firmware/src/controller.c ctl_protect) against the
reference (dsp_sim/controllers/protection.py, run by controller_step), over the real wire.

Both host builds (float and Q24) are configured over a pty exactly as the bench does
(every setting written, COMMIT, read back: hil.dut.dut_process.DutSession.configure),
then fed hand-made samples that trip each check — over-current (on each phase, c from
a + b + c = 0), DC-link under- and over-voltage, no motion, the order of the checks, the
latch until CONTROL RESET and a SENSE_TRIPPED sample on top of a latched fault — and every
answer is compared with the numba reference on the same samples: the same fault flag and
fault code (ACTUATION ``horizon``) in every sample, V0 in every faulted one, and (float
build, bit-exact with the reference) the same switching state and horizon in the others.
The levels sit on the boundaries: a code exactly at a level does not trip, one above does.

No C compiler: the module is skipped with that reason.
"""

from __future__ import annotations

import numpy as np
import pytest

from hil.targets import sil_build as sil

if sil.compiler() is None:
    pytest.skip("no C compiler: install gcc (apt-get install gcc) or set CC; these tests "
                "build firmware/ with it", allow_module_level=True)

from drivers.protocol import (ACT_FAULT, FAULT_BENCH_TRIP, FAULT_NO_MOTION,  # noqa: E402
                              FAULT_NONE, FAULT_OVERCURRENT, FAULT_OVERVOLTAGE,
                              FAULT_UNDERVOLTAGE, FLAG_LOCKSTEP, SENSE_TRIPPED, Reference,
                              SensorCur, SensorPos, seq16)
from dsp_sim.controllers import layout as L                                   # noqa: E402
from dsp_sim.controllers.controller import controller_reset, controller_step  # noqa: E402
from dsp_sim.controllers.settings import ControllerParams                     # noqa: E402
from hil.conformance.probe import Probe                                       # noqa: E402
from hil.dut.dut_process import DutOptions, DutSession                        # noqa: E402
from plant_rt import layout as PL                                             # noqa: E402

HALF = 2048                 # 12-bit ADC (the default): code 2048 = 0 A
FS_A = 50.0                 # ADC full scale (the default)
VDC_DV = 5400               # 540 V, inside every window below

#: one sample: (count, c_a, c_b, vdc_dv, status), currents in codes from 0 A; "RESET"
#: sends CONTROL RESET there
RESET = "RESET"


def s(count, ca=0, cb=0, vdc=VDC_DV, status=0):
    return (count, ca, cb, vdc, status)


def _control(**protect):
    return ControllerParams(controller="aave", n2=4, sensing="codes", **protect)


# the levels: 25 A -> 25 * 2048 / 50 = 1024 codes exactly; 10 A -> 409.6 -> 409;
# 5 A -> 204.8 -> 204; 300.01 V -> ceil(3000.1) = 3001; 600.07 V -> floor(6000.7) = 6000
SCENARIOS = {
    "off": (_control(), [s(k, 2047 if k % 2 else -2048, 0, vdc=1 + 6000 * (k % 2))
                         for k in range(6)] + [s(6, 0, 0)] * 4),
    "overcurrent-a": (_control(protect_overcurrent_a=25.0),
                      [s(k, ca) for k, ca in enumerate((0, 500, 1000, 1024, -1024, 1025,
                                                        0, 0))]),
    "overcurrent-b-negative": (_control(protect_overcurrent_a=25.0),
                               [s(k, 0, cb) for k, cb in enumerate((-1000, -1024, -1025,
                                                                    0))]),
    "overcurrent-phase-c": (_control(protect_overcurrent_a=10.0),     # 409 codes
                            [s(0, 200, 209), s(1, -209, -200), s(2, 200, 210), s(3)]),
    "undervoltage": (_control(protect_vdc_min_v=300.01),               # 3001
                     [s(k, vdc=v) for k, v in enumerate((3100, 3002, 3001, 3000, 5400))]),
    "overvoltage": (_control(protect_vdc_max_v=600.07),                # 6000
                    [s(k, vdc=v) for k, v in enumerate((5900, 5999, 6000, 6001, 5400))]),
    "no-motion": (_control(protect_no_motion_a=5.0, protect_no_motion_periods=4),   # 204
                  [s(0, 300), s(1, 300), s(1, 300), s(1, 300),   # still 0, 0, 1, 2
                   s(1, 204),                                    # at the level: 0
                   s(1, 0, -205), s(1, 0, -205), s(2, 0, -205),  # 1, 2, moved: 0
                   s(2, 150, 60), s(2, -205), s(2, -205),        # (c: 210) 1, 2, 3
                   s(2, 205),                                    # 4: trips
                   s(3), s(4)]),
    "no-motion-one-period": (_control(protect_no_motion_a=5.0, protect_no_motion_periods=1),
                             [s(-5, 300), s(-5, 300), s(-5)]),
    "order": (_control(protect_overcurrent_a=25.0, protect_no_motion_a=5.0,
                       protect_no_motion_periods=1, protect_vdc_min_v=600.0,
                       protect_vdc_max_v=500.0),     # every vdc trips one of them
              [s(0, 1025, 0), RESET, s(0, 1024, 0), RESET,
               s(0, 300, vdc=5500), RESET, s(0, 300, vdc=6000), s(0, 300, vdc=6000)]),
    "order-no-motion-last": (_control(protect_overcurrent_a=25.0, protect_no_motion_a=5.0,
                                      protect_no_motion_periods=1, protect_vdc_min_v=300.0,
                                      protect_vdc_max_v=600.0),
                             [s(0, 300), s(0, 300, vdc=6001), RESET,     # OV, not NM
                              s(0, 300), s(0, 1025), RESET,              # OC
                              s(0, 300), s(0, 300, vdc=2999), RESET,     # UV
                              s(0, 300), s(0, 300)]),                    # NM
    "latch-reset-and-bench-trip": (
        _control(protect_overcurrent_a=25.0, protect_vdc_min_v=300.0),
        [s(0, 100), s(1, 2000), s(2), s(3), RESET,                      # code 1 latched
         s(0, 100), s(1, vdc=2999), s(2, vdc=2999, status=SENSE_TRIPPED),  # 3, then 5
         s(3), RESET, s(0), s(1, status=SENSE_TRIPPED), s(2, 2000), RESET,  # 5 wins
         s(0, 100), s(1, 200), s(2, 300)]),
}


def reference(control: ControllerParams, samples, theta_ref: float = 0.3):
    """(state, fault code, horizon) of every sample as the reference answers it: the
    simulated DSP's controller_step, V0 + the code under a fault, code 5 (FAULT_BENCH_TRIP)
    from a SENSE_TRIPPED sample on until RESET (dsp_sim/kernels.py on_sensor_cur)."""
    c = control.as_array()
    x = np.zeros(L.NX)
    out = np.zeros(L.NO)
    meas = np.zeros(PL.NM)
    controller_reset(c, x)
    tripped = False
    answers = []
    for item in samples:
        if item == RESET:
            controller_reset(c, x)
            tripped = False
            continue
        count, ca, cb, vdc, status = item
        if status & SENSE_TRIPPED:
            tripped = True
        if tripped:
            answers.append((0, FAULT_BENCH_TRIP, None))
            continue
        meas[PL.M_ENC_COUNT] = count
        meas[PL.M_ADC_A] = HALF + ca
        meas[PL.M_ADC_B] = HALF + cb
        meas[PL.M_VDC] = vdc / 10.0                  # as the simulated DSP stores it
        state = controller_step(c, x, theta_ref, meas, out)
        fault = int(out[L.O_FAULT])
        answers.append((int(state), fault, None if fault else int(out[L.O_HORIZON])))
    return answers


def firmware(probe: Probe, samples, theta_ref: float = 0.3):
    """(state, fault code or FAULT_NONE, horizon or None) of every sample from the DUT."""
    probe.reset()
    answers = []
    seq = 0
    for item in samples:
        if item == RESET:
            probe.reset()
            continue
        count, ca, cb, vdc, status = item
        act = probe.period([Reference(theta_ref),
                            SensorPos(seq=seq16(seq), encoder_count=count, status=status),
                            SensorCur(seq=seq16(seq), adc_a=HALF + ca, adc_b=HALF + cb,
                                      vdc_dv=vdc)])
        assert act is not None, f"sample {seq}: no ACTUATION"
        seq += 1
        if act.flags & ACT_FAULT:
            answers.append((act.state, act.horizon, None))
        else:
            answers.append((act.state, FAULT_NONE, act.horizon))
    return answers


@pytest.fixture(scope="module", params=sil.NUMERICS)
def session(request):
    """One firmware process per numeric, handshaken over a pty; each test configures it."""
    numeric = request.param
    binary = sil.build(numeric)
    options = DutOptions(link="serial",
                         dut_argv=lambda link, spin_us: sil.dut_argv(binary, link, spin_us))
    dut = DutSession(options, ts_s=1e-4, flags=FLAG_LOCKSTEP)
    dut.__enter__()
    try:
        yield numeric, dut, Probe(dut)
    finally:
        dut.close()


def test_reference_trips_where_the_scenarios_say():
    """The samples above do what their comments say on the reference itself (so that the
    comparison below is not vacuous)."""
    codes = {name: [a[1] for a in reference(control, samples)]
             for name, (control, samples) in SCENARIOS.items()}
    N, OC, NM, UV, OV, BT = (FAULT_NONE, FAULT_OVERCURRENT, FAULT_NO_MOTION,
                             FAULT_UNDERVOLTAGE, FAULT_OVERVOLTAGE, FAULT_BENCH_TRIP)
    assert codes["off"] == [N] * 10
    assert codes["overcurrent-a"] == [N] * 5 + [OC] * 3
    assert codes["overcurrent-b-negative"] == [N, N, OC, OC]
    assert codes["overcurrent-phase-c"] == [N, N, OC, OC]
    assert codes["undervoltage"] == [N, N, N, UV, UV]
    assert codes["overvoltage"] == [N, N, N, OV, OV]
    assert codes["no-motion"] == [N] * 11 + [NM] * 3
    assert codes["no-motion-one-period"] == [N, NM, NM]
    assert codes["order"] == [OC, UV, UV, OV, OV]
    assert codes["order-no-motion-last"] == [N, OV, N, OC, N, UV, N, NM]
    assert codes["latch-reset-and-bench-trip"] == [N, OC, OC, OC, N, UV, BT, BT,
                                                   N, BT, BT, N, N, N]


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_firmware_trips_in_the_same_sample_as_the_reference(session, scenario):
    numeric, dut, probe = session
    control, samples = SCENARIOS[scenario]
    confirmed = dut.configure(control)           # written, COMMITted, read back
    assert confirmed["oc_trip"] == control.protect_overcurrent_a
    assert confirmed["still_periods"] == control.protect_no_motion_periods
    want = reference(control, samples)
    got = firmware(probe, samples)
    for k, (g, w) in enumerate(zip(got, want)):
        assert g[1] == w[1], f"{numeric} {scenario} sample {k}: fault {g} vs reference {w}"
        if w[1] != FAULT_NONE:
            assert g[0] == 0, f"{numeric} {scenario} sample {k}: {g} is not V0"
        elif numeric == "float":                 # bit-exact with the reference
            assert g == w, f"{numeric} {scenario} sample {k}: {g} vs reference {w}"
    assert len(got) == len(want)
