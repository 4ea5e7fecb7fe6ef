"""The bench's error tree (see STYLE.md): one base, one class per kind of failure."""

from drivers.errors import FrameError, LinkError, LinkTimeout
from plant_rt.errors import ConfigError, HilError, PlantTrip


class DutError(HilError):
    """The device under test misbehaved (crashed, wrong ident, protocol violation)."""


__all__ = ["ConfigError", "DutError", "FrameError", "HilError", "LinkError", "LinkTimeout",
           "PlantTrip"]
