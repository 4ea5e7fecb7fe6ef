"""Faults injected into the drive: what breaks, when, and for how long (docs/faults.md).

A fault is a small frozen dataclass in SI units; a run's plant carries a tuple of them
(``PlantConfig.faults``), and the plant kernels apply them (plant_rt/fault_kernels.py).
Because the plant runs on the bench for every target, the same fault reaches the
in-process model, the emulated DSP, the C firmware on the host or on an emulated
Cortex-M4, and a board whose sensors the bench emulates — in the same period.

Each fault has a **trigger** and a **duration**:

* ``AtTime(t_s)`` / ``AtPeriod(k)``: from that period on;
* ``OnSignal(signal, level_si, edge, hysteresis_si)``: the first period whose true
  ``signal`` (``omega_m_rad_s``, ``theta_m_rad``, ``i_abs_a``, ``i_q_a``, ``time_s``) at
  the period's start crosses ``level_si`` in the direction ``edge`` ("rising",
  "falling", "either"); it must have been beyond the level by ``hysteresis_si`` on the
  other side first, so noise around the level does not fire it;
* ``AfterFault(index, delay_s)``: ``delay_s`` after the onset of an earlier fault of the
  same run (its index in the tuple, smaller than this one's).

``duration_s = None`` lasts until the end of the run; otherwise the fault is active for
round(duration_s / Ts) periods (at least one) from its onset. A fault fires once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from plant_rt import fault_kernels as K
from plant_rt import layout as L
from plant_rt.errors import ConfigError
from plant_rt.validation import check_range

SIGNALS = {"omega_m_rad_s": K.SIG_OMEGA_M, "theta_m_rad": K.SIG_THETA_M,
           "i_abs_a": K.SIG_I_ABS, "i_q_a": K.SIG_I_Q, "time_s": K.SIG_TIME}
EDGES = {"rising": K.EDGE_RISING, "either": K.EDGE_EITHER, "falling": K.EDGE_FALLING}
#: a current-sensor fault's phase → the kernel's phase mask (bit 0: a, bit 1: b)
PHASES = {"a": 1, "b": 2, "both": 3}
LEGS = {"a": 0, "b": 1, "c": 2}
SWITCHES = {"upper": 1, "lower": 0}


def check_crossing(owner: str, edge: str, level_field: str, level, hysteresis_field: str,
                   hysteresis) -> None:
    """The settings of a level crossing (:func:`fault_kernels.first_crossing`), for a
    fault's trigger and a capture's alike: a known edge, a finite level, a hysteresis
    ≥ 0; a ConfigError naming ``owner``'s field otherwise."""
    if edge not in EDGES:
        raise ConfigError(f"{owner}.edge = {edge!r}: choose one of {', '.join(EDGES)}")
    check_range(owner, level_field, level)
    check_range(owner, hysteresis_field, hysteresis, ge=0)


# --- triggers ---
@dataclass(frozen=True)
class AtTime:
    """The period that starts at or after ``t_s``."""

    t_s: float

    def __post_init__(self):
        check_range(type(self).__name__, "t_s", self.t_s, unit="s", ge=0)

    def encode(self, row, ts_s: float, index: int) -> None:
        row[L.F_TRIG] = K.TRIG_PERIOD
        row[L.F_T_PERIOD] = math.ceil(round(self.t_s / ts_s, 9))

    def describe(self) -> str:
        return f"at t = {self.t_s:g} s"


@dataclass(frozen=True)
class AtPeriod:
    """Period ``k`` (0 = the first)."""

    k: int

    def __post_init__(self):
        check_range(type(self).__name__, "k", self.k, ge=0, integer=True)

    def encode(self, row, ts_s: float, index: int) -> None:
        row[L.F_TRIG] = K.TRIG_PERIOD
        row[L.F_T_PERIOD] = self.k

    def describe(self) -> str:
        return f"at period {self.k}"


