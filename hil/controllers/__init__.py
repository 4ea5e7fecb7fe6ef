"""The simulated DSP build: the reference controllers as per-period numba step functions."""

from .controller import controller_reset, controller_step
from .loop_time import f2812_loop_time_us
from .params import CONTROLLERS, ControllerParams

__all__ = ["CONTROLLERS", "ControllerParams", "controller_reset", "controller_step",
           "f2812_loop_time_us"]
