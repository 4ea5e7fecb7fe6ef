"""The acceptance report on paper and on a 1000 px screen, measured by a real Chromium.

A realistic page (E1 both controllers with long measurement names and notes, an E4
sweep, E7 as the emulated target logs it: DUT loop time, link statistics, events; two
sessions, one run key logged twice, so the runs table has its widest form: session /
worker and DUT loop-time columns) is laid out by headless Chromium three ways:

* on screen at ``--window-size=1000,800``: a script added to a copy of the page writes
  what it measured into the DOM (``--dump-dom``): no table wider than its box, the
  document no wider than the window;
* with the page's ``@media print`` rules made screen rules, at the width of the A4
  page's text (its ``@page`` margins read from report.css): the same, plus every table
  and plot shown (closed ``<details>`` too) and the navigation gone;
* printed (``--print-to-pdf``), read back with ``pdftotext``: every column header of
  every table is in the PDF's text (a clipped column's text is not painted, so it is
  not there). Each header is tagged with a token naming its table and column, so a
  column lost in one table cannot be found in another.

The comparison page (report.css + compare.css) is measured the same two first ways.
"""

from __future__ import annotations

import dataclasses
import html
import itertools
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dsp_sim.controllers.loop_time import f2812_loop_time_us
from hil.plan.experiments import EXPERIMENTS
from hil.targets.model import run_once
from reports import build_report
from reports.compare import build_comparison
from runrecord.measurements import Limit, Measurement
from runrecord.session_log import SESSION_LOG_NAME, SessionLog

from test_report import log_result

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
SCREEN_PX = 1000
A4_WIDTH_MM = 210.0
REPORT_CSS = Path(__file__).resolve().parents[1] / "reports" / "report.css"


def _browser() -> str | None:
    return next((p for p in map(shutil.which, BROWSERS) if p), None)


@pytest.fixture(scope="module")
def browser() -> str:
    exe = _browser()
    if exe is None:
        reason = (f"no Chromium on PATH (looked for {', '.join(BROWSERS)}): "
                  "apt-get install chromium")
        if os.environ.get("CI"):
            pytest.fail(reason + " (CI installs it: .ci/run)")
        pytest.skip(reason)
    return exe


def print_text_width_px(css: str = "") -> int:
    """The width of an A4 page's text in CSS px: the page less the left and right
    margins of report.css's ``@page`` rule (96 px to the inch)."""
    css = css or REPORT_CSS.read_text(encoding="utf-8")
    m = re.search(r"@page\s*\{[^}]*size:\s*A4;[^}]*margin:\s*([\d.]+)mm(?:\s+([\d.]+)mm)?",
                  css)
    assert m, "report.css must print on A4 with a margin in mm: @page { size: A4; margin: …mm }"
    side = float(m[2] or m[1])
    return int((A4_WIDTH_MM - 2 * side) / 25.4 * 96)


# ------------------------------------------------------------------ the page

LONG = "itae_pos[ls_model/true=0.1,rs_model/true=10,psi_m_model/true=25,kp=400]"
NOTE = ("known deviation: with the controller's Rs ×10 the explicit Heun prediction "
        "diverges over N2 = 100 steps, every active vector's cost is inf and V0 wins; "
        "see docs/conventions.md and the strict xfail of test_proposed_stable_over_the_"
        "papers_ranges_with_a_very_long_identifier_without_spaces_to_wrap")
SIGNED = {"bench_file": "/lab/benches/drives-lab/bench-3-f2812-cpld-serial-921600.toml",
          "bench_sha256": "3f2a9c1e7b4d" + "5" * 52,
          "thresholds_file": "/lab/acceptance/testcases/thresholds-release-2.4.toml",
          "thresholds_sha256": "a1b2c3d4e5f6" + "7" * 52,
          "operator": "A. Engineer", "station": "bench 3, drives lab"}


def _measurements(r, exp_id: str, ctrl: str) -> list:
    m = r.metrics
    return [
        Measurement("itae_pos", m["itae_pos"], "rad·s²", Limit(high=0.855),
                    paper=0.7771 if ctrl == "aave" else 0.9499, experiment=exp_id,
                    controller=ctrl, why="paper Table 2 ± 10 %"),
        Measurement(LONG, m["itae_pos"] * 3, "rad·s²", Limit(low=0.1, high=5.0),
                    paper=0.7771, experiment=exp_id, controller=ctrl, why=NOTE,
                    expected_fail=ctrl == "nmpsc"),
        Measurement("max_speed_rpm", 584.0, "rpm", None, paper=118.0, experiment=exp_id,
                    controller=ctrl, why="reference only: the paper's figure reads in "
                                         "mechanical rpm"),
        Measurement("loop_time_f2812_max_us", 85.0, "µs", Limit(high=100.0), paper=85.0,
                    experiment=exp_id, controller=ctrl, why="F2812 loop-time model")]


