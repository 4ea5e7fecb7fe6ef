"""The bench's error tree (see STYLE.md): one base, one class per kind of failure."""

from plant_rt.errors import ConfigError, HilError, PlantTrip


class LinkError(HilError):
    """A transport failed (port missing, bus down, peer vanished)."""


class LinkTimeout(LinkError, TimeoutError):
    """No frame arrived within the timeout."""


class FrameError(HilError):
    """Bytes arrived but do not form a valid frame (CRC, length, unknown id)."""


class DutError(HilError):
    """The device under test misbehaved (crashed, wrong ident, protocol violation)."""


__all__ = ["ConfigError", "DutError", "FrameError", "HilError", "LinkError", "LinkTimeout",
           "PlantTrip"]
