"""Failed signal checks get their plot in the report (reports.attachments): a FAIL with an
attachment shows an inline <svg> with the band, a PASS (or INFO) does not; an expected
failure is drawn and marked; an attachment the page cannot draw says why."""

from __future__ import annotations

import dataclasses
import re

import pytest

from hil.plan.experiments import EXPERIMENTS
from hil.run.log_run import run_meta
from hil.run.signals import in_band, step_info
from hil.targets.model import run_once
from reports import build_report
from reports.attachments import failed_checks
from runrecord import RunLog, read_run
from runrecord.measurements import Limit, Measurement

from helpers import HtmlBalance


def _log(path, r, exp, measurements):
    meta = run_meta(exp, case=r.case, point=r.point, controller=r.controller,
                    target=r.target, timing=r.timing, link=r.link, dut=r.dut, plant=r.plant,
                    control=r.control, extra={"session": "attachments", "test": "t"})
    log = RunLog(path, meta)
    log.write_blocks(dict(r.data), len(r.data["time_s"]), r.plant.ts_s)
    for m in measurements:
        log.measurement(m)
    log.finish({"complete": r.complete, "periods": r.periods_done,
                "periods_planned": r.periods_planned, "metrics": r.metrics})
    return path


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    root = tmp_path_factory.mktemp("attachments")
    e2 = dataclasses.replace(EXPERIMENTS["E2"], duration_s=0.35)
    r = run_once(e2, e2.cases[0], e2.points()[0], "aave")
    d = r.data
    t, theta, ref = d["time_s"], d["theta_rad"], d["theta_ref_rad"]
    wide = in_band(t, theta, ref, abs_tol=1.1, time_tol_s=0.0044, window=(0.3, 0.35))
    tight = in_band(t, theta, ref, abs_tol=0.01, window=(0.3, 0.35))
    step = step_info(t, d["omega_rad_s"], 0.0, 200.0, 0.0)

    def meas(name, value, limit, att, **kw):
        return Measurement(name, value, "", limit, experiment="E2", controller="aave",
                           why="test", attachment=att, **kw)

    ms = [meas("in_band_fraction[wide]", wide.value, Limit(low=0.5),
               wide.plot_data("θ", "rad")),
          meas("in_band_fraction[tight]", tight.value, Limit(low=0.99),
               tight.plot_data("θ", "rad")),
          meas("in_band_fraction[info]", tight.value, None, tight.plot_data("θ", "rad")),
          meas("overshoot_pct[start]", step.overshoot_pct, Limit(high=-1.0),
               step.plot_data("ω", "rad/s", figure="overshoot_pct"), expected_fail=True),
          meas("in_band_fraction[odd]", 0.0, Limit(low=1.0),
               {"kind": "band", "time_s": [0, 1], "signal": ["x", 1]}),
          meas("in_band_fraction[plain]", 0.0, Limit(low=1.0), None)]
    assert [m.outcome for m in ms] == ["PASS", "FAIL", "INFO", "FAIL", "FAIL", "FAIL"]
    path = _log(root / "E2_plus_aave.mcap", r, e2, ms)
    out = build_report([root], root / "report.html")
    return out.read_text(encoding="utf-8"), read_run(path)


def _figures(html: str) -> dict:
    """id → markup of every check plot on the page."""
    return {m.group(1): m.group(0) for m in
            re.finditer(r'<figure id="(check-[^"]+)" class="check-plot">.*?</figure>', html,
                        re.S)}


def test_a_failed_check_with_an_attachment_shows_its_band(page):
    html, _ = page
    figs = _figures(html)
    tight = [f for k, f in figs.items() if "in_band_fraction-tight" in k]
    assert len(tight) == 1
    assert "<svg" in tight[0] and '<polygon class="band"' in tight[0]
    assert "tolerance band" in tight[0] and "out of band" in tight[0]
    assert "abs_tol = 0.01" in tight[0]                     # the band's parameters


def test_a_passed_or_info_check_gets_no_plot(page):
    html, _ = page
    figs = _figures(html)
    assert not [k for k in figs if "wide" in k or "info" in k or "plain" in k]
    assert html.count('class="check-plot"') == 3            # tight, start, odd


def test_an_expected_failure_is_drawn_and_marked(page):
    html, _ = page
    (fig,) = [f for k, f in _figures(html).items() if "overshoot_pct-start" in k]
    assert "<svg" in fig and "settling band" in fig and "expected (xfail" in fig


def test_an_attachment_that_cannot_be_drawn_says_why(page):
    html, _ = page
    (fig,) = [f for k, f in _figures(html).items() if "odd" in k]
    assert "<svg" not in fig and "attachment not drawn" in fig


def test_the_summary_links_to_the_plots(page):
    html, _ = page
    summary = html.split('<section id="summary">', 1)[1].split("</section>", 1)[0]
    links = re.findall(r'<a href="#(check-[^"]+)"', summary)
    assert len(links) == 3 and set(links) == set(_figures(html))


def test_page_with_check_plots_is_balanced_html(page):
    html, _ = page
    p = HtmlBalance()
    p.feed(html)
    assert not p.errors and not p.stack


def test_failed_checks_reads_only_the_log(page):
    _, rec = page
    plots = failed_checks([rec])
    assert [c.name for c in plots] == ["in_band_fraction[tight]", "overshoot_pct[start]",
                                       "in_band_fraction[odd]"]
    assert len({c.anchor for c in plots}) == 3
