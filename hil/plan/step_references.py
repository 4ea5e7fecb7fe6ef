"""Step references θ*(t) (electrical rad) for the step-response experiment X1.

Same protocol as :mod:`hil.plan.references` (``values(t_s)``, ``describe()``): a position
step, and a ramp that starts at a given time (a step of the speed demand θ̇*).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_rt.validation import check_range


@dataclass(frozen=True)
class PositionStepReference:
    """θ* = initial before ``t_step_s``, final from then on (a position step)."""

    final_rad: float
    t_step_s: float = 0.0
    initial_rad: float = 0.0

    def __post_init__(self):
        o = type(self).__name__
        check_range(o, "t_step_s", self.t_step_s, unit="s", ge=0)
        check_range(o, "final_rad", self.final_rad, unit="rad")
        check_range(o, "initial_rad", self.initial_rad, unit="rad")

    def values(self, t_s: np.ndarray) -> np.ndarray:
        t_s = np.asarray(t_s, dtype=np.float64)
        return np.where(t_s >= self.t_step_s, self.final_rad, self.initial_rad)

    def describe(self) -> str:
        return (f"θ* = {self.initial_rad:g} → {self.final_rad:g} rad at "
                f"t = {self.t_step_s:g} s")


@dataclass(frozen=True)
class SpeedStepReference:
    """θ* = slope·(t − t_step)⁺: the speed demand θ̇* steps 0 → slope at ``t_step_s``."""

    slope_rad_s: float
    t_step_s: float = 0.0

    def __post_init__(self):
        o = type(self).__name__
        check_range(o, "t_step_s", self.t_step_s, unit="s", ge=0)
        check_range(o, "slope_rad_s", self.slope_rad_s, unit="rad/s")

    def values(self, t_s: np.ndarray) -> np.ndarray:
        t_s = np.asarray(t_s, dtype=np.float64)
        return self.slope_rad_s * np.maximum(t_s - self.t_step_s, 0.0)

    def describe(self) -> str:
        return f"θ* = {self.slope_rad_s:+g}·(t − {self.t_step_s:g} s)⁺ rad"
