"""E9's gain heat map (reports/heatmap.py) from run records alone: cells, trips, the
claim's cells, the paper's gain marked, and the section of a rendered page."""

import ast
from pathlib import Path

from reports import heatmap
from runrecord.reader import RunRecord

SPEC = {"metric": "itae_pos", "baseline": "nmpsc", "rows": ["vdc", "encoder"],
        "cols": "speed", "paper_gain_pct": 15.03, "paper_note": "Table 5", "claim": "gain > 0"}


def rec(point, ctrl, itae, complete=True, trip=None):
    return RunRecord(path=f"{point}-{ctrl}.mcap",
                     meta={"experiment": "E9", "point": point, "controller": ctrl,
                           "report": {"plot": "sweep", "heatmap": SPEC},
                           "started_utc": "2026-12-15T06:00:00+00:00"},
                     result={"complete": complete, "trip": trip, "metrics": {"itae_pos": itae}})


def runs():
    out = []
    for point, a, c in (("vdc=311V,encoder=2500 lines,speed=difference", 0.62, 0.64),
                        ("vdc=540V,encoder=2500 lines,speed=difference", 0.66, 0.64),
                        ("vdc=540V,encoder=2500 lines,speed=window", 0.50, 0.64)):
        out += [rec(point, "aave", a), rec(point, "nmpsc", c)]
    out += [rec("vdc=800V,encoder=17 bit,speed=difference", "aave", 0.0, False, "over-current"),
            rec("vdc=800V,encoder=17 bit,speed=difference", "nmpsc", 0.6)]
    return out


def test_cells_are_the_gain_over_the_baseline():
    (m,) = heatmap.gain_maps(runs(), SPEC)
    assert m.controller == "aave" and m.baseline == "nmpsc"
    assert m.rows == ["311V · 2500 lines", "540V · 2500 lines", "800V · 17 bit"]
    assert m.cols == ["difference", "window"]
    assert abs(m.cells[("311V · 2500 lines", "difference")].gain - 100 * (1 - 0.62 / 0.64)) < 1e-12
    assert m.cells[("540V · 2500 lines", "difference")].gain < 0
    assert m.cells[("800V · 17 bit", "difference")].why == "trip (aave)"
    assert m.cells[("311V · 2500 lines", "window")].why == "not run"
    assert {(c.row, c.col) for c in m.holds} == {("311V · 2500 lines", "difference"),
                                                  ("540V · 2500 lines", "window")}


def test_svg_marks_the_paper_gain_and_the_claims_cells():
    (m,) = heatmap.gain_maps(runs(), SPEC)
    text = heatmap.heatmap_svg(m, "E9 <map>")
    assert "&lt;map&gt;" in text and "<map>" not in text          # escaped
    assert text.count('class="cell holds"') == 2 and 'class="paper"' in text
    assert "paper +15.0 %" in text and "+21.9 % ★" in text       # 1 − 0.50/0.64 ≥ 15 %
    assert "trip (aave)" in text and "not run" in text


def test_rows_and_columns_in_the_order_the_logs_give():
    spec = dict(SPEC, rows_order=["800V · 17 bit", "540V · 2500 lines"],
                cols_order=["window", "difference"])
    (m,) = heatmap.gain_maps(runs(), spec)
    assert m.rows == ["800V · 17 bit", "540V · 2500 lines", "311V · 2500 lines"]
    assert m.cols == ["window", "difference"]


def test_no_spec_no_map_and_the_page_shows_it():
    plain = [RunRecord(path="x", meta={"point": "kp=1", "controller": "aave"}, result={})]
    assert heatmap.heatmap_plots("E4", plain) is None
    plots = heatmap.heatmap_plots("E9", runs())
    assert len(plots.figures) == 1 and "holds in 2 of 6 cells" in plots.figures[0].caption


def test_reports_never_import_hil():
    tree = ast.parse((Path(heatmap.__file__)).read_text())
    names = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)] + \
            [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not any(n == "hil" or n.startswith("hil.") for n in names)


def test_a_campaign_s_map_shows_each_cell_s_interval_and_verdict():
    """Cells from a campaign record's gains: HOLDS outlined, within the noise dashed,
    a cell whose proposed controller tripped in every draw says so."""
    def gain(point, mean, low, high, verdict, n=16, **extra):
        return {"point": point, "proposed": "aave", "baseline": "nmpsc",
                "metric": "itae_pos", "mean_pct": mean, "low_pct": low, "high_pct": high,
                "n": n, "verdict": verdict, **extra}
    gains = [gain("vdc=311V,encoder=2500 lines,speed=difference", 0.6, 0.2, 1.0, "HOLDS"),
             gain("vdc=540V,encoder=2500 lines,speed=difference", 0.4, -0.3, 1.1,
                  "INCONCLUSIVE"),
             gain("vdc=540V,encoder=2500 lines,speed=window", -12.5, -13.3, -11.7, "FAILS"),
             gain("vdc=800V,encoder=17 bit,speed=difference", float("nan"), float("nan"),
                  float("nan"), "FAILS", n=0, only_baseline=16)]
    (m,) = heatmap.campaign_maps(gains, SPEC)
    assert m.cells[("311V · 2500 lines", "difference")].half_width == 0.4
    assert [(c.row, c.col) for c in m.holds] == [("311V · 2500 lines", "difference")]
    assert m.count("FAILS") == 2 and m.count("FAILS", False) == 1
    assert m.count("INCONCLUSIVE", True) == 1
    assert m.cells[("800V · 17 bit", "difference")].why == "aave trips"
    text = heatmap.heatmap_svg(m, "E9 campaign")
    assert text.count('class="cell holds"') == 1 and text.count('class="cell noise"') == 1
    assert "+0.6 ± 0.4 %" in text and "-12.5 ± 0.8 %" in text and "aave trips" in text
    assert "within the noise" in text
