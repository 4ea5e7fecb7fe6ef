"""The HTML acceptance report, built from real MCAP run logs only.

The logs come from real (short) model-target runs written with :class:`runrecord.RunLog`
the way the pytest plugin will write them; beside them lie a truncated copy, a garbage
file and a valid MCAP file that is not one of ours.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from hil.controllers.loop_time import f2812_loop_time_us
from hil.experiments import EXPERIMENTS
from runrecord.measurements import Limit, Measurement
from hil.model_target import RunResult, run_once
from runrecord import RunLog, git_revision, package_versions, read_run
from reports import build_report, collect_mcap
from reports.cli import main as report_main
from reports.html_report import fmt_num
from reports.svg import Series, decimate_minmax, histogram, line_plot, sweep_plot

from helpers import HtmlBalance

SESSION = "test-session-1"


def log_result(path: Path, r: RunResult, exp, measurements=(), events=(),
               test: str = "tests/test_report.py::fixture") -> Path:
    """Write one run the way the pytest plugin will: meta, blocks, events, measurements,
    link stats and the result record."""
    point = next(p for p in exp.points() if p.label == r.point)
    meta = {
        "experiment": exp.id, "title": exp.title, "figure": exp.figure, "case": r.case,
        "point": r.point, "point_settings": point.settings_dict, "controller": r.controller,
        "sensing": r.sensing, "target": r.target, "timing": r.timing, "link": r.link,
        "dut": r.dut, "git_revision": git_revision(), "bench_file": None,
        "plant": dataclasses.asdict(r.plant), "control": dataclasses.asdict(r.control),
        "package_versions": package_versions(),
        "started_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "test": test, "paper": [dataclasses.asdict(p) for p in exp.paper],
        "session": SESSION,
    }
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
                                  note="known deviation (strict xfail in the test)"))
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
        r.target, r.timing, r.link, r.dut = "emulated", "lockstep", "serial", "SIMD 1.0"
        r.link_stats = {"frames": r.periods_done, "late": 0, "crc_errors": 0,
                        "response_us_max": 412.5}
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
    return {"root": root, "out": out, "html": out.read_text(encoding="utf-8"),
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
    assert "Overall: FAIL" in page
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
    assert report_main([str(logs["root"] / "session" / "E4"), "-o", str(out)]) == 0
    assert out.exists() and 'id="E4"' in out.read_text(encoding="utf-8")
    assert "report:" in capsys.readouterr().out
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


def test_a_run_whose_dut_died_appears_as_failed_with_its_data(tmp_path):
    """The DUT crashes mid-run: the run's log and the report keep what was logged."""
    import shlex
    import sys as _sys

    from hil.dut_process import DutOptions
    from hil.emulated_target import EmulatedOptions, run_emulated
    from hil.run_logging import write_run_log
    from reports.html_report import build_report

    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.1)
    fake = shlex.quote(str(Path(__file__).resolve().parent / "fake_dut.py"))
    cmd = (f"{shlex.quote(_sys.executable)} {fake} --link {{link}} "
           f"--controller-json {{controller_json}} --die-after 400")
    r = run_emulated(exp, exp.cases[0], exp.points()[0], "aave",
                     options=EmulatedOptions(dut=DutOptions(dut_cmd=cmd), response_timeout_s=0.2))
    assert not r.complete and r.periods_done == 400
    write_run_log(r, exp, tmp_path / "died.mcap").finish()
    html = build_report([tmp_path], tmp_path / "r.html").read_text()
    assert "INCOMPLETE" in html and "lost at period 400" in html
