"""Frozen parameter sets of the emulated drive, with Table 1 of the paper as defaults.

The plant always uses these *true* values. The controller gets its own *model*
copy (``dsp_sim.controllers.settings.ControllerParams``); a parameter-mismatch experiment is
simply two different instances. Every field carries its SI unit in its name.

The numba kernels take one flat float64 array (see :mod:`plant_rt.layout`);
:meth:`PlantConfig.as_array` builds it, so the dataclasses stay the only place
where names, units and ranges are defined.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from plant_rt import layout as L
from plant_rt.validation import check_range

MAX_DELAY_PERIODS = L.MAX_DELAY_PERIODS


@dataclass(frozen=True)
class MotorParams:
    """Surface PMSM in the dq frame (the paper's Table 1: INOVANCE ISMH2-10C30CD)."""

    rs_ohm: float = 2.875          #: stator resistance
    ls_h: float = 0.835e-3         #: stator inductance, Ld = Lq
    j_kgm2: float = 0.0008         #: rotor (+ load) inertia
    b_nms: float = 0.0008          #: viscous friction, N·m per mechanical rad/s
    pole_pairs: int = 4
    psi_m_wb: float = 0.175        #: permanent-magnet flux linkage

    #: each field's rule (unit and bounds): the constructor checks it, and the wire
    #: protocol's parameter table (dsp_sim/controllers/wire_parameters.py) is derived from it
    RULES = {
        "rs_ohm": dict(unit="Ω", gt=0),
        "ls_h": dict(unit="H", gt=0),
        "j_kgm2": dict(unit="kg·m²", gt=0),
        "b_nms": dict(unit="N·m·s", ge=0),
        "pole_pairs": dict(ge=1, le=64, integer=True),
        "psi_m_wb": dict(unit="Wb", gt=0),
    }

    def __post_init__(self):
        o = type(self).__name__
        for name, rule in self.RULES.items():
            check_range(o, name, getattr(self, name), **rule)

    def scaled(self, *, rs: float = 1.0, ls: float = 1.0, psi_m: float = 1.0,
               j: float = 1.0, b: float = 1.0) -> "MotorParams":
        """A copy with parameters multiplied by ratios (parameter-mismatch sweeps, E5)."""
        return MotorParams(rs_ohm=self.rs_ohm * rs, ls_h=self.ls_h * ls,
                           j_kgm2=self.j_kgm2 * j, b_nms=self.b_nms * b,
                           pole_pairs=self.pole_pairs, psi_m_wb=self.psi_m_wb * psi_m)


@dataclass(frozen=True)
class InverterParams:
    """Two-level three-phase bridge fed by a stiff DC bus (rated 800 V, paper sim 540 V)."""

    vdc_v: float = 540.0

    def __post_init__(self):
        check_range(type(self).__name__, "vdc_v", self.vdc_v, unit="V", gt=0, le=2000)


@dataclass(frozen=True)
class EncoderParams:
    """Incremental encoder read by the CPLD as a signed count.

    10 000 counts/rev = 2500-line quadrature, the default for the EI34H class
    (the paper does not give the resolution).
    """

    counts_per_rev: int = 10_000
    #: where the counter's edges lie against the rotor's zero angle, as a fraction of
    #: one count (0 ≤ it < 1): how far past an edge the rotor stood at power-on. An
    #: incremental counter starts at 0 wherever the rotor is, so only this part of an
    #: initial angle or a zero offset is noise; a whole-count offset is a commissioning
    #: error of the angle (``faults.EncoderOffsetJump``). A campaign draws it
    #: (``encoder_offset_counts`` in hil/plan/perturbations.py).
    zero_offset_counts: float = 0.0

    RULES = {"counts_per_rev": dict(ge=4, le=2**30, integer=True),
             "zero_offset_counts": dict(unit="count", ge=0, lt=1)}

    def __post_init__(self):
        for name, rule in self.RULES.items():
            check_range(type(self).__name__, name, getattr(self, name), **rule)

    @classmethod
    def incremental(cls, lines: int) -> "EncoderParams":
        """A quadrature encoder of ``lines`` lines per revolution: 4 counts per line."""
        check_range(cls.__name__, "lines", lines, ge=1, le=2**28, integer=True)
        return cls(counts_per_rev=4 * int(lines))

    @classmethod
    def absolute(cls, bits: int) -> "EncoderParams":
        """An absolute (single-turn) encoder of ``bits`` bits, read as a multi-turn count."""
        check_range(cls.__name__, "bits", bits, ge=2, le=30, integer=True)
        return cls(counts_per_rev=2 ** int(bits))

    def describe(self) -> str:
        """The resolution in words: "2500 lines (10000 counts/rev)", "17 bit" …"""
        n = self.counts_per_rev
        if n & (n - 1) == 0 and n >= 2**12:
            return f"{n.bit_length() - 1} bit ({n} counts/rev)"
        if n % 4 == 0:
            return f"{n // 4} lines ({n} counts/rev)"
        return f"{n} counts/rev"


@dataclass(frozen=True)
class AdcParams:
    """Phase-current ADC: bipolar range ±full_scale_a mapped onto 0 … 2**bits − 1.

    The F2812 ADC is 12 bit. Noise (Gaussian, seeded) and offset are added to the
    true current before quantisation.
    """

    bits: int = 12
    full_scale_a: float = 50.0
    noise_std_a: float = 0.0
    offset_a: float = 0.0

    #: the rules of the fields the controller decodes with (≤ 16 bits: the wire
    #: protocol's SENSOR_CUR carries 16-bit codes); noise and offset are checked below
    RULES = {"bits": dict(ge=2, le=16, integer=True), "full_scale_a": dict(unit="A", gt=0)}

    def __post_init__(self):
        o = type(self).__name__
        for name, rule in self.RULES.items():
            check_range(o, name, getattr(self, name), **rule)
        check_range(o, "noise_std_a", self.noise_std_a, unit="A", ge=0)
        check_range(o, "offset_a", self.offset_a, unit="A", gt=-self.full_scale_a,
                    lt=self.full_scale_a)


@dataclass(frozen=True)
class SensorTiming:
    """Delays between the motor and the controller, each switchable.

    * ``sample_delay_periods``: the sample the controller receives in period k was
      taken at the start of period k − d (conversion/transfer latency).
    * ``compute_delay_periods``: the switching state the controller computes in
      period k is applied from period k + d (1 = what a DSP that computes during
      the period really does).

    Both 0 is the paper's ideal simulation.
    """

    sample_delay_periods: int = 0
    compute_delay_periods: int = 0

    def __post_init__(self):
        o = type(self).__name__
        for name in ("sample_delay_periods", "compute_delay_periods"):
            check_range(o, name, getattr(self, name), ge=0, le=MAX_DELAY_PERIODS, integer=True)

    @classmethod
    def dsp(cls) -> "SensorTiming":
        """What a real DSP sees: no extra sampling latency, one-period computation delay."""
        return cls(sample_delay_periods=0, compute_delay_periods=1)


@dataclass(frozen=True)
class ProtectionParams:
    """Trip levels of the emulated drive. Exceeding one stops the run with a reason.

    The paper's ideal simulation has no current limit: its finite-control-set
    controllers drive the 3.65 A motor with current peaks of ≈ 91 A (AAVE) and
    ≈ 124 A (conventional NMPSC, N2 = 100) in E1 — measured with this emulator.
    The default instantaneous trip therefore sits above that, so the paper's
    experiments run as published; bench-like experiments set a tighter limit.
    """

    max_current_a: float = 150.0
    max_speed_rpm: float = 6000.0

    def __post_init__(self):
        o = type(self).__name__
        check_range(o, "max_current_a", self.max_current_a, unit="A", gt=0)
        check_range(o, "max_speed_rpm", self.max_speed_rpm, unit="rpm", gt=0)


@dataclass(frozen=True)
class PlantConfig:
    """Everything the plant emulator needs: physical parts composed, plus integration."""

    motor: MotorParams = field(default_factory=MotorParams)
    inverter: InverterParams = field(default_factory=InverterParams)
    encoder: EncoderParams = field(default_factory=EncoderParams)
    adc: AdcParams = field(default_factory=AdcParams)
    timing: SensorTiming = field(default_factory=SensorTiming)
    protection: ProtectionParams = field(default_factory=ProtectionParams)
    ts_s: float = 1e-4             #: control period (fs = 10 kHz)
    substeps: int = 10             #: RK4 sub-steps per control period
    lock_speed: bool = False       #: dynamometer holds the shaft at its initial speed
    seed: int = 0                  #: seed of the ADC noise generator
    #: injected faults (plant_rt/faults.py, docs/faults.md): at most layout.MAX_FAULTS
    faults: tuple = ()

    def __post_init__(self):
        o = type(self).__name__
        if not isinstance(self.faults, tuple):
            object.__setattr__(self, "faults", tuple(self.faults))
        from plant_rt.faults import encode_faults
        encode_faults(self.faults, np.zeros(L.NP), self.ts_s,
                      self.timing.sample_delay_periods)     # a bad fault: ConfigError now
        check_range(o, "ts_s", self.ts_s, unit="s", gt=0, le=0.1)
        check_range(o, "substeps", self.substeps, ge=1, le=10_000, integer=True)
        check_range(o, "seed", self.seed, ge=0, lt=2**32, integer=True)
        if not isinstance(self.lock_speed, bool):
            from plant_rt.errors import ConfigError
            raise ConfigError(f"{o}.lock_speed = {self.lock_speed!r} must be true or false")

    def as_array(self) -> np.ndarray:
        """Flat float64 parameter vector in the order of :mod:`plant_rt.layout`."""
        m, a = self.motor, self.adc
        arr = np.zeros(L.NP, dtype=np.float64)
        arr[L.P_RS] = m.rs_ohm
        arr[L.P_LS] = m.ls_h
        arr[L.P_J] = m.j_kgm2
        arr[L.P_B] = m.b_nms
        arr[L.P_POLES] = m.pole_pairs
        arr[L.P_PSI] = m.psi_m_wb
        arr[L.P_VDC] = self.inverter.vdc_v
        arr[L.P_TS] = self.ts_s
        arr[L.P_SUBSTEPS] = self.substeps
        arr[L.P_CPR] = self.encoder.counts_per_rev
        arr[L.P_ENC_OFFSET] = self.encoder.zero_offset_counts
        arr[L.P_ADC_BITS] = a.bits
        arr[L.P_ADC_FS] = a.full_scale_a
        arr[L.P_ADC_NOISE] = a.noise_std_a
        arr[L.P_ADC_OFFSET] = a.offset_a
        arr[L.P_MAX_CURRENT] = self.protection.max_current_a
        arr[L.P_MAX_SPEED_E] = self.protection.max_speed_rpm * 2 * math.pi / 60 * m.pole_pairs
        arr[L.P_LOCK_SPEED] = 1.0 if self.lock_speed else 0.0
        arr[L.P_SAMPLE_DELAY] = self.timing.sample_delay_periods
        arr[L.P_COMPUTE_DELAY] = self.timing.compute_delay_periods
        arr[L.P_SEED] = self.seed
        if self.faults:
            from plant_rt.faults import encode_faults
            encode_faults(self.faults, arr, self.ts_s, self.timing.sample_delay_periods)
        return arr
