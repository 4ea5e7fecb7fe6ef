"""Error tree shared by every layer of the bench.

It lives in the bottom layer (``plant_rt``) so that ``drivers`` and ``hil`` can
raise and catch the same classes without importing upward. ``hil.errors``
re-exports these and adds the link/DUT errors.
"""


class HilError(Exception):
    """Base of every error the bench raises on purpose."""


class ConfigError(HilError, ValueError):
    """A parameter, bench file or CLI argument is invalid.

    The message names the field, the value given and the allowed range, so the
    user can fix the input without reading the code.
    """


class PlantTrip(HilError):
    """The emulated drive tripped (over-current, over-speed), as a real drive would."""

    def __init__(self, reason: str, time_s: float, period: int):
        super().__init__(f"plant tripped at t = {time_s:.6f} s (period {period}): {reason}")
        self.reason = reason
        self.time_s = time_s
        self.period = period
