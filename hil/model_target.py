"""The ``model`` target: run an experiment with plant and reference controller in-process.

This is the fastest rung of the target ladder (ARCHITECTURE.md): no link, one
numba loop per run. It turns an :class:`~hil.experiments.Experiment` into plant and
controller configurations, runs every (case, sweep point, controller), and
returns :class:`RunResult` objects with the per-period arrays and the metrics.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from plant_rt import layout as PL
from plant_rt.errors import ConfigError
from plant_rt.params import PlantConfig, SensorTiming

from . import metrics as M
from .closed_loop import NR, RECORD_COLUMNS, run_closed_loop
from .controllers.loop_time import f2812_loop_time_us
from .controllers.params import CONTROLLERS, ControllerParams
from .experiments import SENSING_REGIMES, Case, Experiment, SweepPoint


@dataclass
class RunResult:
    """One closed-loop run: configuration, per-period data, outcome and metrics."""

    experiment: str
    case: str
    point: str
    controller: str
    sensing: str
    plant: PlantConfig
    control: ControllerParams
    data: dict
    periods_planned: int
    periods_done: int
    trip: str | None
    host_wall_s: float
    metrics: dict = field(default_factory=dict)
    target: str = "model"
    timing: str = "simulated"
    link: str | None = None
    dut: str | None = None                      # firmware ident, e.g. "SIMD 1.0"
    link_stats: dict | None = None
    error: str | None = None                    # why an emulated run ended early
    events: list = field(default_factory=list)  # {"time_s", "kind", "detail"} (link events)
    log: object = None                          # its open RunLog, when logged live

    @property
    def complete(self) -> bool:
        return (self.trip is None and self.error is None
                and self.periods_done == self.periods_planned)

    @property
    def switching_digest(self) -> str:
        """SHA-256 of the applied switching sequence: equal digests = identical runs."""
        states = np.asarray(self.data["applied_state"], dtype=np.uint8)
        return hashlib.sha256(states.tobytes()).hexdigest()[:16]

    def summary(self) -> dict:
        """JSON-ready description (no arrays)."""
        return {"experiment": self.experiment, "case": self.case, "point": self.point,
                "controller": self.controller, "sensing": self.sensing,
                "n2": self.control.max_horizon, "complete": self.complete, "trip": self.trip,
                "error": self.error, "target": self.target, "timing": self.timing,
                "link": self.link, "dut": self.dut, "link_stats": self.link_stats,
                "periods": self.periods_done, "periods_planned": self.periods_planned,
                "switching_digest": self.switching_digest, "metrics": self.metrics}


def build_configs(exp: Experiment, controller: str, point: SweepPoint,
                  overrides: dict | None = None,
                  plant: PlantConfig | None = None) -> tuple[PlantConfig, ControllerParams]:
    """Plant (true) and controller (model) configurations for one run.

    Precedence: experiment settings < sweep point < ``overrides`` (CLI/test).
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"unknown controller {controller!r}: choose one of "
                          f"{', '.join(CONTROLLERS)}")
    plant = plant or PlantConfig()
    if exp.sensing == "realistic":
        plant = _replace(plant, timing=SensorTiming.dsp())
    settings = dict(exp.settings)
    settings.update({k: v for k, v in point.settings if k != "controller"})
    settings.update(overrides or {})
    model = plant.motor.scaled(**point.mismatch_dict) if point.mismatch else plant.motor
    try:
        control = ControllerParams(controller=controller, model=model, ts_s=plant.ts_s,
                                   sensing="ideal" if exp.sensing == "ideal" else "codes",
                                   encoder=plant.encoder, adc=plant.adc, **settings)
    except TypeError as err:
        raise ConfigError(f"invalid controller setting in {exp.id}: {err}") from err
    return plant, control


def _replace(obj, **changes):
    from dataclasses import replace
    return replace(obj, **changes)


def run_once(exp: Experiment, case: Case, point: SweepPoint, controller: str,
             overrides: dict | None = None, plant: PlantConfig | None = None) -> RunResult:
    """Run one (case, point, controller) of ``exp`` on the model target."""
    plant_cfg, control = build_configs(exp, controller, point, overrides, plant)
    n = int(round(exp.duration_s / plant_cfg.ts_s))
    t = np.arange(n) * plant_cfg.ts_s
    theta_ref = case.reference.values(t)
    load_t, load_v = case.load.arrays()
    prm, c = plant_cfg.as_array(), control.as_array()
    record = np.zeros((n, NR))
    run_closed_loop(prm, c, np.zeros(4), theta_ref[:1], load_t, load_v, record[:1])  # compile
    t0 = time.perf_counter()
    done, trip = run_closed_loop(prm, c, np.zeros(4), theta_ref, load_t, load_v, record)
    wall = time.perf_counter() - t0
    data = {name: record[:done, i].copy() for i, name in enumerate(RECORD_COLUMNS)}
    result = RunResult(
        experiment=exp.id, case=case.label, point=point.label, controller=controller,
        sensing=exp.sensing, plant=plant_cfg, control=control, data=data,
        periods_planned=n, periods_done=int(done),
        trip=PL.TRIP_REASONS[trip] if trip else None, host_wall_s=wall)
    result.metrics = compute_metrics(result, exp)
    return result


