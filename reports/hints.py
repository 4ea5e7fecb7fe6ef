"""Presentation hints: how to show the runs, as the run logs themselves say it.

The report knows nothing of the paper or of the bench's controllers. The bench writes
into every run's ``meta`` (the ``run`` metadata record):

* ``sensing_text`` — what the run's sensing regime means (shown beside its badge);
* ``controller_spec`` — ``{"role": "proposed" | "conventional", "colour": "#rrggbb",
  "rank": int, "description": str}``: plot colour, order of controllers, and which side
  of the paper's comparison the controller stands on;
* ``report`` — ``{"plot": "time_series" | "sweep", "metrics": [...], "rank": int}``:
  which figures an experiment gets, the metrics of its sweep figures, its order;
* ``metric_units`` — ``{metric: unit}``.

A log written by an older bench lacks them, and the page is then neutral rather than
guessed: grey, no role (the run counts for neither side of a paper comparison),
experiments in natural id order, sweep figures unless every controller has exactly one
point, no sensing text, no units. A hint describes a controller or an experiment, not
one run: given by any log of a page it holds for all the page's runs of that
controller / experiment. When logs disagree (two bench versions merged), the latest
(``started_utc``, then path) has the last word, so the page never depends on the
order the files were read in.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from reports import model, svg

PROPOSED, CONVENTIONAL = "proposed", "conventional"
ROLES = (PROPOSED, CONVENTIONAL)
TIME_SERIES, SWEEP = "time_series", "sweep"
NEUTRAL_COLOUR = "#7f7f7f"
_COLOUR = re.compile(r"#[0-9a-fA-F]{6}")


@dataclass(frozen=True)
class ControllerHints:
    """What the logs say about one controller (neutral defaults for an older log)."""

    role: str | None = None
    colour: str = NEUTRAL_COLOUR
    rank: int | None = None
    description: str = ""


@dataclass(frozen=True)
class ExperimentHints:
    """What the logs say about one experiment's section (None: not said)."""

    plot: str | None = None
    metrics: tuple | None = None
    rank: int | None = None


def _int(v) -> int | None:
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _controller_hints(spec) -> ControllerHints | None:
    if not isinstance(spec, dict):
        return None
    colour = spec.get("colour")
    return ControllerHints(
        role=spec.get("role") if spec.get("role") in ROLES else None,
        colour=colour if isinstance(colour, str) and _COLOUR.fullmatch(colour)
        else NEUTRAL_COLOUR,
        rank=_int(spec.get("rank")),
        description=str(spec.get("description") or ""))


def _experiment_hints(rep) -> ExperimentHints | None:
    if not isinstance(rep, dict):
        return None
    ms = rep.get("metrics")
    return ExperimentHints(
        plot=rep.get("plot") if rep.get("plot") in (TIME_SERIES, SWEEP) else None,
        metrics=tuple(str(m) for m in ms) if isinstance(ms, (list, tuple)) else None,
        rank=_int(rep.get("rank")))


