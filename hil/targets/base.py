"""The :class:`Target` protocol: one rung of the target ladder, one way to run.

A target takes a :class:`~hil.plan.run_plan.RunPlan` and returns a
:class:`~hil.run.run_result.RunResult`; where the controller runs (in-process, another
process over a pty or CAN, a C build, a board) is the target's business alone. Targets
are made by :func:`hil.targets.factory.open_target`, the one place that checks options,
bench files and link budgets (with each rung's own checks, ``TargetKind.check``), for
the CLI and the pytest plugin alike.

A new rung is one row of :data:`hil.targets.kinds.TARGET_KINDS` (a ``TargetKind``
subclass whose ``open`` makes its target: one with these members, usually an
:class:`~hil.targets.emulated.EmulatedTarget` with the rung's DUT command).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from hil.run.run_metrics import compute_metrics
from hil.plan.run_plan import RunPlan
from hil.run.run_result import RunResult

#: timing modes of a target with a link: lockstep is exact, realtime is paced by the clock
TIMINGS = ("lockstep", "realtime")


@runtime_checkable
class Target(Protocol):
    #: the rung the runs are labelled with (model, emulated, sil, external-sil, hil)
    name: str
    #: "simulated" (model), "lockstep" or "realtime"
    timing: str
    #: transport to the DUT ("serial", "can") or None in-process
    link: str | None
    #: runs of this target may run on threads side by side (no link, no process)
    thread_safe: bool
    #: the run writes its log while it runs (a killed run keeps its data)
    logs_live: bool

    def run(self, plan: RunPlan, log=None) -> RunResult:
        """Run one plan; ``log`` (a :class:`runrecord.RunLog`, or None) receives the
        per-period blocks while the run is going when :attr:`logs_live`."""

    def describe(self) -> str:
        """One line for progress output and report headers."""

    def close(self) -> None:
        """Release what the target holds (built binaries stay)."""


def result_of(plan: RunPlan, data: dict, *, periods: int, trip: str | None, host_wall_s: float,
              target: str, timing: str, link: str | None = None, dut: str | None = None,
              link_stats: dict | None = None, error: str | None = None,
              events: tuple = (), late_fraction_max: float = 0.01,
              dut_build: str | None = None, dut_settings: dict | None = None) -> RunResult:
    """The RunResult of a finished (or ended) run, with its metrics — for every target;
    a run whose bench broke its contract is marked inconclusive (hil.run.bench_contract)."""
    from hil.run.bench_contract import contract_breaches
    metrics = compute_metrics(data, plan.plant, plan.experiment, periods=periods,
                              host_wall_s=host_wall_s, realtime=timing == "realtime")
    return RunResult(experiment=plan.experiment.id, case=plan.case.label,
                     point=plan.point.label, controller=plan.controller,
                     sensing=plan.experiment.sensing, plant=plan.plant, control=plan.control,
                     data=data, periods_planned=plan.periods, periods_done=periods, trip=trip,
                     host_wall_s=host_wall_s, metrics=metrics, target=target, timing=timing,
                     link=link, dut=dut, dut_build=dut_build, dut_settings=dut_settings,
                     link_stats=link_stats, error=error,
                     events=tuple(events),
                     late_fraction_max=late_fraction_max if timing == "realtime" else None,
                     inconclusive=contract_breaches(
                         link_stats, periods=periods, timing=timing,
                         late_fraction_max=late_fraction_max))
