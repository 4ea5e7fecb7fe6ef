"""Injected plant faults (plant_rt/faults.py): every fault class changes what the DUT sees
from its onset period on and not before, triggers fire when they say, bad faults are
refused with the field named, and a run without faults is the plant of before.

Open loop on the plant emulator (the kernels every target steps): the same switching
sequence with and without the fault, sample by sample. A sensor fault changes the sample
of its onset period; an inverter, mechanical or DC-link fault acts while the onset period
is integrated, so the first sample it can change is the next one (the DC link's own
reading changes at the onset).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from plant_rt import faults as F
from plant_rt.emulator import PlantEmulator
from plant_rt.errors import ConfigError
from plant_rt.load import step_load
from plant_rt.params import AdcParams, PlantConfig, SensorTiming

ONSET = 40
AT = F.AtPeriod(ONSET)
N = 80
#: an open-loop sequence that turns the motor and keeps moderate currents in every phase
#: (an active vector one period in four, stepping round), read by a ±200 A ADC that never
#: clips them
STATES = [(1 + (k // 4) % 6) if k % 4 == 0 else 0 for k in range(N)]
ADC = AdcParams(full_scale_a=200.0)

#: (fault, the first period whose sample it changes: "onset", "next", or "later" for an
#: open switch, which matters only once its leg is commanded to its rail with the current
#: flowing out of (upper) or into (lower) the leg)
CASES = [
    (F.EncoderStuck(AT), "next"),          # frozen at the onset count: the next differs
    (F.EncoderLost(AT), "onset"),
    (F.EncoderOffsetJump(AT, offset_counts=7), "onset"),
    (F.EncoderNoiseBurst(AT, std_counts=50.0), "onset"),
    (F.EncoderDirectionFlip(AT), "next"),  # mirrored about the onset count
    (F.CurrentOffset(AT, phase="a", offset_a=3.0), "onset"),
    (F.CurrentGain(AT, phase="b", gain=1.5), "onset"),
    (F.CurrentStuck(AT, phase="both"), "next"),
    (F.CurrentSaturation(AT, phase="both", limit_a=0.5), "onset"),
    (F.CurrentPhaseLost(AT, phase="a"), "onset"),
    (F.SwitchOpen(AT, leg="a", switch="upper"), "later"),
    (F.SwitchOpen(AT, leg="b", switch="lower"), "later"),
    (F.DcLinkSag(AT, fraction=0.2), "onset"),
    (F.DcLinkRipple(AT, fraction=0.1, frequency_hz=1234.0), "onset"),
    (F.LoadImpulse(AT, torque_nm=2.0), "next"),
    (F.LockedRotor(AT), "next"),
    (F.FrictionStep(AT, b_nms=0.5), "next"),
    (F.LateSample(AT, periods=1), "onset"),
]


def _samples(faults: tuple = (), states=STATES, **plant) -> np.ndarray:
    cfg = PlantConfig(timing=SensorTiming.dsp(), adc=ADC, faults=faults, **plant)
    emu = PlantEmulator(cfg, step_load(0.0, 0.0))
    out = [emu.reset().copy()]
    for s in states:
        out.append(emu.step(s).copy())
    return np.array(out)


def _first_difference(a: np.ndarray, b: np.ndarray):
    rows = np.flatnonzero(np.any(a != b, axis=1))
    return int(rows[0]) if len(rows) else None


@pytest.mark.parametrize("fault,first", CASES, ids=lambda c: getattr(c, "name", str(c)))
def test_fault_changes_what_the_dut_sees_from_its_onset_on_and_not_before(fault, first):
    clean, faulty = _samples(), _samples((fault,))
    # sample k of the run is row k (row 0: the sample after reset)
    got = _first_difference(clean, faulty)
    if first == "later":
        assert got is not None and got > ONSET
    else:
        assert got == (ONSET if first == "onset" else ONSET + 1)


def test_no_faults_is_the_plant_of_before():
    """No fault at all, and a fault that never fires, give the same samples."""
    never = F.EncoderLost(F.AtPeriod(10**9))
    assert np.array_equal(_samples(), _samples((never,)))


def test_a_duration_ends_the_fault():
    clean = _samples()
    faulty = _samples((F.EncoderOffsetJump(AT, duration_s=5e-4, offset_counts=3),))  # 5 Ts
    assert _first_difference(clean, faulty) == ONSET
    # count only differs in the 5 periods of the fault (the motor never felt it)
    rows = np.flatnonzero(np.any(clean != faulty, axis=1))
    assert rows.tolist() == list(range(ONSET, ONSET + 5))


def test_signal_trigger_fires_on_its_crossing_with_hysteresis():
    """Rising through 20 rad/s mechanical: the first period whose speed is ≥ 20."""
    cfg = PlantConfig(timing=SensorTiming.dsp(), adc=ADC)
    emu = PlantEmulator(cfg, step_load(0.0, 0.0))
    emu.reset()
    speeds = [emu.state[2] / cfg.motor.pole_pairs]
    for s in STATES:
        emu.step(s)
        speeds.append(emu.state[2] / cfg.motor.pole_pairs)
    level = 0.5 * max(speeds)
    want = next(k for k, w in enumerate(speeds) if w >= level)
    trig = F.OnSignal("omega_m_rad_s", level, edge="rising", hysteresis_si=0.1 * level)
    faulty = _samples((F.EncoderLost(trig),))
    assert _first_difference(_samples(), faulty) == want
    # a level never reached, and a falling edge through a level never fallen below
    for never in (F.OnSignal("omega_m_rad_s", 2 * max(speeds)),
                  F.OnSignal("omega_m_rad_s", -2 * max(speeds), edge="falling")):
        assert np.array_equal(_samples(), _samples((F.EncoderLost(never),)))


def test_after_fault_trigger_follows_the_earlier_fault():
    first = F.CurrentOffset(AT, offset_a=1.0)
    second = F.EncoderLost(F.AfterFault(0, delay_s=3e-4))           # 3 periods later
    both = _samples((first, second))
    only_first = _samples((first,))
    assert _first_difference(only_first, both) == ONSET + 3


def test_the_record_marks_the_faults_active_in_each_period():
    """Model target: plant_faults is the mask of the active faults; fault_windows reads
    onset and end back from it."""
    from hil.plan.experiments import EXPERIMENTS
    from hil.plan.run_plan import plan_run
    from hil.run.fault_metrics import fault_windows
    from hil.targets.model import ModelTarget
    exp = dataclasses.replace(EXPERIMENTS["F4"], duration_s=0.12)
    case = dataclasses.replace(exp.cases[0], faults=(
        F.LoadImpulse(F.AtTime(0.1), 0.005, torque_nm=3.0),
        F.FrictionStep(F.AfterFault(0, 0.002), b_nms=0.01)))
    r = ModelTarget().run(plan_run(exp, case, exp.points()[0], "aave"))
    mask = r.data["plant_faults"].astype(int)
    assert np.flatnonzero(mask & 1).tolist() == list(range(1000, 1050))
    assert np.flatnonzero(mask & 2)[0] == 1020 and mask[-1] == 2
    windows = fault_windows(r.data, r.plant)
    assert [(w["onset_period"], w["end_period"]) for w in windows] == [(1000, 1050), (1020, None)]
    # the load column carries the impulse
    assert r.data["load_nm"][1000] == pytest.approx(1.0 + 3.0)
    assert r.metrics["onset_period"] == 1000


@pytest.mark.parametrize("make,field", [
    (lambda: F.EncoderOffsetJump(AT, offset_counts=1.5), "offset_counts"),
    (lambda: F.CurrentOffset(AT, phase="c"), "phase"),
    (lambda: F.SwitchOpen(AT, leg="d"), "leg"),
    (lambda: F.DcLinkSag(AT, fraction=1.0), "fraction"),
    (lambda: F.LateSample(AT, periods=0), "periods"),
    (lambda: F.EncoderLost(AT, duration_s=0.0), "duration_s"),
    (lambda: F.EncoderLost("at 0.1 s"), "trigger"),
    (lambda: F.OnSignal("speed", 1.0), "signal"),
    (lambda: F.OnSignal("omega_m_rad_s", 1.0, edge="up"), "edge"),
    (lambda: F.AtTime(-1.0), "t_s"),
])
def test_bad_faults_name_their_field(make, field):
    with pytest.raises(ConfigError, match=field):
        make()


def test_bad_fault_lists_in_a_plant_config_are_refused():
    with pytest.raises(ConfigError, match="AfterFault"):
        PlantConfig(faults=(F.EncoderLost(F.AfterFault(0)),))
    with pytest.raises(ConfigError, match="at most"):
        PlantConfig(faults=tuple(F.EncoderLost(AT) for _ in range(9)))
    with pytest.raises(ConfigError, match="not a plant fault"):
        PlantConfig(faults=("EncoderLost",))
    with pytest.raises(ConfigError, match="exceed"):
        PlantConfig(timing=SensorTiming(sample_delay_periods=3),
                    faults=(F.LateSample(AT, periods=2),))


def test_a_long_load_table_is_searched_to_the_same_segment_as_a_short_one():
    """load_torque_at bisects tables of more than SCAN_POINTS points: same values as the
    scan, steps (repeated times) included."""
    from plant_rt.load import SCAN_POINTS, load_torque_at, load_torque_before
    rng = np.random.default_rng(1)
    times = np.sort(np.concatenate([rng.uniform(0, 1, 40), [0.5, 0.5, 0.25, 0.25]]))
    torques = rng.normal(size=times.size)
    assert times.size > SCAN_POINTS
    for t in np.concatenate([times, rng.uniform(-0.1, 1.1, 500)]):
        for f in (load_torque_at, load_torque_before):
            # the scan's answer: tables of ≤ SCAN_POINTS points around t
            i = np.searchsorted(times, t)
            lo, hi = max(0, i - 6), min(times.size, i + 6)
            if lo == 0 or hi == times.size:
                continue                      # (a window at an end would clip)
            assert f(t, times, torques) == f(t, times[lo:hi], torques[lo:hi])