@dataclass(frozen=True)
class OnSignal:
    """When the true ``signal`` crosses ``level_si`` (see the module docstring)."""

    signal: str
    level_si: float
    edge: str = "rising"
    hysteresis_si: float = 0.0

    def __post_init__(self):
        o = type(self).__name__
        if self.signal not in SIGNALS:
            raise ConfigError(f"{o}.signal = {self.signal!r} is not a signal: choose one of "
                              f"{', '.join(SIGNALS)}")
        check_crossing(o, self.edge, "level_si", self.level_si, "hysteresis_si",
                       self.hysteresis_si)

    def encode(self, row, ts_s: float, index: int) -> None:
        row[L.F_TRIG] = K.TRIG_SIGNAL
        row[L.F_T_SIGNAL] = SIGNALS[self.signal]
        row[L.F_T_LEVEL] = self.level_si
        row[L.F_T_EDGE] = EDGES[self.edge]
        row[L.F_T_HYST] = self.hysteresis_si

    def describe(self) -> str:
        h = f", hysteresis {self.hysteresis_si:g}" if self.hysteresis_si else ""
        return f"when {self.signal} crosses {self.level_si:g} ({self.edge}{h})"


@dataclass(frozen=True)
class AfterFault:
    """``delay_s`` after the onset of the run's fault number ``index`` (an earlier one)."""

    index: int
    delay_s: float = 0.0

    def __post_init__(self):
        o = type(self).__name__
        check_range(o, "index", self.index, ge=0, lt=L.MAX_FAULTS, integer=True)
        check_range(o, "delay_s", self.delay_s, unit="s", ge=0)

    def encode(self, row, ts_s: float, index: int) -> None:
        if self.index >= index:
            raise ConfigError(f"fault {index}: AfterFault(index={self.index}) must name an "
                              f"earlier fault of the run (index < {index})")
        row[L.F_TRIG] = K.TRIG_AFTER
        row[L.F_T_AFTER] = self.index
        row[L.F_T_DELAY] = round(self.delay_s / ts_s)

    def describe(self) -> str:
        return f"{self.delay_s:g} s after fault {self.index}"


TRIGGERS = (AtTime, AtPeriod, OnSignal, AfterFault)


# --- faults ---
@dataclass(frozen=True)
class PlantFault:
    """Base: a trigger, a duration (None: until the end), and the kind's parameters.

    A kind declares its parameters instead of code: ``RULES`` (field → the bounds of
    plant_rt.validation.check_range), ``CHOICES`` (field → its allowed names and their
    kernel codes) and ``PARAMS``, the fields that fill the kernel row's F_A, F_B, F_C in
    that order (plant_rt/fault_kernels.py reads them).
    """

    trigger: object = field(default_factory=lambda: AtTime(0.0))
    duration_s: float | None = None

    KIND = 0
    FAMILY = ""
    RULES: ClassVar[dict] = {}
    CHOICES: ClassVar[dict] = {}
    PARAMS: ClassVar[tuple] = ()

    def __post_init__(self):
        o = self.name
        if not isinstance(self.trigger, TRIGGERS):
            raise ConfigError(f"{o}.trigger = {self.trigger!r} is not a trigger: use one of "
                              f"{', '.join(t.__name__ for t in TRIGGERS)}")
        if self.duration_s is not None:
            check_range(o, "duration_s", self.duration_s, unit="s", gt=0)
        for name, choices in self.CHOICES.items():
            if getattr(self, name) not in choices:
                raise ConfigError(f"{o}.{name} = {getattr(self, name)!r}: choose one of "
                                  f"{', '.join(choices)}")
        for name, rule in self.RULES.items():
            check_range(o, name, getattr(self, name), **rule)

    def params(self) -> tuple:
        """(F_A, F_B, F_C) of the kernel row: ``PARAMS``' values, a choice as its code."""
        values = [float(self.CHOICES[n][getattr(self, n)]) if n in self.CHOICES
                  else float(getattr(self, n)) for n in self.PARAMS]
        return tuple(values + [0.0] * (3 - len(values)))

    def encode(self, row, ts_s: float, index: int) -> None:
        row[L.F_KIND] = self.KIND
        self.trigger.encode(row, ts_s, index)
        row[L.F_DURATION] = (0.0 if self.duration_s is None
                             else max(1, round(self.duration_s / ts_s)))
        row[L.F_A], row[L.F_B], row[L.F_C] = self.params()

    @property
    def name(self) -> str:
        return type(self).__name__

    def describe(self) -> str:
        """One line: what, when, how long — for the report and the /faults topic."""
        args = ", ".join(f"{k} = {v}" for k, v in self.__dict__.items()
                         if k not in ("trigger", "duration_s"))
        how_long = ("until the end" if self.duration_s is None
                    else f"for {self.duration_s:g} s")
        return f"{self.name}({args}) {self.trigger.describe()}, {how_long}"


