"""The HTML acceptance report, built from real MCAP run logs only.

The logs come from real (short) model-target runs written with :class:`runrecord.RunLog`
the way the pytest plugin writes them; beside them lie a truncated copy, a garbage
file and a valid MCAP file that is not one of ours. A second set is written as an
older bench did, without the presentation hints: the report must render it neutrally.
"""

from __future__ import annotations

import ast
import dataclasses
import os
import re
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from markupsafe import escape

import reports
from dsp_sim.controllers.loop_time import f2812_loop_time_us
from dsp_sim.controllers.registry import CONTROLLERS
from hil.plan.experiments import EXPERIMENTS, SENSING_REGIMES
from hil.run.log_run import run_meta
from hil.run.run_result import RunResult
from hil.targets.model import run_once
from reports import build_report, collect_mcap, fmt_num
from reports.cli import main as report_main
from reports.hints import NEUTRAL_COLOUR
from reports.svg import Panel, Series, decimate_minmax, histogram, line_plot, sweep_plot
from runrecord import RunLog, read_run
from runrecord.measurements import Limit, Measurement

from helpers import HtmlBalance, fake_dut, read_page

SESSION = "test-session-1"


def log_result(path: Path, r: RunResult, exp, measurements=(), events=(),
               test: str = "tests/test_report.py::fixture", strip=(),
               meta: dict | None = None) -> Path:
    """Write one run the way the pytest plugin does: meta (with the presentation hints
    of :func:`hil.run.log_run.run_meta`, less the keys in ``strip``, plus ``meta``: the
    plugin's ``extra`` such as bench file, thresholds, operator), blocks, events,
    measurements, link stats and the result record."""
    point = next(p for p in exp.points() if p.label == r.point)
    meta = run_meta(exp, case=r.case, point=r.point, controller=r.controller,
                    target=r.target, timing=r.timing, link=r.link, dut=r.dut,
                    plant=r.plant, control=r.control,
                    extra={"point_settings": point.settings_dict, "bench_file": None,
                           "test": test, "session": SESSION, **(meta or {})})
    for key in strip:                   # what an older bench did not write
        meta.pop(key)
    data = dict(r.data)
    data["f2812_model_us"] = f2812_loop_time_us(data["horizon"])
    log = RunLog(path, meta)
    n = len(data["time_s"])
    log.write_blocks(data, n, r.plant.ts_s)
    for t, kind, detail in events:
        log.event(t, kind, detail)
    for m in measurements:
        log.measurement(m)
    if r.link_stats:
        log.link_stats(r.link_stats, float(data["time_s"][-1]))
    log.finish({"complete": r.complete, "trip": r.trip, "error": r.error,
                "periods": r.periods_done, "periods_planned": r.periods_planned,
                "metrics": r.metrics, "link_stats": r.link_stats,
                "switching_digest": r.switching_digest, "host_wall_s": r.host_wall_s})
    return path


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    sub = root / "session"
    measurements = []
    # E1, both controllers, with measurements (one FAIL, one INFO, one expected failure)
    e1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.1)
    for ctrl in ("aave", "nmpsc"):
        r = run_once(e1, e1.cases[0], e1.points()[0], ctrl)
        ms = [Measurement("itae_pos", r.metrics["itae_pos"], "rad·s²", Limit(high=0.855),
                          paper=0.7771 if ctrl == "aave" else 0.9499, experiment="E1",
                          controller=ctrl, why="paper value + 10 %"),
              Measurement("max_speed_rpm", r.metrics["max_speed_rpm"], "rpm", None,
                          experiment="E1", controller=ctrl, why="reference only")]
        if ctrl == "aave":
            ms.append(Measurement("max_delay_s", r.metrics["max_delay_s"], "s",
                                  Limit(high=1e-3), paper=0.004, experiment="E1",
                                  controller=ctrl, why="deliberately failing limit"))
        else:
            ms.append(Measurement("mean_horizon", r.metrics["mean_horizon"], "",
                                  Limit(low=1e6), paper=3.0, experiment="E1",
                                  controller=ctrl, why="bench vs paper",
                                  note="known deviation (strict xfail in the test)",
                                  expected_fail=True))
        measurements += ms
        events = [(0.0, "start", f"{ctrl} started"),
                  *((k * 1e-3, "horizon", f"P changed <{k}> & more") for k in range(60))]
        log_result(sub / f"E1-{ctrl}.mcap", r, e1, ms, events)
    # E4 sweep, 2 Kp points, both controllers
    e4 = dataclasses.replace(EXPERIMENTS["E4"], duration_s=0.1,
                             sweep=EXPERIMENTS["E4"].sweep[:2])
    for point in e4.points():
        for ctrl in ("aave", "nmpsc"):
            r = run_once(e4, e4.cases[0], point, ctrl)
            m = Measurement("itae_pos", r.metrics["itae_pos"], "rad·s²", Limit(high=1.0),
                            experiment="E4", controller=ctrl, why=f"sweep {point.label}")
            measurements.append(m)
            log_result(sub / "E4" / f"E4-{point.label}-{ctrl}.mcap", r, e4, [m])
    # E7 (realistic sensing), as the emulated target would log it: DUT loop time, link
    e7 = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.1)
    for ctrl in ("aave", "nmpsc"):
        r = run_once(e7, e7.cases[0], e7.points()[0], ctrl)
        rng = np.random.default_rng(1)
        r.data["loop_time_dut_us"] = f2812_loop_time_us(r.data["horizon"]) \
            + rng.normal(0, 1.0, r.periods_done)
        r = dataclasses.replace(r, target="emulated", timing="lockstep", link="serial",
                                dut="SIMD 1.0",
                                link_stats={"frames": r.periods_done, "late": 0,
                                            "crc_errors": 0, "response_us_max": 412.5})
        log_result(sub / f"E7-{ctrl}.mcap", r, e7)
    # a truncated copy of a longer E1 run
    e1_long = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.3)
    full = log_result(root / "E1-long.mcap", run_once(e1_long, e1_long.cases[0],
                                                      e1_long.points()[0], "aave"), e1_long)
    blob = full.read_bytes()
    (sub / "E1-truncated.mcap").write_bytes(blob[: int(len(blob) * 0.6)])
    full.unlink()
    # garbage, and valid MCAP that is not ours
    (sub / "garbage.mcap").write_bytes(b"this is not an mcap file at all\x00\x01" * 40)
    from mcap.writer import Writer
    with open(sub / "foreign.mcap", "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="someone-else")
        sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/other", message_encoding="json", schema_id=sid)
        w.add_message(cid, log_time=0, publish_time=0, data=b"{}")
        w.finish()
    out = build_report([root], root / "report" / "report.html", title="Test <report> & co")
    return {"root": root, "out": out, "html": read_page(out),
            "measurements": measurements}


def test_truncated_copy_reads_as_incomplete(logs):
    rec = read_run(logs["root"] / "session" / "E1-truncated.mcap")
    assert rec.truncated and not rec.complete and rec.data["time_s"].size > 0


def test_collect_expands_directories_recursively(logs):
    names = {p.name for p in collect_mcap([logs["root"]])}
    assert {"E1-aave.mcap", "E4-kp=150-nmpsc.mcap", "garbage.mcap", "foreign.mcap",
            "E1-truncated.mcap"} <= names
    assert len(names) == 11


def test_report_is_balanced_html(logs):
    p = HtmlBalance()
    p.feed(logs["html"])
    p.close()
    assert not p.errors, p.errors[:5]
    assert not p.stack, p.stack
    assert {"html", "head", "body", "table", "section", "svg"} <= p.seen
    assert logs["html"].startswith("<!DOCTYPE html>")
    assert "Test &lt;report&gt; &amp; co" in logs["html"]


def test_report_has_experiments_measurements_and_verdict(logs):
    page = logs["html"]
    for exp in ("E1", "E4", "E7"):
        assert f'id="{exp}"' in page
    for m in logs["measurements"]:
        assert m.name in page
        assert fmt_num(m.value) in page, (m.name, m.value)
    # the failing measurement is marked, the expected failure is shown as FAIL too
    assert len(re.findall(r'<td class="outcome fail">FAIL</td>', page)) >= 2 * 2
    assert 'class="outcome info"' in page and 'class="outcome pass"' in page
    assert "expected (xfail / known deviation)" in page
    # a run log cut mid-run (E1-truncated): the session was killed, so no verdict at all,
    # the failed measurements said all the same
    assert "Overall: INCOMPLETE" in page and "failed measurement(s)" in page
    assert "1 run log(s) cut mid-run" in page
    # the paper's values sit beside ours
    assert "0.7771" in page and "0.9499" in page
    # events are capped and escaped
    assert "61 event(s), showing the first 50" in page
    assert "P changed &lt;3&gt; &amp; more" in page and "P changed <3>" not in page


def test_report_marks_incomplete_and_unreadable(logs):
    page = logs["html"]
    assert "INCOMPLETE" in page
    assert "file ends early (run killed or crashed)" in page
    unreadable = page.split('id="unreadable"', 1)[1]
    assert "garbage.mcap" in unreadable and "foreign.mcap" in unreadable
    assert "not a run log of this bench" in unreadable
    assert "Traceback" not in page


def test_report_sensing_dut_and_link(logs):
    page = logs["html"]
    e7 = page.split('id="E7"', 1)[1].split("<section", 1)[0]
    assert "REALISTIC sensing" in e7 and "SIMD 1.0" in e7 and "crc_errors" in e7
    assert "loop time (DUT) mean / max" in e7
    e1 = page.split('id="E1"', 1)[1].split("<section", 1)[0]
    assert "IDEAL sensing" in e1


def test_report_is_self_contained_with_plots(logs):
    page = logs["html"]
    assert "http://" not in page and "https://" not in page
    assert not re.search(r"<(script|link|img|iframe)\b", page)
    assert not re.search(r"\bsrc\s*=", page)
    assert all(u.startswith("#") for u in re.findall(r"url\(([^)]*)\)", page))
    assert page.count("<svg") >= 8
    e4 = page.split('id="E4"', 1)[1].split("<section", 1)[0]
    assert "itae_pos vs kp" in e4 and "max_delay_s vs kp" in e4
    assert len(page) < 5e6


def test_cli_writes_the_report(logs, tmp_path, capsys):
    out = tmp_path / "r.html"
    # run logs of a pytest session without its session.mcap: the page is written, but
    # without pytest's outcomes it cannot say PASS (exit 1)
    assert report_main([str(logs["root"] / "session" / "E4"), "-o", str(out)]) == 1
    page = out.read_text(encoding="utf-8")
    assert out.exists() and 'id="E4"' in page
    assert "not every test&#39;s outcome is known" in page
    assert "left no session log beside their run logs" in page
    assert "NO VERDICT" in capsys.readouterr().out
    (tmp_path / "empty").mkdir()
    assert report_main([str(tmp_path / "empty"), "-o", str(out)]) == 2
    assert report_main([str(tmp_path / "missing"), "-o", str(out)]) == 2


def test_svg_decimation_keeps_ripple_envelope():
    t = np.arange(30000) * 1e-4
    y = np.sin(2 * np.pi * t) + 0.2 * np.where(np.arange(t.size) % 2, 1.0, -1.0)
    x2, y2 = decimate_minmax(t, y, 1500)
    assert x2.size <= 1500
    assert y2.max() == pytest.approx(y.max()) and y2.min() == pytest.approx(y.min())
    assert np.all(np.diff(x2) >= 0)
    s = line_plot([Series("a <b>", t, y), Series("gap", t, np.where(t > 1, np.nan, y))],
                  title="t & t")
    assert s.startswith("<svg") and "a &lt;b&gt;" in s and "viewBox" in s
    assert s.count("<polyline") >= 2
    assert "<svg" in histogram([("x", y)], xlabel="v", xunit="V")
    assert "kp=1" in sweep_plot(["kp=1", "kp=2"], [Series("c", None, [1.0, float("nan")])])


def _decimate_bucket_by_bucket(x, y, max_points):
    """decimate_minmax as it was written first, one bucket at a time: the reference."""
    n = min(x.size, y.size)
    x, y = x[:n], y[:n]
    if n <= max_points or max_points < 4:
        return x, y
    nb = max(1, max_points // 2)
    edges = np.linspace(0, n, nb + 1).astype(int)
    xs, ys = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[a:b]
        ok = np.isfinite(seg)
        if not ok.any():
            xs.append(x[a]); ys.append(np.nan)
            continue
        for i in sorted({a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))}):
            xs.append(x[i]); ys.append(y[i])
        if not ok.all():
            xs.append(x[b - 1]); ys.append(np.nan)
    return np.asarray(xs), np.asarray(ys)


