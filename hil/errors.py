"""The bench's error tree (see STYLE.md): one base, one class per kind of failure."""

from drivers.errors import FrameError, LinkError, LinkTimeout
from plant_rt.errors import ConfigError, HilError, PlantTrip


class DutError(HilError):
    """The device under test misbehaved (crashed, wrong ident, protocol violation)."""


class BenchSetupError(DutError):
    """The bench cannot reach its DUT at all (the board's port cannot be opened, the DUT
    program cannot be started): no run of the session can be made, so it is said once
    and the session stops, instead of one failure per test."""


__all__ = ["BenchSetupError", "ConfigError", "DutError", "FrameError", "HilError", "LinkError", "LinkTimeout",
           "PlantTrip"]
