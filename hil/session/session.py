"""One bench session, the same for ``pytest testcases`` and ``hil run``.

A :class:`Session` owns what makes a run evidence: the target (opened once, from the
checked request), running an experiment's plans, every run's MCAP log under
``runs/<session>/`` (complete on disk before the next file's runs start), the
INCONCLUSIVE bookkeeping of who read which run, measurements against the thresholds
file, the session log (``session.mcap``) and the HTML report with the ``runs/latest``
pointer at the end.

It never talks to pytest: it raises typed errors (:class:`~hil.errors.BenchSetupError`:
no run can be made at all; :class:`~hil.errors.TargetUnavailable`: a tool is missing;
:class:`~plant_rt.errors.ConfigError`: a measurement without a limit), returns refused
runs in :attr:`ResultSet.refused`, and reports progress through the ``progress``
callable it is given. The front ends (``hil/pytest_plugin``, ``hil/cli``) decide how to
show each.
"""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path
from typing import Callable

from plant_rt.errors import ConfigError
from runrecord import git_revision
from runrecord.measurements import Measurement

from hil.errors import BenchSetupError
from hil.plan.experiments import Experiment, get_experiment, paper_value
from hil.plan.run_plan import plan_experiment
from hil.run.log_run import finish_run_log, log_name, start_run_log, write_run_log
from hil.run.run_metrics import check_threshold_unit, metric_unit
from hil.session.outcomes import OutcomeBook
from hil.session.results import RefusedRun, ResultSet
from hil.session.settings import SessionSettings
from hil.session.sweep import run_plans

REPORT_TITLE = "PMSM HIL acceptance report"


def run_label(r) -> str:
    """``run E1 sine/nominal/aave``: which run a reason is about."""
    return f"run {r.experiment} {r.case}/{r.point}/{r.controller}"


def group_of(reader: str) -> str:
    """The group whose runs are finished together: a pytest node id's test file (its
    module-scoped experiments), or the whole name of any other reader (``hil run E1``)."""
    return reader.split("::")[0]


