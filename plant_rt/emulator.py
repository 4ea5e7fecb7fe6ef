"""Per-period Python API of the plant, for the bench loop and for tests.

One jitted call per control period (``plant_step``): calling numba from Python
costs 1–2 µs, so the sub-steps never leave the kernel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant_rt import layout as L
from plant_rt.errors import ConfigError, PlantTrip
from plant_rt.kernel import plant_reset, plant_sample, plant_step, simulate_switching
from plant_rt.load import LoadTable, no_load
from plant_rt.params import PlantConfig


@dataclass(frozen=True)
class InitialState:
    """Initial electrical state of the motor (defaults: at rest, aligned)."""

    i_d_a: float = 0.0
    i_q_a: float = 0.0
    omega_e_rad_s: float = 0.0
    theta_e_rad: float = 0.0

    def as_tuple(self):
        return (self.i_d_a, self.i_q_a, self.omega_e_rad_s, self.theta_e_rad)


class PlantEmulator:
    """The "real motor": true parameters, inverter, sensors, delays, protection."""

    def __init__(self, config: PlantConfig | None = None, load: LoadTable | None = None,
                 initial: InitialState | None = None):
        self.config = config or PlantConfig()
        self.load = load or no_load()
        self.params = self.config.as_array()
        self._load_t, self._load_v = self.load.arrays()
        self.state = np.zeros(L.NS)
        self.sample_buf = np.zeros(L.NM)
        self.reset(initial or InitialState())

    def reset(self, initial: InitialState | None = None) -> np.ndarray:
        """Restart at t = 0 and return the first sample the controller sees."""
        plant_reset(self.state, self.params, *(initial or InitialState()).as_tuple())
        plant_sample(self.state, self.params, self.sample_buf)
        return self.sample_buf

    def sample(self) -> np.ndarray:
        """The sample delivered to the controller in the current period (length NM)."""
        plant_sample(self.state, self.params, self.sample_buf)
        return self.sample_buf

    def step(self, switching_state: int) -> np.ndarray:
        """Apply the controller's choice for this period, advance Ts, return the next sample.

        Raises :class:`PlantTrip` when a protection limit is crossed.
        """
        if isinstance(switching_state, bool) or int(switching_state) != switching_state \
                or not 0 <= switching_state <= 7:
            raise ConfigError(f"switching_state = {switching_state!r} is out of range: "
                              "must be an integer 0 … 7")
        trip = plant_step(self.state, self.params, int(switching_state), self._load_t,
                          self._load_v, self.sample_buf)
        if trip:
            raise PlantTrip(L.TRIP_REASONS[trip], self.time_s, self.period)
        return self.sample_buf

    @property
    def time_s(self) -> float:
        return float(self.state[L.S_TIME])

    @property
    def period(self) -> int:
        return int(self.state[L.S_PERIOD])

    @property
    def applied_state(self) -> int:
        """Switching state applied during the last period (after the compute delay)."""
        return int(self.state[L.S_APPLIED])

    @property
    def electrical_state(self) -> np.ndarray:
        """[i_d (A), i_q (A), ω_e (rad/s), θ_e (rad)] — a copy."""
        return self.state[:4].copy()


def simulate_open_loop(config: PlantConfig, switching_states, initial: InitialState | None = None,
                       load: LoadTable | None = None) -> tuple[np.ndarray, int]:
    """Batch open-loop run; returns ([i_d, i_q, ω_e, θ_e] at each period boundary, periods done)."""
    raw = np.asarray(switching_states)
    seq = raw.astype(np.int64)
    if raw.ndim != 1 or (seq.size and (seq.min() < 0 or seq.max() > 7)) \
            or not np.array_equal(seq, raw):
        raise ConfigError("switching_states must be a 1-D sequence of integers 0 … 7")
    record = np.full((seq.size + 1, 4), np.nan)
    tt, tv = (load or no_load()).arrays()
    x0 = np.array((initial or InitialState()).as_tuple(), dtype=np.float64)
    done = simulate_switching(config.as_array(), x0, seq, tt, tv, record)
    return record[: done + 1], int(done)
