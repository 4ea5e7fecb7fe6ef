"""Merged reports (several sessions / workers) and the side-by-side comparison A vs B.

Two sets of real run logs from short model-target runs: A with the default settings,
B with a changed position gain (``overrides={"kp": 250.0}``, "firmware v2"). A has a
run that B lacks and the other way round; one measurement passes on A and fails on B.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from hil.plan.experiments import EXPERIMENTS
from runrecord.measurements import Limit, Measurement
from hil.targets.model import run_once
from hil.run.log_run import write_run_log
from reports.cli import main as report_main
from reports.compare import build_comparison, fmt_delta, fmt_pct

from helpers import HtmlBalance, read_page
from reports import build_report, fmt_num

V2 = {"kp": 250.0}
GENERATED = re.compile(r"<dt>generated</dt><dd>[^<]*</dd>")


def _log(path: Path, r, exp, meta: dict, measurements=()) -> Path:
    log = write_run_log(r, exp, path, meta)
    for m in measurements:
        log.measurement(m)
    log.finish()
    return path


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("cmp")
    e1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.1)
    e4 = dataclasses.replace(EXPERIMENTS["E4"], duration_s=0.1,
                             sweep=EXPERIMENTS["E4"].sweep[:2])
    runs = {}
    for side, overrides in (("A", None), ("B", V2)):
        for ctrl in ("aave", "nmpsc"):
            runs[side, "E1", ctrl] = run_once(e1, e1.cases[0], e1.points()[0], ctrl,
                                              overrides=overrides)
        for point in e4.points():
            runs[side, "E4", point.label] = run_once(e4, e4.cases[0], point, "aave",
                                                     overrides=overrides)
    last = e4.points()[-1]
    runs["B", "E4", "nmpsc"] = run_once(e4, e4.cases[0], last, "nmpsc", overrides=V2)
    a_itae = runs["A", "E1", "aave"].metrics["itae_pos"]
    b_itae = runs["B", "E1", "aave"].metrics["itae_pos"]
    assert b_itae > a_itae            # the higher gain is worse on this short sine
    limit = Limit(high=(a_itae + b_itae) / 2)       # A passes, B fails
    for side in ("A", "B"):
        meta = {"session": side, "worker": "main"}
        d = root / side
        r = runs[side, "E1", "aave"]
        _log(d / "E1_aave.mcap", r, e1, meta, [
            Measurement("itae_pos", r.metrics["itae_pos"], "rad·s²", limit,
                        experiment="E1", controller="aave", why="regression check"),
            Measurement("max_delay_s", r.metrics["max_delay_s"], "s", Limit(high=1.0),
                        experiment="E1", controller="aave", why="always passes")])
        if side == "A":                                     # only in A
            _log(d / "E1_nmpsc.mcap", runs["A", "E1", "nmpsc"], e1, meta)
        for point in e4.points():
            _log(d / "E4" / f"E4_{point.label}_aave.mcap", runs[side, "E4", point.label], e4,
                 meta)
    _log(root / "B" / "E4" / "E4_nmpsc.mcap", runs["B", "E4", "nmpsc"], e4,   # only in B
         {"session": "B", "worker": "gw1"})
    out = build_comparison([root / "A"], [root / "B"], root / "out" / "cmp.html",
                           title="v1 <vs> v2")
    return {"root": root, "runs": runs, "out": out, "page": read_page(out),
            "e4_last": last.label}


def _section(page: str, sid: str) -> str:
    return page.split(f'id="{sid}"', 1)[1].split("<section", 1)[0]


def _balanced(page: str) -> HtmlBalance:
    p = HtmlBalance()
    p.feed(page)
    p.close()
    assert not p.errors, p.errors[:5]
    assert not p.stack, p.stack
    return p


# ------------------------------------------------------------------ comparison

def test_comparison_is_balanced_self_contained_html(sets):
    page = sets["page"]
    assert page.startswith("<!DOCTYPE html>")
    p = _balanced(page)
    assert {"html", "head", "body", "table", "section", "svg"} <= p.seen
    assert "v1 &lt;vs&gt; v2" in page
    assert "http://" not in page and "https://" not in page
    assert not re.search(r"<(script|link|img|iframe)\b", page)
    assert not re.search(r"\bsrc\s*=", page)
    assert all(u.startswith("#") for u in re.findall(r"url\(([^)]*)\)", page))


def test_comparison_header_names_both_sides(sets):
    header = sets["page"].split("</header>", 1)[0]
    for word in ("DUT firmware", "git revision", "session(s)", "target", "machine(s)",
                 "none (model)", "model", "python "):
        assert word in header, word
    sides = header.split('class="sides"', 1)[1]
    assert "<td>A</td>" in sides and "<td>B</td>" in sides   # the sessions, one per side
    assert "gw1" in sides and "main" in sides


def test_comparison_matches_run_keys_and_computes_deltas(sets):
    page, runs = sets["page"], sets["runs"]
    e1, e4 = _section(page, "E1"), _section(page, "E4")
    assert "aave" in e1 and "kp=150" in e4 and "kp=250" in e4
    a = runs["A", "E1", "aave"].metrics["itae_pos"]
    b = runs["B", "E1", "aave"].metrics["itae_pos"]
    d = b - a
    assert fmt_num(a) in e1 and fmt_num(b) in e1
    assert fmt_delta(d) in e1 and fmt_delta(d).startswith("+")
    assert fmt_pct(d / a * 100) in e1
    # higher ITAE on B is worse: the delta cell is coloured so
    assert re.search(r'<td class="num worse">' + re.escape(fmt_delta(d)) + "</td>", e1)
    for point in ("kp=150", "kp=250"):
        a = runs["A", "E4", point].metrics["itae_pos"]
        b = runs["B", "E4", point].metrics["itae_pos"]
        assert fmt_delta(b - a) in e4, point
    for metric in ("itae_speed", "max delay", "mean horizon P", "loop time (F2812 model) max",
                   "loop time (F2812 model) mean"):
        assert metric in e1, metric


def test_comparison_puts_the_regression_at_the_top(sets):
    page = sets["page"]
    summary = _section(page, "summary")
    assert "1 measurement regression(s)" in summary
    regressions = summary.split('id="regressions"', 1)[1]
    assert "REGRESSION PASS → FAIL" in regressions
    row = re.search(r'<tr class="regression">(.*?)</tr>', regressions).group(1)
    assert "itae_pos" in row and "aave" in row and "PASS" in row and "FAIL" in row
    assert "max_delay_s" not in regressions                # passes on both sides
    assert page.index("REGRESSION PASS → FAIL") < page.index('id="E1"')


def test_comparison_lists_runs_on_one_side_only(sets):
    unmatched = _section(sets["page"], "unmatched")
    rows = re.findall(r"<tr>(.*?)</tr>", unmatched.split("<tbody>", 1)[1])
    only = {("nmpsc" in r and "E1" in r and "side-a" in r) for r in rows}
    assert True in only, rows
    assert any("nmpsc" in r and sets["e4_last"] in r and "side-b" in r for r in rows), rows
    assert len(rows) == 2


def test_comparison_has_overlaid_and_sweep_plots(sets):
    page = sets["page"]
    e1, e4 = _section(page, "E1"), _section(page, "E4")
    assert e1.count("<svg") == 1                      # one matched E1 run, overlaid
    assert 'stroke-dasharray="6 3"' in e1            # B dashed
    assert "θ error, speed ω, horizon P" in e1
    assert "itae_pos vs kp" in e4 and "max_delay_s vs kp" in e4
    assert "aave A" in e4 and "aave B" in e4


def test_cli_compare(sets, tmp_path, capsys):
    root = sets["root"]
    out = tmp_path / "cmp.html"
    assert report_main(["--compare", str(root / "A"), str(root / "B"), "-o", str(out)]) == 0
    assert "comparison:" in capsys.readouterr().out
    assert "REGRESSION PASS → FAIL" in out.read_text(encoding="utf-8")
    out2 = tmp_path / "cmp2.html"
    assert report_main(["--a", str(root / "A" / "E1_aave.mcap"), str(root / "A" / "E4"),
                        "--b", str(root / "B"), "-o", str(out2),
                        "--labels", "v1", "v2"]) == 0
    page2 = out2.read_text(encoding="utf-8")
    assert "v1 vs v2" in page2 and 'id="E4"' in page2
    capsys.readouterr()
    (tmp_path / "empty").mkdir()
    for argv in (["--compare", str(root / "A"), str(tmp_path / "missing")],
                 ["--compare", str(tmp_path / "empty"), str(root / "B")],
                 ["--compare", str(root / "A")],
                 ["--a", str(root / "A")]):
        assert report_main(argv + ["-o", str(tmp_path / "x.html")]) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "x.html").exists()


# ------------------------------------------------------------------ merged report

def test_merged_report_is_independent_of_path_order(sets, tmp_path):
    root = sets["root"]
    files = sorted(root.glob("[AB]/**/*.mcap"))
    pages = []
    for i, paths in enumerate(([root / "A", root / "B"], [root / "B", root / "A"],
                               list(reversed(files)))):
        out = build_report(paths, tmp_path / f"r{i}.html")
        pages.append(out.read_text(encoding="utf-8"))
    assert len(GENERATED.findall(pages[0])) == 1
    stripped = [GENERATED.sub("", p) for p in pages]
    assert stripped[0] == stripped[1] == stripped[2]


def test_merged_report_shows_the_same_run_from_two_sessions_as_two_rows(sets, tmp_path):
    root = sets["root"]
    page = build_report([root / "B", root / "A"], tmp_path / "r.html").read_text(
        encoding="utf-8")
    _balanced(page)
    header = page.split("</header>", 1)[0]
    assert "session(s)</dt><dd>A, B</dd>" in header
    assert "worker(s)</dt><dd>gw1, main</dd>" in header
    assert "logged more than once" in header
    runs = _section(page, "E1").split("<h3>Runs</h3>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr>(.*?)</tr>", runs.split("<tbody>", 1)[1])
    aave = [r for r in rows if "<td>aave</td>" in r]
    assert len(aave) == 2
    assert "A / main" in aave[0] and "B / main" in aave[1]
    assert all("logged 2×" in r for r in aave)
    nmpsc = [r for r in rows if "<td>nmpsc</td>" in r]
    assert len(nmpsc) == 1 and "logged" not in nmpsc[0]
    # both sessions' measurements stay, each labelled
    summary = _section(page, "summary")
    assert summary.count("regression check") == 2
    # the sweep figure draws one curve per session for the doubled keys
    e4 = _section(page, "E4")
    assert "aave [A / main]" in e4 and "aave [B / main]" in e4
