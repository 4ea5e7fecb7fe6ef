"""The bench's pytest plugin (entry point ``pytest11: hil``): hooks and fixtures over
one :class:`hil.session.Session`.

    pytest testcases                       # emulated DSP over a local socket, lockstep
    pytest testcases --target model        # in-process, fastest
    pytest testcases --hil --bench b.toml  # the real board

Options are resolved once into frozen :class:`~hil.session.settings.SessionSettings`
(``options.py``). Fixtures: ``hil_settings``, ``hil_session`` (the session: runs
experiments on the chosen target, logs every run to MCAP, caches results across tests),
``measure`` (a measurement with the limit of ``testcases/thresholds.toml``, into the
run's log and the JUnit XML) and ``claim``. The session raises typed errors; only here
do they become ``pytest.skip`` / ``pytest.exit``. At the end of the session the HTML
report is built from the session's MCAP files and its path printed.
"""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from plant_rt.errors import ConfigError, HilError

from hil.errors import BenchSetupError, TargetUnavailable
from hil.pytest_plugin import options, signals, verdicts
from hil.pytest_plugin.stash import (report_key, session_key, settings_key, unused_key,
                                     verdict_key)
from hil.session.session import Session, group_of
from hil.session.settings import SessionSettings
from hil.targets.kinds import TARGET_KINDS


class PytestSession(Session):
    """The session as tests see it (``hil_session``): its typed errors said pytest's way —
    a target that cannot be made here or a run the DUT refuses skips the test with the
    reason; a bench that cannot reach its DUT at all ends the session, said once."""

    def run(self, *args, **kwargs):
        try:
            results = super().run(*args, **kwargs)
        except TargetUnavailable as err:
            pytest.skip(f"--target {self.settings.target}: {err}")
        except BenchSetupError as err:
            pytest.exit(f"hil: no test can run on {self.target.describe()}: {err}",
                        returncode=pytest.ExitCode.USAGE_ERROR)
        if results.refused:             # protocol v2: a setting this DUT cannot take
            pytest.skip(results.refused[0].reason)
        return results


def pytest_addoption(parser):
    options.addoption(parser)


def pytest_configure_node(node):
    """xdist controller → worker: share one session folder for every worker's logs."""
    s = node.config.stash[settings_key]
    node.workerinput["hil_session_dir"] = str(s.session_dir)


def pytest_configure(config):
    options.keep_files_together(config)
    config.addinivalue_line("markers", "hil_only: needs the real board (--hil)")
    config.addinivalue_line("markers", "experiment(id): the paper experiment a test checks")
    config.addinivalue_line("markers", "campaign(runs=N): the test judges a campaign of N "
                                       "draws (the campaign fixture; --campaign N overrides)")
    config.addinivalue_line("markers", "known_deviation(claim): a paper claim this bench "
                                       "measurably does not reproduce (strict: XFAIL with "
                                       "this run's numbers, FAIL once it holds)")
    for plugin, name in ((verdicts, "hil-verdicts"), (signals, "hil-signals")):
        if not config.pluginmanager.is_registered(plugin):
            config.pluginmanager.register(plugin, name)
    config.pluginmanager.register(verdicts.Booker(config))
    config.stash[settings_key] = options.resolve(config)


def pytest_report_header(config):
    s = config.stash[settings_key]
    return [f"hil: {s.describe()}; run logs in {s.session_dir}"]


def pytest_collection_modifyitems(config, items):
    s = config.stash[settings_key]
    if TARGET_KINDS[s.target].board:
        return
    skip = pytest.mark.skip(reason="needs the real board: run with --hil --bench BENCH.toml")
    for item in items:
        if item.get_closest_marker("hil_only"):
            item.add_marker(skip)


@pytest.fixture(scope="session")
def hil_settings(request) -> SessionSettings:
    return request.config.stash[settings_key]


@pytest.fixture(scope="session")
def hil_session(request) -> PytestSession:
    return request.config.stash[session_key]