@pytest.mark.parametrize("cells", [None, 1, 64])
def test_vectorised_decimation_keeps_exactly_what_the_bucket_loop_kept(cells, monkeypatch):
    """Same points, NaN gap markers and ±inf as a per-bucket loop, also when the buckets
    are taken a few at a time (bounded scratch memory for long runs)."""
    import reports.svg as svg
    if cells is not None:
        monkeypatch.setattr(svg, "_DECIMATE_CELLS", cells)
    rng = np.random.default_rng(7)
    for trial in range(120):
        n = int(rng.integers(1, 20000))
        y = rng.normal(size=n)
        if trial % 3 == 0:
            y[rng.random(n) < rng.random() * 0.5] = np.nan
        if trial % 5 == 0:
            y[rng.random(n) < 0.01] = np.inf
            y[rng.random(n) < 0.01] = -np.inf
        if trial % 7 == 0:
            y[: n // 2] = np.nan
        if trial % 4 == 0:
            y = np.round(y)                               # ties: the first one is kept
        x = np.cumsum(rng.random(n))
        max_points = int(rng.choice([4, 5, 100, 1500, 3001]))
        want = _decimate_bucket_by_bucket(x, y, max_points)
        got = decimate_minmax(x, y, max_points)
        np.testing.assert_array_equal(got[0], want[0], err_msg=f"trial {trial}")
        np.testing.assert_array_equal(got[1], want[1], err_msg=f"trial {trial}")


def test_loop_time_histogram_tells_the_model_from_the_dut_in_its_legend():
    """Issue 22 item 13: the F2812 model and the DUT of one controller share a colour;
    the DUT's outline and its legend swatch are dashed, the model's solid."""
    rng = np.random.default_rng(0)
    page = histogram([("aave F2812 model", rng.normal(80, 2, 500)),
                      ("aave DUT", rng.normal(82, 2, 500))],
                     colors={"aave F2812 model": "#1f77b4", "aave DUT": "#1f77b4"},
                     dashes={"aave DUT": "2 2"})
    swatches = re.findall(r"<line [^>]*stroke=\"#1f77b4\"[^>]*/>", page)
    assert len(swatches) == 2
    assert sum('stroke-dasharray="2 2"' in sw for sw in swatches) == 1
    outlines = re.findall(r"<polygon [^>]*/>", page)
    assert sum('stroke-dasharray="2 2"' in o for o in outlines) == 1


def _chromium() -> str | None:
    return shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists(
        "/usr/bin/chromium") else None)


