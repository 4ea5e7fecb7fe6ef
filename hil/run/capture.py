"""Triggered capture: the periods around an event of a run, with a pre-trigger, as one
window a test names and the report zooms into (docs/faults.md, docs/writing-test-cases.md).

``Capture(name, trigger, pre_s, post_s)``: the window holds every record column from
``pre_s`` before the trigger period to ``post_s`` after it — the trigger period k_t, then
periods k_t − round(pre_s/Ts) … k_t + round(post_s/Ts), clipped to the run. The triggers:

* ``OnFaultOnset(index=0)``: the onset period of the run's injected fault ``index``;
* ``OnDutFault()``: the first period whose answer carries the DUT's ACT_FAULT;
* ``OnLevel(column, level, edge="rising", hysteresis=0.0)``: the first period in which a
  record column crosses a level — the rule of the plant faults' ``OnSignal``
  (plant_rt/fault_kernels.py ``crossing_step``, one definition for both).

The window is cut from the run's record, which the bench keeps at full rate for the whole
run in lockstep and in real time alike, so its first period is exactly k_t − pre in both
modes and taking it costs the timing loop nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_rt.errors import ConfigError
from plant_rt.fault_kernels import first_crossing
from plant_rt.faults import EDGES, check_crossing
from plant_rt.validation import check_range

from hil.run.recorder import RECORD_COLUMNS


@dataclass(frozen=True)
class OnFaultOnset:
    """The onset period of the run's injected fault number ``index``."""

    index: int = 0

    def period(self, data: dict, ts_s: float) -> int | None:
        mask = np.nan_to_num(np.asarray(data["plant_faults"]), nan=0.0).astype(np.int64)
        on = np.flatnonzero((mask >> self.index) & 1)
        return int(on[0]) if len(on) else None

    def describe(self) -> str:
        return f"onset of fault {self.index}"


@dataclass(frozen=True)
class OnDutFault:
    """The first period whose answer carries the DUT's fault state."""

    def period(self, data: dict, ts_s: float) -> int | None:
        hits = np.flatnonzero(np.nan_to_num(np.asarray(data["dut_fault"]), nan=0.0) > 0)
        return int(hits[0]) if len(hits) else None

    def describe(self) -> str:
        return "the DUT's first fault"


@dataclass(frozen=True)
class OnLevel:
    """The first period in which record column ``column`` crosses ``level``."""

    column: str
    level: float
    edge: str = "rising"
    hysteresis: float = 0.0

    def __post_init__(self):
        o = type(self).__name__
        if self.column not in RECORD_COLUMNS:
            raise ConfigError(f"{o}.column = {self.column!r} is not a record column: choose "
                              f"one of {', '.join(RECORD_COLUMNS)}")
        check_crossing(o, self.edge, "level", self.level, "hysteresis", self.hysteresis)

    def period(self, data: dict, ts_s: float) -> int | None:
        k = first_crossing(np.asarray(data[self.column], dtype=np.float64), float(self.level),
                           float(self.hysteresis), float(EDGES[self.edge]))
        return None if k < 0 else int(k)

    def describe(self) -> str:
        return f"{self.column} crossing {self.level:g} ({self.edge})"


CAPTURE_TRIGGERS = (OnFaultOnset, OnDutFault, OnLevel)


@dataclass(frozen=True)
class Capture:
    """What to capture: a name (the report's title), a trigger, the seconds before and
    after the trigger period."""

    name: str
    trigger: object
    pre_s: float = 0.005
    post_s: float = 0.02

    def __post_init__(self):
        o = type(self).__name__
        if not isinstance(self.trigger, CAPTURE_TRIGGERS):
            raise ConfigError(f"{o}.trigger = {self.trigger!r}: use one of "
                              f"{', '.join(t.__name__ for t in CAPTURE_TRIGGERS)}")
        check_range(o, "pre_s", self.pre_s, unit="s", ge=0)
        check_range(o, "post_s", self.post_s, unit="s", ge=0)
        if not str(self.name).strip():
            raise ConfigError(f"{o}.name must not be empty")


@dataclass(frozen=True)
class CaptureWindow:
    """A captured window: periods ``k0`` … ``k1 − 1`` of the run, the trigger at
    ``trigger_period``; ``data`` the record columns over it."""

    name: str
    trigger: str
    trigger_period: int
    k0: int
    k1: int
    pre_s: float
    post_s: float
    ts_s: float
    data: dict

    def to_message(self) -> dict:
        """The run log's ``/capture`` message (JSON: arrays as lists, NaN as null)."""
        return {"name": self.name, "trigger": self.trigger,
                "trigger_period": self.trigger_period, "k0": self.k0, "k1": self.k1,
                "pre_s": self.pre_s, "post_s": self.post_s, "ts_s": self.ts_s,
                "trigger_s": self.trigger_period * self.ts_s,
                "columns": {k: [None if v != v else float(v) for v in a]
                            for k, a in self.data.items()}}


def take_capture(data: dict, ts_s: float, capture: Capture) -> CaptureWindow | None:
    """The window of ``capture`` in a run's record; None when its trigger never fired."""
    kt = capture.trigger.period(data, ts_s)
    if kt is None:
        return None
    n = len(data["time_s"])
    k0 = max(0, kt - int(round(capture.pre_s / ts_s)))
    k1 = min(n, kt + int(round(capture.post_s / ts_s)) + 1)
    cols = {name: np.asarray(data[name], dtype=float)[k0:k1] for name in RECORD_COLUMNS
            if name in data}
    return CaptureWindow(name=capture.name, trigger=capture.trigger.describe(),
                         trigger_period=kt, k0=k0, k1=k1, pre_s=capture.pre_s,
                         post_s=capture.post_s, ts_s=ts_s, data=cols)
