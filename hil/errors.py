"""The bench's error tree (see STYLE.md): one base, one class per kind of failure."""

from drivers.errors import FrameError, LinkError, LinkTimeout
from plant_rt.errors import ConfigError, HilError, PlantTrip


class DutError(HilError):
    """The device under test misbehaved (crashed, wrong ident, protocol violation)."""


class BenchSetupError(DutError):
    """The bench cannot reach its DUT at all (the board's port cannot be opened, the DUT
    program cannot be started): no run of the session can be made, so it is said once
    and the session stops, instead of one failure per test."""


class DutCannotConfigure(DutError):
    """The DUT cannot take a setting the run needs: it speaks protocol version 1 (no
    settings at all), does not support that parameter or controller (IDENT_CAPS), or
    refused the value (NACK). The run is not made; a test that needs it is skipped with
    this reason ("DUT CLRM 1.0 cannot set kp …")."""


class TargetUnavailable(HilError):
    """The target cannot be made on this host: a tool it needs is missing (no C compiler
    for sil; no cross compiler or QEMU for pil). Not a failure of the DUT: a test that
    needs the target is skipped with this reason, ``hil run`` says it and exits 2."""


class DutConfigMismatch(DutError):
    """The DUT took the run's settings, but what it reads back differs from what was
    written: the run is refused (it would be labelled with settings the DUT does not
    have)."""


__all__ = ["BenchSetupError", "ConfigError", "DutCannotConfigure", "DutConfigMismatch",
           "DutError", "FrameError", "HilError", "LinkError", "LinkTimeout", "PlantTrip",
           "TargetUnavailable"]