def test_report_renders_in_headless_chromium(logs, tmp_path):
    exe = _chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium not installed on CI: apt-get install chromium")
        pytest.skip("chromium not installed: apt-get install chromium")
    shot = tmp_path / "shot.png"
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
           f"--screenshot={shot}", "--window-size=1280,2000",
           logs["out"].resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert shot.exists(), (proc.returncode, proc.stderr[-2000:])
    assert shot.stat().st_size > 10_000
    keep = os.environ.get("HIL_REPORT_SHOT")        # for looking at it by hand
    if keep:
        shutil.copy(shot, keep)


@pytest.mark.timing
def test_a_run_whose_dut_died_appears_as_failed_with_its_data(tmp_path):
    """The DUT crashes mid-run: the run's log and the report keep what was logged."""
    from hil.dut.dut_process import DutOptions
    from hil.targets.emulated import EmulatedOptions, run_emulated
    from hil.run.log_run import write_run_log
    from reports.html_report import build_report

    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.1)
    cmd = fake_dut("--die-after 400")
    r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave",
                     options=EmulatedOptions(dut=DutOptions(dut_cmd=cmd), response_timeout_s=0.2))
    assert not r.complete and r.periods_done == 400
    write_run_log(r, exp, tmp_path / "died.mcap").finish()
    html = build_report([tmp_path], tmp_path / "r.html").read_text()
    assert "INCOMPLETE" in html and "lost at period 400" in html


