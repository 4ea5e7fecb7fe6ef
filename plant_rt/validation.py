"""Range checks for frozen parameter dataclasses.

One helper so that every invalid value produces the same kind of message:
``MotorParams.ls_h = -0.001 H is out of range: must be > 0``.
"""

from __future__ import annotations

import math

from .errors import ConfigError


def check_range(owner: str, field: str, value, *, unit: str = "", gt=None, ge=None,
                lt=None, le=None, integer: bool = False) -> None:
    """Raise :class:`ConfigError` unless ``value`` lies in the given range.

    ``gt``/``ge``/``lt``/``le`` are the open/closed bounds; ``integer`` requires a
    whole number (``bool`` is rejected, since ``True`` is almost always a typo).
    """
    name = f"{owner}.{field}"
    shown = f"{value!r}{(' ' + unit) if unit else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name} = {value!r} must be a number"
                          f"{' (integer)' if integer else ''}")
    if integer and (isinstance(value, float) and not value.is_integer()):
        raise ConfigError(f"{name} = {shown} must be a whole number")
    if not math.isfinite(value):
        raise ConfigError(f"{name} = {shown} must be finite")
    parts = []
    if gt is not None:
        parts.append(f"> {gt}")
    if ge is not None:
        parts.append(f">= {ge}")
    if lt is not None:
        parts.append(f"< {lt}")
    if le is not None:
        parts.append(f"<= {le}")
    ok = ((gt is None or value > gt) and (ge is None or value >= ge)
          and (lt is None or value < lt) and (le is None or value <= le))
    if not ok:
        raise ConfigError(f"{name} = {shown} is out of range: must be {' and '.join(parts)}"
                          f"{(' ' + unit) if unit else ''}")


def check_choice(owner: str, field: str, value, allowed) -> None:
    """Raise :class:`ConfigError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ConfigError(f"{owner}.{field} = {value!r} is not allowed: choose one of "
                          f"{', '.join(repr(a) for a in allowed)}")
