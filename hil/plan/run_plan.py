"""What one run is before it runs: experiment, case, point, controller and their configs.

Every target takes a :class:`RunPlan` and nothing else, so "which plant, which
controller settings, how many periods, which reference" is decided here once, the
same way for the in-process model and for a board.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from plant_rt.errors import ConfigError
from plant_rt.load import LoadTable
from plant_rt.params import PlantConfig, SensorTiming

from dsp_sim.controllers.settings import ControllerParams
from dsp_sim.controllers.registry import controller_spec
from hil.plan.experiments import Case, Experiment, SweepPoint
from hil.plan.sensing_chain import apply_chain


@dataclass(frozen=True)
class RunPlan:
    experiment: Experiment
    case: Case
    point: SweepPoint
    controller: str
    plant: PlantConfig
    control: ControllerParams
    #: a campaign's run: which draw of its perturbations (hil.plan.perturbations.Draw);
    #: None for an ordinary run
    draw: object = None

    @property
    def ts_s(self) -> float:
        return self.plant.ts_s

    @property
    def periods(self) -> int:
        return int(round(self.experiment.duration_s / self.plant.ts_s))

    @property
    def load(self) -> LoadTable:
        return self.case.load

    def theta_ref(self) -> np.ndarray:
        """θ* of every period (electrical rad), sampled at the period starts."""
        return self.case.reference.values(np.arange(self.periods) * self.plant.ts_s)

    @property
    def label(self) -> str:
        return (f"{self.experiment.id} case={self.case.label} point={self.point.label} "
                f"controller={self.controller}"
                + (f" draw={self.draw.index}" if self.draw is not None else ""))


def build_configs(exp: Experiment, controller: str, point: SweepPoint,
                  overrides: dict | None = None,
                  plant: PlantConfig | None = None) -> tuple[PlantConfig, ControllerParams]:
    """Plant (true) and controller (model) configurations for one run.

    Precedence: experiment settings < sweep point < ``overrides`` (CLI/test).
    """
    controller_spec(controller)                      # an unknown name: ConfigError
    plant = plant or PlantConfig()
    if exp.sensing == "realistic":
        plant = replace(plant, timing=SensorTiming.dsp())
    if exp.chain or point.chain:
        plant = apply_chain(plant, exp.chain + point.chain)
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


def plan_run(exp: Experiment, case: Case, point: SweepPoint, controller: str,
             overrides: dict | None = None, plant: PlantConfig | None = None) -> RunPlan:
    plant_cfg, control = build_configs(exp, controller, point, overrides, plant)
    if case.faults:
        plant_cfg = replace(plant_cfg, faults=plant_cfg.faults + tuple(case.faults))
    return RunPlan(exp, case, point, controller, plant_cfg, control)


def plan_experiment(exp: Experiment, controllers: tuple | None = None, *, full: bool = False,
                    overrides: dict | None = None,
                    plant: PlantConfig | None = None) -> list[RunPlan]:
    """Every case × sweep point × controller of ``exp``, in report order.

    A point that pins its controller (E8) runs that controller only.
    """
    plans = []
    for case in exp.cases:
        for point in exp.points(full):
            pinned = point.settings_dict.get("controller")
            for ctrl in ((pinned,) if pinned else (controllers or exp.controllers)):
                plans.append(plan_run(exp, case, point, ctrl, overrides, plant))
    return plans
