"""Errors of the link layer (re-exported by :mod:`hil.errors`)."""

from plant_rt.errors import HilError


class LinkError(HilError):
    """A transport failed (port missing, bus down, peer vanished)."""


def require(module: str, package: str, what: str):
    """Import an optional transport library, or say exactly what to install."""
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise LinkError(f"{what} unavailable: install {package} (pip install {package})") \
            from err


class LinkTimeout(LinkError, TimeoutError):
    """No expected frame arrived within the timeout."""


class FrameError(HilError):
    """Bytes arrived that do not form a valid message (CRC, length, unknown id, range)."""


class UnknownIdError(FrameError):
    """A well-formed frame with an identifier this protocol does not define."""
