"""The docs' table of settings per experiment (docs/protocol.md, "Settings per experiment").

Which DUT parameters differ from their defaults in each experiment's runs. It lives on
the side that owns the experiments: the wire table (:mod:`dsp_sim.controllers.wire_parameters`)
knows nothing of experiments.

    python -m hil.plan.settings_table      # the table, for docs/protocol.md
"""

from __future__ import annotations

import sys

from dsp_sim.controllers.settings import ControllerParams
from dsp_sim.controllers.wire_parameters import PARAMETERS

from hil.plan.experiments import EXPERIMENTS
from hil.plan.run_plan import plan_experiment


def experiments_table() -> str:
    """Which parameters differ from their defaults in each experiment's runs (the table
    of docs/protocol.md, "Settings per experiment")."""
    defaults = ControllerParams()
    rows = ["| experiment | runs | controller | settings other than the defaults (every run) |",
            "|---|---|---|---|"]
    for eid, exp in EXPERIMENTS.items():
        plans = plan_experiment(exp)
        for controller in dict.fromkeys(plan.controller for plan in plans):
            mine = [plan for plan in plans if plan.controller == controller]
            cells = []
            for plan in mine:
                diff = [f"{p.name} = {p.value_of(plan.control)!r}".replace("'", "")
                        for p in PARAMETERS if p.name != "controller"
                        and p.value_of(plan.control) != p.value_of(defaults)]
                cells.append(", ".join(diff) or "—")
            rows.append(f"| {eid} | {len(mine)} | `{controller}` | "
                        f"{'; '.join(dict.fromkeys(cells))} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(experiments_table())
    sys.exit(0)
