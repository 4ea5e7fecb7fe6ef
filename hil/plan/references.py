"""Position references θ*(t), in electrical radians (docs/conventions.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_rt.validation import check_range


@dataclass(frozen=True)
class SineReference:
    """θ* = offset + amplitude·sin(2π·f·t)."""

    amplitude_rad: float
    frequency_hz: float
    offset_rad: float = 0.0

    def __post_init__(self):
        check_range(type(self).__name__, "frequency_hz", self.frequency_hz, unit="Hz", gt=0)
        check_range(type(self).__name__, "amplitude_rad", self.amplitude_rad, unit="rad")

    def values(self, t_s: np.ndarray) -> np.ndarray:
        return self.offset_rad + self.amplitude_rad * np.sin(2 * np.pi * self.frequency_hz * t_s)

    def describe(self) -> str:
        return f"θ* = {self.amplitude_rad:g}·sin(2π·{self.frequency_hz:g}·t) rad"


@dataclass(frozen=True)
class RampReference:
    """θ* = slope·t: constant speed demand (E2's ±200 rad/s)."""

    slope_rad_s: float

    def __post_init__(self):
        check_range(type(self).__name__, "slope_rad_s", self.slope_rad_s, unit="rad/s")

    def values(self, t_s: np.ndarray) -> np.ndarray:
        return self.slope_rad_s * t_s

    def describe(self) -> str:
        return f"θ* = {self.slope_rad_s:+g}·t rad"


@dataclass(frozen=True)
class ConstantReference:
    """θ* = value: hold position (servo stiffness, E6)."""

    value_rad: float = 0.0

    def values(self, t_s: np.ndarray) -> np.ndarray:
        return np.full_like(t_s, self.value_rad, dtype=np.float64)

    def describe(self) -> str:
        return f"θ* = {self.value_rad:g} rad"
