"""Measurements with declared limits, in the manner of OpenHTF.

A :class:`Measurement` has a name, a value with its unit, an optional
:class:`Limit`, the paper's value for comparison and an outcome. ``str(limit)``
is the text the report shows ("≤ 0.855 rad·s²"). NaN never passes.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field

from plant_rt.errors import ConfigError, HilError

PASS, FAIL, INFO, INCONCLUSIVE = "PASS", "FAIL", "INFO", "INCONCLUSIVE"


class UnjudgedMeasurement(HilError):
    """A test asked whether a measurement without a limit passed."""


class InconclusiveRun(HilError):
    """A test asked whether a measurement passed whose run the bench cannot stand behind
    (it broke its own timing, re-sent periods, saw bad or foreign frames)."""


@dataclass(frozen=True)
class Limit:
    low: float | None = None
    high: float | None = None

    def __post_init__(self):
        for name in ("low", "high"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or abs(v) > sys.float_info.max or math.isnan(v)):
                raise ConfigError(f"Limit.{name} = {v!r} must be a finite number")
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ConfigError(f"inverted limit: low {self.low} > high {self.high}")
        if self.low is None and self.high is None:
            raise ConfigError("a limit needs low, high or both")

    def check(self, value: float) -> bool:
        if value is None or not isinstance(value, (int, float)) or math.isnan(value):
            return False
        return (self.low is None or value >= self.low) and \
            (self.high is None or value <= self.high)

    def text(self, unit: str = "") -> str:
        u = f" {unit}" if unit else ""
        if self.low is not None and self.high is not None:
            return f"{self.low:g} … {self.high:g}{u}"
        if self.high is not None:
            return f"≤ {self.high:g}{u}"
        return f"≥ {self.low:g}{u}"

    def __str__(self) -> str:
        return self.text()


@dataclass(frozen=True)
class Measurement:
    name: str
    value: float
    unit: str = ""
    limit: Limit | None = None
    paper: float | None = None
    experiment: str = ""
    controller: str = ""
    why: str = ""
    note: str = ""
    #: the test that took it is marked strict xfail: a FAIL is the known deviation it
    #: documents (set by the pytest plugin from the marker, never from note text)
    expected_fail: bool = False
    #: why the run it was taken from is INCONCLUSIVE ("" when the bench kept its contract)
    inconclusive: str = ""
    #: what the report draws beside it when it fails (e.g. a signal and its tolerance
    #: band: {"kind": "band", "time_s": [...], "signal": [...], "low": [...], ...});
    #: plain JSON, decimated by whoever attaches it
    #: (plot data: not in the repr, which pytest prints into a failure's one-line reason)
    attachment: dict | None = field(default=None, compare=False, repr=False)

    @property
    def outcome(self) -> str:
        if self.limit is None:
            return INFO
        if self.inconclusive:
            return INCONCLUSIVE
        return PASS if self.limit.check(self.value) else FAIL

    @property
    def passed(self) -> bool:
        """True for PASS, False for FAIL; asking it of an INFO measurement is an error.

        An INFO measurement has no limit, so it can neither pass nor fail: a test that
        asserts on one would count as a pass what nothing judged.
        """
        if self.limit is None:
            raise UnjudgedMeasurement(
                f"{self.experiment} {self.name}[{self.controller}] has no limit, so it cannot "
                f"pass: add [{self.experiment}.\"{self.name}\".{self.controller or '…'}] with "
                "min and/or max to the thresholds file, or do not assert on it (it is "
                "reported as INFO)")
        if self.inconclusive:
            raise InconclusiveRun(f"{self.experiment} {self.name}[{self.controller}] = "
                                  f"{self.value:.6g} {self.unit} is not judged: the run is "
                                  f"INCONCLUSIVE ({self.inconclusive})")
        return self.outcome == PASS

    def describe(self) -> str:
        lim = f" (limit {self.limit.text(self.unit)})" if self.limit else ""
        paper = f", paper {self.paper:g}" if self.paper is not None else ""
        return (f"{self.experiment} {self.name}[{self.controller}] = {self.value:.6g} "
                f"{self.unit}{lim}{paper}: {self.outcome}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["limit_text"] = self.limit.text(self.unit) if self.limit else ""
        d["outcome"] = self.outcome
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Measurement":
        lim = d.get("limit")
        value = d.get("value")
        return cls(name=str(d["name"]), value=float("nan") if value is None else float(value),
                   unit=d.get("unit", ""),
                   limit=Limit(**lim) if lim else None, paper=d.get("paper"),
                   experiment=d.get("experiment", ""), controller=d.get("controller", ""),
                   why=d.get("why", ""), note=d.get("note", ""),
                   expected_fail=bool(d.get("expected_fail", False)),
                   inconclusive=str(d.get("inconclusive") or ""),
                   attachment=d.get("attachment") if isinstance(d.get("attachment"), dict)
                   else None)
