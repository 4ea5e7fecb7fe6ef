"""Where a campaign's runs are made: in this process, or on a Dask cluster.

Runs of a campaign are deterministic, independent and CPU-bound — what a Dask
``distributed`` cluster does well, so the bench uses one instead of a pool of its own:

* ``workers = 0``: every run in this process on the session's target, one after another;
* no ``--scheduler``: a :class:`distributed.LocalCluster` of ``workers`` processes on
  this machine, listening on 127.0.0.1 only;
* ``--scheduler tcp://HOST:8786`` (or ``tls://``): the cluster started there with
  ``dask scheduler`` / ``dask worker``; TLS comes from Dask's own configuration
  (``distributed.comm.tls.*``, docs/scale-out.md).

Each worker process opens the target once (the model target in-process; an emulated
or SIL target starts its own DUT process) and keeps it for the runs it gets. A worker
answers with its code version: a worker with other code would give other numbers, so
its runs are refused by name. Logs are written here, by the session, as each result
arrives; a worker that dies mid-run has its run made again elsewhere by the scheduler,
and a result is taken once per plan key, so no run is logged twice.
"""

from __future__ import annotations

import atexit
import logging
import os
from pathlib import Path
from typing import Iterator

from plant_rt.errors import ConfigError

from hil.errors import BenchSetupError, DutCannotConfigure

#: how long a --scheduler campaign waits for a first worker before it says so
WORKER_WAIT_S = 60.0

_WORKER_TARGETS: dict = {}


def make_run(target, plan, key: str, path: Path, extra_meta: dict):
    """Run ``plan`` on ``target`` and write its finished log to ``path``; the run as a
    :class:`~hil.session.campaign.CampaignRun`. Where the run is made, so that N workers
    write N logs at once (writing a log costs more than an E1 run on the model target)."""
    from hil.run.log_run import write_run_log
    from hil.session.campaign import CampaignRun, _fresh_name
    r = target.run(plan)
    tmp = _fresh_name(path)            # renamed into place whole: never written over
    write_run_log(r, plan.experiment, tmp, extra_meta).finish()
    os.replace(tmp, path)
    return CampaignRun.of(key, plan, r, path), r.timing


def _worker_code_version() -> str:
    """Run on every worker before a campaign (Client.run)."""
    from hil.session.campaign import code_version
    return code_version()


def run_on_worker(request, plan, key: str, log_name: str, extra_meta: dict):
    """A Dask task: ``plan`` on this worker process's target for ``request``, its log
    written here and sent back as bytes (the worker may be another machine).

    Returns (code version, CampaignRun or None, timing, log bytes, refusal or None): a
    refused run is an answer, not an error to retry."""
    import tempfile
    from hil.session.campaign import code_version
    target = _WORKER_TARGETS.get(repr(request))
    if target is None:
        from hil.targets.factory import open_target
        target = _WORKER_TARGETS[repr(request)] = open_target(request)
        atexit.register(target.close)
    with tempfile.TemporaryDirectory(prefix="hil-campaign-") as tmp:
        path = Path(tmp) / log_name
        try:
            item, timing = make_run(target, plan, key, path, extra_meta)
        except DutCannotConfigure as err:
            return code_version(), None, None, None, str(err)
        return code_version(), item, timing, path.read_bytes(), None


class InProcessRuns:
    """``workers = 0``: the session's own target, in plan order, logs written in place."""

    def __init__(self, target):
        self.target = target

    def describe(self) -> str:
        return "in this process"

    def run(self, jobs: list) -> Iterator:
        """(key, plan, log path, extra meta) → (key, plan, CampaignRun or None, timing,
        refusal or None), the log finished at its path."""
        for key, plan, path, extra in jobs:
            try:
                item, timing = make_run(self.target, plan, key, path, extra)
                yield key, plan, item, timing, None
            except DutCannotConfigure as err:
                yield key, plan, None, None, str(err)

    def close(self) -> None:
        pass


