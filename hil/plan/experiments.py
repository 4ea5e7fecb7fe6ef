"""The paper's experiments E1–E8 (docs/experiments.md) as data, shared by tests, CLI and reports.

Experiments with an X id (X1 …) are not in the paper: checks in its spirit, on its
setup, for what it does not publish (X1: step response). E9 (sensing map, issue 16) is
E7 across sensing chains: where the paper's bench claim holds.

Each experiment fixes the reference, load, duration, controller tuning, sensing
regime and the paper's reference values. Sweeps (E3–E6, E8) list their points;
``coarse`` grids keep CI fast, ``full`` grids are the paper's figures.

Assumptions where the paper is silent are written next to the value and in
docs/experiments.md (e.g. E7's reference and E6's load level).
"""

from __future__ import annotations

import re

from dataclasses import dataclass, field

from plant_rt.errors import ConfigError
from plant_rt.load import LoadTable, no_load, step_load

from hil.plan.references import ConstantReference, RampReference, SineReference
from hil.plan.step_references import PositionStepReference

SENSING_REGIMES = {
    "ideal": "true state, no delays (the paper's simulation)",
    "realistic": "encoder counts + speed from count differences + 12-bit ADC codes, "
                 "one-period computation delay (what the DSP sees)",
}


@dataclass(frozen=True)
class Case:
    """One reference/load combination of an experiment (E2 has a + and a − ramp)."""

    label: str
    reference: object
    load: LoadTable = field(default_factory=no_load)
    #: plant faults injected in this case's runs (plant_rt/faults.py; the F experiments)
    faults: tuple = ()


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: controller-setting overrides and model/true parameter ratios."""

    label: str
    settings: tuple = ()        # (("lambda_omega", 0.6), ...) → ControllerParams fields;
                                # a "controller" entry pins the point to one controller
    mismatch: tuple = ()        # (("rs", 10.0), ...) → MotorParams.scaled ratios
    chain: tuple = ()           # (("vdc_v", 800.0), ...) → sensing chain (hil/plan/sensing_chain.py)

    @property
    def settings_dict(self) -> dict:
        return dict(self.settings)

    @property
    def mismatch_dict(self) -> dict:
        return dict(self.mismatch)


@dataclass(frozen=True)
class PaperValue:
    """A number the paper reports, kept visible in reports beside ours."""

    metric: str
    proposed: float | None
    conventional: float | None
    unit: str
    note: str = ""


@dataclass(frozen=True)
class Experiment:
    id: str
    title: str
    summary: str                                  # one line, shown by `hil run --help`
    figure: str                                   # where in the paper
    duration_s: float
    cases: tuple
    settings: tuple = ()                          # ControllerParams overrides for all runs
    sensing: str = "ideal"
    #: sensing-chain settings of every run (hil/plan/sensing_chain.py), after ``sensing``'s
    chain: tuple = ()
    controllers: tuple = ("aave", "nmpsc")        # proposed first, then the baseline
    steady_after_s: float = 0.1                   # static error / stiffness window start
    sweep: tuple = ()                             # coarse sweep points
    sweep_full: tuple = ()                        # the paper's grid (--full)
    paper: tuple = ()
    #: how the report shows it: "time_series" (one point per controller) or "sweep"
    report_plot: str = "sweep"
    #: result metrics of the sweep figures
    report_metrics: tuple = ("itae_pos",)
    #: a heat map of the gain over the baseline, cells from the point labels' parts
    #: (reports/heatmap.py), as (key, value) pairs; (): none
    report_heatmap: tuple = ()

    def points(self, full: bool = False) -> tuple:
        """Sweep points to run; a non-sweep experiment has one nominal point."""
        if full and self.sweep_full:
            return self.sweep_full
        return self.sweep or (SweepPoint("nominal"),)


def _grid(name_a, values_a, name_b, values_b):
    return tuple(SweepPoint(f"{name_a}={a:g},{name_b}={b:g}", ((name_a, a), (name_b, b)))
                 for a in values_a for b in values_b)


E1_SINE = SineReference(amplitude_rad=10.0, frequency_hz=5.0)
TABLE4_PAIRS = ((1, 1), (1, 0.6), (1, 0.2), (0.6, 1), (0.6, 0.6), (0.6, 0.2),
                (0.2, 1), (0.2, 0.6), (0.2, 0.2))
PAPER_E1 = (
    PaperValue("itae_pos", 0.7771, 0.9499, "rad·s²", "Table 2"),
    PaperValue("itae_speed", 7.931, 10.73, "rad/s·s²", "Table 2; not reproducible under "
               "the conventions of docs/conventions.md — reference only"),
    PaperValue("max_delay_s", 0.004, 0.0042, "s", "Table 2 (≈)"),
    PaperValue("max_static_error_rad", 1.0, 1.2, "rad", "Table 2 (≈)"),
    PaperValue("horizon_convergence_s", 0.022, None, "s", "Fig. 6: P reaches 1 at ≈ 22 ms"),
    PaperValue("itae_pos_improvement_pct", 100 * (1 - 0.7771 / 0.9499), None, "%",
               "Table 2: 1 − 0.7771 / 0.9499"),
)

EXPERIMENTS: dict[str, Experiment] = {}


def _add(e: Experiment) -> None:
    EXPERIMENTS[e.id] = e


_add(Experiment(
    report_plot="time_series",
    id="E1", title="Sine tracking", figure="Fig. 6, Table 2",
    summary="θ* = 10·sin(2π·5t) rad for 1.5 s, N2 = 100, λω = 1, λi = 0.5, ideal sensing",
    duration_s=1.5, cases=(Case("sine", E1_SINE),), settings=(("n2", 100),),
    paper=PAPER_E1))

_add(Experiment(
    report_plot="time_series",
    id="E2", title="Ramps with a load step", figure="Fig. 7, Table 3",
    summary="θ* = ±200·t rad for 0.8 s with a 3 N·m load step at 0.3 s, N2 = 100, ideal",
    duration_s=0.8, settings=(("n2", 100),),
    cases=(Case("+", RampReference(200.0), step_load(0.3, 3.0)),
           Case("-", RampReference(-200.0), step_load(0.3, 3.0))),
    paper=(PaperValue("itae_pos[+]", 0.2241, 0.232, "rad·s²", "Table 3"),
           PaperValue("itae_pos[-]", 0.2171, 0.213, "rad·s²", "Table 3"),
           PaperValue("itae_speed[+]", 1.982, 2.15, "rad/s·s²", "Table 3, reference only"),
           PaperValue("itae_speed[-]", 1.718, 1.504, "rad/s·s²", "Table 3, reference only"))
          + tuple(PaperValue(f"in_band_fraction[load step {c}]", 1.0, None, "",
                             "implied, not printed: Fig. 7 states no band, so the band is "
                             "the proposed controller's Table 2 accuracy under the same "
                             "ideal sensing (max static error ≈ 1 rad, max delay ≈ 4 ms, "
                             "+ 10 %); Table 2's figures are maxima, so the band holds at "
                             "every instant (share 1)")
                  for c in "+-")))

_add(Experiment(
    id="E3", title="Weighting-factor sensitivity", figure="Fig. 8",
    summary="E1 swept over λω × λi; spread of position ITAE (proposed vs conventional)",
    duration_s=1.5, cases=(Case("sine", E1_SINE),), settings=(("n2", 100),),
    sweep=_grid("lambda_omega", (0.2, 0.6, 1.0), "lambda_i", (0.2, 0.6, 1.0)),
    sweep_full=_grid("lambda_omega", tuple(round(0.1 * i, 1) for i in range(1, 11)),
                     "lambda_i", tuple(round(0.1 * i, 1) for i in range(1, 11))),
    paper=(PaperValue("itae_pos_variation_pct", 35.876, 63.456, "%", "Fig. 8"),
           PaperValue("itae_pos_mean", 0.0902, 0.1112, "rad·s²",
                      "Fig. 8; the paper's sweep window is not stated — reference only"))))

_add(Experiment(
    report_metrics=("itae_pos", "max_delay_s"),
    id="E4", title="Position-gain sweep", figure="Fig. 9",
    summary="E1 swept over Kp = 150 … 400; ITAE and max delay fall as Kp rises",
    duration_s=1.5, cases=(Case("sine", E1_SINE),), settings=(("n2", 100),),
    sweep=tuple(SweepPoint(f"kp={k}", (("kp", float(k)),)) for k in (150, 250, 300, 400)),
    sweep_full=tuple(SweepPoint(f"kp={k}", (("kp", float(k)),)) for k in range(150, 401, 25)),
    paper=(PaperValue("trend", None, None, "", "ITAE and max delay decrease with Kp"),)))

_MISMATCH_COARSE = (("rs", (0.1, 10.0, 50.0)), ("ls", (0.1, 10.0, 1000.0)),
                    ("psi_m", (0.1, 5.0, 25.0)))
_MISMATCH_FULL = (("rs", (0.1, 0.5, 2.0, 5.0, 10.0, 20.0, 50.0)),
                  ("ls", (0.1, 0.5, 2.0, 10.0, 100.0, 1000.0)),
                  ("psi_m", (0.1, 0.5, 2.0, 5.0, 10.0, 25.0)))


def _mismatch(grid):
    return tuple(SweepPoint(f"{name}_model/true={r:g}", mismatch=((name, r),))
                 for name, ratios in grid for r in ratios)


_add(Experiment(
    report_metrics=("itae_pos", "max_static_error_rad"),
    id="E5", title="Parameter mismatch", figure="Fig. 10",
    summary="E1 with the controller's Rs, Ls, ψm scaled 0.1…50, 0.1…1000, 0.1…25 × true",
    duration_s=1.5, cases=(Case("sine", E1_SINE),), settings=(("n2", 100),),
    sweep=_mismatch(_MISMATCH_COARSE), sweep_full=_mismatch(_MISMATCH_FULL),
    paper=(PaperValue("stable", None, None, "", "stable over the whole ranges"),)))

_add(Experiment(
    report_metrics=("servo_stiffness", "itae_pos"),
    id="E6", title="Servo stiffness", figure="Fig. 11, Table 4",
    summary="hold θ* = 0, 2 N·m load step at 0.05 s; K = |T_L/Δθ| per λω/λi pair",
    duration_s=0.3, steady_after_s=0.15,
    cases=(Case("hold", ConstantReference(0.0), step_load(0.05, 2.0)),),
    settings=(("n2", 100),),
    sweep=tuple(SweepPoint(f"lambda_omega={a:g},lambda_i={b:g}",
                           (("lambda_omega", float(a)), ("lambda_i", float(b))))
                for a, b in TABLE4_PAIRS),
    paper=tuple(PaperValue(f"servo_stiffness[lambda_omega={a:g},lambda_i={b:g}]", v, c,
                           "N·m/rad", "Table 4 (average)")
                for (a, b), v, c in zip(TABLE4_PAIRS,
                                        (31.6162, 65.3566, 105.8032, 37.1100, 31.6480,
                                         50.7884, 6.5644, 14.5511, 31.6480),
                                        (18.3050,) + (None,) * 8))
          + (PaperValue("stiffness_gain_pct", 42.102, None, "%",
                        "Sec. 4: servo stiffness +42.102 % at λω = λi = 1"),
             PaperValue("constant_fraction[lambda_omega=1,lambda_i=1]", 1.0, None, "",
                        "implied, not printed: Table 4's 31.6162 N·m/rad lets θ deflect "
                        "T_L/K = 0.0633 rad under the (assumed) 2 N·m; a position that "
                        "holds stays within that of its mean the whole loaded window "
                        "(share 1)"))))

_add(Experiment(
    report_plot="time_series",
    id="E7", title="Bench experiment, 3 cycles", figure="Figs 13–16, Table 5",
    summary="3 cycles of θ* = 10·sin(2π·1t) rad, N2 = 4, 2 N·m load step at 1.5 s, "
            "realistic sensing and delays",
    duration_s=3.0, sensing="realistic", steady_after_s=0.1,
    cases=(Case("sine", SineReference(10.0, 1.0), step_load(1.5, 2.0)),),
    settings=(("n2", 4),),
    paper=(PaperValue("itae_pos", 2.323, 2.734, "rad·s²", "Table 5"),
           PaperValue("max_speed_rpm", 117.937, 158.665, "rpm", "Table 5"),
           PaperValue("max_static_error_rad", 0.366, 0.408, "rad", "Table 5"),
           PaperValue("mean_horizon", 2.973, 3.0, "", "Table 5"),
           PaperValue("max_delay_s", 0.040, 0.052, "s", "Table 5"),
           PaperValue("itae_pos_improvement_pct", 15.033, None, "%",
                      "Table 5: position ITAE −15.033 %"))))

_add(Experiment(
    report_plot="time_series",
    id="E8", title="Controller loop time", figure="Sec. 5.2",
    summary="per-period loop time: MPSC, NMPSC (N = 3), AAVE (N2 = 4) on the E7 setup",
    duration_s=3.0, sensing="realistic", controllers=("mpsc", "nmpsc", "aave"),
    cases=(Case("sine", SineReference(10.0, 1.0), step_load(1.5, 2.0)),),
    sweep=(SweepPoint("mpsc", (("controller", "mpsc"), ("n2", 1))),
           SweepPoint("nmpsc N=3", (("controller", "nmpsc"), ("n2", 3))),
           SweepPoint("aave N2=4", (("controller", "aave"), ("n2", 4)))),
    paper=(PaperValue("loop_time_f2812_max_us[mpsc]", None, 25.0, "µs", "Sec. 5.2"),
           PaperValue("loop_time_f2812_max_us[nmpsc N=3]", None, 65.0, "µs", "Sec. 5.2"),
           PaperValue("loop_time_f2812_max_us[aave N2=4]", 85.0, None, "µs", "Sec. 5.2"),
           PaperValue("loop_time_f2812_mean_us[aave N2=4]", 64.415, None, "µs", "Sec. 5.2"),
           PaperValue("loop_time_dut_max_us", 85.0, None, "µs",
                      "Sec. 5.2: AAVE (N2 = 4) on the F2812 board"))))


#: E9's axes: E7 across the sensing chain (issue 16). Bus voltages: 311 V (a 220 V mains
#: rectified), 540 V (the paper's simulation, E7), 800 V (the paper's inverter rating);
#: encoders: a 2 500-line incremental (E7's 10 000 counts/rev) and 17- / 20-bit absolute
#: ones; estimators with their ControllerParams defaults (N = 4, τ = 1 ms, bw = 1000 rad/s),
#: fixed before any E9 run
E9_VDC = (311.0, 540.0, 800.0)
E9_ENCODERS = (("2500 lines", ("encoder_lines", 2500)), ("17 bit", ("encoder_bits", 17)),
               ("20 bit", ("encoder_bits", 20)))
E9_ESTIMATORS = ("difference", "window", "lowpass", "observer")


def _e9_point(v, enc, est):
    chain = dict(E9_ENCODERS)[enc]
    return SweepPoint(f"vdc={v:g}V,encoder={enc},speed={est}", (("speed_estimator", est),),
                      chain=(("vdc_v", v), chain))


def _sensing_map(estimators):
    return tuple(_e9_point(v, enc, est) for v in E9_VDC for enc, _ in E9_ENCODERS
                 for est in estimators)


#: the default (CI) grid: E7's cell and one step from it along each axis that completes
#: (311 V; 17 bit; window) — 4 points × 3 controllers = 12 runs (≈ 1 s on the model
#: target, ≈ 2 min emulated). 800 V and the observer at 540 V trip the over-current
#: protection (the full map shows it), and a tripped run makes a session's report FAIL,
#: so they are in the --full grid only
E9_COARSE = (_e9_point(540.0, "2500 lines", "difference"),
             _e9_point(311.0, "2500 lines", "difference"),
             _e9_point(540.0, "17 bit", "difference"),
             _e9_point(540.0, "2500 lines", "window"))


#: the E9 cell with E7's chain (540 V, 2 500 lines, difference)
E9_E7_CELL = "vdc=540V,encoder=2500 lines,speed=difference"

_add(Experiment(
    id="E9", title="Sensing map", figure="Table 5 across sensing chains (not in the paper)",
    summary="E7 across bus voltage {311, 540, 800 V} × encoder {2500 lines, 17, 20 bit} × "
            "speed estimator: position-ITAE gain of the proposed controllers over NMPSC N = 4",
    duration_s=3.0, sensing="realistic", steady_after_s=0.1,
    cases=(Case("sine", SineReference(10.0, 1.0), step_load(1.5, 2.0)),),
    settings=(("n2", 4),), controllers=("aave", "nmpsc", "aave-rising"),
    sweep=E9_COARSE, sweep_full=_sensing_map(E9_ESTIMATORS),
    report_metrics=("itae_pos",),
    report_heatmap=(("metric", "itae_pos"), ("baseline", "nmpsc"), ("rows", ("vdc", "encoder")),
                    ("cols", "speed"), ("paper_gain_pct", 100 * (1 - 2.323 / 2.734)),
                    ("rows_order", tuple(f"{v:g}V · {enc}" for v in E9_VDC
                                         for enc, _ in E9_ENCODERS)),
                    ("cols_order", E9_ESTIMATORS),
                    ("paper_note", "Table 5: position ITAE 2.323 vs 2.734 rad·s² (+15.0 %)"),
                    ("claim", "the proposed controller's position ITAE is below the "
                              "conventional NMPSC's (gain > 0)")),
    paper=(PaperValue("itae_pos_improvement_pct", 100 * (1 - 2.323 / 2.734), None, "%",
                      "Table 5 (E7's chain unknown: a reference for every cell)"),)))


#: X1's position step: 0 → 1 rad at 10 ms. Its first speed demand Kp·Δθ = 300 rad/s
#: stays within what E1 asks (peak θ̇* = 10·2π·5 = 314 rad/s)
X1_STEP = PositionStepReference(final_rad=1.0, t_step_s=0.01)

_add(Experiment(
    report_plot="time_series",
    id="X1", title="Step response", figure="not in the paper; its claims: Table 2",
    summary="θ* steps 0 → 1 rad at 10 ms, 0.2 s, N2 = 4, ideal sensing: overshoot and "
            "settling time, proposed vs conventional",
    duration_s=0.2, settings=(("n2", 4),),
    # N2 = 4, the paper's bench horizon (E7, E8): with the simulation's N2 = 100 neither
    # controller leaves standstill on a position step — every active vector held over
    # the 100-period prediction overshoots ω* so far that V0 is the cheapest, and P
    # cannot fall while ω = 0 (docs/experiments.md)
    cases=(Case("position step", X1_STEP),)))


def paper_value(experiment: str, name: str, controller: str) -> float | None:
    """The paper's number for measurement ``name`` of ``controller`` in ``experiment``.

    The one source of paper values: the experiment's ``paper`` table; the controller's
    role (registry) picks the proposed or the conventional column.
    """
    from dsp_sim.controllers.registry import CONTROLLERS, PROPOSED
    exp = EXPERIMENTS.get(experiment)
    row = next((p for p in exp.paper if p.metric == name), None) if exp else None
    if row is None or controller not in CONTROLLERS:
        return None
    return row.proposed if CONTROLLERS[controller].role == PROPOSED else row.conventional


#: an id of one's own: a letter, then letters, digits or "_" (upper case), as E1 … X1
_ID = re.compile(r"[A-Z][A-Z0-9_]{0,23}")


def register(exp: Experiment) -> Experiment:
    """Declare an experiment of your own, next to the tests that run it: in a
    ``conftest.py`` of your test cases (pytest imports it before it checks the thresholds
    file) or a module both it and ``hil run --experiments FILE`` import. It is then an
    experiment like ours: ``hil_session.run("X2")``, its limits in your thresholds file,
    ``hil run X2``, its section in the report (docs/writing-test-cases.md, §7).

    Registering the same experiment again (a module imported twice) is harmless; another
    experiment under a taken id is an error naming both.
    """
    if not isinstance(exp, Experiment):
        raise ConfigError(f"register({exp!r}): an Experiment is needed "
                          "(hil.plan.experiments.Experiment)")
    if not _ID.fullmatch(exp.id):
        raise ConfigError(f"experiment id {exp.id!r}: a capital letter, then capital "
                          "letters, digits or _ (e.g. X2), at most 24 characters")
    taken = EXPERIMENTS.get(exp.id)
    if taken is not None and taken != exp:
        raise ConfigError(f"experiment id {exp.id} is taken ({taken.title!r}); give "
                          f"{exp.title!r} another id (E1 … E9 are the paper's)")
    EXPERIMENTS[exp.id] = exp
    return exp


def get_experiment(name: str) -> Experiment:
    """Look an experiment up by id (case-insensitive); the error lists the valid ids."""
    key = str(name).strip().upper()
    if key not in EXPERIMENTS:
        raise ConfigError(f"unknown experiment {name!r}: choose one of "
                          f"{', '.join(EXPERIMENTS)}")
    return EXPERIMENTS[key]