def test_report_shows_the_runs_as_their_logs_say(logs):
    """Colours, order, units and sensing text come from the logs' presentation hints."""
    page = logs["html"]
    e1 = page.split('id="E1"', 1)[1].split("<section", 1)[0]
    assert f'stroke="{CONTROLLERS["aave"].colour}"' in e1
    assert f'stroke="{CONTROLLERS["nmpsc"].colour}"' in e1
    assert str(escape(SENSING_REGIMES["ideal"])) in e1
    assert "<th>itae_pos [rad·s²]</th>" in e1
    assert page.index('id="E1"') < page.index('id="E4"') < page.index('id="E7"')
    # the paper's "proposed" column is answered by the controller whose role says so
    paper = e1.split("Paper values beside ours", 1)[1].split("<h3>", 1)[0]
    assert "aave" in paper and "nmpsc" in paper


class OldBenchMeasurement(Measurement):
    """A measurement as an older bench logged it: no ``expected_fail`` flag."""

    def to_dict(self) -> dict:
        d = super().to_dict()
        d.pop("expected_fail")
        return d


OLD_BENCH_KEYS = ("sensing_text", "controller_spec", "report", "metric_units")


@pytest.fixture(scope="module")
def old_bench_page(tmp_path_factory):
    """Logs of an older bench: no presentation hints, no expected_fail. E1 is logged
    under three ids (E1, E10, E2) to see the natural order; E4 is a two-point sweep."""
    root = tmp_path_factory.mktemp("old-bench")
    e1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.05)
    e4 = dataclasses.replace(EXPERIMENTS["E4"], duration_s=0.05,
                             sweep=EXPERIMENTS["E4"].sweep[:2])
    for ctrl in ("aave", "nmpsc"):
        r = run_once(e1, e1.cases[0], e1.points()[0], ctrl)
        m = OldBenchMeasurement("mean_horizon", r.metrics["mean_horizon"], "",
                                Limit(low=1e6), experiment="E1", controller=ctrl,
                                note="strict xfail: known deviation")
        for exp in (e1, dataclasses.replace(e1, id="E10", title="<i>ten</i> & co"),
                    dataclasses.replace(e1, id="E2")):
            log_result(root / f"{exp.id}-{ctrl}.mcap", r, exp,
                       [m] if exp is e1 else [], strip=OLD_BENCH_KEYS)
        for point in e4.points():
            log_result(root / f"E4-{point.label}-{ctrl}.mcap",
                       run_once(e4, e4.cases[0], point, ctrl), e4, strip=OLD_BENCH_KEYS)
    page = build_report([root], root / "report.html").read_text(encoding="utf-8")
    return page