@pytest.fixture(scope="module")
def pages(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("print")
    a, b = root / "session-a", root / "session-b"
    e1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)
    e4 = dataclasses.replace(EXPERIMENTS["E4"], duration_s=0.05,
                             sweep=EXPERIMENTS["E4"].sweep[:2])
    e7 = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.05)
    for sess, sub in (("acceptance-2026-12-15-a", a), ("acceptance-2026-12-15-b", b)):
        meta = {**SIGNED, "session": sess, "worker": "gw0"}
        for ctrl in ("aave", "nmpsc") if sub == a else ("aave",):
            r = run_once(e1, e1.cases[0], e1.points()[0], ctrl)
            events = [(k * 1e-3, "horizon", f"P changed {k} → {k + 1} after the error "
                       f"prediction window closed (period {k * 10})") for k in range(12)]
            log_result(sub / f"E1-{ctrl}.mcap", r, e1, _measurements(r, "E1", ctrl),
                       events, meta=meta)
        if sub == b:
            continue
        for point in e4.points():
            for ctrl in ("aave", "nmpsc"):
                r = run_once(e4, e4.cases[0], point, ctrl)
                log_result(sub / f"E4-{point.label}-{ctrl}.mcap", r, e4,
                           [Measurement(f"itae_pos[{point.label}]", r.metrics["itae_pos"],
                                        "rad·s²", None, experiment="E4", controller=ctrl)],
                           meta=meta)
        for ctrl in ("aave", "nmpsc"):
            r = run_once(e7, e7.cases[0], e7.points()[0], ctrl)
            rng = np.random.default_rng(1)
            r.data["loop_time_dut_us"] = f2812_loop_time_us(r.data["horizon"]) \
                + rng.normal(0, 1.0, r.periods_done)
            stats = {"frames": r.periods_done, "late": 0, "crc_errors": 0, "retries": 0,
                     "response_us_max": 412.5, "events_by_kind": {"late": 0, "retry": 0,
                                                                  "crc_error": 0}}
            r = dataclasses.replace(r, target="emulated", timing="lockstep", link="serial",
                                    dut="SIMD 1.0", link_stats=stats)
            log_result(sub / f"E7-{ctrl}.mcap", r, e7, _measurements(r, "E7", ctrl),
                       [(0.01, "crc_error", "frame 112: CRC mismatch, re-sent")],
                       meta={**meta, "dut": "SIMD 1.0"})
    # pytest's outcomes of session A: the Tests section and its table
    slog = SessionLog(a / SESSION_LOG_NAME, {"session": "acceptance-2026-12-15-a", **SIGNED})
    for nodeid, category, reason in (
            ("testcases/test_e1_sine_tracking.py::test_position_itae_within_10_percent_"
             "of_paper[aave]", "passed", ""),
            ("testcases/test_e5_parameter_mismatch.py::test_proposed_stable_over_the_papers_"
             "ranges[ls_model/true=0.1-rs_model/true=10]", "xfailed", NOTE),
            ("testcases/test_e7_bench_experiment.py::test_on_the_board", "skipped",
             "needs --hil --bench FILE")):
        slog.outcome(nodeid, "call", category, reason, 1.25, nodeid[15:17].upper())
    slog.finish({"exitstatus": 0})
    report = build_report([root], root / "report.html")
    comparison = build_comparison([a], [b], root / "compare.html")
    return {"report": report, "comparison": comparison}


def test_the_page_has_its_widest_tables(pages):
    page = pages["report"].read_text(encoding="utf-8")
    assert "<th>session / worker</th>" in page and "loop time (DUT) mean / max" in page
    assert "logged 2×" in page and LONG in page and "far-from-paper" in page
    assert 'class="signoff"' in page and "<details" in page
    assert '<table class="tests">' in page


# ------------------------------------------------------------------ measuring