class Session:
    """Runs experiments on the configured target, logs each run, caches results."""

    def __init__(self, settings: SessionSettings,
                 progress: Callable[[str], None] | None = None):
        self.settings = settings
        self.progress = progress or (lambda line: None)
        self._cache: dict = {}
        self.logs: dict[int, object] = {}       # id(RunResult) → its RunLog
        self._logs_by_group: dict[str, list] = {}  # group → logs of the runs it made
        self._thresholds = None
        self._campaign_rules = None
        self._target = None
        #: who reads results now (a pytest node id; ``hil run E1``): runs it reads are
        #: noted for it
        self.current_test = ""
        #: reader → the INCONCLUSIVE runs it used (id → RunResult)
        self._inconclusive: dict[str, dict] = {}
        #: reader → INCONCLUSIVE reasons that are no run's (note_inconclusive)
        self._noted: dict[str, list] = {}
        #: group → the INCONCLUSIVE runs its readers asked for (id → RunResult)
        self._inconclusive_groups: dict[str, dict] = {}
        #: reader → the runs it read (id → RunResult)
        self._used: dict[str, dict] = {}
        #: reader → thresholds keys its measurements were judged against
        self.thresholds_used: dict[str, set] = {}
        #: test → ``experiment.name.controller`` of each limited measurement it wrote to a
        #: run log: its outcome in the session log names them, so that a report missing
        #: one of them (a run log deleted or cut) cannot pass (reports/verdict.py)
        self.measured: dict[str, set] = {}
        #: id → log of a run whose group ended before any reader measured on it: it stays
        #: open for a later file that reads the run from the cache and measures it
        #: (E5 runs E1 for its bound, test_e1 measures E1), until that file is done or
        #: the session closes (its data and result are on disk already)
        self._unclaimed: dict[int, object] = {}
        self.book = OutcomeBook(settings.session_dir, self.session_meta)

    def session_meta(self) -> dict:
        """The session log's first record: who, what, where, against which limits."""
        s = self.settings
        return {"session": s.session_id, "target": s.describe(), "front_end": s.front_end,
                "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(
                    timespec="seconds"),
                "git_revision": git_revision(), "full": s.full, **s.signing(),
                # the limits applied, as loaded: a re-judgement can show them without the
                # file (which may have been edited or lost since)
                "thresholds_toml": s.thresholds_data.decode("utf-8")
                if s.thresholds_data is not None else None}

    # --- who used which run
    def note_use(self, runs) -> None:
        """The current reader read these runs: remember them, and the inconclusive
        ones' reasons."""
        for r in runs:
            self._used.setdefault(self.current_test, {})[id(r)] = r
            if getattr(r, "inconclusive", ()):
                self._inconclusive.setdefault(self.current_test, {})[id(r)] = r

    def _note_group(self, results, reader: str) -> None:
        """Runs a group asked for (run or from the cache): any inconclusive one makes
        every reader of the group INCONCLUSIVE. Coarse on purpose — a run reached
        through a fixture, a copy or a NumPy array is not seen by ResultSet's
        bookkeeping, and a false PASS is worse than a wider INCONCLUSIVE."""
        for r in results:
            if getattr(r, "inconclusive", ()):
                self._inconclusive_groups.setdefault(group_of(reader), {})[id(r)] = r

    def inconclusive_reasons(self, reader: str) -> list[str]:
        """Why ``reader`` is INCONCLUSIVE, each reason naming its run, and saying so
        when the run is one another reader of the group used."""
        own = self._inconclusive.get(reader, {})
        group = {k: r for k, r in self._inconclusive_groups.get(group_of(reader), {}).items()
                 if k not in own}
        out = [f"{run_label(r)}: {x}" for r in own.values() for x in r.inconclusive]
        out += self._noted.get(reader, [])
        out += [f"{run_label(r)}, a run of this test file this test did not read: {x}"
                for r in group.values() for x in r.inconclusive]
        return list(dict.fromkeys(out))

    def used_complete_runs(self, reader: str) -> bool:
        """The reader read at least one run, and every run it read is complete and
        conclusive (a known deviation must rest on a measurement that really ran)."""
        used = list(self._used.get(reader, {}).values())
        return bool(used) and all(r.complete and not r.inconclusive for r in used)

    # --- thresholds
    @property
    def thresholds(self) -> dict:
        if self._thresholds is None:
            from runrecord.thresholds import load_thresholds
            s = self.settings        # the copy read when the session loaded it
            self._thresholds = (load_thresholds(s.thresholds, s.thresholds_data)
                                if s.thresholds else {})
        return self._thresholds

    @property
    def campaign_rules(self):
        """The ``[campaign]`` rules of the thresholds file as loaded (defaults without
        one): hil/session/campaign_rules.py."""
        if self._campaign_rules is None:
            from hil.session.campaign_rules import CampaignRules, campaign_rules
            from runrecord.thresholds import campaign_table
            s = self.settings
            self._campaign_rules = (campaign_rules(campaign_table(s.thresholds,
                                                                  s.thresholds_data),
                                                   str(s.thresholds))
                                    if s.thresholds else CampaignRules())
        return self._campaign_rules

    # --- running
    @property
    def target(self):
        """The session's target, made once by its row of the target table (checks
        happen there; :class:`~hil.errors.TargetUnavailable` when a tool is missing)."""
        if self._target is None:
            from hil.targets.factory import open_target
            self._target = open_target(self.settings.request)
        return self._target

    def run(self, experiment, controllers=None, overrides=None, *, full=None,
            test: str = "") -> ResultSet:
        """Every case × point × controller of ``experiment`` on the session's target, each
        run logged the moment it ends; cached (the same request runs once a session).
        Runs the DUT refuses are in the result's ``refused``; the others still run."""
        exp = experiment if isinstance(experiment, Experiment) else get_experiment(experiment)
        full = self.settings.full if full is None else full
        controllers = tuple(dict.fromkeys(controllers)) if controllers else None  # once each
        key = (exp, controllers or (), tuple(sorted((overrides or {}).items())), full)
        test = test or self.current_test
        if key in self._cache:
            self._note_group(self._cache[key], test)
            return self._cache[key]
        t0 = time.monotonic()
        target = self.target
        self.progress(f"{exp.id} {exp.title}: {len(exp.points(full)) * len(exp.cases)} "
                      f"point(s) on {target.describe()}")
        extra = self._run_meta(exp, test)
        plans = plan_experiment(exp, controllers, full=full, overrides=overrides)

        def log_result(plan, log, r):
            """Right after each run: its result record, before the next run starts."""
            self.logs[id(r)] = (finish_run_log(log, r) if log is not None
                                else write_run_log(r, exp, self._log_path(r), extra))
            self._logs_by_group.setdefault(group_of(test), []).append(self.logs[id(r)])

        refused: list[RefusedRun] = []

        def note_refused(plan, err):
            refused.append(RefusedRun.of(plan, err))
            self.progress(f"{exp.id} case={plan.case.label} point={plan.point.label} "
                          f"controller={plan.controller}: REFUSED by the DUT: {err}")

        if not self.settings.worker:     # (an xdist worker's outcomes are its controller's
            self.book.open()             # to book) a session killed from here on leaves
                                         # a session log that says so
        try:
            outcomes = run_plans(
                target, plans, progress=self.progress, workers=self.settings.sweep_workers,
                open_log=lambda plan: start_run_log(plan, target, self._log_path(plan),
                                                    extra),
                on_result=log_result, on_refused=note_refused)
        except BenchSetupError:
            if not self.logs:   # the DUT was never reached: nothing of this session ran
                self.book.discard()
            raise
        results = ResultSet((r for _, _, r in outcomes), on_use=self.note_use,
                            refused=refused)
        self.progress(f"{exp.id} done in {time.monotonic() - t0:.1f} s")
        self._note_group([r for _, _, r in outcomes], test)
        self._cache[key] = results
        return results

    def run_campaign(self, experiment, runs: int | None = None, controllers=None,
                     overrides=None, *, full=None, test: str = ""):
        """A campaign of ``experiment`` (hil/session/campaign_run.py): --campaign N, else
        ``runs``, else [campaign] runs; its record and measurements beside the run logs.
        Returns (CampaignResult, measurements); the same request runs once a session."""
        from hil.session.campaign_run import run_campaign, write_campaign_record
        exp = experiment if isinstance(experiment, Experiment) else get_experiment(experiment)
        test = test or self.current_test
        s = self.settings
        runs = s.campaign_runs or runs or self.campaign_rules.runs
        full = s.full if full is None else full
        controllers = tuple(dict.fromkeys(controllers)) if controllers else None
        key = ("campaign", exp, runs, controllers or (),
               tuple(sorted((overrides or {}).items())), full)
        if key not in self._cache:
            result = run_campaign(self, exp, runs, controllers, overrides, full=full,
                                  test=test, scheduler=s.scheduler,
                                  workers=s.campaign_worker_count())
            self._cache[key] = (result, write_campaign_record(self, result, test)[1])
        return self._cache[key]

    def keep_log(self, owner, log, test: str) -> None:
        """``log`` stays open for measurements of ``owner`` (a run, a campaign) until the
        readers of ``test``'s group are done."""
        self.logs[id(owner)] = log
        self._logs_by_group.setdefault(group_of(test), []).append(log)

    def record_campaign_measurement(self, result, m) -> None:
        """A reader took campaign measurement ``m``: into the campaign record, so the
        report counts it (ConfigError once the record was finished, as for a run)."""
        log = self._claim_log(result, self.current_test)
        if log is None or log.finished:
            raise ConfigError(
                f"campaign measurement {m.name!r}: the campaign record of "
                f"{result.experiment.id} was finished when the tests of the file that first "
                "measured it were done; read a campaign in the tests of one file")
        log.measurement(m)

    def note_inconclusive(self, reader: str, reason: str) -> None:
        """``reader`` read a result the bench cannot call PASS or FAIL that is no run's
        (a campaign's claim within its noise): the reader is INCONCLUSIVE with it."""
        self._noted.setdefault(reader, []).append(reason)

    def _run_meta(self, exp: Experiment, test: str) -> dict:
        """What every run log of this session says beyond the run itself: who asked
        for it, which session, the signed files and the limits that apply."""
        s = self.settings
        return {"test": test, "session": s.session_dir.name, "worker": s.worker or "main",
                **s.signing(), "thresholds": {
                    f"{e}.{m}.{c}": {"limit": str(t.limit), "unit": t.unit,
                                     "paper": paper_value(e, m, c), "why": t.why}
                    for (e, m, c), t in self.thresholds.items() if e == exp.id}}

    def _log_path(self, r) -> Path:
        prefix = f"{self.settings.worker}_" if self.settings.worker else ""
        path = self.settings.session_dir / log_name(r, prefix)
        n = 1
        while path.exists():
            n += 1
            path = path.with_name(path.stem.rsplit("__", 1)[0] + f"__{n}.mcap")
        return path

    # --- measuring
    def measure(self, name, value, *, experiment, controller="", run=None, unit="",
                note="", info=False, attachment=None, expected_fail=False,
                reader: str | None = None) -> Measurement:
        """A measurement with the limit of the thresholds file's entry
        [experiment."name".controller], written to ``run``'s log.

        No entry and not ``info``: a ConfigError naming the key and the file (``info``:
        nothing is asserted on it, it is reported as INFO). The paper's value comes from
        the experiment's paper table; a value that rests on a run the bench cannot stand
        behind is INCONCLUSIVE.
        """
        reader = self.current_test if reader is None else reader
        path = self.settings.thresholds
        if path is None:
            raise ConfigError(
                f"measure({name!r}): no thresholds file — testcases/thresholds.toml was "
                "not found; give --thresholds FILE")
        key = f'[{experiment}."{name}".{controller or "…"}]'
        dotted = f"{experiment}.{name}.{controller}"      # thresholds_used's and measured's
        thr = self.thresholds.get((experiment, name, controller))
        if thr is None and not info:
            raise ConfigError(f"measure({name!r}): no limit for {key} in {path}: add the "
                              "entry (min and/or max, unit, why), or pass info=True if the "
                              "test asserts nothing on it")
        if thr is not None and info:
            raise ConfigError(f"measure({name!r}, info=True): {key} has a limit in {path} "
                              "— a limited measurement is judged: drop info=True")
        if thr is not None:
            check_threshold_unit(key, path, thr.unit, unit or metric_unit(name))
            self.thresholds_used.setdefault(reader, set()).add(dotted)
        if run is not None:
            self.note_use([run])
        log = self._claim_log(run, reader)
        if log is not None and log.finished:
            raise ConfigError(
                f"measure({name!r}): the log of run {run.experiment} {run.case} {run.point} "
                f"{run.controller} was finished when the tests of the file that first "
                "measured it were done, so this measurement could not be kept; measure a run "
                "in the tests of one file (its runs are cached, not re-run, for other files)")
        # a value may come from any run the reader read, not only ``run``
        reasons = list(dict.fromkeys([
            *(f"{run_label(run)}: {x}" for x in getattr(run, "inconclusive", ())),
            *self.inconclusive_reasons(reader)]))
        m = Measurement(name=name, value=float(value), unit=thr.unit if thr else unit,
                        limit=thr.limit if thr else None,
                        paper=paper_value(experiment, name, controller),
                        experiment=experiment, controller=controller,
                        why=thr.why if thr else "", note=note, expected_fail=expected_fail,
                        inconclusive="; ".join(reasons), attachment=attachment)
        if log is not None:
            log.measurement(m)
            if thr is not None:
                self.measured.setdefault(reader, set()).add(dotted)
        return m

    def capture(self, run, capture):
        """The :class:`~hil.run.capture.CaptureWindow` of ``capture`` in ``run``'s record,
        written to the run's log (``/capture``: the report zooms into it); None when the
        trigger never fired, and nothing is written."""
        from hil.run.capture import take_capture
        window = take_capture(run.data, run.plant.ts_s, capture)
        log = self._claim_log(run, self.current_test)
        if log is not None and log.finished:
            raise ConfigError(
                f"capture({capture.name!r}): the log of run {run_label(run)} was finished "
                "when the tests of the file that first measured it were done; capture a run "
                "in the tests of one file")
        if window is not None and log is not None:
            log.capture(window.to_message())
        return window

    def judge_metrics(self, results: ResultSet, reader: str) -> list[Measurement]:
        """Each run's metrics against the thresholds entries that name exactly that run:
        the experiment, the metric by its name and a controller with one run in
        ``results`` (``hil run``). An entry of a sweep (several runs per controller) is
        the test case's to judge: which run or which aggregate it means is in the test."""
        by_controller = _runs_by_controller(results)
        out = []
        for (e, metric, controller), _ in sorted(self.thresholds.items()):
            runs = by_controller.get(controller, [])
            if len(runs) != 1 or runs[0].experiment != e or metric not in runs[0].metrics:
                continue
            r = runs[0]
            out.append(self.measure(metric, r.metrics[metric], experiment=e,
                                    controller=controller, run=r, reader=reader,
                                    note="(hil run: this run's metric against the "
                                         "thresholds entry; known deviations are the test "
                                         "cases')"))
        return out

    def unjudged_entries(self, results: ResultSet) -> list[str]:
        """The thresholds entries of the controllers in ``results`` that
        :meth:`judge_metrics` leaves alone, each with why: ``hil run`` prints them, so
        that a limit under a misspelt metric name is never dropped in silence."""
        by_controller = _runs_by_controller(results)
        out = []
        for (e, metric, controller), _ in sorted(self.thresholds.items()):
            runs = by_controller.get(controller, [])
            if not runs or runs[0].experiment != e:
                continue
            key = f'[{e}."{metric}".{controller}]'
            if len(runs) != 1:
                out.append(f"{key}: {len(runs)} runs of {controller} (a sweep's entry: "
                           "its test case judges it)")
            elif metric not in runs[0].metrics:
                out.append(f"{key}: no metric of the run has that name (a test case's own "
                           "measurement, which pytest testcases judges — or a typo)")
        return out

    # --- ending
    def finish_logs_of(self, group: str) -> None:
        """The readers of ``group`` are done: finish the logs of the runs it made or
        measured, so they are complete on disk (a later SIGKILL of the session cannot
        touch them). A log nobody has measured on yet is left open for a later reader
        (:attr:`_unclaimed`)."""
        done = []
        for log in self._logs_by_group.pop(group, []):
            if getattr(log, "readings", 1):
                done.append(log)
            else:
                self._unclaimed[id(log)] = log
        _finish_all(done)

    def _claim_log(self, run, reader: str):
        """``run``'s log, for ``reader`` to measure or capture on: a log left open by the
        group that ran it becomes ``reader``'s group's, finished when that one is done."""
        log = self.logs.get(id(run)) if run is not None else None
        if log is not None and self._unclaimed.pop(id(log), None) is not None:
            self._logs_by_group.setdefault(group_of(reader or ""), []).append(log)
        return log

    def close(self) -> None:
        """Finish every run log and close the target (its DUT: CONTROL STOP, process
        ended)."""
        _finish_all(self.logs.values())
        if self._target is not None:
            self._target.close()

    def has_run_logs(self) -> bool:
        d = self.settings.session_dir
        return d.is_dir() and any(d.glob("*.mcap"))

    def write_report(self):
        """The session's HTML report from its log files, and ``runs/latest`` pointed at
        it; returns :class:`reports.report_page.WrittenReport` (path, verdict)."""
        from reports.latest import point_to_latest
        from reports.report_page import write_report
        s = self.settings
        page = write_report([s.session_dir], s.report, title=REPORT_TITLE)
        point_to_latest(s.runs_dir, s.session_dir, s.report)
        return page


def _runs_by_controller(results: ResultSet) -> dict[str, list]:
    by_controller: dict[str, list] = {}
    for r in list.__iter__(results):
        by_controller.setdefault(r.controller, []).append(r)
    return by_controller


def _finish_all(logs) -> None:
    for log in list(logs):
        try:
            log.finish()
        except Exception:  # noqa: BLE001 — never lose the other logs over one
            pass