def test_a_log_without_presentation_hints_renders_neutrally(old_bench_page):
    page = old_bench_page
    p = HtmlBalance()
    p.feed(page)
    p.close()
    assert not p.errors and not p.stack
    assert "could not be drawn" not in page and "Traceback" not in page
    # experiments in natural id order, every meta value escaped
    assert (page.index('id="E1"') < page.index('id="E2"') < page.index('id="E4"')
            < page.index('id="E10"'))
    assert "&lt;i&gt;ten&lt;/i&gt; &amp; co" in page and "<i>ten</i>" not in page
    # grey, no sensing text, no units
    e1 = page.split('id="E1"', 1)[1].split("<section", 1)[0]
    assert f'stroke="{NEUTRAL_COLOUR}"' in e1
    assert CONTROLLERS["nmpsc"].colour not in e1
    assert ('<span class="sensing unknown">IDEAL sensing</span> <span class="muted"></span>'
            in e1)
    assert SENSING_REGIMES["ideal"].split(",")[0] not in page
    assert "<th>itae_pos</th>" in e1 and "itae_pos [" not in e1
    # no role: the run answers neither column of the paper table
    paper = e1.split("Paper values beside ours", 1)[1].split("<h3>", 1)[0]
    assert "aave" not in paper and "nmpsc" not in paper
    # one point per controller: time series; two points: sweep figures
    assert "position θ*, θ and error" in e1
    e4 = page.split('id="E4"', 1)[1].split("<section", 1)[0]
    assert "itae_pos vs kp" in e4 and "representative run" in e4
    # a note saying "xfail" does not make a failure expected: only the flag does
    assert "expected (xfail / known deviation)" not in page
    assert "of them expected: <b>0</b>" in page and "Overall: FAIL" in page


def test_svg_escapes_every_text_it_draws():
    """The pages insert svg.py's output as markup: every label must be escaped there."""
    evil = '<x y="1">&'
    ser = Series(evil, [0.0, 1.0, 2.0], [0.0, 1.0, 4.0], color=evil, dash=evil)
    plots = [
        line_plot([Panel([ser], ylabel=evil, yunit=evil)], title=evil, xlabel=evil,
                  xunit=evil),
        histogram([(evil, [1.0, 2.0, 2.5])], title=evil, xlabel=evil, xunit=evil,
                  colors={evil: evil}),
        sweep_plot([evil, "b"], [Series(evil, None, [1.0, 2.0], color=evil, dash=evil)],
                   title=evil, xlabel=evil, xunit=evil, ylabel=evil, yunit=evil),
        sweep_plot([1.0, 10.0, 1000.0], [Series(evil, None, [1.0, 100.0, 1e4])],
                   logx=True, title=evil, xlabel=evil, ylabel=evil, yunit=evil),
    ]
    for s in plots:
        assert "<x" not in s and '"1">' not in s
        assert "&lt;x y=&quot;1&quot;&gt;&amp;" in s