MEASURE = r"""<script>
window.addEventListener('load', () => {
  const W = window.innerWidth, seen = e => e.getClientRects().length > 0;
  const out = {window: W, document: document.documentElement.scrollWidth, tables: [],
               over: [], hidden: [], nav: Array.from(document.querySelectorAll('nav')).some(seen)};
  document.querySelectorAll('table').forEach((t, i) => {
    const box = t.parentElement, right = t.getBoundingClientRect().right;
    const head = Array.from(t.querySelectorAll('thead th')).map(h => h.textContent.trim());
    const row = {table: i, cls: t.className, width: t.scrollWidth, box: box.clientWidth,
                 right: Math.round(right), head: head.join(' | ')};
    out.tables.push(row);
    if (!seen(t)) out.hidden.push(row);
  });
  document.querySelectorAll('svg, pre, dl, figure, .signoff').forEach(e => {
    const r = e.getBoundingClientRect();
    if (r.right > W + 1) out.over.push(e.tagName + ' ' + Math.round(r.right));
  });
  const pre = document.createElement('pre');
  pre.id = 'measured'; pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def chromium(exe: str, tmp: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", f"--user-data-dir={tmp / 'profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


def measure(exe: str, page: Path, tmp: Path, width: int, printed: bool = False) -> dict:
    """Lay ``page`` out at ``width`` px and measure it; ``printed``: with its print rules."""
    text = page.read_text(encoding="utf-8")
    if printed:
        assert "@media print" in text, "the page has no print rules"
        text = text.replace("@media print", "@media all")
    probe = tmp / f"probe-{page.stem}-{width}{'-print' if printed else ''}.html"
    probe.write_text(text.replace("</body>", MEASURE + "</body>"), encoding="utf-8")
    proc = chromium(exe, tmp, f"--window-size={width},800", "--virtual-time-budget=20000",
                    "--dump-dom", probe.as_uri())
    m = re.search(r'<pre id="measured">(.*?)</pre>', proc.stdout, re.S)
    assert m, ("chromium wrote no measurement", proc.returncode, proc.stderr[-2000:])
    got = json.loads(html.unescape(m[1]))
    assert got["window"] == width, got["window"]
    return got


def too_wide(got: dict) -> list[str]:
    """Every table wider than its box or reaching past the window, and the document."""
    w = got["window"]
    out = [f"table {t['table']} ({t['cls'] or '-'}: {t['head'][:70]}): {t['width']} px "
           f"in a {t['box']} px box, right edge {t['right']} px"
           for t in got["tables"] if t["width"] > t["box"] + 1 or t["right"] > w + 1]
    if got["document"] > w:
        out.append(f"document {got['document']} px wide in a {w} px window")
    return out + [f"{o} past {w} px" for o in got["over"]]


PAGES = ("report", "comparison")


@pytest.mark.parametrize("which", PAGES)
def test_no_table_is_wider_than_a_1000px_screen(browser, pages, which, tmp_path):
    got = measure(browser, pages[which], tmp_path, SCREEN_PX)
    assert len(got["tables"]) >= (15 if which == "report" else 5)
    assert not too_wide(got), "\n".join(too_wide(got))


@pytest.mark.parametrize("which", PAGES)
def test_printed_every_table_fits_the_a4_page(browser, pages, which, tmp_path):
    """The print rules, applied on screen at the width of an A4 page's text."""
    width = print_text_width_px()
    got = measure(browser, pages[which], tmp_path, width, printed=True)
    assert not too_wide(got), f"at {width} px:\n" + "\n".join(too_wide(got))
    # every table is on paper, those of closed <details> too; no navigation
    assert not got["hidden"], [t["head"] for t in got["hidden"]]
    assert not got["nav"]


def _tag_headers(text: str) -> tuple[str, list[tuple[str, str]]]:
    """The page with a token after every column header naming its table and column
    (``q3x5q``: table 3, column 5), and the (token, header text) pairs."""
    tags, tables = [], itertools.count()

    def thead(m):
        t, cols = next(tables), itertools.count()

        def th(mh):
            tok = f"q{t}x{next(cols)}q"
            tags.append((tok, html.unescape(re.sub(r"<[^>]+>", "", mh[1])).strip()))
            return f"<th>{mh[1]} <span>{tok}</span></th>"

        return re.sub(r"<th>(.*?)</th>", th, m[0], flags=re.S)

    return re.sub(r"<thead>.*?</thead>", thead, text, flags=re.S), tags


def test_printed_pdf_keeps_every_column_header(browser, pages, tmp_path):
    pdftotext = shutil.which("pdftotext")
    if pdftotext is None:
        pytest.skip("pdftotext not on PATH (apt-get install poppler-utils): the print "
                    "layout is still measured by test_printed_every_table_fits_the_a4_page")
    tagged, tags = _tag_headers(pages["report"].read_text(encoding="utf-8"))
    assert len({tok.split("x")[0] for tok, _ in tags}) >= 15
    page = tmp_path / "tagged.html"
    page.write_text(tagged, encoding="utf-8")
    pdf = tmp_path / "report.pdf"
    proc = chromium(browser, tmp_path, "--no-pdf-header-footer", f"--print-to-pdf={pdf}",
                    page.as_uri())
    assert pdf.exists() and pdf.stat().st_size > 10_000, (proc.returncode,
                                                          proc.stderr[-2000:])
    text = subprocess.run([pdftotext, "-enc", "UTF-8", str(pdf), "-"], capture_output=True,
                          text=True, timeout=120, check=True).stdout
    flat = re.sub(r"\s+", "", text)
    lost = [(tok, head) for tok, head in tags if tok not in flat]
    assert not lost, f"{len(lost)} of {len(tags)} column headers not in the PDF: {lost[:12]}"
    missing = sorted({w for _, head in tags for w in head.split() if w not in flat})
    assert not missing, missing
    assert "Signed(name,date):" in flat and SIGNED["bench_sha256"] in flat
