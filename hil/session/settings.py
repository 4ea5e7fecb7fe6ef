"""What a bench session was asked for, resolved once and frozen: the same for both front ends.

The pytest plugin (``hil/pytest_plugin/options.py``) and ``hil run``
(``hil/cli/__init__.py``) each translate their own options into one
:class:`SessionSettings`; everything after that — the target, the run logs, the
thresholds, the report — is the :class:`~hil.session.session.Session`'s business and is
the same code for both. The checks here raise :class:`~plant_rt.errors.ConfigError`
naming the user's option; only the front ends decide how to say so (a pytest usage
error, ``hil: error:`` and exit 2).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import itertools
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

from plant_rt.errors import ConfigError, HilError

from hil.plan.experiments import EXPERIMENTS
from hil.targets.kinds import TARGET_KINDS


@dataclass(frozen=True)
class SessionSettings:
    #: the target kind asked for (a row name of :data:`hil.targets.kinds.TARGET_KINDS`)
    target: str
    link: str | None
    timing: str | None
    bench: str | None
    runs_dir: Path
    session_dir: Path
    report: Path
    full: bool
    thresholds: Path | None
    #: the target request, checked (targets.factory.CheckedRequest; a plain
    #: TargetRequest on the xdist controller of several benches, which runs none)
    request: object = None
    worker: str = ""             # pytest-xdist worker id ("" when not distributed)
    sweep_workers: int = 1
    sil_numeric: str = "float"
    operator: str | None = None      # --operator, else the bench file's [station] operator
    station: str | None = None       # --station, else the bench file's [station] name
    #: --report given: the report goes there instead of SESSION/report.html
    report_given: bool = False
    #: which front end started the session ("pytest", "hil run"): named in its log
    front_end: str = "pytest"
    #: the thresholds file's bytes as read once, when the session loaded it: the limits
    #: applied and hashed are these, whatever happens to the file later
    thresholds_data: bytes | None = None
    #: the bench file's SHA-256, taken once when the session loaded it
    bench_sha256: str | None = None
    #: --campaign N: every campaign of the session runs N draws (None: the test's
    #: @pytest.mark.campaign(runs=…), else [campaign] runs of the thresholds file)
    campaign_runs: int | None = None
    #: --scheduler: a Dask scheduler's address for the campaigns' runs (None: local)
    scheduler: str | None = None
    #: --campaign-workers: local Dask worker processes (0: in this process; None: one
    #: per CPU, or 0 in a pytest-xdist worker, whose siblings have the CPUs already)
    campaign_workers: int | None = None

    def campaign_worker_count(self) -> int:
        """--campaign-workers, else one local Dask worker per CPU — per two CPUs where a
        run keeps a DUT process busy beside the bench's — and none (in this process)
        where that makes one worker, or in a pytest-xdist worker, whose siblings have
        the CPUs already (measured in benchmarks/campaign.py)."""
        if self.campaign_workers is not None:
            return self.campaign_workers
        if self.worker:
            return 0
        from hil.session.campaign_exec import cpus
        n = cpus() // (2 if TARGET_KINDS[self.target].has_dut else 1)
        return n if n >= 2 else 0

    @property
    def thresholds_sha256(self) -> str | None:
        if self.thresholds_data is None:
            return None
        return hashlib.sha256(self.thresholds_data).hexdigest()

    @property
    def session_id(self) -> str:
        return self.session_dir.name

    def signing(self) -> dict:
        """What the report's sign-off block names: files with their hashes, who, where."""
        return {"operator": self.operator, "station": self.station,
                "bench_file": self.bench, "bench_sha256": self.bench_sha256,
                "thresholds_file": str(self.thresholds) if self.thresholds else None,
                "thresholds_sha256": self.thresholds_sha256}

    def describe(self) -> str:
        """The request as given (the made target describes itself once it exists)."""
        return TARGET_KINDS[self.target].describe_request(
            getattr(self.request, "bench", None), link=self.link, timing=self.timing,
            bench_file=self.bench)


