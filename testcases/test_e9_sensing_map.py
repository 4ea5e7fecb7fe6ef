"""E9 — sensing map (issue 16): E7 (Table 5's bench experiment) across the sensing chain,
to show where the paper's bench claim — the proposed controller 15.0 % better in position
ITAE than the conventional NMPSC (N = 4) — holds.

Axes: bus voltage {311, 540, 800 V} × encoder {2 500 lines, 17 bit, 20 bit} × the DUT's
speed estimator (difference, window N = 4, low-pass τ = 1 ms, observer bw = 1000 rad/s:
ControllerParams' defaults). Default grid (CI): E7's cell and one step along each axis
(311 V; 17 bit; window), 4 points × 3 controllers = 12 runs — measured 3.8 s on the model
target, 125–150 s emulated (2 cores); ``--full``: the whole grid, 36 points, 108 runs
(≈ 5 s of simulation on the model target, 46 s with logging and ``--sweep-workers 2``).
The report draws the gain as a heat map (reports/heatmap.py) with the paper's +15.0 %
marked.

Measured (model, full grid): the literal AAVE beats NMPSC only at 311 V / 2 500 lines /
difference (+0.3 %), the rising variant at 311 and 540 V with 2 500 lines and the
difference estimator (+2.3 %, +1.4 %); every other cell is worse (window, low-pass and
observer −5 … −26 %); +15 % is reached nowhere. At 800 V the proposed controllers trip
the 150 A over-current protection in every cell (NMPSC too, except with the difference
estimator), and with the observer at 540 V all three trip. These are single runs: as a campaign
(``hil run E9 --campaign 16 --full``, docs/experiments.md) the claim HOLDS in the
difference/2 500-line cells at 311 V for both proposed controllers (literal +0.5 ± 0.4 %)
and at 540 V for the rising variant; the literal AAVE in E7's cell, where the one run
above says −1.6 %, is within the noise over 16 draws (+0.5 ± 0.8 %) and HOLDS over 64
(+0.47 ± 0.33 %).
"""

import pytest

from hil.plan.experiments import E9_E7_CELL, get_experiment
from hil.targets.model import run_once

EXP = "E9"
CONTROLLERS = ("aave", "nmpsc", "aave-rising")
PAPER_GAIN = 100 * (1 - 2.323 / 2.734)


@pytest.fixture(scope="module")
def runs(hil_session):
    return hil_session.run(EXP, CONTROLLERS)


def gains(runs, controller):
    """point → gain in % over NMPSC (None where either run tripped or stopped).

    Only the runs of complete cells are read (``runs.get``): a known deviation rests on
    runs that really ran, and a tripped cell has no gain. The cells are picked by looking
    at the runs without reading them (``list.__iter__``)."""
    every = list(list.__iter__(runs))
    done = {(r.controller, r.point) for r in every if r.complete}
    out = {}
    for point in dict.fromkeys(r.point for r in every):
        if (controller, point) in done and ("nmpsc", point) in done:
            p, c = runs.get(controller=controller, point=point), \
                runs.get(controller="nmpsc", point=point)
            out[point] = 100 * (1 - p.metrics["itae_pos"] / c.metrics["itae_pos"])
        else:
            out[point] = None
    return out


def test_every_cell_ran(runs):
    points = {r.point for r in runs}
    assert E9_E7_CELL in points
    for r in runs:
        assert r.complete or r.trip, r.error
        assert r.control.sensing == "codes" and r.plant.timing.compute_delay_periods == 1


#: metrics of the host's or the link's timing, which differ from run to run
TIMING = ("host", "dut", "response", "lateness", "late")


def test_the_e7_cell_equals_e7(runs):
    """The cell with E7's chain (540 V, 2 500 lines, difference) is E7, bit for bit: the
    same plant and controller settings, switching sequence and metrics. E7 is run here
    in-process (model target, no log: E7's own file logs and measures E7; every target
    gives the model's record, tests/test_one_recorder.py) — 3 runs, ≈ 0.1 s."""
    e7 = get_experiment("E7")
    for ctrl in CONTROLLERS:
        a = runs.get(controller=ctrl, point=E9_E7_CELL)
        b = run_once(e7, e7.cases[0], e7.points()[0], ctrl)
        assert a.plant == b.plant and a.control == b.control
        assert a.switching_digest == b.switching_digest
        for k in set(a.metrics) | set(b.metrics):
            if not any(t in k for t in TIMING):
                va, vb = a.metrics.get(k), b.metrics.get(k)
                assert va == vb or (va != va and vb != vb), (ctrl, k, va, vb)


@pytest.mark.parametrize("controller", ["aave", "aave-rising"])
def test_gain_map_recorded(runs, measure, controller):
    """The gain of every cell as INFO, and where the claim (gain > 0) holds."""
    g = gains(runs, controller)
    for point, gain in g.items():
        if gain is not None:
            measure(f"itae_pos_improvement_pct[{point}]", gain, experiment=EXP,
                    controller=controller, run=runs.get(controller=controller, point=point),
                    unit="%", info=True)
    holds = sorted(p for p, v in g.items() if v is not None and v > 0)
    print(f"{controller}: claim holds in {len(holds)} of {len(g)} cells: {holds}")


@pytest.mark.known_deviation(
    "Table 5: the proposed controller 15.0 % better in position ITAE on the bench; across "
    "bus voltage, encoder and speed estimator no cell of this map reaches it")
@pytest.mark.parametrize("controller", ["aave", "aave-rising"])
def test_paper_gain_reached_in_some_cell(runs, claim, controller):
    g = {p: v for p, v in gains(runs, controller).items() if v is not None}
    best = max(g, key=g.get)
    claim(g[best] >= PAPER_GAIN,
          f"{controller}: best cell {best} {g[best]:+.1f} % (paper +{PAPER_GAIN:.1f} %)")
