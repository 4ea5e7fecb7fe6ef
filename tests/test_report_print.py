"""The acceptance report on paper and on screen, measured by a real Chromium.

A realistic page (E1 both controllers with long measurement names and notes, an E4
sweep, E7 as the emulated target logs it: DUT loop time, link statistics, events; two
sessions, one run key logged twice, so the runs table has its widest form: session /
worker and DUT loop-time columns) is laid out by headless Chromium three ways:

* on screen at ``--window-size=1000,800`` (and 1920), every ``<details>`` opened: a
  script added to a copy of the page writes what it measured into the DOM
  (``--dump-dom``): no table wider than its box, the document no wider than the window, no name broken inside a word;
* with the page's ``@media print`` rules made screen rules, at the width of the A4
  page's text (its ``@page`` margins read from report.css): the same, plus every table
  meant for paper shown (closed ``<details>`` too), the screen-only parts gone with a
  printed line saying where they are, and the navigation gone;
* printed (``--print-to-pdf``), read back with ``pdftotext`` page by page: every column
  header of every printed table is in the PDF's text (a clipped column's text is not
  painted, so it is not there), and no table row or count box starts on one page and
  ends on the next. Headers, rows and count boxes are tagged with tokens naming them,
  so one lost in one place cannot be found in another.

The report of a real default ``pytest testcases`` session (what a lab signs) is printed
too: at most 15 A4 pages (``pdfinfo``), no row or count box split, no mid-word break.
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
import sys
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

from helpers import read_page
from test_report import log_result

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
SCREEN_PX = 1000
A4_WIDTH_MM = 210.0
ROOT = Path(__file__).resolve().parents[1]
REPORT_CSS = ROOT / "reports" / "report.css"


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
    page = read_page(pages["report"])
    assert "<th>session / worker</th>" in page and "loop time (DUT) mean / max" in page
    assert "logged 2×" in page and LONG in page and "far-from-paper" in page
    assert 'class="signoff"' in page and "<details" in page
    assert '<table class="tests">' in page


# ------------------------------------------------------------------ measuring

MEASURE = r"""<script>
window.addEventListener('load', () => {
  // on screen the worst case: every closed <details> opened, as a reader may; printed,
  // the print rules alone must show them
  if (__OPEN__) document.querySelectorAll('details').forEach(d => { d.open = true; });
  const W = window.innerWidth, seen = e => e.getClientRects().length > 0;
  const out = {window: W, document: document.documentElement.scrollWidth, tables: [],
               over: [], hidden: [], nav: Array.from(document.querySelectorAll('nav')).some(seen)};
  document.querySelectorAll('table').forEach((t, i) => {
    const box = t.parentElement, right = t.getBoundingClientRect().right;
    const head = Array.from(t.querySelectorAll(':scope > thead th')).map(h => h.textContent.trim());
    const row = {table: i, cls: t.className, width: t.scrollWidth, box: box.clientWidth,
                 right: Math.round(right), head: head.join(' | '),
                 screen_only: t.closest('.screen-only') !== null, shown: seen(t)};
    out.tables.push(row);
    if (!seen(t) && !row.screen_only) out.hidden.push(row);
  });
  out.print_only = Array.from(document.querySelectorAll('.print-only')).filter(seen).length;
  out.screen_only = Array.from(document.querySelectorAll('.screen-only')).length;
  // a name broken inside a word: a line break between two letters or digits of one
  // text node (a <wbr> splits the text, so a break there is between nodes)
  out.midword = [];
  document.querySelectorAll('td.name, td.wrap, table.tests td:first-child').forEach(td => {
    if (!seen(td) || out.midword.length > 20) return;
    const walk = document.createTreeWalker(td, NodeFilter.SHOW_TEXT);
    for (let n = walk.nextNode(); n; n = walk.nextNode()) {
      const s = n.textContent, r = document.createRange();
      let prev = null;
      for (let i = 0; i < s.length; i++) {
        r.setStart(n, i); r.setEnd(n, i + 1);
        const rect = r.getClientRects()[0];
        if (!rect) continue;
        if (prev !== null && rect.top > prev + 2 && /[0-9A-Za-z]/.test(s[i - 1])
            && /[0-9A-Za-z]/.test(s[i])) {
          out.midword.push(td.textContent.trim().slice(0, 90) + ' | broken before ' +
                           JSON.stringify(s.slice(i, i + 12)));
          break;
        }
        prev = rect.top;
      }
    }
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
    script = MEASURE.replace("__OPEN__", "false" if printed else "true")
    probe.write_text(text.replace("</body>", script + "</body>"), encoding="utf-8")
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
    assert not got["midword"], got["midword"]


def test_a_wide_screen_uses_its_width_and_breaks_no_name_inside_a_word(browser, pages,
                                                                        tmp_path):
    """At 1920 px the page is not a 1240 px column in the middle, and a metric or test
    name wraps (if at all) at its parts: ``itae_pos_im|provement_pct`` was the bug."""
    got = measure(browser, pages["report"], tmp_path, 1920)
    assert max(t["right"] for t in got["tables"]) > 1600, got["tables"][:3]
    assert not got["midword"], got["midword"]


@pytest.mark.parametrize("which", PAGES)
def test_printed_every_table_fits_the_a4_page(browser, pages, which, tmp_path):
    """The print rules, applied on screen at the width of an A4 page's text."""
    width = print_text_width_px()
    got = measure(browser, pages[which], tmp_path, width, printed=True)
    assert not too_wide(got), f"at {width} px:\n" + "\n".join(too_wide(got))
    # every table meant for paper is on it, those of closed <details> too; no navigation
    assert not got["hidden"], [t["head"] for t in got["hidden"]]
    assert not got["nav"]
    assert not got["midword"], got["midword"]
    if got["screen_only"]:      # what paper leaves out, paper says where it is
        assert got["print_only"] >= 1, "screen-only parts without a printed pointer"


# ------------------------------------------------------------------ the PDF

def _tag_headers(text: str) -> tuple[str, list[tuple[int, str, str]]]:
    """The page with a token after every column header naming its table and column
    (``q3x5q``: table 3, column 5), and the (table, token, header text) triples. Tables
    count in document order, as ``querySelectorAll('table')`` does."""
    tags, tables = [], itertools.count()

    def thead(m):
        t, cols = next(tables), itertools.count()

        def th(mh):
            tok = f"q{t}x{next(cols)}q"
            tags.append((t, tok, html.unescape(re.sub(r"<[^>]+>", "", mh[1])).strip()))
            return f"<th>{mh[1]} <span>{tok}</span></th>"

        return re.sub(r"<th>(.*?)</th>", th, m[0], flags=re.S)

    return re.sub(r"<thead>.*?</thead>", thead, text, flags=re.S), tags


TOKEN = '<span style="font-size:5px">{}</span>'


def _tag_blocks(text: str) -> tuple[str, list[tuple[str, str]]]:
    """The page with a start and an end token in every table row (first and last cell)
    and every count box (first and last count): the (start, end) token pairs."""
    pairs, rows, boxes = [], itertools.count(), itertools.count()

    def row(m):
        cells = re.findall(r"<td[^>]*>", m[2])
        if not cells:
            return m[0]
        k = next(rows)
        a, z = f"qr{k}aq", f"qr{k}zq"
        pairs.append((a, z))
        body = m[2].replace(cells[0], cells[0] + TOKEN.format(a), 1)
        cut = body.rfind("</td>")
        return m[1] + body[:cut] + TOKEN.format(z) + body[cut:] + m[3]

    def box(m):
        k = next(boxes)
        a, z = f"qc{k}aq", f"qc{k}zq"
        pairs.append((a, z))
        return f'<div class="counts"><div>{TOKEN.format(a)}{m[1]}{TOKEN.format(z)}</div></div>'

    text = re.sub(r"(<tr[^>]*>)(.*?)(</tr>)", row, text, flags=re.S)
    text = re.sub(r'<div class="counts"><div>(.*?)</div></div>', box, text, flags=re.S)
    return text, pairs


def print_pdf(exe: str, page_text: str, tmp: Path, name: str) -> Path:
    page = tmp / f"{name}.html"
    page.write_text(page_text, encoding="utf-8")
    pdf = tmp / f"{name}.pdf"
    proc = chromium(exe, tmp, "--no-pdf-header-footer", f"--print-to-pdf={pdf}",
                    page.as_uri())
    assert pdf.exists() and pdf.stat().st_size > 10_000, (proc.returncode,
                                                          proc.stderr[-2000:])
    return pdf


def _poppler(tool: str) -> str:
    exe = shutil.which(tool)
    if exe is None:
        reason = f"{tool} not on PATH (apt-get install poppler-utils)"
        if os.environ.get("CI"):
            pytest.fail(reason + " (CI installs it: .ci/run)")
        pytest.skip(reason + ": the print layout is still measured by "
                    "test_printed_every_table_fits_the_a4_page")
    return exe


def pdf_pages(pdf: Path) -> list[str]:
    """The PDF's text, one whitespace-free string per page."""
    text = subprocess.run([_poppler("pdftotext"), "-enc", "UTF-8", str(pdf), "-"],
                          capture_output=True, text=True, timeout=120, check=True).stdout
    return [re.sub(r"\s+", "", p) for p in text.split("\f")]


def pdf_page_count(pdf: Path) -> int:
    info = subprocess.run([_poppler("pdfinfo"), str(pdf)], capture_output=True, text=True,
                          timeout=60, check=True).stdout
    return int(re.search(r"^Pages:\s+(\d+)", info, re.M)[1])


def split_blocks(pages_text: list[str], pairs: list[tuple[str, str]]) -> list[str]:
    """Every tagged row or count box that starts on one page and ends on another, or
    of which only one end is on paper (a screen-only row has neither)."""
    where = {}
    for n, text in enumerate(pages_text, 1):
        for tok in re.findall(r"q[rc]\d+[az]q", text):
            where.setdefault(tok, n)
    return [f"{a}: page {where.get(a)} → {z}: page {where.get(z)}" for a, z in pairs
            if (a in where or z in where) and where.get(a) != where.get(z)]


def test_printed_pdf_keeps_every_column_header(browser, pages, tmp_path):
    got = measure(browser, pages["report"], tmp_path, print_text_width_px(), printed=True)
    tagged, tags = _tag_headers(pages["report"].read_text(encoding="utf-8"))
    printed = {t["table"] for t in got["tables"] if t["shown"]}
    tags = [(tok, head) for t, tok, head in tags if t in printed]
    assert len({tok.split("x")[0] for tok, _ in tags}) >= 3     # summary, deviations, tests
    flat = "".join(pdf_pages(print_pdf(browser, tagged, tmp_path, "headers")))
    lost = [(tok, head) for tok, head in tags if tok not in flat]
    assert not lost, f"{len(lost)} of {len(tags)} column headers not in the PDF: {lost[:12]}"
    missing = sorted({w for _, head in tags for w in head.split() if w not in flat})
    assert not missing, missing
    assert "Signed(name,date):" in flat and SIGNED["bench_sha256"] in flat


def test_printed_pdf_splits_no_row_and_no_count_box(browser, pages, tmp_path):
    tagged, pairs = _tag_blocks(pages["report"].read_text(encoding="utf-8"))
    assert len(pairs) > 30
    split = split_blocks(pdf_pages(print_pdf(browser, tagged, tmp_path, "rows")), pairs)
    assert not split, split[:12]


# ------------------------------------------------------------------ the default session

MAX_PRINTED_PAGES = 15


@pytest.fixture(scope="module")
def default_report(browser, tmp_path_factory) -> Path:
    """The report of a real default ``pytest testcases`` session (emulated DSP), as the
    README's first command writes it."""
    runs = tmp_path_factory.mktemp("default-session")
    proc = subprocess.run([sys.executable, "-m", "pytest", "testcases", "-q",
                           "-p", "no:cacheprovider", "--runs-dir", str(runs)],
                          cwd=ROOT, capture_output=True, text=True, timeout=900,
                          # its campaign's runs are the suite's own testcases campaign's
                          # (the same plans): one of the two makes them (docs/scale-out.md)
                          env={**os.environ, "HIL_RUNS_DIR": str(runs),
                               "HIL_RUN_CACHE": str(ROOT / "runs" / "cache")})
    reports = sorted(p for p in runs.glob("*/report.html") if not p.parent.is_symlink())
    assert len(reports) == 1, (proc.returncode, proc.stdout[-3000:], proc.stderr[-2000:])
    return reports[0]


def test_the_default_report_prints_short_and_whole(browser, default_report, tmp_path):
    """What a lab signs: at most 15 A4 pages, no table row or count box split across
    two pages, every column header of every printed table on paper."""
    pdf = print_pdf(browser, default_report.read_text(encoding="utf-8"), tmp_path, "default")
    n = pdf_page_count(pdf)
    assert n <= MAX_PRINTED_PAGES, f"the default report prints on {n} A4 pages"
    tagged, pairs = _tag_blocks(default_report.read_text(encoding="utf-8"))
    split = split_blocks(pdf_pages(print_pdf(browser, tagged, tmp_path, "default-rows")),
                         pairs)
    assert not split, split[:12]
    text = "".join(pdf_pages(pdf))
    for part in ("Sign-off", "Summary", "Tests", "Knowndeviations", "E1—", "X1—"):
        assert part in text, part


def test_the_default_report_breaks_no_name_inside_a_word(browser, default_report, tmp_path):
    for width, printed in ((SCREEN_PX, False), (1920, False), (print_text_width_px(), True)):
        got = measure(browser, default_report, tmp_path, width, printed=printed)
        assert not got["midword"], (width, got["midword"])
        assert not too_wide(got), (width, too_wide(got))