@pytest.fixture
def measure(request, hil_session):
    """``measure(name, value, experiment=…, controller=…, run=RunResult, unit=…, note=…,
    info=False, attachment=None)`` → :class:`runrecord.measurements.Measurement`.

    The limit and unit come from the thresholds file's entry
    [experiment."name".controller]; a measurement without one is an error naming the
    key and the file, unless ``info=True`` says nothing is asserted on it (it is then
    reported as INFO beside the paper's value, and asking whether it passed is an
    error). The measurement is written to ``run``'s MCAP log (``attachment``, plain JSON
    such as a signal and its band, goes with it for the report to draw) and to the JUnit
    XML properties; a run the bench cannot stand behind makes it INCONCLUSIVE. The test
    asserts on ``.passed`` (:meth:`hil.session.Session.measure`).
    """
    def _measure(name, value, *, experiment, controller="", run=None, unit="", note="",
                 info=False, attachment=None):
        m = hil_session.measure(
            name, value, experiment=experiment, controller=controller, run=run, unit=unit,
            note=note, info=info, attachment=attachment, reader=request.node.nodeid,
            expected_fail=request.node.get_closest_marker("known_deviation") is not None)
        junit = {k: v for k, v in m.to_dict().items() if k != "attachment"}  # plots: log only
        request.node.user_properties.append((f"{experiment}.{name}.{controller}",
                                             json.dumps(junit)))
        return m

    return _measure


@pytest.fixture
def capture(hil_session):
    """``capture(run, trigger, pre_s=0.005, post_s=0.02, name=…)`` →
    :class:`hil.run.capture.CaptureWindow` (None: the trigger never fired): the periods
    of ``run`` around its trigger (``OnFaultOnset``, ``OnDutFault``, ``OnLevel``, from
    hil.run.capture), written to the run's log and zoomed into by the report."""
    from hil.run.capture import Capture

    def _capture(run, trigger, *, pre_s=0.005, post_s=0.02, name=None):
        return hil_session.capture(run, Capture(name or trigger.describe(), trigger,
                                                pre_s, post_s))

    return _capture


@pytest.fixture
def campaign(request, hil_session):
    """``campaign(experiment, controllers=None, overrides=None)`` →
    :class:`hil.session.campaign_outcome.CampaignOutcome`: the experiment run as a
    campaign (docs/scale-out.md) of ``--campaign N`` draws, else the test's
    ``@pytest.mark.campaign(runs=N)``, else ``[campaign] runs``; one campaign per request
    and session. ``.get(name, controller)`` gives one of its measurements (a limit as a
    pass rate, a claim as a paired gain); a claim within the noise makes the test that
    reads it INCONCLUSIVE with the interval."""
    from hil.session.campaign_outcome import CampaignOutcome
    marker = request.node.get_closest_marker("campaign")
    runs = marker.kwargs.get("runs") if marker is not None else None
    reader = request.node.nodeid

    def _campaign(experiment, controllers=None, overrides=None):
        try:
            result, measurements = hil_session.run_campaign(
                experiment, runs, controllers, overrides, test=reader)
        except TargetUnavailable as err:
            pytest.skip(f"--target {hil_session.settings.target}: {err}")
        except BenchSetupError as err:
            pytest.exit(f"hil: no test can run on {hil_session.settings.describe()}: {err}",
                        returncode=pytest.ExitCode.USAGE_ERROR)
        if result.refused:
            pytest.skip(result.refused[0].reason)

        bench_broke = [f"run {x.experiment} {x.case}/{x.point}/{x.controller} draw "
                       f"{x.draw}: {'; '.join(x.inconclusive)}"
                       for x in result.items if x.inconclusive]

        def on_read(m):
            # a campaign's verdict rests on all its runs: one the bench cannot stand
            # behind makes every reader of it INCONCLUSIVE, as for a single run
            while bench_broke:
                hil_session.note_inconclusive(reader, bench_broke.pop(0))
            m = replace(m, expected_fail=request.node.get_closest_marker(
                "known_deviation") is not None)
            hil_session.record_campaign_measurement(result, m)
            junit = {k: v for k, v in m.to_dict().items() if k != "attachment"}
            request.node.user_properties.append(
                (f"{m.experiment}.{m.name}.{m.controller}", json.dumps(junit)))
            if m.inconclusive:
                hil_session.note_inconclusive(reader, f"{m.name}[{m.controller}]: "
                                                      f"{m.inconclusive}")
            return m

        return CampaignOutcome(result, measurements, on_read)

    return _campaign