# encoder
@dataclass(frozen=True)
class EncoderStuck(PlantFault):
    """The count freezes at its value of the onset period."""
    KIND, FAMILY = K.ENC_STUCK, "encoder"


@dataclass(frozen=True)
class EncoderLost(PlantFault):
    """The count reads 0 (a cable off: the counter cleared, no edges)."""
    KIND, FAMILY = K.ENC_LOST, "encoder"


@dataclass(frozen=True)
class EncoderOffsetJump(PlantFault):
    """The count jumps by ``offset_counts`` (a lost index, a slipped coupling)."""
    offset_counts: int = 100
    KIND, FAMILY = K.ENC_OFFSET, "encoder"
    RULES = {"offset_counts": dict(integer=True, ge=-2**30, le=2**30)}
    PARAMS = ("offset_counts",)


@dataclass(frozen=True)
class EncoderNoiseBurst(PlantFault):
    """Missed and extra counts: rint(std_counts · N(0, 1)) added every period (seeded)."""
    std_counts: float = 5.0
    KIND, FAMILY = K.ENC_NOISE, "encoder"
    RULES = {"std_counts": dict(gt=0, le=2**20)}
    PARAMS = ("std_counts",)


@dataclass(frozen=True)
class EncoderDirectionFlip(PlantFault):
    """The count runs backwards from its onset value (A and B swapped)."""
    KIND, FAMILY = K.ENC_FLIP, "encoder"


# current sensor: ``phase`` a, b or both
@dataclass(frozen=True)
class CurrentOffset(PlantFault):
    """``offset_a`` added to the phase current before the ADC."""
    phase: str = "a"
    offset_a: float = 1.0
    KIND, FAMILY = K.CUR_OFFSET, "current sensor"
    CHOICES = {"phase": PHASES}
    RULES = {"offset_a": dict(unit="A", ge=-1e4, le=1e4)}
    PARAMS = ("phase", "offset_a")


@dataclass(frozen=True)
class CurrentGain(PlantFault):
    """The phase current multiplied by ``gain`` before the ADC (a drifted shunt)."""
    phase: str = "a"
    gain: float = 1.2
    KIND, FAMILY = K.CUR_GAIN, "current sensor"
    CHOICES = {"phase": PHASES}
    RULES = {"gain": dict(ge=-100, le=100)}
    PARAMS = ("phase", "gain")


@dataclass(frozen=True)
class CurrentStuck(PlantFault):
    """The ADC code freezes at its value of the onset period."""
    phase: str = "a"
    KIND, FAMILY = K.CUR_STUCK, "current sensor"
    CHOICES = {"phase": PHASES}
    PARAMS = ("phase",)


@dataclass(frozen=True)
class CurrentSaturation(PlantFault):
    """The sensor clips at ±``limit_a`` (an amplifier with a lower range than the ADC)."""
    phase: str = "a"
    limit_a: float = 5.0
    KIND, FAMILY = K.CUR_SATURATION, "current sensor"
    CHOICES = {"phase": PHASES}
    RULES = {"limit_a": dict(unit="A", gt=0, le=1e4)}
    PARAMS = ("phase", "limit_a")


@dataclass(frozen=True)
class CurrentPhaseLost(PlantFault):
    """The sensor reads 0 A (the mid code): a broken wire to the ADC."""
    phase: str = "a"
    KIND, FAMILY = K.CUR_LOST, "current sensor"
    CHOICES = {"phase": PHASES}
    PARAMS = ("phase",)


