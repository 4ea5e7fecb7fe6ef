"""How a campaign judges: the ``[campaign]`` table of the thresholds file, checked.

    [campaign]
    runs = 22                # draws when neither --campaign N nor the test says
    seed = 0                 # draw i of seed s is always the same plant
    confidence = 0.90        # of every bound and interval
    pass_rate = 0.90         # a limit holds when ≥ 90 % of runs meet it (lower bound)
    rule = "pass_rate"       # or "quantile": the q-quantile's bound within the limit
    quantile = 0.95

    [campaign.claims.E1]     # a comparative claim; default for every experiment with
    metric = "itae_pos"      # two controllers or more: each beats the second (the
    proposed = "aave"        # baseline) on its first report metric by more than 0 %
    baseline = "nmpsc"
    min_gain_pct = 0.0

    [campaign.perturbations] # what is varied (hil/plan/perturbations.py: defaults)
    tolerance_pct = { rs = 5.0 }

It lives in the thresholds file because it is part of what a signed verdict rests on:
the sign-off names that file's hash, so it names these rules too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from plant_rt.errors import ConfigError

from hil.plan.experiments import EXPERIMENTS, Experiment
from hil.plan.perturbations import Perturbations

RULES = ("pass_rate", "quantile")
_KEYS = {"runs", "seed", "confidence", "pass_rate", "rule", "quantile", "claims", "perturbations"}
_CLAIM_KEYS = {"metric", "proposed", "baseline", "min_gain_pct"}


@dataclass(frozen=True)
class Claim:
    """The proposed controller's ``metric`` is lower than the baseline's by more than
    ``min_gain_pct`` %, draw by draw."""

    metric: str
    proposed: str
    baseline: str
    min_gain_pct: float = 0.0

    def text(self) -> str:
        return (f"{self.proposed} beats {self.baseline} on {self.metric} by more than "
                f"{self.min_gain_pct:g} %")


@dataclass(frozen=True)
class CampaignRules:
    #: draws of a campaign that neither --campaign N nor its test sets; 22 is the
    #: fewest whose all-pass Clopper–Pearson bound reaches 90 % at 90 % confidence
    runs: int = 22
    seed: int = 0
    confidence: float = 0.90
    pass_rate: float = 0.90
    rule: str = "pass_rate"
    quantile: float = 0.95
    claims: dict = field(default_factory=dict)        # experiment id → Claim
    perturbations: Perturbations = field(default_factory=Perturbations)

    def claims_for(self, exp: Experiment) -> list[Claim]:
        """The declared claim of ``exp``, else the paper's own: each of its controllers
        beats the second, the baseline (the experiments list the proposed controller
        first, then the baseline, then variants), on its first report metric."""
        if exp.id in self.claims:
            return [self.claims[exp.id]]
        if len(exp.controllers) < 2 or not exp.report_metrics:
            return []
        base = exp.controllers[1]
        return [Claim(exp.report_metrics[0], c, base) for c in exp.controllers if c != base]

    def describe(self) -> dict:
        return {"runs": self.runs, "seed": self.seed, "confidence": self.confidence, "pass_rate": self.pass_rate,
                "rule": self.rule, "quantile": self.quantile,
                "claims": {e: vars(c) for e, c in self.claims.items()},
                "perturbations": self.perturbations.describe()}


def _fraction(where, name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1:
        raise ConfigError(f"{where}: [campaign] {name} = {v!r} must be a number between 0 "
                          "and 1 (e.g. 0.90)")
    return float(v)


def campaign_rules(table: dict, where: str) -> CampaignRules:
    """Check ``[campaign]`` of the thresholds file ``where``; every error names the key."""
    unknown = set(table) - _KEYS
    if unknown:
        raise ConfigError(f"{where}: [campaign] has unknown key(s) {', '.join(sorted(unknown))}"
                          f"; known are {', '.join(sorted(_KEYS))}")
    kw = {}
    if "runs" in table:
        n = table["runs"]
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 10_000:
            raise ConfigError(f"{where}: [campaign] runs = {n!r} must be an integer 1 … 10000")
        kw["runs"] = n
    if "seed" in table:
        s = table["seed"]
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ConfigError(f"{where}: [campaign] seed = {s!r} must be an integer ≥ 0")
        kw["seed"] = s
    for name in ("confidence", "pass_rate", "quantile"):
        if name in table:
            kw[name] = _fraction(where, name, table[name])
    if "rule" in table:
        if table["rule"] not in RULES:
            raise ConfigError(f"{where}: [campaign] rule = {table['rule']!r}: use one of "
                              f"{', '.join(RULES)}")
        kw["rule"] = table["rule"]
    claims = {}
    table_claims = table.get("claims") or {}
    if not isinstance(table_claims, dict):
        raise ConfigError(f"{where}: [campaign.claims] must be a table of experiments "
                          "([campaign.claims.E1] metric = …, proposed = …, baseline = …)")
    from hil.run.run_metrics import METRIC_UNITS
    for exp, c in table_claims.items():
        name = f"{where}: [campaign.claims.{exp}]"
        if exp not in EXPERIMENTS:
            raise ConfigError(f"{name}: no such experiment; the experiments are "
                              f"{', '.join(EXPERIMENTS)}")
        if not isinstance(c, dict) or set(c) - _CLAIM_KEYS or not {"metric", "proposed",
                                                                    "baseline"} <= set(c):
            raise ConfigError(f"{name} needs metric, proposed and baseline (and may have "
                              "min_gain_pct), nothing else")
        known = EXPERIMENTS[exp].controllers
        for key in ("proposed", "baseline"):
            if c[key] not in known:
                raise ConfigError(f"{name} {key} = {c[key]!r}: {exp} runs "
                                  f"{', '.join(known)}")
        if c["metric"] not in METRIC_UNITS:
            raise ConfigError(f"{name} metric = {c['metric']!r}: not a run metric; they are "
                              f"{', '.join(sorted(METRIC_UNITS))}")
        gain = c.get("min_gain_pct", 0.0)
        if isinstance(gain, bool) or not isinstance(gain, (int, float)) or \
                not math.isfinite(gain):
            raise ConfigError(f"{name} min_gain_pct = {gain!r} must be a number (%)")
        claims[exp] = Claim(str(c["metric"]), str(c["proposed"]), str(c["baseline"]),
                            float(gain))
    kw["claims"] = claims
    if "perturbations" in table:
        if not isinstance(table["perturbations"], dict):
            raise ConfigError(f"{where}: [campaign.perturbations] must be a table")
        kw["perturbations"] = Perturbations.from_table(table["perturbations"], where)
    return CampaignRules(**kw)



def _whole(text: str, low: int, high: int, what: str) -> int:
    import argparse             # argparse and pytest both name the option on this error
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if not low <= n <= high:
        raise argparse.ArgumentTypeError(f"{n}: give {what}")
    return n


def campaign_count(text: str) -> int:
    """``--campaign N``: 1 … 10 000 draws."""
    return _whole(text, 1, 10_000, "1 … 10000 runs")


def campaign_workers(text: str) -> int:
    """``--campaign-workers K``: 0 (in this process) … 256."""
    return _whole(text, 0, 256, "0 (in this process) … 256")


#: the campaign options of both front ends (``hil run`` and pytest), one definition
CAMPAIGN_OPTIONS = (
    ("--campaign", dict(type=campaign_count, metavar="N",
                        help="run each experiment (pytest: each campaign test) N times over "
                             "the perturbations of [campaign] in the thresholds file and "
                             "judge each limit and claim with its confidence (default for "
                             "a test: its @pytest.mark.campaign(runs=…), else [campaign] "
                             "runs; docs/scale-out.md)")),
    ("--scheduler", dict(metavar="ADDRESS",
                         help="campaigns: send the runs to the Dask scheduler there "
                              "(tcp://HOST:8786, tls://…) instead of a local cluster")),
    ("--campaign-workers", dict(type=campaign_workers, metavar="K",
                                help="campaigns without --scheduler: K local Dask worker "
                                     "processes (default: one per CPU, per two CPUs for "
                                     "a target with a DUT process, 0 under pytest-xdist; "
                                     "0: in this process)")),
)
