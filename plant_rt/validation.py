"""Range checks for frozen parameter dataclasses.

One helper so that every invalid value produces the same kind of message:
``MotorParams.ls_h = -0.001 H is out of range: must be > 0``. A value the user typed
as a command-line option (or another name of their own) is checked with ``where=``, and
the message names that instead of the field: ``--n2 0: must be >= 1 and <= 1000``.
"""

from __future__ import annotations

import math

from plant_rt.errors import ConfigError


def range_text(*, gt=None, ge=None, lt=None, le=None) -> str:
    """The bounds in words, ``">= 1 and <= 1000"`` ("" when unbounded)."""
    parts = []
    if gt is not None:
        parts.append(f"> {gt}")
    if ge is not None:
        parts.append(f">= {ge}")
    if lt is not None:
        parts.append(f"< {lt}")
    if le is not None:
        parts.append(f"<= {le}")
    return " and ".join(parts)


def _plain(value) -> str:
    """A number as a user would type it: ``-5`` for -5.0, ``nan``, ``0.0001``."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return str(int(value))
    return _repr(value)


def _repr(value) -> str:
    """repr, except for integers too long to print (or to read in a message)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"<{value.bit_length()}-bit integer>"
    return repr(value)


def _too_large(value) -> bool:
    """An integer beyond float range: no setting can use it (numpy, struct, math fail)."""
    try:
        float(value)
    except OverflowError:
        return True
    return False


def check_range(owner: str, field: str, value, *, unit: str = "", gt=None, ge=None,
                lt=None, le=None, integer: bool = False, where: str | None = None) -> None:
    """Raise :class:`ConfigError` unless ``value`` lies in the given range.

    ``gt``/``ge``/``lt``/``le`` are the open/closed bounds; ``integer`` requires a
    whole number (``bool`` is rejected, since ``True`` is almost always a typo).
    ``where``: the name the user gave the value (``"--n2"``); the message then reads
    ``--n2 0: must be …`` and does not name ``owner.field``.
    """
    u = f" {unit}" if unit else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        problem = f"must be a number{' (integer)' if integer else ''}"
        _raise(owner, field, _repr(value), problem, problem, where, value)
    if integer and (isinstance(value, float) and not value.is_integer()):
        _raise(owner, field, f"{_repr(value)}{u}", "must be a whole number",
               "must be a whole number", where, value)
    if _too_large(value) or not math.isfinite(value):
        _raise(owner, field, f"{_repr(value)}{u}", "must be finite", "must be finite", where,
               value)
    ok = ((gt is None or value > gt) and (ge is None or value >= ge)
          and (lt is None or value < lt) and (le is None or value <= le))
    if not ok:
        bounds = range_text(gt=gt, ge=ge, lt=lt, le=le) + u
        _raise(owner, field, f"{_repr(value)}{u}", f"is out of range: must be {bounds}",
               f"must be {bounds}", where, value)


def check_choice(owner: str, field: str, value, allowed, *, where: str | None = None) -> None:
    """Raise :class:`ConfigError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        choose = f"choose one of {', '.join(repr(a) for a in allowed)}"
        _raise(owner, field, _repr(value), f"is not allowed: {choose}", choose, where, value)


def _raise(owner, field, shown, problem, problem_at, where, value):
    if where is not None:
        raise ConfigError(f"{where} {_plain(value)}: {problem_at}")
    raise ConfigError(f"{owner}.{field} = {shown} {problem}")