class Hints:
    """The presentation hints of one page's runs, gathered once from all their logs."""

    def __init__(self, runs=()):
        self.controllers: dict[str, ControllerHints] = {}
        self.experiments: dict[str, ExperimentHints] = {}
        self.units: dict[str, str] = {}
        self.sensing: dict[str, str] = {}
        for r in sorted(runs, key=lambda r: (model.started(r), model.abspath(r))):  # latest last
            spec = _controller_hints(model.meta(r, "controller_spec"))
            if spec is not None:
                self.controllers[model.controller(r)] = spec
            rep = _experiment_hints(model.meta(r, "report"))
            if rep is not None:
                self.experiments[model.exp_id(r)] = rep
            units = model.meta(r, "metric_units")
            if isinstance(units, dict):
                self.units.update({str(k): str(v) for k, v in units.items()
                                   if isinstance(v, str)})
            text = model.meta(r, "sensing_text")
            if isinstance(text, str) and text:
                self.sensing[str(model.meta(r, "sensing"))] = text

    # ------------------------------------------------------------ look up

    def controller(self, name: str) -> ControllerHints:
        return self.controllers.get(name, ControllerHints())

    def experiment(self, exp: str) -> ExperimentHints:
        return self.experiments.get(exp, ExperimentHints())

    def unit(self, metric: str) -> str:
        return self.units.get(metric, "")

    def with_unit(self, label: str, metric: str) -> str:
        """``label [unit]``, or the bare label where the logs give no unit."""
        u = self.unit(metric)
        return f"{label} [{u}]" if u else label

    def sensing_text(self, sensing: str) -> str:
        return self.sensing.get(str(sensing), "")

    def with_role(self, role: str) -> list[str]:
        """The controllers on one side of the paper's comparison, in rank order."""
        return sorted((c for c, h in self.controllers.items() if h.role == role),
                      key=self.controller_key)

    # ------------------------------------------------------------ order

    def controller_key(self, name: str) -> tuple:
        rank = self.controller(name).rank
        return (0, rank, name) if rank is not None else (1, 0, name)

    def experiment_key(self, exp: str) -> tuple:
        rank = self.experiment(exp).rank
        name = model.natural_key(exp)
        return (0, rank, name) if rank is not None else (1, 0, name)

    def run_sort_key(self, rec) -> tuple:
        """A total order on runs that depends on their content only (never on the order
        the files were found or given in): experiment, case, controller, point, then
        where the run came from (session, worker, start time) and finally the path."""
        return (self.experiment_key(model.exp_id(rec)), model.case(rec),
                self.controller_key(model.controller(rec)),
                model.natural_key(model.point(rec)), model.session(rec), model.worker(rec),
                model.started(rec), model.abspath(rec))

    def sort_runs(self, runs) -> list:
        return sorted(runs, key=self.run_sort_key)

    def sort_controllers(self, names) -> list[str]:
        return sorted(set(names), key=self.controller_key)

    # ------------------------------------------------------------ figures

    def plot_kind(self, exp: str, runs: list) -> str:
        """``time_series`` or ``sweep`` as the logs say; unsaid, time series only when
        every controller ran exactly one point (nothing to sweep over)."""
        said = self.experiment(exp).plot
        if said is not None:
            return said
        points: dict[str, set] = {}
        for r in runs:
            points.setdefault(model.controller(r), set()).add(model.point(r))
        return TIME_SERIES if points and all(len(p) == 1 for p in points.values()) else SWEEP

    def sweep_metrics(self, exp: str, runs: list) -> list[str]:
        """The metrics of an experiment's sweep figures that some run has; unsaid,
        every numeric metric the runs have (by name)."""
        said = self.experiment(exp).metrics
        if said is None:
            said = sorted({k for r in runs for k, v in model.metrics(r).items()
                           if model.metric_value(r, k) is not None})
        return [m for m in said if any(model.metric_value(r, m) is not None for r in runs)]

    def colours(self, items) -> dict:
        """key → colour for ``(key, controller)`` pairs: the controller's colour, and a
        spare palette colour wherever that colour is taken already (two runs of one
        controller on one plot stay apart)."""
        taken = {h.colour for h in self.controllers.values()}
        spare = [c for c in svg.PALETTE if c not in taken]
        out, used = {}, set()
        for key, ctrl in items:
            c = self.controller(ctrl).colour
            if c in used:
                c = next((s for s in spare if s not in used),
                         svg.PALETTE[len(out) % len(svg.PALETTE)])
                if c in spare:
                    spare.remove(c)
            used.add(c)
            out[key] = c
        return out


__all__ = ["Hints", "ControllerHints", "ExperimentHints", "PROPOSED", "CONVENTIONAL",
           "ROLES", "TIME_SERIES", "SWEEP", "NEUTRAL_COLOUR"]
