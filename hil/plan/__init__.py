"""The paper's content as data: experiments, references, the sensing chain, run plans.

What to run, never how: every target takes a :class:`~hil.plan.run_plan.RunPlan` and
nothing else.
"""
