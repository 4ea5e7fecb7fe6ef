"""The DUT side of the wire in Python: what the firmware on the TMS320F2812 does.

A peer of ``firmware/`` (the same DUT in C): the simulated DSP process
(``hil dsp-sim``, :mod:`dsp_sim.process`) with its compiled per-period loop
(:mod:`dsp_sim.loop`, :mod:`dsp_sim.kernels`), and the reference controllers with their
settings and the protocol's wire-parameter table (:mod:`dsp_sim.controllers`). It
imports the plant's types (``plant_rt``) and the wire (``drivers``), never the bench:
the ``model`` target imports it to run the same controller in-process.
"""
