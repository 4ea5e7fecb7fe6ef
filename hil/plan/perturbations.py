"""What a campaign varies between its runs, and the draw of one run.

A single run answers "did this controller meet the limit on *this* plant, *this* noise
seed, *this* integration step?". A campaign (``--campaign N``) asks it N times over
changes that must not matter, so that a verdict can say how sure it is
(:mod:`reports.campaign_stats`). Each change is declared here with its default and its
off switch (0, or ``substeps = []``); ``[campaign.perturbations]`` in the thresholds
file overrides them, so the signed thresholds file also names what was varied.

The draws are seeded: draw ``i`` of campaign seed ``s`` comes from
``numpy.random.default_rng(SeedSequence([s, i]))`` and nothing else, so the same
campaign twice (or on another machine, or half of it resumed) gives the same plans, and
a draw never depends on which worker ran the one before it.

Only the *true* plant changes: the controller's model stays the nameplate one (what a
drive's firmware is tuned with), exactly as on a bench where the next motor off the line
is within its tolerances.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from plant_rt.errors import ConfigError
from plant_rt.load import LoadTable

#: motor parameter → the MotorParams field it scales
TOLERANCE_FIELDS = {"rs": "rs_ohm", "ls": "ls_h", "psi_m": "psi_m_wb", "j": "j_kgm2",
                    "b": "b_nms"}
DISTRIBUTIONS = ("uniform", "normal")
#: the largest zero offset below one count (an offset of 1 would be the next edge)
_BELOW_ONE = float(np.nextafter(1.0, 0.0))


def _number(v) -> bool:
    """A finite real number (TOML's true is not one, nor inf or nan)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Perturbations:
    """The changes a campaign draws for each run; every default documented, every one
    switchable off (docs/scale-out.md lists them)."""

    #: Gaussian noise on the phase-current ADC (A, 1 σ); the seed is drawn per run.
    #: Acts only where the controller reads ADC codes (the realistic-sensing experiments).
    #: 0.05 A ≈ 2 LSB of the F2812's 12-bit ±50 A channel.
    noise_std_a: float = 0.05
    #: each load-step time moves by a uniform draw in ± this (s): when the step lands
    #: within the control period must not decide a verdict
    load_jitter_s: float = 1e-4
    #: plant parameter tolerances, ± % of nameplate (Rs, Ls, ψm, J, B)
    tolerance_pct: dict = field(default_factory=lambda: {
        "rs": 5.0, "ls": 5.0, "psi_m": 2.0, "j": 5.0, "b": 10.0})
    #: how a tolerance is drawn: "uniform" in ± pct, or "normal" with σ = pct / 3
    distribution: str = "uniform"
    #: RK4 sub-steps per period drawn from these (the integration must not matter);
    #: () keeps the experiment's own
    substeps: tuple = (10, 20)
    #: the encoder's zero offset within one count (``EncoderParams.zero_offset_counts``),
    #: drawn uniform in [0, this) counts: where the counter's edges lie against the
    #: rotor's angle at power-on (the only part of an initial rotor angle an incremental
    #: counter, which starts at 0, can see): the default 1.0 draws it over a whole count,
    #: so no verdict rests on where the edges happen to lie (over eight offsets E7's
    #: position ITAE moves by 1.6 % for AAVE, 3.9 % for NMPSC: more than the gain between
    #: them). Acts only where the controller reads counts.
    encoder_offset_counts: float = 1.0

    def __post_init__(self):
        if not (_number(self.noise_std_a) and 0 <= self.noise_std_a <= 10):
            raise ConfigError(f"perturbation noise_std_a = {self.noise_std_a!r} must be a "
                              "number 0 … 10 (A; 0 switches it off)")
        if not (_number(self.load_jitter_s) and 0 <= self.load_jitter_s <= 0.1):
            raise ConfigError(f"perturbation load_jitter_s = {self.load_jitter_s!r} must be "
                              "0 … 0.1 s (0 switches it off)")
        if not (_number(self.encoder_offset_counts) and 0 <= self.encoder_offset_counts <= 1):
            raise ConfigError(f"perturbation encoder_offset_counts = "
                              f"{self.encoder_offset_counts!r} must be 0 … 1 (counts; 0 "
                              "switches it off, 1 draws over a whole count)")
        if not isinstance(self.tolerance_pct, dict):
            raise ConfigError(f"perturbation tolerance_pct = {self.tolerance_pct!r} must be a "
                              "table (rs = 5.0, …)")
        if not isinstance(self.substeps, tuple):
            raise ConfigError(f"perturbation substeps = {self.substeps!r} must be a list of "
                              "integers ([10, 20]; [] keeps the experiment's)")
        if self.distribution not in DISTRIBUTIONS:
            raise ConfigError(f"perturbation distribution = {self.distribution!r}: use one of "
                              f"{', '.join(DISTRIBUTIONS)}")
        for name, pct in self.tolerance_pct.items():
            if name not in TOLERANCE_FIELDS:
                raise ConfigError(f"perturbation tolerance_pct.{name}: unknown parameter; "
                                  f"known are {', '.join(TOLERANCE_FIELDS)}")
            if not (_number(pct) and 0 <= pct < 50):
                raise ConfigError(f"perturbation tolerance_pct.{name} = {pct!r} must be "
                                  "0 … 50 (% of nameplate; 0 switches it off)")
        for n in self.substeps:
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1000:
                raise ConfigError(f"perturbation substeps = {list(self.substeps)!r}: each "
                                  "must be an integer 1 … 1000 ([] keeps the experiment's)")

    @classmethod
    def from_table(cls, table: dict, where: str) -> "Perturbations":
        """``[campaign.perturbations]`` of a thresholds file; unknown keys are errors
        that name the file."""
        known = {f.name for f in fields(cls)}
        unknown = set(table) - known
        if unknown:
            raise ConfigError(f"{where}: [campaign.perturbations] has unknown key(s) "
                              f"{', '.join(sorted(unknown))}; known are "
                              f"{', '.join(sorted(known))}")
        kw = dict(table)
        if "tolerance_pct" in kw:
            if not isinstance(kw["tolerance_pct"], dict):
                raise ConfigError(f"{where}: [campaign.perturbations] tolerance_pct must be "
                                  "a table (rs = 5.0, …)")
            kw["tolerance_pct"] = {**cls().tolerance_pct, **kw["tolerance_pct"]}
        if "substeps" in kw:
            kw["substeps"] = tuple(kw["substeps"]) if isinstance(kw["substeps"], list) \
                else kw["substeps"]
        try:
            return cls(**kw)
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from None

    def describe(self) -> dict:
        """JSON-ready, for the run logs and the campaign record."""
        return {**asdict(self), "substeps": list(self.substeps)}


@dataclass(frozen=True)
class Draw:
    """What one run of a campaign got: its index and the values drawn for it."""

    index: int
    noise_seed: int
    load_shift_s: float
    ratios: dict            # "rs" → true / nameplate
    substeps: int | None
    encoder_offset_counts: float = 0.0

    def describe(self) -> dict:
        return asdict(self)


def draw(perturbations: Perturbations, campaign_seed: int, index: int) -> Draw:
    """Draw ``index`` of a campaign: a function of (seed, index, perturbations) only."""
    rng = np.random.default_rng(np.random.SeedSequence([int(campaign_seed), int(index)]))
    noise_seed = int(rng.integers(0, 2**32))
    shift = float(rng.uniform(-1.0, 1.0)) * perturbations.load_jitter_s
    ratios = {}
    for name in TOLERANCE_FIELDS:                    # a fixed order: the draw is stable
        u = float(rng.uniform(-1.0, 1.0)) if perturbations.distribution == "uniform" \
            else float(np.clip(rng.normal(0.0, 1.0 / 3.0), -1.0, 1.0))
        pct = perturbations.tolerance_pct.get(name, 0.0)
        ratios[name] = 1.0 + u * pct / 100.0
    k = int(rng.integers(0, len(perturbations.substeps))) if perturbations.substeps else None
    # drawn last and always, so that switching it on or off leaves every other draw as
    # it was (campaigns measured before it existed keep their plants)
    u = float(rng.uniform(0.0, 1.0))
    return Draw(index=index, noise_seed=noise_seed, load_shift_s=shift, ratios=ratios,
                substeps=perturbations.substeps[k] if k is not None else None,
                encoder_offset_counts=min(u * perturbations.encoder_offset_counts,
                                          _BELOW_ONE))


def shifted_load(load: LoadTable, shift_s: float, end_s: float) -> LoadTable:
    """The load schedule with every event after t = 0 moved by ``shift_s`` (kept within
    the run: a step never moves before 0 or past the end)."""
    if shift_s == 0.0:
        return load
    times = tuple(t if t == 0.0 else min(max(t + shift_s, 0.0), end_s)
                  for t in load.times_s)
    return replace(load, times_s=times)


def perturbed(plan, d: Draw, perturbations: Perturbations):
    """``plan`` with the true plant and the load of draw ``d``; the controller's model,
    the reference and the labels are the plan's own."""
    plant = plan.plant
    motor = plant.motor.scaled(**d.ratios)
    adc = replace(plant.adc, noise_std_a=perturbations.noise_std_a) \
        if perturbations.noise_std_a > 0 and plant.adc.noise_std_a == 0 else plant.adc
    encoder = replace(plant.encoder, zero_offset_counts=d.encoder_offset_counts) \
        if d.encoder_offset_counts else plant.encoder
    plant = replace(plant, motor=motor, adc=adc, encoder=encoder, seed=d.noise_seed,
                    substeps=d.substeps or plant.substeps)
    load = shifted_load(plan.case.load, d.load_shift_s, plan.experiment.duration_s)
    case = replace(plan.case, load=load) if load is not plan.case.load else plan.case
    if not all(math.isfinite(v) for v in d.ratios.values()):
        raise ConfigError(f"draw {d.index}: a tolerance ratio is not finite ({d.ratios})")
    return replace(plan, plant=plant, case=case, draw=d)