# inverter
@dataclass(frozen=True)
class SwitchOpen(PlantFault):
    """One switch of a leg never conducts; its freewheeling diode still does."""
    leg: str = "a"
    switch: str = "upper"
    KIND, FAMILY = K.SWITCH_OPEN, "inverter"
    CHOICES = {"leg": LEGS, "switch": SWITCHES}
    PARAMS = ("leg", "switch")


@dataclass(frozen=True)
class DcLinkSag(PlantFault):
    """The DC link drops to (1 − ``fraction``) of its voltage (a weak supply); a negative
    fraction is a swell."""
    fraction: float = 0.3
    KIND, FAMILY = K.VDC_SAG, "inverter"
    RULES = {"fraction": dict(gt=-10, lt=1)}
    PARAMS = ("fraction",)


@dataclass(frozen=True)
class DcLinkRipple(PlantFault):
    """Vdc·(1 + ``fraction``·sin(2π·``frequency_hz``·t)), held over each period."""
    fraction: float = 0.1
    frequency_hz: float = 100.0
    KIND, FAMILY = K.VDC_RIPPLE, "inverter"
    RULES = {"fraction": dict(gt=0, lt=1), "frequency_hz": dict(unit="Hz", gt=0)}
    PARAMS = ("fraction", "frequency_hz")


# mechanics
@dataclass(frozen=True)
class LoadImpulse(PlantFault):
    """``torque_nm`` of extra load while active (give a duration for an impulse)."""
    torque_nm: float = 1.0
    KIND, FAMILY = K.LOAD_IMPULSE, "mechanics"
    RULES = {"torque_nm": dict(unit="N·m", ge=-1000, le=1000)}
    PARAMS = ("torque_nm",)


@dataclass(frozen=True)
class LockedRotor(PlantFault):
    """The rotor stops where it stands and stays (a jammed gearbox)."""
    KIND, FAMILY = K.JAM, "mechanics"


@dataclass(frozen=True)
class FrictionStep(PlantFault):
    """Viscous friction rises by ``b_nms`` (N·m per mechanical rad/s): a dry bearing."""
    b_nms: float = 0.01
    KIND, FAMILY = K.FRICTION_STEP, "mechanics"
    RULES = {"b_nms": dict(unit="N·m·s", ge=0, le=100)}
    PARAMS = ("b_nms",)


# timing
@dataclass(frozen=True)
class LateSample(PlantFault):
    """The DUT gets the sample of ``periods`` periods earlier (a slow conversion)."""
    periods: int = 1
    KIND, FAMILY = K.LATE_SAMPLE, "timing"
    RULES = {"periods": dict(ge=1, le=L.MAX_DELAY_PERIODS, integer=True)}
    PARAMS = ("periods",)


FAULT_CLASSES = (EncoderStuck, EncoderLost, EncoderOffsetJump, EncoderNoiseBurst,
                 EncoderDirectionFlip, CurrentOffset, CurrentGain, CurrentStuck,
                 CurrentSaturation, CurrentPhaseLost, SwitchOpen, DcLinkSag, DcLinkRipple,
                 LoadImpulse, LockedRotor, FrictionStep, LateSample)


def encode_faults(faults: tuple, arr, ts_s: float, sample_delay_periods: int) -> None:
    """Write ``faults`` into the parameter vector ``arr`` (PlantConfig.as_array)."""
    if len(faults) > L.MAX_FAULTS:
        raise ConfigError(f"{len(faults)} faults in one run: at most {L.MAX_FAULTS}")
    late = 0
    for i, f in enumerate(faults):
        if not isinstance(f, PlantFault):
            raise ConfigError(f"fault {i} = {f!r} is not a plant fault: use one of "
                              f"{', '.join(c.__name__ for c in FAULT_CLASSES)}")
        r = L.P_FAULT_ROWS + i * L.FW
        f.encode(arr[r:r + L.FW], ts_s, i)
        if isinstance(f, LateSample):
            late += f.periods
    if sample_delay_periods + late > L.MAX_DELAY_PERIODS:
        raise ConfigError(f"LateSample: the sample delay ({sample_delay_periods}) plus the "
                          f"late samples ({late}) exceed {L.MAX_DELAY_PERIODS} periods")
    arr[L.P_NFAULTS] = len(faults)