def _imports(path: Path):
    """(line, absolute module, relative level, imported names) of every import."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, 0, []
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, node.module or "", node.level, [a.name for a in node.names]


REPORT_MODULES = sorted(Path(reports.__file__).parent.glob("*.py"))


@pytest.mark.parametrize("path", REPORT_MODULES, ids=lambda p: p.name)
def test_reports_never_imports_hil(path):
    """A report is built from the logs alone (on a machine without the bench)."""
    for line, module, level, _ in _imports(path):
        assert level or not (module == "hil" or module.startswith("hil.")), \
            f"{path.name}:{line} imports {module}"


@pytest.mark.parametrize("path", REPORT_MODULES, ids=lambda p: p.name)
def test_reports_modules_use_only_public_names_of_each_other(path):
    for line, module, level, names in _imports(path):
        private = [n for n in names if n.startswith("_")]
        assert not (level and private), f"{path.name}:{line} imports {private}"


# ------------------------------------------------------------------ sign-off block

BENCH_SHA = "3f2a9c1e7b4d" + "0" * 51 + "1"
BENCH_SHA_2 = "9e8d7c6b5a41" + "f" * 52
THR_SHA = "a1b2c3d4e5f6" + "7" * 52
SIGNED = {"dut": "SIMD 1.0", "bench_file": "benches/lab-3.toml", "bench_sha256": BENCH_SHA,
          "thresholds_file": "testcases/thresholds.toml", "thresholds_sha256": THR_SHA,
          "operator": "A. Engineer", "station": "bench 3, drives lab"}


def _signoff_block(page: str) -> str:
    block = page.split('<div class="signoff"', 1)[1].split("</header>", 1)[0]
    return block.split('<dl class="kv"><dt>generated', 1)[0]


def _short_e1(tmp: Path, name: str, ctrl: str = "aave", meta: dict | None = None,
              measurements=()) -> Path:
    e1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.02)
    r = run_once(e1, e1.cases[0], e1.points()[0], ctrl)
    return log_result(tmp / f"{name}.mcap", r, e1, measurements, meta=meta)


@pytest.fixture(scope="module")
def signed_pages(tmp_path_factory):
    """Three pages: runs whose logs name everything; runs of two sessions that disagree
    (two bench files, an operator in one only, a DUT build in one only); the logs of
    the ``logs`` fixture name none of it (model target, no bench file)."""
    root = tmp_path_factory.mktemp("signed")
    (root / "one").mkdir()
    for ctrl in ("aave", "nmpsc"):
        _short_e1(root / "one", f"E1-{ctrl}", ctrl, dict(SIGNED))
    (root / "merged").mkdir()
    _short_e1(root / "merged", "a", "aave", dict(SIGNED))
    _short_e1(root / "merged", "b", "nmpsc",
              {**SIGNED, "bench_file": "benches/lab-4.toml", "bench_sha256": BENCH_SHA_2,
               "operator": None, "dut": "SIMD 1.1", "dut_build": "0123456789abcdef0123"})
    return {k: build_report([root / k], root / f"{k}.html").read_text(encoding="utf-8")
            for k in ("one", "merged")}


def test_signoff_block_names_what_is_signed(signed_pages):
    page = signed_pages["one"]
    block = _signoff_block(page)
    assert page.index('class="signoff"') < page.index("<dt>generated</dt>")
    assert "<h2>Sign-off</h2>" in block and "Overall: " in block
    assert "<dt>DUT firmware</dt><dd>SIMD 1.0</dd>" in block
    assert "<dt>DUT build</dt><dd>not reported by the DUT</dd>" in block
    # the hashes shortened to 12 hex, the whole in the title (and in the page, printed)
    for path, sha in (("benches/lab-3.toml", BENCH_SHA), ("testcases/thresholds.toml", THR_SHA)):
        assert (f'{path}, SHA-256 <code class="digest" title="{sha}">{sha[:12]}'
                f'<span class="digest-rest">{sha[12:]}</span>') in block
    assert "<dt>operator</dt><dd>A. Engineer</dd>" in block
    assert "<dt>station</dt><dd>bench 3, drives lab</dd>" in block
    assert block.count("Signed (name, date):") == 2
    assert block.count('<span class="sign-line"></span>') == 2
    # the provenance lines below no longer repeat what the block names
    rest = page.split("<dt>generated</dt>", 1)[1].split("</header>", 1)[0]
    assert "<dt>bench file</dt>" not in rest and "<dt>DUT firmware</dt>" not in rest


def test_signoff_block_lists_every_value_merged_runs_give(signed_pages):
    block = _signoff_block(signed_pages["merged"])
    assert "<dt>DUT firmware</dt><dd>SIMD 1.0<br>SIMD 1.1</dd>" in block
    # with two firmwares, each build line says whose it is
    assert "SIMD 1.0: not reported by the DUT" in block
    assert ('SIMD 1.1: <code class="digest" title="0123456789abcdef0123">0123456789ab'
            in block)
    assert "benches/lab-3.toml, SHA-256 <code" in block and BENCH_SHA[:12] in block
    assert "benches/lab-4.toml, SHA-256 <code" in block and BENCH_SHA_2[:12] in block
    assert ("<dt>operator</dt><dd>A. Engineer<br>—, not given (bench file [station] or "
            "--operator/--station) in 1 run log(s)</dd>") in block


def test_signoff_block_says_what_the_logs_do_not_give(logs):
    block = _signoff_block(logs["html"])
    assert "<dt>DUT firmware</dt><dd>SIMD 1.0<br>none (in-process: target model)</dd>" \
        in block
    assert "— (in-process: target model)" in block and "not reported by the DUT" in block
    assert "<dt>bench file</dt><dd>none (no bench file given)</dd>" in block
    assert "<dt>thresholds file</dt><dd>none (no thresholds file" in block
    for key in ("operator", "station"):
        assert (f'<dt>{key}</dt><dd class="missing">—, not given (bench file [station] or '
                f"--operator/--station)</dd>") in block
    # (the fixture holds a run log cut mid-run: its session was killed)
    assert "Overall: <span class=\"info\">INCOMPLETE" in block
    assert block.count("Signed (name, date):") == 2


def test_digest_shortens_hex_only():
    from reports.report_page import Digest
    assert Digest(BENCH_SHA).short == BENCH_SHA[:12] and Digest(BENCH_SHA).rest == BENCH_SHA[12:]
    assert Digest("v1.2-dirty").short == "v1.2-dirty" and Digest("v1.2-dirty").rest == ""
    assert Digest("abc123").short == "abc123"


# ------------------------------------------------------------------ deviation from the paper

def _row(value, paper, limit=None, name="max_speed_rpm"):
    from reports.verdict import MeasurementRow
    m = Measurement(name, value, "rpm", limit, paper=paper, experiment="E7",
                    controller="aave")
    return MeasurementRow.of(m.to_dict(), SimpleNamespace(meta={"experiment": "E7"}))


def test_measurement_rows_carry_the_deviation_from_the_paper():
    from reports.verdict import FAR_FROM_PAPER_PCT
    assert FAR_FROM_PAPER_PCT == 50.0
    r = _row(584.0, 118.0)                        # E7's max speed: INFO, far above
    assert r.deviation_pct == pytest.approx((584 - 118) / 118 * 100)
    assert r.far_from_paper == "≫ paper"
    assert _row(30.0, 100.0).far_from_paper == "≪ paper"
    assert _row(-150.0, -100.0).deviation_pct == pytest.approx(-50.0)    # |paper|
    assert _row(-150.0, -100.0).far_from_paper == "≪ paper"              # at the limit
    assert _row(149.0, 100.0).far_from_paper == ""
    assert _row(1.0, 0.0).deviation_pct is None and _row(1.0, None).deviation_pct is None
    judged = _row(584.0, 118.0, Limit(high=1000.0))                     # PASS
    assert judged.outcome == "PASS" and judged.deviation_pct > 300
    assert judged.far_from_paper == ""


def test_far_from_paper_rows_are_marked_in_the_tables(tmp_path):
    ms = [Measurement("max_speed_rpm", 584.0, "rpm", None, paper=118.0, experiment="E1",
                      controller="aave"),
          Measurement("itae_pos", 1.6, "rad·s²", Limit(high=2.0), paper=0.7771,
                      experiment="E1", controller="aave"),
          Measurement("itae_speed", 7.0, "rad/s·s", None, paper=7.931, experiment="E1",
                      controller="aave")]
    _short_e1(tmp_path, "E1-aave", measurements=ms)
    page = read_page(build_report([tmp_path], tmp_path / "r.html"))
    summary = page.split('<table class="summary">', 1)[1].split("</table>", 1)[0]
    assert "<th>paper</th><th>vs paper</th>" in summary
    rows = {name: tr for tr in summary.split("<tr")[2:]
            for name in ("max_speed_rpm", "itae_pos", "itae_speed")
            if f'<td class="name">{name}</td>' in tr}
    assert 'class="row-info far-from-paper"' in rows["max_speed_rpm"]
    assert '+394.9 % <span class="far-mark"' in rows["max_speed_rpm"]
    assert "≫ paper</span>" in rows["max_speed_rpm"]
    # a judged row shows its deviation but is not marked; a near INFO row neither
    assert '<td class="num deviation">+105.9 %</td>' in rows["itae_pos"]
    assert "far-from-paper" not in rows["itae_pos"] and "≫" not in rows["itae_pos"]
    assert '<td class="num deviation">-11.7 %</td>' in rows["itae_speed"]
    assert "far-from-paper" not in rows["itae_speed"]
    # the experiment's own measurement table marks it too
    e1 = page.split('id="E1"', 1)[1].split("<section", 1)[0]
    assert e1.count("far-from-paper") == 1


@pytest.mark.timing
def test_a_real_time_run_shows_how_well_the_bench_held_its_clock(tmp_path):
    """The timing table: late periods against the limit, the longest streak, the
    bench's own lateness, response and DUT loop time; none for lockstep runs."""
    from hil.run.log_run import write_run_log
    from hil.dut.dut_process import DutOptions
    from hil.targets.emulated import EmulatedOptions, run_emulated
    exp = dataclasses.replace(EXPERIMENTS["E7"], duration_s=0.05)
    case, point = exp.cases[0], exp.points()[0]
    late_dut = DutOptions(dut_cmd=fake_dut("--late-every 3 --late-s 0.0003"))  # any host
    rt = run_emulated(exp, case, point, "aave",
                      options=EmulatedOptions(timing="realtime", late_fraction_max=0.0,
                                              dut=late_dut))
    lock = run_emulated(exp, case, point, "nmpsc")
    for r, name in ((rt, "rt.mcap"), (lock, "lock.mcap")):
        write_run_log(r, exp, tmp_path / name).finish()
    html = build_report([tmp_path], tmp_path / "r.html").read_text()
    start = html.index("Real-time timing")
    section = html[start:html.index("<h3>", start)]          # up to the next table
    late = int(rt.data["late"].sum())
    rows = re.findall(r"<tr><td>([^<]*)</td>", section)
    assert rows == ["aave sine"], rows                  # the lockstep run has no row
    assert f'<td class="num">{rt.periods_done}</td><td class="num">{late}</td>' in section
    assert late and "over the limit" in section          # a limit of 0: any late is over
    from reports.timing_section import longest_streak
    assert longest_streak([0, 1, 1, 0, 1, 1, 1, 0]) == 3 and longest_streak([0, 0]) == 0


