"""Load-torque schedules: step, ramp and piecewise-linear table.

Every schedule reduces to one breakpoint table (times, torques) that the numba
kernel interpolates at each integration stage. A repeated time is a step: the
torque jumps to the second value at that instant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from plant_rt.errors import ConfigError
from plant_rt.validation import check_range


@dataclass(frozen=True)
class LoadTable:
    """Piecewise-linear load torque through (time_s, torque_nm) points, held outside.

    Times must be non-decreasing; a time given twice makes a step.
    """

    times_s: tuple = (0.0,)
    torques_nm: tuple = (0.0,)

    def __post_init__(self):
        o = type(self).__name__
        if len(self.times_s) != len(self.torques_nm) or len(self.times_s) == 0:
            raise ConfigError(f"{o}: times_s and torques_nm must be non-empty and of equal "
                              f"length (got {len(self.times_s)} and {len(self.torques_nm)})")
        for i, (t, q) in enumerate(zip(self.times_s, self.torques_nm)):
            check_range(o, f"times_s[{i}]", t, unit="s", ge=0)
            check_range(o, f"torques_nm[{i}]", q, unit="N·m", ge=-1000, le=1000)
        if any(b < a for a, b in zip(self.times_s, self.times_s[1:])):
            raise ConfigError(f"{o}.times_s = {self.times_s} must be non-decreasing")

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.asarray(self.times_s, dtype=np.float64),
                np.asarray(self.torques_nm, dtype=np.float64))

    def at(self, t_s: float) -> float:
        """Torque at ``t_s`` (plain Python, same rule as the kernel)."""
        tt, tv = self.arrays()
        return float(load_torque_at(float(t_s), tt, tv))


def no_load() -> LoadTable:
    return LoadTable((0.0,), (0.0,))


def step_load(time_s: float, torque_nm: float, initial_nm: float = 0.0) -> LoadTable:
    """Torque ``initial_nm`` before ``time_s``, ``torque_nm`` from then on."""
    return LoadTable((time_s, time_s), (initial_nm, torque_nm))


def ramp_load(start_s: float, end_s: float, start_nm: float, end_nm: float) -> LoadTable:
    """Linear ramp from ``start_nm`` at ``start_s`` to ``end_nm`` at ``end_s``."""
    if end_s <= start_s:
        raise ConfigError(f"ramp_load: end_s = {end_s} must be > start_s = {start_s}")
    return LoadTable((start_s, end_s), (start_nm, end_nm))


@njit(inline="always", cache=True)
def _on_segment(i, t, times_s, torques_nm):
    """Linear interpolation on segment i; a zero-length segment is a step (its end value)."""
    t0 = times_s[i]
    t1 = times_s[i + 1]
    if t1 <= t0:
        return torques_nm[i + 1]
    return torques_nm[i] + (torques_nm[i + 1] - torques_nm[i]) * (t - t0) / (t1 - t0)


#: above this many points a table's segment is found by bisection: the linear scan costs
#: a recorded load of 15 000 points (hil/plan/recorded_stimuli.py) 1.4 s per 1.5 s run;
#: below it the scan is quicker than a search call. Both find the same segment.
SCAN_POINTS = 16


@njit(cache=True)
def load_torque_at(t, times_s, torques_nm):
    """Interpolate the breakpoint table at ``t`` (held constant outside it)."""
    n = times_s.shape[0]
    if t < times_s[0]:
        return torques_nm[0]
    if t >= times_s[n - 1]:
        return torques_nm[n - 1]
    if n > SCAN_POINTS:        # the last i with times_s[i] <= t (i ≤ n − 2 here)
        return _on_segment(np.searchsorted(times_s, t, side="right") - 1, t, times_s,
                           torques_nm)
    i = 0
    while i + 1 < n and times_s[i + 1] <= t:
        i += 1
    return _on_segment(i, t, times_s, torques_nm)


@njit(cache=True)
def load_torque_before(t, times_s, torques_nm):
    """Left limit of the table at ``t``: a step exactly at ``t`` has not happened yet.

    The last RK4 stage of a sub-step ending on a step time uses this, so a load
    step acts from its time on and never on the sub-step before it.
    """
    n = times_s.shape[0]
    if t <= times_s[0]:
        return torques_nm[0]
    if t > times_s[n - 1]:
        return torques_nm[n - 1]
    if n > SCAN_POINTS:        # the last i with times_s[i] < t
        return _on_segment(np.searchsorted(times_s, t, side="left") - 1, t, times_s,
                           torques_nm)
    i = 0
    while i + 1 < n and times_s[i + 1] < t:
        i += 1
    return _on_segment(i, t, times_s, torques_nm)
