"""The reference controllers as per-period numba step functions, their settings
(:mod:`~dsp_sim.controllers.settings`) and the wire-parameter table
(:mod:`~dsp_sim.controllers.wire_parameters`)."""

from dsp_sim.controllers.controller import controller_reset, controller_step
from dsp_sim.controllers.loop_time import f2812_loop_time_us
from dsp_sim.controllers.settings import CONTROLLERS, ControllerParams

__all__ = ["CONTROLLERS", "ControllerParams", "controller_reset", "controller_step",
           "f2812_loop_time_us"]
