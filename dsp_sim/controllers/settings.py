"""Controller settings: the model the controller believes in and its tuning knobs.

Defaults are the paper's (Sec. 4): λω = 1, λi = 0.5, N2 = 100, K1 = 0.05, K2 = 1,
M = 2, Kp = 300. Note the paper states the constraint 2·K2 < M and then uses
M = 2·K2; we implement the published values (see docs/controllers.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from plant_rt.errors import ConfigError
from plant_rt.params import AdcParams, EncoderParams, MotorParams
from plant_rt.validation import check_choice, check_range, range_text

from dsp_sim.controllers import layout as L
from dsp_sim.controllers.registry import CONTROLLERS

SENSING = ("ideal", "codes")
#: the DUT's speed estimator under ``sensing = codes`` (docs/controllers.md, "Speed
#: estimators"); the wire code is the index
SPEED_ESTIMATORS = ("difference", "window", "lowpass", "observer")

#: the rule of every checked setting, in checking order: one table for the constructor,
#: ``check_setting`` (the CLI checks an option's value with it) and ``setting_range`` (help)
_CHOICES = {"controller": None, "sensing": SENSING, "speed_estimator": SPEED_ESTIMATORS}     # controller: the registry's names
_RANGES = {
    "ts_s": dict(unit="s", gt=0, le=0.1),
    "lambda_omega": dict(ge=0),
    "lambda_i": dict(ge=0),
    "n2": dict(ge=1, le=1000, integer=True),
    "k1": dict(ge=0),
    "k2": dict(),
    "m": dict(),
    "kp": dict(unit="1/s", gt=0),
    "speed_window": dict(ge=1, le=64, integer=True),
    "speed_tau_s": dict(unit="s", gt=0, le=1),
    "speed_bw_rad_s": dict(unit="rad/s", gt=0, le=1e5),
    # drive protection (dsp_sim/controllers/protection.py); 0 turns a check off
    "protect_overcurrent_a": dict(unit="A", ge=0, le=1e4),
    "protect_no_motion_a": dict(unit="A", ge=0, le=1e4),
    "protect_no_motion_periods": dict(ge=1, le=65535, integer=True),
    "protect_vdc_min_v": dict(unit="V", ge=0, le=6553),
    "protect_vdc_max_v": dict(unit="V", ge=0, le=6553),
}


@dataclass(frozen=True)
class ControllerParams:
    """Everything the controller (reference firmware) is configured with."""

    controller: str = "aave"
    model: MotorParams = field(default_factory=MotorParams)
    ts_s: float = 1e-4
    lambda_omega: float = 1.0
    lambda_i: float = 0.5
    n2: int = 100
    k1: float = 0.05
    k2: float = 1.0
    m: float = 2.0
    kp: float = 300.0
    #: "ideal": use the plant's true state (the paper's simulation);
    #: "codes": decode encoder count and ADC codes as firmware does.
    sensing: str = "ideal"
    encoder: EncoderParams = field(default_factory=EncoderParams)
    adc: AdcParams = field(default_factory=AdcParams)
    #: how the DUT estimates ω from encoder counts (``sensing = codes``): "difference"
    #: over one period (the default, what E7 uses), "window" over ``speed_window``
    #: periods, "lowpass" (the difference through a first-order low-pass of time
    #: constant ``speed_tau_s``), "observer" (a type-2 tracking observer / PLL on the
    #: angle, both poles at exp(−``speed_bw_rad_s``·Ts)); docs/controllers.md
    speed_estimator: str = "difference"
    speed_window: int = 4
    speed_tau_s: float = 1e-3
    speed_bw_rad_s: float = 1000.0
    #: drive protection, checked on every sample before the controller runs
    #: (dsp_sim/controllers/protection.py, docs/protocol.md "Drive protection"): a trip
    #: answers V0 with ACT_FAULT and a fault code until RESET. 0 turns a check off, and
    #: all are off by default so that the paper's experiments run as published.
    protect_overcurrent_a: float = 0.0
    protect_no_motion_a: float = 0.0
    protect_no_motion_periods: int = 20
    protect_vdc_min_v: float = 0.0
    protect_vdc_max_v: float = 0.0

    def __post_init__(self):
        for name in (*_CHOICES, *_RANGES):
            self.check_setting(name, getattr(self, name))
        if self.lambda_omega == 0 and self.lambda_i == 0:
            raise ConfigError(f"{type(self).__name__}: lambda_omega and lambda_i are both 0 "
                              "— the cost would not depend on the vector; set at least one > 0")

    @classmethod
    def check_setting(cls, name: str, value, where: str | None = None) -> None:
        """Check one setting's value against its rule (the same rule the constructor uses).

        ``where``: the name the user gave it, e.g. the CLI option ``"--n2"``; the error then
        says ``--n2 0: must be >= 1 and <= 1000`` instead of ``ControllerParams.n2 = 0 …``.
        """
        o = cls.__name__
        if name in _CHOICES:
            allowed = tuple(CONTROLLERS) if name == "controller" else _CHOICES[name]
            check_choice(o, name, value, allowed, where=where)
        elif name in _RANGES:
            check_range(o, name, value, where=where, **_RANGES[name])
        else:
            raise ConfigError(f"{o} has no range-checked setting {name!r}")

    @staticmethod
    def setting_range(name: str) -> str:
        """A setting's allowed range in words (``">= 1 and <= 1000"``), for help texts."""
        rule = dict(_RANGES[name])
        unit, integer = rule.pop("unit", ""), rule.pop("integer", False)
        text = range_text(**rule) or "any finite number"
        return f"{'whole number ' if integer else ''}{text}{(' ' + unit) if unit else ''}"

    @property
    def horizon_law(self) -> int:
        return CONTROLLERS[self.controller].horizon_law

    @property
    def initial_horizon(self) -> int:
        """P in the first period: N2 for every law except MPSC (P = 1)."""
        return 1 if CONTROLLERS[self.controller].one_step else int(self.n2)

    @property
    def max_horizon(self) -> int:
        return 1 if CONTROLLERS[self.controller].one_step else int(self.n2)

    def with_(self, **changes) -> "ControllerParams":
        """A validated copy with some fields changed (unknown names raise TypeError)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain dict (JSON-ready) that :meth:`from_dict` turns back into these params."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ControllerParams":
        """Validated params from a dict; unknown keys are errors that name the key."""
        if not isinstance(data, dict):
            raise ConfigError(f"controller settings must be a table/object, got {type(data).__name__}")
        nested = {"model": MotorParams, "encoder": EncoderParams, "adc": AdcParams}
        known = {f.name for f in fields(cls)}
        kwargs = {}
        for key, value in data.items():
            if key not in known:
                raise ConfigError(f"unknown controller setting {key!r}: allowed are "
                                  f"{', '.join(sorted(known))}")
            if key in nested:
                sub = nested[key]
                sub_known = {f.name for f in fields(sub)}
                if not isinstance(value, dict) or set(value) - sub_known:
                    bad = set(value) - sub_known if isinstance(value, dict) else value
                    raise ConfigError(f"controller setting {key!r}: unknown field(s) {bad}; "
                                      f"allowed are {', '.join(sorted(sub_known))}")
                value = sub(**value)
            kwargs[key] = value
        return cls(**kwargs)

    def as_array(self) -> np.ndarray:
        m = self.model
        a = np.zeros(L.NC)
        a[L.C_RS], a[L.C_LS], a[L.C_J], a[L.C_B] = m.rs_ohm, m.ls_h, m.j_kgm2, m.b_nms
        a[L.C_POLES], a[L.C_PSI] = m.pole_pairs, m.psi_m_wb
        a[L.C_TS] = self.ts_s
        a[L.C_LAMBDA_OMEGA], a[L.C_LAMBDA_I] = self.lambda_omega, self.lambda_i
        a[L.C_N2] = self.max_horizon
        a[L.C_K1], a[L.C_K2], a[L.C_M], a[L.C_KP] = self.k1, self.k2, self.m, self.kp
        a[L.C_LAW] = self.horizon_law
        a[L.C_SENSING] = L.SENSING_IDEAL if self.sensing == "ideal" else L.SENSING_CODES
        a[L.C_CPR] = self.encoder.counts_per_rev
        a[L.C_ADC_BITS], a[L.C_ADC_FS] = self.adc.bits, self.adc.full_scale_a
        a[L.C_P_INIT] = self.initial_horizon
        a[L.C_SPEED_EST] = SPEED_ESTIMATORS.index(self.speed_estimator)
        a[L.C_SPEED_N] = self.speed_window
        a[L.C_SPEED_TAU] = self.speed_tau_s
        a[L.C_SPEED_BW] = self.speed_bw_rad_s
        a[L.C_PROT_OC_A] = self.protect_overcurrent_a
        a[L.C_PROT_STILL_A] = self.protect_no_motion_a
        a[L.C_PROT_STILL_N] = self.protect_no_motion_periods
        a[L.C_PROT_VDC_MIN_V] = self.protect_vdc_min_v
        a[L.C_PROT_VDC_MAX_V] = self.protect_vdc_max_v
        return a
