"""The metric dictionary of one run (docs/metrics.md), from the recorder's columns.

One function for every target: the columns are the same everywhere (hil/run/recorder.py),
so the numbers are too. Link metrics (DUT loop time, late periods, bench lateness)
appear only when the run had a link that reported them. Host-timing fields
(``loop_time_host_mean_us``, ``loop_time_dut_*``, ``bench_lateness_us``) measure the machine, not
the controller; everything else is a property of the closed loop alone.
"""

from __future__ import annotations

import math

import numpy as np

from plant_rt.errors import ConfigError
from plant_rt.params import PlantConfig

from hil.run import metrics as M
from hil.run.fault_metrics import FAULT_METRIC_UNITS, fault_metrics
from dsp_sim.controllers.loop_time import f2812_loop_time_us
from hil.plan.experiments import Experiment

#: unit of each metric key (written into every run log for the report)
METRIC_UNITS = {"itae_pos": "rad·s²", "itae_speed": "rad/s·s²", "max_static_error_rad": "rad",
                "max_delay_s": "s", "xcorr_delay_s": "s", "mean_horizon": "",
                "max_horizon": "", "horizon_convergence_s": "s",
                "servo_stiffness": "N·m/rad", "servo_stiffness_rms": "N·m/rad",
                "max_speed_rpm": "rpm", "peak_current_a": "A", "rms_current_a": "A",
                "late_periods": "", "late_fraction": "",
                "loop_time_f2812_mean_us": "µs", "loop_time_f2812_max_us": "µs",
                "loop_time_host_mean_us": "µs", "loop_time_dut_mean_us": "µs",
                "loop_time_dut_max_us": "µs", "loop_time_dut_p99_us": "µs",
                **FAULT_METRIC_UNITS}


def metric_unit(name: str) -> str | None:
    """The unit of metric ``name`` (a test's ``itae_pos[+]`` is ``itae_pos``'s); None for
    a name that is no metric (a test case's own measurement)."""
    return METRIC_UNITS.get(name.split("[", 1)[0])


def check_threshold_unit(key: str, path, written: str, measured: str | None) -> None:
    """A limit is a number in its thresholds entry's unit: an entry whose unit is not the
    measurement's (``measured``, from the test or :data:`METRIC_UNITS`; None: not known)
    would hold a value in rad against a limit meant in mrad, and pass it."""
    if measured is not None and written != measured:
        raise ConfigError(f"{key} in {path} has unit = {written!r}, but the measurement is "
                          f"in {measured!r}: write unit = {measured!r}, with the limit in "
                          "that unit")


#: metric keys that depend on the host's timing, not on the closed loop
HOST_TIMING_KEYS = ("loop_time_host_mean_us", "loop_time_dut_mean_us", "loop_time_dut_max_us",
                    "loop_time_dut_p99_us", "bench_lateness_us")


def compute_metrics(data: dict, plant: PlantConfig, exp: Experiment, *, periods: int,
                    host_wall_s: float, realtime: bool = False) -> dict:
    """All metrics of one run (NaN where undefined; only ``periods`` if fewer than 2)."""
    if periods < 2:
        return {"periods": periods}
    d = data
    ts = plant.ts_s
    t = d["time_s"]
    err = d["theta_ref_rad"] - d["theta_rad"]
    horizon = d["horizon"]        # NaN while the DUT is in its fault state
    poles = plant.motor.pole_pairs
    loop_us = f2812_loop_time_us(np.nan_to_num(horizon, nan=0.0))
    out = {
        "itae_pos": M.itae(t, err, ts),
        "itae_speed": M.itae(t, d["omega_ref_rad_s"] - d["omega_rad_s"], ts),
        "max_static_error_rad": M.max_static_error(t, err, exp.steady_after_s),
        "max_delay_s": M.max_delay(t, d["theta_ref_rad"], d["theta_rad"]),
        "xcorr_delay_s": M.xcorr_delay(d["theta_ref_rad"], d["theta_rad"], ts),
        "mean_horizon": _nan_or(np.nanmean, horizon),
        "max_horizon": _nan_or(np.nanmax, horizon),
        "horizon_convergence_s": M.horizon_convergence_time(t, horizon),
        "max_speed_rpm": float(np.max(np.abs(d["omega_rad_s"])) / poles * 60 / (2 * math.pi)),
        "peak_current_a": float(np.max(np.hypot(d["i_d_a"], d["i_q_a"]))),
        "rms_current_a": float(np.sqrt(np.mean(d["i_d_a"] ** 2 + d["i_q_a"] ** 2))),
        "loop_time_f2812_mean_us": float(np.mean(loop_us)),
        "loop_time_f2812_max_us": float(np.max(loop_us)),
        "loop_time_host_mean_us": host_wall_s / periods * 1e6,
    }
    if np.ptp(d["theta_ref_rad"]) == 0 and np.any(d["load_nm"] != 0):
        k_mean, k_rms = M.servo_stiffness(d["load_nm"], err, t, exp.steady_after_s)
        out["servo_stiffness"] = k_mean
        out["servo_stiffness_rms"] = k_rms
    lt = d.get("loop_time_dut_us")
    if lt is not None and np.any(~np.isnan(lt)):
        out.update({"loop_time_dut_mean_us": float(np.nanmean(lt)),
                    "loop_time_dut_max_us": float(np.nanmax(lt)),
                    "loop_time_dut_p99_us": float(np.nanpercentile(lt, 99))})
    out.update(fault_metrics(d, plant))
    if realtime:
        late = d["late"]
        out["late_periods"] = int(np.sum(late))
        out["late_fraction"] = float(np.mean(late))
        bl = d["bench_lateness_us"]
        out["bench_lateness_us"] = {
            "p50": float(np.nanpercentile(bl, 50)), "p99": float(np.nanpercentile(bl, 99)),
            "max": float(np.nanmax(bl))}
    return out


def _nan_or(f, x) -> float:
    """f(x) over the values that are not NaN; NaN when there are none."""
    return float(f(x)) if np.any(~np.isnan(x)) else float("nan")


def closed_loop_metrics(metrics: dict) -> dict:
    """``metrics`` less its host-timing fields: what must be equal on every target."""
    return {k: v for k, v in metrics.items() if k not in HOST_TIMING_KEYS}
