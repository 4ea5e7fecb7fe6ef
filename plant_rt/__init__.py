"""plant_rt — the real-time plant emulator: SPMSM + two-level inverter + sensors + load.

Importing this package compiles nothing: every numba kernel is compiled lazily
on first call and cached on disk (``cache=True``), in a directory keyed by a hash
of the kernel sources (:mod:`plant_rt.numba_cache`), so a changed kernel is never
served from a stale cache.
"""

from plant_rt import numba_cache  # noqa: F401 — must precede every @njit(cache=True)

from plant_rt.emulator import InitialState, PlantEmulator, simulate_open_loop
from plant_rt.errors import ConfigError, HilError, PlantTrip
from plant_rt.load import LoadTable, no_load, ramp_load, step_load
from plant_rt.params import (AdcParams, EncoderParams, InverterParams, MotorParams,
    PlantConfig, ProtectionParams, SensorTiming)

__all__ = [
    "AdcParams", "ConfigError", "EncoderParams", "HilError", "InitialState", "InverterParams",
    "LoadTable", "MotorParams", "PlantConfig", "PlantEmulator", "PlantTrip", "ProtectionParams",
    "SensorTiming", "no_load", "ramp_load", "simulate_open_loop", "step_load",
]
