"""A campaign: one experiment run N times over declared perturbations.

Each run of a campaign is an ordinary run — its own plan, its own MCAP log with its
switching digest — whose true plant and load are draw ``i`` of
:mod:`hil.plan.perturbations`. What makes it a campaign is here: the plans (every case ×
point × controller × draw, the same draw for every controller so that gains are
paired), the key of each plan, and the result cache that makes a campaign resumable.

**Resumable.** A deterministic run (model target, or a DUT in lockstep) is a function of
its plan and the code. Its key is the SHA-256 of the complete plan, the target request
and the code version (:func:`code_version`); when its log is finished, a copy goes to
``runs/cache/<key>.mcap`` with a small JSON summary beside it. A campaign started again
(after a SIGKILL half way, or the same one next week on unchanged code) takes every run
it finds there — the log is copied into the new session folder, so the session holds
each run once — and runs only the others. Real-time runs and INCONCLUSIVE runs are never
cached: they are not a function of their plan.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from hil.plan.experiments import Experiment
from hil.plan.perturbations import draw, perturbed
from hil.plan.run_plan import RunPlan, plan_experiment
from hil.run.code_version import code_version  # noqa: F401 (the campaign's cache key)
from hil.session.campaign_rules import CampaignRules

def campaign_plans(exp: Experiment, runs: int, rules: CampaignRules,
                   controllers: tuple | None = None, *, full: bool = False,
                   overrides: dict | None = None) -> list[RunPlan]:
    """Draw-major: draw 0 of every case × point × controller, then draw 1, …; so a
    campaign stopped early still has whole pairs, and every controller of a draw gets
    the same perturbed plant (the gain is paired)."""
    base = plan_experiment(exp, controllers, full=full, overrides=overrides)
    out = []
    for i in range(runs):
        d = draw(rules.perturbations, rules.seed, i)
        out.extend(perturbed(p, d, rules.perturbations) for p in base)
    return out


#: bench-file fields that never change a run nor its log's labels: where the file was,
#: the per-session CAN group, the pinned CPU, who and where
_NOT_IDENTITY = ("path", "can_channel", "cpu", "operator", "station")


def request_identity(request) -> str:
    """What of a checked target request a run and its log's labels depend on: the rung,
    the link kind, the timing, the DUT command, the numeric build and the bench
    settings — not the per-session CAN group or xdist worker index, so that the
    sessions of one runs folder share their deterministic runs."""
    from dataclasses import asdict, is_dataclass
    req = getattr(request, "request", request)
    bench = getattr(request, "bench", None)
    parts = {"kind": getattr(request, "kind", getattr(req, "kind", None)),
             "sil_numeric": getattr(req, "sil_numeric", None),
             "dut_cmd": getattr(req, "dut_cmd", None)}
    if is_dataclass(bench):
        parts["bench"] = {k: v for k, v in asdict(bench).items() if k not in _NOT_IDENTITY}
    return json.dumps(parts, sort_keys=True, default=str)


def plan_key(plan: RunPlan, target_request: str) -> str:
    """The identity of a run: the complete plan (its frozen dataclasses' repr holds
    every setting, the reference, the load and the draw), the target asked for and the
    code version."""
    h = hashlib.sha256()
    for part in (repr(plan), target_request, code_version()):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:24]


@dataclass(frozen=True)
class CampaignRun:
    """One run of a campaign as the statistics and ``--json`` see it."""

    key: str
    draw: int
    experiment: str
    case: str
    point: str
    controller: str
    metrics: dict
    switching_digest: str
    complete: bool
    status: str
    inconclusive: tuple
    log: str                    # the log's file name in the session folder
    cached: bool = False        # taken from the result cache, not run by this session
    error: str | None = None
    trip: str | None = None

    @classmethod
    def of(cls, key: str, plan: RunPlan, r, log: Path, cached: bool = False):
        return cls(key=key, draw=plan.draw.index, experiment=r.experiment, case=r.case,
                   point=r.point, controller=r.controller, metrics=dict(r.metrics),
                   switching_digest=r.switching_digest, complete=r.complete,
                   status=r.status, inconclusive=tuple(r.inconclusive), log=log.name,
                   cached=cached, error=r.error, trip=r.trip)

    def to_json(self) -> dict:
        return {"key": self.key, "draw": self.draw, "experiment": self.experiment,
                "case": self.case, "point": self.point, "controller": self.controller,
                "metrics": self.metrics, "switching_digest": self.switching_digest,
                "complete": self.complete, "status": self.status,
                "inconclusive": list(self.inconclusive), "log": self.log,
                "cached": self.cached, "error": self.error, "trip": self.trip}

    @classmethod
    def from_json(cls, d: dict, log: str, cached: bool) -> "CampaignRun":
        return cls(key=d["key"], draw=int(d["draw"]), experiment=d["experiment"],
                   case=d["case"], point=d["point"], controller=d["controller"],
                   metrics=dict(d["metrics"]), switching_digest=d["switching_digest"],
                   complete=bool(d["complete"]), status=d["status"],
                   inconclusive=tuple(d["inconclusive"]), log=log, cached=cached,
                   error=d.get("error"), trip=d.get("trip"))

    def summary(self) -> dict:
        """Its entry in ``hil run --json``."""
        return self.to_json()


@dataclass
class CampaignResult:
    """Every run of one campaign, in plan order, and the ones the DUT refused."""

    experiment: Experiment
    runs: int                           # draws asked for
    rules: CampaignRules
    items: list = field(default_factory=list)     # CampaignRun
    refused: list = field(default_factory=list)   # results.RefusedRun
    ran: int = 0                                  # made by this session
    cached: int = 0                               # taken from the cache
    #: from the campaign's start to its first result (executor start-up: a cluster's
    #: worker processes, their imports and numba cache loads), and to its last
    first_result_s: float | None = None
    elapsed_s: float = 0.0
    #: thresholds entries of the experiment the campaign did not judge, with why
    unjudged: list = field(default_factory=list)
    #: computed once when its record is written (campaign_verdicts.statistics / gains):
    #: per cell × controller × metric, and per claim × cell
    statistics: list = field(default_factory=list)
    gains: list = field(default_factory=list)

    def values(self, metric: str, controller: str, case: str, point: str) -> list:
        """``metric`` of each draw (None where the run has none), in draw order."""
        by_draw = {x.draw: x for x in self.items if x.controller == controller
                   and x.case == case and x.point == point}
        return [by_draw[i].metrics.get(metric) if i in by_draw and by_draw[i].complete
                else None for i in range(self.runs)]

    def cells(self) -> list[tuple[str, str]]:
        """(case, point) of the campaign, in plan order."""
        return list(dict.fromkeys((x.case, x.point) for x in self.items))

    def controllers(self) -> list[str]:
        return list(dict.fromkeys(x.controller for x in self.items))


class RunCache:
    """``runs/cache/``: finished logs of deterministic runs by plan key, each with its
    :class:`CampaignRun` as JSON. Written atomically (a temporary file, then a rename),
    the JSON last: an entry whose JSON is there is whole; a half-written one is not
    seen. Shared by the sessions of one runs folder on purpose — its entries are
    read-only facts about a plan, and two sessions writing one key write the same run."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)

    def _paths(self, key: str) -> tuple[Path, Path]:
        return self.folder / f"{key}.mcap", self.folder / f"{key}.json"

    def get(self, key: str) -> tuple[Path, dict] | None:
        log, meta = self._paths(key)
        if not (log.is_file() and meta.is_file()):
            return None
        try:
            d = json.loads(meta.read_text(encoding="utf-8"))
            whole = _ends_whole(log, d.get("log_bytes"))
        except (OSError, ValueError):
            return None
        return (log, d) if d.get("key") == key and whole else None

    def put(self, key: str, log_path: Path, run: CampaignRun) -> None:
        """A finished log into the cache: a hard link where it can (no bytes copied;
        neither name is ever written again, every writer renames a new file into place),
        else a copy; the JSON last, with the log's size (:func:`_ends_whole`)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        log, meta = self._paths(key)
        link_into_place(log_path, log)
        entry = {**run.to_json(), "log_bytes": log.stat().st_size}
        write_atomically(meta, json.dumps(entry, allow_nan=True).encode("utf-8"))


def _fresh_name(dst: Path) -> Path:
    """A temporary name beside ``dst`` that no file has (never one a crash left behind:
    writing through an old hard link would change another session's log)."""
    return dst.with_name(f".{dst.name}.{uuid.uuid4().hex}.tmp")


def _ends_whole(log: Path, size) -> bool:
    """The cached log is the file the entry was written for, to its end: its size as
    recorded and MCAP's closing magic (a power cut between the log and its entry — the
    bench does not fsync, as its run logs do not — leaves an entry that is not taken)."""
    if not isinstance(size, int) or log.stat().st_size != size or size < len(_MCAP_MAGIC):
        return False
    with open(log, "rb") as fh:
        fh.seek(-len(_MCAP_MAGIC), os.SEEK_END)
        return fh.read() == _MCAP_MAGIC


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _atomic_copy(src: Path, dst: Path) -> None:
    tmp = _fresh_name(dst)
    with open(src, "rb") as fin, open(tmp, "xb") as fout:
        shutil.copyfileobj(fin, fout)
    os.replace(tmp, dst)


def write_atomically(dst: Path, data: bytes) -> None:
    """``data`` to ``dst`` through a fresh temporary name, then renamed: a reader (or a
    SIGKILL) never sees half a file, and no existing file is written into."""
    tmp = _fresh_name(dst)
    with open(tmp, "xb") as fh:
        fh.write(data)
    os.replace(tmp, dst)


def link_into_place(src: Path, dst: Path) -> None:
    """``dst`` becomes ``src``'s file: a hard link under a fresh name, renamed onto
    ``dst`` (where the two folders share a file system), else a copy."""
    tmp = _fresh_name(dst)
    try:
        os.link(src, tmp)
    except OSError:
        _atomic_copy(src, dst)
        return
    os.replace(tmp, dst)


def take_from_cache(cached_log: Path, dst: Path) -> None:
    """A cached run's log into the session folder (a hard link, or a copy)."""
    link_into_place(cached_log, dst)


def cacheable(item: CampaignRun, timing: str) -> bool:
    """Only what is a function of its plan: simulated or lockstep timing, a run the
    bench stands behind, that did not end on an error (a DUT that died, a broken link:
    the bench's failure, not a fact about the plan; a trip is one)."""
    return timing in ("simulated", "lockstep") and not item.inconclusive \
        and not item.error