_SESSIONS_IN_THIS_PROCESS = itertools.count(1)


def new_session_dir(runs_dir: Path) -> Path:
    """A session folder no other session gets: start time and process id, and a number
    for a second session of the same process in the same second (``hil.cli.main`` called
    twice by a script). Not created here: the first log of the session creates it."""
    stem = _dt.datetime.now().strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}"
    while True:
        n = next(_SESSIONS_IN_THIS_PROCESS)
        path = runs_dir / (stem if n == 1 else f"{stem}-{n}")
        if not path.exists():
            return path


def check_runs_dir(runs_dir: Path, where: str) -> None:
    """The run logs must be writable there: say so before any run starts, once.

    Tried, not asked (``os.access`` says yes to root everywhere, /proc included): the
    missing folders are made and a file is written in the last, then all of it is
    removed again — nothing is left behind (the pytest plugin is active in every pytest
    run of this environment).
    """
    existing, missing = runs_dir, []
    while not existing.exists() and existing != existing.parent:
        missing.append(existing)
        existing = existing.parent
    if not existing.is_dir():
        raise ConfigError(f"{where} {runs_dir}: {existing} is not a folder; the run "
                          "logs (MCAP) need a folder")
    made = []
    try:
        for folder in reversed(missing):
            folder.mkdir()
            made.append(folder)
        fd, probe = tempfile.mkstemp(prefix=".hil-write-probe-", dir=runs_dir)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ConfigError(f"{where} {runs_dir}: cannot write the run logs there "
                          f"({err.strerror or err}); give --runs-dir a folder you can "
                          "write to") from None
    finally:
        for folder in reversed(made):
            try:
                folder.rmdir()
            except OSError:
                pass


def resolve_thresholds(path: Path, given: str | None, where: str
                       ) -> tuple[Path, bytes] | None:
    """The thresholds file ``path`` and its bytes, read and checked once, now: a bad one
    is one usage error, and what the session applies and hashes is this copy.

    Given (``given`` as the user wrote it, ``where`` names the option) and missing: an
    error. Not given and the default missing: None — a measurement then fails with the reason (a pytest run of another
    project is not disturbed). An experiment id the bench does not know is an error: a
    typo in an id would never be judged, nor reported unused.
    """
    from runrecord.thresholds import load_thresholds
    if not path.exists():
        if given:
            raise ConfigError(f"{where} {given}: no such file (the acceptance "
                              "thresholds: see testcases/thresholds.toml)")
        return None
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{where} {path}: cannot read it: {err}") from None
    try:
        entries = load_thresholds(path, data)
    except HilError as err:
        raise ConfigError(str(err)) from None
    from hil.session.campaign_rules import campaign_rules
    from runrecord.thresholds import campaign_table
    try:                            # [campaign]: checked now too, not at the first campaign
        campaign_rules(campaign_table(path, data), str(path))
    except HilError as err:
        raise ConfigError(str(err)) from None
    unknown = sorted({e for e, _, _ in entries if e not in EXPERIMENTS})
    if unknown:
        raise ConfigError(f"{path}: experiment(s) {', '.join(unknown)} unknown; the "
                          f"experiments are {', '.join(EXPERIMENTS)}")
    from dsp_sim.controllers.registry import CONTROLLERS
    strangers = sorted(f'[{e}."{m}".{c}]' for e, m, c in entries if c not in CONTROLLERS)
    if strangers:           # a misspelt controller's limit would be judged by nothing
        raise ConfigError(f"{path}: {', '.join(strangers)} name(s) no controller; the "
                          f"controllers are {', '.join(CONTROLLERS)}")
    from hil.run.run_metrics import check_threshold_unit, metric_unit
    for (e, m, c), thr in entries.items():
        check_threshold_unit(f'[{e}."{m}".{c}]', path, thr.unit, metric_unit(m))
    return path, data
