"""A recorded closed-loop run of the model target, to replay to a DUT period by period.

The conformance clauses that check what a DUT does with one period (answer, re-send,
incomplete or corrupted frames, a tripped sample, RESET) need real samples: a sample
of zeros would never tell a controller that stepped twice from one that did not. The
stream holds θ*, the sensor sample and the reference controller's choice of every
period, so a clause can send period k's group and, for the float reference, know the
answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.framing import encode_frame
from plant_rt import layout as PL
from plant_rt.emulator import PlantEmulator

from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import controller_reset, controller_step
from hil.plan.experiments import EXPERIMENTS, SweepPoint
from hil.plan.run_plan import build_configs
from hil.targets.emulated import period_messages


class ModelStream:
    """Experiment ``exp_id``'s first case and point with ``controller``, ``periods``
    long, closed around the reference controller in this process."""

    def __init__(self, exp_id: str, controller: str, periods: int | None = None,
                 point: SweepPoint | None = None):
        exp = EXPERIMENTS[exp_id]
        case, point = exp.cases[0], point or exp.points()[0]
        plant_cfg, self.control = build_configs(exp, controller, point)
        n = periods or int(round(exp.duration_s / plant_cfg.ts_s))
        self.ts_s = plant_cfg.ts_s
        self.theta_ref = case.reference.values(np.arange(n) * plant_cfg.ts_s)
        self.meas = np.zeros((n, PL.NM))
        self.state = np.zeros(n, dtype=np.int64)
        self.horizon = np.zeros(n, dtype=np.int64)
        emu = PlantEmulator(plant_cfg, case.load)
        c, x, out = self.control.as_array(), np.zeros(CL.NX), np.zeros(CL.NO)
        controller_reset(c, x)
        for k in range(n):
            self.meas[k] = emu.sample()
            self.state[k] = controller_step(c, x, self.theta_ref[k], self.meas[k], out)
            self.horizon[k] = out[CL.O_HORIZON]
            emu.step(int(self.state[k]))
        self.truth = self.control.sensing == "ideal"
        self.label = f"{exp_id}/{controller}"

    @property
    def periods(self) -> int:
        return int(self.state.size)

    def messages(self, k: int, status: int = 0) -> list:
        """Period k's group as messages (REFERENCE, TRUTH_*, SENSOR_POS, SENSOR_CUR)."""
        return period_messages(k, float(self.theta_ref[k]), self.meas[k], self.truth, status)

    def window(self, start: int, periods: int) -> "StreamWindow":
        """Periods start … start + periods − 1, sent as seq 0, 1, … after a RESET: samples
        of a moving motor (at standstill a controller run twice on one sample chooses as
        it did once, and a re-send bug would hide)."""
        if not 0 <= start and start + periods <= self.periods:
            raise ValueError(f"window {start} … {start + periods - 1} is outside the "
                             f"{self.periods} periods of {self.label}")
        return StreamWindow(self, start, periods)

    def period_bytes(self, k: int) -> bytes:
        """Period k's group as serial frames."""
        return b"".join(encode_frame(m) for m in self.messages(k))



@dataclass(frozen=True)
class StreamWindow:
    """Some periods of a stream, renumbered from seq 0 (what follows a RESET)."""

    stream: ModelStream
    start: int
    periods: int

    @property
    def label(self) -> str:
        return f"{self.stream.label} periods {self.start} … {self.start + self.periods - 1}"

    def messages(self, i: int, status: int = 0) -> list:
        s, k = self.stream, self.start + i
        return period_messages(i, float(s.theta_ref[k]), s.meas[k], s.truth, status)