@pytest.fixture
def claim():
    """``claim(holds, measured)``: state a paper claim in a test marked
    ``@pytest.mark.known_deviation("…")``; ``measured`` is this run's numbers, which
    become the XFAIL reason when the claim is not met (hil.pytest_plugin.verdicts)."""
    return verdicts.check_claim


def pytest_sessionstart(session):
    config = session.config
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    capture = config.pluginmanager.get_plugin("capturemanager")

    def progress(line: str) -> None:
        """One line on the terminal even while pytest captures output (long runs)."""
        if reporter is None:
            return
        if capture is not None:
            with capture.global_and_fixture_disabled():
                reporter.ensure_newline()
                reporter.write_line(f"[hil] {line}")
        else:
            reporter.write_line(f"[hil] {line}")

    config.stash[session_key] = PytestSession(config.stash[settings_key], progress)


def pytest_runtest_setup(item):
    hs = item.config.stash.get(session_key, None)
    if hs is not None:
        hs.current_test = item.nodeid


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item, nextitem):
    """After the last test of a file, finish the run logs that file's experiments made."""
    hs = item.config.stash.get(session_key, None)
    done = group_of(item.nodeid)
    if hs is not None and (nextitem is None or group_of(nextitem.nodeid) != done):
        hs.finish_logs_of(done)


def pytest_sessionfinish(session, exitstatus):
    config = session.config
    hs = config.stash.get(session_key, None)
    if hs is None:
        return
    hs.close()
    s = hs.settings
    if hasattr(config, "workerinput"):
        return                    # a worker: the controller builds one report for all
    unused = verdicts.unused_thresholds(config, hs)
    if unused and session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    config.stash[unused_key] = unused
    hs.book.finish({"exitstatus": int(session.exitstatus), "unused_thresholds": unused,
                    "thresholds_file": str(s.thresholds) if s.thresholds else None})
    if not hs.has_run_logs():
        return
    try:
        page = hs.write_report()
        config.stash[report_key] = str(s.report)
        config.stash[verdict_key] = page.verdict
    except (ImportError, HilError, OSError, ConfigError) as err:
        config.stash[report_key] = f"NOT written: {err}"


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    hs = config.stash.get(session_key, None)
    if hs is None or hasattr(config, "workerinput"):
        return
    tr = terminalreporter
    inconclusive = tr.stats.get(verdicts.INCONCLUSIVE, [])
    if inconclusive:
        tr.write_sep("=", "INCONCLUSIVE (the bench broke its own contract, or a campaign's "
                          "result lies within its noise: neither PASS nor FAIL)", yellow=True)
        for rep in inconclusive:
            tr.write_line(f"INCONCLUSIVE {rep.nodeid} - {verdicts.reason_of(rep)}")
    unused = config.stash.get(unused_key, [])
    if unused:
        tr.write_sep("=", "thresholds entries no test used", red=True)
        tr.write_line(f"{hs.settings.thresholds}: {len(unused)} entr(y/ies) no test of "
                      "this session judged a measurement against — a typo in a key, or a "
                      "limit nobody checks; fix or remove them:")
        for key in unused:
            tr.write_line(f"  {key}")
    if report_key not in config.stash:
        return
    tr.write_sep("-", "HIL acceptance")
    tr.write_line(f"run logs (MCAP): {hs.settings.session_dir}")
    verdict = config.stash.get(verdict_key, "")
    tr.write_line(f"HTML report: {config.stash[report_key]}"
                  + (f" (verdict {verdict}; {hs.settings.runs_dir / 'report.html'} opens "
                     "the latest)" if verdict else ""))
