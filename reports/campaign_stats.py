"""The statistics of a campaign: how sure a verdict is, from scipy.stats only.

Three questions, each answered by a library routine so that nothing here is a home-made
formula:

* *Where does a metric lie?* The median and a distribution-free confidence interval for
  it (``scipy.stats.quantile_test``), or for any other quantile; with too few runs for
  the asked confidence the bound is NaN, which never passes.
* *Does the limit hold?* The share of runs within it, with a one-sided Clopper–Pearson
  lower bound (``scipy.stats.binomtest(...).proportion_ci(method="exact")``): "≥ 90 % of
  runs pass, at 90 % confidence" holds when that bound is ≥ 0.90.
* *Does the proposed controller beat the baseline?* The gain of each draw (the same
  perturbed plant for both controllers: paired), and the t interval of its mean
  (``scipy.stats.ttest_1samp(...).confidence_interval``). HOLDS only when the whole
  interval is on the claimed side, FAILS when it is wholly on the other, otherwise
  INCONCLUSIVE — within noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HOLDS, FAILS, WITHIN_NOISE = "HOLDS", "FAILS", "INCONCLUSIVE"
#: the end of every campaign measurement's name: it judges many runs, not one
CAMPAIGN_SUFFIX = "[campaign]"


def is_campaign_measurement(name) -> bool:
    return str(name).endswith(CAMPAIGN_SUFFIX)


def _stats():
    import scipy.stats      # (imported on use: a report without a campaign needs no scipy)
    return scipy.stats


@dataclass(frozen=True)
class Distribution:
    """A metric across the runs of a campaign."""

    n: int
    median: float
    low: float              # confidence interval of the median
    high: float
    minimum: float
    maximum: float
    confidence: float

    def text(self, unit: str = "") -> str:
        u = f" {unit}" if unit else ""
        return (f"median {self.median:.4g}{u} ({self.confidence:.0%} CI {self.low:.4g} … "
                f"{self.high:.4g}; range {self.minimum:.4g} … {self.maximum:.4g}; "
                f"{self.n} runs)")


def finite(values) -> np.ndarray:
    a = np.asarray([v for v in values if v is not None], dtype=float)
    return a[np.isfinite(a)]


def quantile_interval(values, q: float, confidence: float) -> tuple[float, float]:
    """Two-sided ``confidence`` interval of the ``q`` quantile (order statistics; NaN
    where there are too few runs for it)."""
    x = finite(values)
    if len(x) == 0:
        return math.nan, math.nan
    ci = _stats().quantile_test(x, q=0.0, p=q).confidence_interval(confidence)
    return float(ci.low), float(ci.high)


def quantile_bound(values, q: float, confidence: float, upper: bool) -> float:
    """One-sided bound of the ``q`` quantile: ``upper`` — the quantile is below it with
    ``confidence`` (NaN when too few runs: the test cannot pass on it). A run without a
    value (it tripped, or never got there) counts as the worst there is — +∞ under an
    upper bound, −∞ under a lower one — so a trip is outside every limit here too."""
    worst = math.inf if upper else -math.inf
    x = np.asarray([v if v is not None and math.isfinite(v) else worst for v in values],
                   dtype=float)
    if len(x) == 0:
        return math.nan
    # (the hypothesised value ``q=`` of the test does not enter its confidence interval)
    res = _stats().quantile_test(x, q=0.0, p=q, alternative="less" if upper else "greater")
    ci = res.confidence_interval(confidence)
    return float(ci.high if upper else ci.low)


def distribution(values, confidence: float) -> Distribution:
    x = finite(values)
    if len(x) == 0:
        return Distribution(0, math.nan, math.nan, math.nan, math.nan, math.nan, confidence)
    low, high = quantile_interval(x, 0.5, confidence)
    return Distribution(n=len(x), median=float(np.median(x)), low=low, high=high,
                        minimum=float(x.min()), maximum=float(x.max()),
                        confidence=confidence)


@dataclass(frozen=True)
class PassRate:
    passed: int
    n: int
    lower_bound: float      # one-sided Clopper–Pearson, at ``confidence``
    confidence: float

    @property
    def share(self) -> float:
        return self.passed / self.n if self.n else math.nan


def pass_rate(passed: int, n: int, confidence: float) -> PassRate:
    """Share of ``n`` runs that passed, with its one-sided exact lower bound."""
    if n == 0:
        return PassRate(0, 0, math.nan, confidence)
    ci = _stats().binomtest(int(passed), int(n), alternative="greater").proportion_ci(
        confidence_level=confidence, method="exact")
    return PassRate(int(passed), int(n), float(ci.low), confidence)


def runs_needed(rate: float, confidence: float) -> int:
    """The fewest runs, all passing, whose Clopper–Pearson bound reaches ``rate``
    (what a report says when a campaign is too short to show it)."""
    return int(math.ceil(math.log(1 - confidence) / math.log(rate)))


@dataclass(frozen=True)
class Gain:
    """The paired gain of a proposed controller over a baseline, in %."""

    n: int
    mean_pct: float
    low_pct: float
    high_pct: float
    claim_pct: float        # the claim: gain > claim_pct
    confidence: float
    gains_pct: tuple        # per draw
    #: draws without a pair: only the baseline completed (the proposed controller
    #: tripped or stopped), only the proposed one, neither
    only_baseline: int = 0
    only_proposed: int = 0
    neither: int = 0

    @property
    def verdict(self) -> str:
        """On the paired draws; with none, FAILS when the baseline completed draws the
        proposed controller could not (it cannot be better where it does not finish),
        else no comparison: INCONCLUSIVE."""
        if self.n == 0 and self.only_baseline > 0:
            return FAILS
        if self.n < 2 or not (math.isfinite(self.low_pct) and math.isfinite(self.high_pct)):
            return WITHIN_NOISE
        if self.low_pct > self.claim_pct:
            # better on every paired draw's evidence, but not where it did not finish
            return WITHIN_NOISE if self.only_baseline else HOLDS
        if self.high_pct <= self.claim_pct:
            return FAILS
        return WITHIN_NOISE

    @property
    def half_width_pct(self) -> float:
        return (self.high_pct - self.low_pct) / 2

    def unpaired_text(self) -> str:
        parts = [f"{k} draw(s) {what}" for k, what in (
            (self.only_baseline, "where only the baseline completed"),
            (self.only_proposed, "where only the proposed controller completed"),
            (self.neither, "where neither completed")) if k]
        return "; ".join(parts)

    def text(self) -> str:
        unpaired = self.unpaired_text()
        if self.n == 0:
            core = f"no paired run: {unpaired or 'no draws'}"
            return (f"FAILS: {core}" if self.verdict == FAILS
                    else f"INCONCLUSIVE (no comparison: {core})")
        core = (f"gain {self.mean_pct:+.2f} ± {self.half_width_pct:.2f} % "
                f"({self.confidence:.0%} CI {self.low_pct:+.2f} … {self.high_pct:+.2f} %, "
                f"{self.n} paired runs; claim > {self.claim_pct:+g} %"
                + (f"; left out: {unpaired}" if unpaired else "") + ")")
        if self.verdict == WITHIN_NOISE and self.only_baseline and \
                self.low_pct > self.claim_pct:
            return (f"INCONCLUSIVE (the proposed controller did not finish "
                    f"{self.only_baseline} draw(s) the baseline finished: {core})")
        if self.verdict == WITHIN_NOISE:
            return f"INCONCLUSIVE (within noise: {core})"
        return f"{self.verdict}: {core}"


def paired_gain(proposed, baseline, confidence: float, claim_pct: float = 0.0) -> Gain:
    """Gain 100·(1 − proposed/baseline) per draw (lower metric = better), and the t
    interval of its mean. Draws where either value is missing or not finite are left
    out (a tripped run has no ITAE to compare)."""
    def ok(v):
        return v is not None and math.isfinite(v)

    pairs = [(p, b) for p, b in zip(proposed, baseline) if ok(p) and ok(b) and b != 0]
    unpaired = dict(only_baseline=sum(1 for p, b in zip(proposed, baseline)
                                      if not ok(p) and ok(b)),
                    only_proposed=sum(1 for p, b in zip(proposed, baseline)
                                      if ok(p) and not ok(b)),
                    neither=sum(1 for p, b in zip(proposed, baseline)
                                if not ok(p) and not ok(b)))
    g = np.array([100.0 * (1.0 - p / b) for p, b in pairs], dtype=float)
    if len(g) < 2:
        m = float(g[0]) if len(g) else math.nan
        return Gain(len(g), m, math.nan, math.nan, claim_pct, confidence, tuple(g.tolist()),
                    **unpaired)
    if np.ptp(g) == 0.0:            # every draw the same gain: no spread, exact interval
        low = high = float(g[0])
    else:
        ci = _stats().ttest_1samp(g, 0.0).confidence_interval(confidence)
        low, high = float(ci.low), float(ci.high)
    return Gain(len(g), float(g.mean()), low, high, claim_pct, confidence, tuple(g.tolist()),
                **unpaired)