def compute_metrics(r: RunResult, exp: Experiment) -> dict:
    """The metric dictionary of SPEC section 6 for one run (NaN where undefined)."""
    d = r.data
    if r.periods_done < 2:
        return {"periods": r.periods_done}
    ts = r.plant.ts_s
    t = d["time_s"]
    err = d["theta_ref_rad"] - d["theta_rad"]
    horizon = d["horizon"]
    poles = r.plant.motor.pole_pairs
    loop_us = f2812_loop_time_us(horizon)
    out = {
        "itae_pos": M.itae(t, err, ts),
        "itae_speed": M.itae(t, d["omega_ref_rad_s"] - d["omega_rad_s"], ts),
        "max_static_error_rad": M.max_static_error(t, err, exp.steady_after_s),
        "max_delay_s": M.max_delay(t, d["theta_ref_rad"], d["theta_rad"]),
        "xcorr_delay_s": M.xcorr_delay(d["theta_ref_rad"], d["theta_rad"], ts),
        "mean_horizon": float(np.mean(horizon)),
        "max_horizon": float(np.max(horizon)),
        "horizon_convergence_s": M.horizon_convergence_time(t, horizon),
        "max_speed_rpm": float(np.max(np.abs(d["omega_rad_s"])) / poles * 60 / (2 * math.pi)),
        "peak_current_a": float(np.max(np.hypot(d["i_d_a"], d["i_q_a"]))),
        "rms_current_a": float(np.sqrt(np.mean(d["i_d_a"] ** 2 + d["i_q_a"] ** 2))),
        "loop_time_us": {
            "f2812_model_mean": float(np.mean(loop_us)),
            "f2812_model_max": float(np.max(loop_us)),
            "host_mean": r.host_wall_s / r.periods_done * 1e6,
        },
    }
    if np.ptp(d["theta_ref_rad"]) == 0 and np.any(d["load_nm"] != 0):
        k_mean, k_rms = M.servo_stiffness(d["load_nm"], err, t, exp.steady_after_s)
        out["servo_stiffness"] = k_mean
        out["servo_stiffness_rms"] = k_rms
    return out


def run_experiment(exp: Experiment, controllers: tuple | None = None, *, full: bool = False,
                   overrides: dict | None = None, plant: PlantConfig | None = None,
                   progress: Callable[[str], None] | None = None,
                   runner: Callable[..., RunResult] | None = None,
                   workers: int = 1) -> list[RunResult]:
    """Every case × sweep point × controller of ``exp``; ``progress`` gets one line per run.

    ``runner`` runs one (exp, case, point, controller, overrides, plant); the default is
    this module's :func:`run_once` (the model target), :mod:`hil.emulated_target`
    supplies one for the emulated DSP.

    ``workers`` > 1 runs the points of the model target on that many threads: the
    closed-loop kernel releases the GIL (``nogil=True``), and every run is
    deterministic, so the results are identical to a serial run, in the same order.
    """
    if workers > 1 and runner is not None:
        raise ConfigError("workers > 1 parallelises the model target only; the emulated "
                          "target parallelises across pytest-xdist workers (-n)")
    runner = runner or run_once
    results = []
    points = exp.points(full)
    jobs = []
    for case in exp.cases:
        for point in points:
            pinned = point.settings_dict.get("controller")
            for ctrl in ((pinned,) if pinned else (controllers or exp.controllers)):
                jobs.append((case, point, ctrl))
    if workers > 1:
        from concurrent.futures import ThreadPoolExecutor
        run_once(exp, exp.cases[0], exp.points(full)[0], jobs[0][2], overrides, plant)  # compile
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(runner, exp, case, point, ctrl, overrides, plant)
                       for case, point, ctrl in jobs]
            outcomes = [f.result() for f in futures]
    else:
        outcomes = None
    for i, (case, point, ctrl) in enumerate(jobs, 1):
        r = outcomes[i - 1] if outcomes else runner(exp, case, point, ctrl, overrides, plant)
        results.append(r)
        if progress:
            status = "ok" if r.complete else f"INCOMPLETE ({r.trip or r.error})"
            progress(f"{exp.id} [{i}/{len(jobs)}] case={case.label} point={point.label} "
                     f"controller={ctrl}: itae_pos={r.metrics.get('itae_pos', float('nan')):.4f} "
                     f"{status} ({r.host_wall_s:.2f} s)")
    return results


__all__ = ["RunResult", "SENSING_REGIMES", "build_configs", "compute_metrics",
           "run_experiment", "run_once"]
