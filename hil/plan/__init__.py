"""The paper's content as data: experiments, references, the sensing chain, run plans.

What to run, never how: every target takes a :class:`~hil.plan.run_plan.RunPlan` and
nothing else.
"""

# the fault-reaction experiments F1 … F5 (docs/faults.md) join E1 … X1 in the registry
# whenever the plan is imported, so that every front end lists them
from hil.plan import fault_experiments  # noqa: E402,F401
