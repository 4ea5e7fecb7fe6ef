"""pytest's options of the bench, resolved once into :class:`~hil.session.settings.SessionSettings`.

CLI > ini > defaults. Every check runs here, before any test: a bad option, bench file,
thresholds file or runs folder is one usage error, said once.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from drivers.registry import DUT_LINK_SPECS, KINDS as LINK_KINDS
from plant_rt.errors import HilError
from runrecord.provenance import file_sha256

from hil.session.campaign_rules import CAMPAIGN_OPTIONS
from hil.session.settings import (SessionSettings, check_runs_dir, new_session_dir,
                                  resolve_thresholds)
from hil.targets.kinds import BOARD_KIND, TARGET_KINDS

TARGETS = tuple(TARGET_KINDS)


def addoption(parser) -> None:
    g = parser.getgroup("hil", "PMSM HIL bench")
    g.addoption("--hil", action="store_true", default=None,
                help="run against the real board (needs --bench)")
    g.addoption("--bench", action="append",
                help="bench file (TOML), see bench.example.toml; with pytest-xdist give one "
                     "per worker (repeat the option): worker gwN uses the N-th")
    g.addoption("--target", choices=TARGETS,
                help="where the controller runs (default: emulated): " + " | ".join(TARGETS))
    g.addoption("--sil-numeric", choices=("float", "fixed"), default="float",
                help="--target sil / pil: the firmware's numeric type (default float)")
    g.addoption("--link", choices=LINK_KINDS,
                help="transport to the DUT process: " + DUT_LINK_SPECS.replace("%", "%%")
                     + "; a board: its bench file's [link]")
    g.addoption("--timing", choices=("lockstep", "realtime"), help="timing mode")
    g.addoption("--dut-cmd", help="run this program as the DUT (--target emulated, the "
                                  "default, or sil): {link} is replaced by its link spec "
                                  "(see --link); as [dut] command in a bench file")
    g.addoption("--runs-dir", help="where MCAP run logs go (default: runs/ in the rootdir)")
    g.addoption("--report", help="HTML report path (default: RUNS_DIR/SESSION/report.html; "
                                 "RUNS_DIR/report.html always opens the latest)")
    g.addoption("--operator", help="who runs the session: named in the report's sign-off "
                                   "block (default: the bench file's [station] operator)")
    g.addoption("--station", help="which bench: named in the report's sign-off block "
                                  "(default: the bench file's [station] name)")
    g.addoption("--thresholds", help="thresholds TOML (default: ini hil_thresholds, else "
                                     "testcases/thresholds.toml in the rootdir)")
    g.addoption("--full", action="store_true", default=None,
                help="the paper's full sweep grids (slow)")
    g.addoption("--sweep-workers", type=int, default=1,
                help="model target: run sweep points on this many threads (default 1)")
    for flag, kwargs in CAMPAIGN_OPTIONS:
        g.addoption(flag, **kwargs)
    for name, default, help_ in (("hil_target", "emulated", "default target"),
                                 ("hil_runs_dir", "runs", "default MCAP folder"),
                                 ("hil_thresholds", "", "thresholds TOML (default: "
                                                        "testcases/thresholds.toml)")):
        parser.addini(name, help_, default=default)


def resolve(config) -> SessionSettings:
    try:
        return _resolve(config)
    except HilError as err:          # a ConfigError naming the option or the file
        raise pytest.UsageError(str(err)) from None


def _resolve(config) -> SessionSettings:
    opt = config.getoption
    hil = bool(opt("--hil"))
    default = config.getini("hil_target") or "emulated"
    if default not in TARGETS:
        raise pytest.UsageError(f"ini hil_target = {default!r}: choose one of {TARGETS}")
    explicit = opt("--target") or (BOARD_KIND if hil else None)
    target = explicit or default
    if hil and opt("--target") not in (None, BOARD_KIND):
        raise pytest.UsageError(f"--hil conflicts with --target {opt('--target')}")
    if TARGET_KINDS[target].board and not opt("--bench"):
        raise pytest.UsageError("--hil needs --bench FILE: the board's port and settings "
                                "(copy bench.example.toml)")
    if not TARGET_KINDS[target].has_dut and (opt("--link") or opt("--timing")
                                             or opt("--dut-cmd")):
        raise pytest.UsageError("--link/--timing/--dut-cmd apply to the targets with a DUT "
                                "(emulated, sil, pil, hil), not to --target model")
    root = Path(config.rootpath)
    runs_dir = Path(opt("--runs-dir") or root / config.getini("hil_runs_dir"))
    worker_input = getattr(config, "workerinput", None)
    if worker_input is not None and "hil_session_dir" in worker_input:
        session_dir = runs_dir / Path(worker_input["hil_session_dir"]).name  # one for all
    else:
        session_dir = new_session_dir(runs_dir)
    distributed = bool(getattr(config.option, "numprocesses", None)
                       or getattr(config.option, "tx", None))
    bench = _bench_for_worker(opt("--bench"), worker_input, distributed)
    request = _target_request(explicit, default, bench, opt, worker_input)
    target = request.kind
    workers = opt("--sweep-workers")
    if workers < 1:
        raise pytest.UsageError(f"--sweep-workers {workers}: must be ≥ 1")
    if workers > 1 and TARGET_KINDS[target].has_dut:
        raise pytest.UsageError("--sweep-workers applies to --target model; the emulated and "
                                "hil targets parallelise with pytest-xdist (-n N)")
    thresholds = _thresholds_path(config, root)
    check_runs_dir(runs_dir, "--runs-dir" if opt("--runs-dir") else "ini hil_runs_dir")
    bench_cfg = getattr(request, "bench", None)
    return SessionSettings(
        target=target, request=request, link=opt("--link"), timing=opt("--timing"),
        bench=bench, runs_dir=runs_dir,
        worker=worker_input.get("workerid", "") if worker_input else "",
        sweep_workers=workers, sil_numeric=opt("--sil-numeric"), session_dir=session_dir,
        report=Path(opt("--report") or session_dir / "report.html"),
        report_given=bool(opt("--report")), full=bool(opt("--full")),
        thresholds=thresholds[0] if thresholds else None,
        thresholds_data=thresholds[1] if thresholds else None, bench_sha256=file_sha256(bench),
        operator=opt("--operator") or getattr(bench_cfg, "operator", None),
        station=opt("--station") or getattr(bench_cfg, "station", None), front_end="pytest",
        campaign_runs=opt("--campaign"), scheduler=opt("--scheduler"),
        campaign_workers=opt("--campaign-workers"))


def _thresholds_path(config, root: Path) -> tuple[Path, bytes] | None:
    """--thresholds (relative to the working folder), else ini hil_thresholds (relative to
    the rootdir), else testcases/thresholds.toml in the rootdir."""
    option = config.getoption("--thresholds")
    given = option or config.getini("hil_thresholds")
    path = Path(given) if given else root / "testcases" / "thresholds.toml"
    if not path.is_absolute():
        path = (Path.cwd() if option else root) / path
    return resolve_thresholds(path, given or None,
                              "--thresholds" if option else "ini hil_thresholds")


def _target_request(explicit, default, bench, opt, worker_input):
    """The factory's request for this process, checked now: a bad bench file or a
    wrong combination is a usage error before any test runs, said once."""
    from hil.targets.factory import TargetRequest, check_request
    request = TargetRequest(kind=explicit, default_kind=default, bench=bench,
                            link=opt("--link"), timing=opt("--timing"),
                            dut_cmd=opt("--dut-cmd"), sil_numeric=opt("--sil-numeric"),
                            worker_index=_worker_index(worker_input))
    if bench is None and opt("--bench"):
        # the xdist controller of several benches runs no test: each worker checks its own
        return replace(request, kind=explicit or default)
    return check_request(request)   # the session's target is made from this, unchecked


def _worker_index(worker_input) -> int | None:
    """N of pytest-xdist worker gwN (None when not distributed)."""
    wid = (worker_input or {}).get("workerid", "")
    return int(wid[2:]) if wid.startswith("gw") and wid[2:].isdigit() else None


def _bench_for_worker(benches, worker_input, distributed=False) -> str | None:
    """The bench file of this process: the N-th --bench on xdist worker gwN."""
    if not benches:
        return None
    if len(benches) == 1:
        return benches[0]
    if worker_input is None and distributed:
        return None                 # the xdist controller runs no tests itself
    if worker_input is None:
        raise pytest.UsageError(f"{len(benches)} --bench files but no pytest-xdist workers: "
                                f"run with -n {len(benches)} (one bench per worker) or give "
                                "one --bench")
    wid = worker_input.get("workerid", "gw0")
    index = _worker_index(worker_input) or 0
    if index >= len(benches):
        raise pytest.UsageError(f"worker {wid} has no bench file: {len(benches)} --bench "
                                f"given for more workers; give one per worker (-n "
                                f"{len(benches)}) so two boards never share a port")
    return benches[index]


def keep_files_together(config) -> None:
    """Under pytest-xdist keep each test file on one worker (``--dist loadfile``): the
    experiments are module-scoped fixtures, so splitting a file would run them twice.
    (The scheduler is chosen at session start, after every pytest_configure.)"""
    opt = config.option
    if getattr(opt, "dist", "no") == "load":
        opt.dist = "loadfile"