def test_a_killed_emulated_run_is_labelled_with_its_target_and_dut(tmp_path):
    """Issue 22 item 3: the log of an emulated run cut mid-run names its target and the
    DUT that answered (written before the first period), never "model target"."""
    from hil.plan.run_plan import plan_run
    from hil.run.log_run import start_run_log
    from hil.targets.emulated import EmulatedTarget
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.3)
    plan = plan_run(exp, exp.cases[0], exp.points()[0], "aave")
    target = EmulatedTarget()
    try:
        log = start_run_log(plan, target, tmp_path / "full.mcap")
        target.run(plan, log=log)
        blob = (tmp_path / "full.mcap").read_bytes()        # before its result and summary
    finally:
        target.close()
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "E1-cut.mcap").write_bytes(blob[: int(len(blob) * 0.6)])
    html = build_report([tmp_path / "cut"], tmp_path / "r.html").read_text()
    block = _signoff_block(html)
    assert "<dt>DUT firmware</dt><dd>SIMD 2.0</dd>" in block and "model" not in block
    assert "py-ref" in block
    section = html[html.index('id="E1"'):]
    assert "<dt>target</dt><dd>emulated</dd>" in section
    assert "<dt>DUT firmware</dt><dd>SIMD 2.0</dd>" in section
    from types import SimpleNamespace
    from reports.report_page import no_dut_text
    cut_early = SimpleNamespace(meta={"target": "sil", "link": "socket"}, result={})
    assert no_dut_text(cut_early) == ("not recorded (target sil: the log ends before its DUT "
                                      "answered)")
