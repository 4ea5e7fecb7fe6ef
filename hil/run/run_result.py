"""The outcome of one run, the same type on every target (frozen: made once, at the end)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

from plant_rt.params import PlantConfig

from dsp_sim.controllers.settings import ControllerParams


@dataclass(frozen=True)
class RunResult:
    """One closed-loop run: configuration, per-period data, outcome and metrics."""

    experiment: str
    case: str
    point: str
    controller: str
    sensing: str
    plant: PlantConfig
    control: ControllerParams
    data: dict                                  # recorder.RECORD_COLUMNS (+ derived)
    periods_planned: int
    periods_done: int
    trip: str | None
    host_wall_s: float
    metrics: dict = field(default_factory=dict)
    target: str = "model"                       # the rung: model, emulated, sil, …
    timing: str = "simulated"
    link: str | None = None
    dut: str | None = None                      # firmware ident, e.g. "SIMD 2.0"
    #: protocol v2: the DUT's build id (IDENT_BUILD) and the settings it confirmed by
    #: readback before the run (parameter name → value, dsp_sim/controllers/wire_parameters.py)
    dut_build: str | None = None
    dut_settings: dict | None = None
    link_stats: dict | None = None
    error: str | None = None                    # why a run over a link ended early
    events: tuple = ()                          # {"time_s", "kind", "detail"} (link events)
    #: why the bench cannot stand behind this run (hil.run.bench_contract); empty when it can
    inconclusive: tuple = ()
    #: real time: the share of late periods above which the run is INCONCLUSIVE
    late_fraction_max: float | None = None

    @property
    def complete(self) -> bool:
        return (self.trip is None and self.error is None
                and self.periods_done == self.periods_planned)

    @property
    def status(self) -> str:
        """One word and why: ``ok``, ``INCONCLUSIVE (…)`` — the bench broke its contract,
        which also explains an early end — or ``INCOMPLETE (…)``."""
        if self.inconclusive:
            return f"INCONCLUSIVE ({'; '.join(self.inconclusive)})"
        return "ok" if self.complete else f"INCOMPLETE ({self.trip or self.error})"

    @property
    def switching_digest(self) -> str:
        """SHA-256 of the applied switching sequence: equal digests = identical runs."""
        states = np.asarray(self.data["applied_state"], dtype=np.uint8)
        return hashlib.sha256(states.tobytes()).hexdigest()[:16]

    def summary(self) -> dict:
        """JSON-ready description (no arrays)."""
        return {"experiment": self.experiment, "case": self.case, "point": self.point,
                "controller": self.controller, "sensing": self.sensing,
                "n2": self.control.max_horizon, "complete": self.complete, "trip": self.trip,
                "error": self.error, "target": self.target, "timing": self.timing,
                "link": self.link, "dut": self.dut, "dut_build": self.dut_build,
                "dut_settings": self.dut_settings, "link_stats": self.link_stats,
                "inconclusive": list(self.inconclusive),
                "late_fraction_max": self.late_fraction_max,
                "periods": self.periods_done, "periods_planned": self.periods_planned,
                "switching_digest": self.switching_digest, "metrics": self.metrics}