class DaskRuns:
    """A Dask client: of a local cluster it starts, or of ``scheduler``'s cluster."""

    def __init__(self, request, *, scheduler: str | None, workers: int):
        try:
            from distributed import Client, LocalCluster
        except ImportError as err:      # a dependency: only a broken install lacks it
            raise ConfigError(f"--campaign needs Dask distributed ({err}); "
                              "pip install distributed") from None
        self.request = request
        self.scheduler = scheduler
        self._cluster = None
        if scheduler:
            import dask
            try:        # Dask's own connect time-out (DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT)
                self.client = Client(scheduler, timeout=dask.config.get(
                    "distributed.comm.timeouts.connect"))
            except (OSError, TimeoutError, ValueError) as err:
                raise ConfigError(f"--scheduler {scheduler}: cannot reach a Dask scheduler "
                                  f"there ({err}); give tcp://HOST:PORT of one started with "
                                  "`dask scheduler`, with workers started by `dask worker "
                                  "tcp://HOST:PORT`") from None
            try:
                self._check_workers()
            except BaseException:
                self.client.close()
                raise
        else:
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                         processes=True, host="127.0.0.1",
                                         dashboard_address=None,
                                         silence_logs=logging.WARNING)
            try:
                self.client = Client(self._cluster)
            except BaseException:
                self._cluster.close()
                raise

    def _check_workers(self) -> None:
        """Before any run: a worker there at all (else a campaign would wait forever),
        and every worker running this code (else it would give other numbers), each
        refused by its address."""
        from hil.session.campaign import code_version
        try:
            self.client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            raise ConfigError(f"--scheduler {self.scheduler}: no Dask worker joined it in "
                              f"{WORKER_WAIT_S:g} s; start one with `dask worker "
                              f"{self.scheduler}`") from None
        try:
            versions = self.client.run(_worker_code_version)
        except Exception as err:  # noqa: BLE001 — a worker without the bench installed
            raise ConfigError(f"--scheduler {self.scheduler}: a Dask worker cannot run the "
                              f"bench ({type(err).__name__}: {err}); install this checkout "
                              "on every worker (pip install -e .)") from None
        mine = code_version()
        other = sorted(addr for addr, v in versions.items() if v != mine)
        if other:
            raise ConfigError(f"--scheduler {self.scheduler}: Dask worker(s) "
                              f"{', '.join(other)} run other code (code version "
                              f"{versions[other[0]]}, this bench {mine}): install this "
                              "checkout on every worker; nothing was run")

    def describe(self) -> str:
        n = len(self.client.scheduler_info().get("workers", {}))
        where = self.scheduler or "a local cluster (127.0.0.1)"
        return f"on {where}: {n} Dask worker(s)"

    def run(self, jobs: list) -> Iterator:
        """As :meth:`InProcessRuns.run`; each log comes back as bytes and is written to
        its path here (a temporary name, then a rename: whole or not there)."""
        from distributed import as_completed
        from hil.session.campaign import code_version, write_atomically
        mine = code_version()
        futures = {}
        for key, plan, path, extra in jobs:
            fut = self.client.submit(run_on_worker, self.request, plan, key, path.name, extra,
                                     key=f"hil-run-{key}", pure=False)
            futures[fut] = (key, plan, path)
        try:
            for fut in as_completed(list(futures)):
                key, plan, path = futures.pop(fut)
                try:
                    version, item, timing, data, refused = fut.result()
                except DutCannotConfigure:
                    raise
                except Exception as err:  # noqa: BLE001 — KilledWorker, a worker's error
                    raise BenchSetupError(
                        f"run {plan.label} failed on the Dask cluster: "
                        f"{type(err).__name__}: {err}") from err
                if version != mine:
                    raise ConfigError(
                        f"a Dask worker runs other code (code version {version}, this bench "
                        f"{mine}): install this checkout on every worker; no run of it was "
                        "kept")
                fut.release()
                if data is not None:
                    write_atomically(path, data)
                yield key, plan, item, timing, refused
        finally:
            for fut in futures:         # stopped early (an error, Ctrl-C): leave no work
                fut.cancel()

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self._cluster is not None:
                self._cluster.close()


def cpus() -> int:
    """The CPUs this process may use: one local Dask worker each, by default."""
    import os
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
        else (os.cpu_count() or 1)


def open_executor(target_factory, request, *, scheduler: str | None, workers: int):
    """The executor a campaign's options ask for (``target_factory`` gives the
    session's own target, only opened for ``workers = 0``)."""
    if scheduler is None and workers == 0:
        return InProcessRuns(target_factory())
    if workers < 0:
        raise ConfigError(f"--campaign-workers {workers}: give 0 (in this process) or more")
    return DaskRuns(request, scheduler=scheduler, workers=workers)
