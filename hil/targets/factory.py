"""The one factory of targets: ``open_target(TargetRequest)`` for the CLI and pytest alike.

Every pre-run check happens here, once: which options apply to which target, that a
board run has a bench file that names a board, that a real-time setup fits its link's
budget, that a SIL build exists (it is built here), and that a session (each process,
each xdist worker) gets a CAN group of its own (drivers/can_channels.py). The CLI and
the pytest plugin only translate their options into a :class:`TargetRequest`; the error
texts name the option as both spell it (``--link``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from plant_rt.errors import ConfigError

from hil.targets.base import Target
from hil.targets.kinds import TARGET_KINDS, kind_of


@dataclass(frozen=True)
class TargetRequest:
    """What the user asked for. ``kind=None``: the bench file's kind, else ``default_kind``."""

    kind: str | None = None
    default_kind: str = "model"
    bench: str | None = None              # bench file (TOML) path
    link: str | None = None               # "serial" | "can": overrides the bench file
    timing: str | None = None             # "lockstep" | "realtime": overrides the bench file
    dut_cmd: str | None = None            # run this program as the DUT
    sil_numeric: str = "float"
    #: pytest-xdist worker index (None: not distributed); every process has a CAN
    #: multicast group of its own anyway, this keeps callers in one process apart too
    worker_index: int | None = None


def resolve_kind(req: TargetRequest, bench_kind: str | None) -> str:
    if req.kind is not None:
        kind_of(req.kind)                  # a ConfigError naming the choices
    if req.kind is None:
        return bench_kind or req.default_kind
    if bench_kind is not None and bench_kind != req.kind and TARGET_KINDS[req.kind].has_dut:
        raise ConfigError(f"--target {req.kind} conflicts with the bench file {req.bench}: "
                          f"its [target] kind is {bench_kind!r}; drop --target or edit the "
                          "bench file")
    return req.kind


@dataclass(frozen=True)
class CheckedRequest:
    """A request that passed every check: its kind and its effective bench settings."""

    request: TargetRequest
    kind: str
    bench: object = None                  # BenchConfig (None for the model target)


def check_request(req: TargetRequest) -> CheckedRequest:
    """Every pre-run check, without starting or building anything (usage errors early)."""
    from hil.targets.bench_config import BenchConfig, load_bench
    bench = load_bench(req.bench) if req.bench else None
    kind = resolve_kind(req, bench.target if bench else None)
    row = TARGET_KINDS[kind]
    if not row.has_dut:
        row.check(req, bench)
        return CheckedRequest(req, kind)
    bench = bench or BenchConfig(path="<defaults>", target=kind)
    changes = {key: value for key, value in (("link_type", req.link), ("timing", req.timing),
                                             ("dut_command", req.dut_cmd)) if value}
    if (req.link or bench.link_type) == "can" and not TARGET_KINDS[bench.target].board \
            and bench.can_interface == "udp_multicast":
        # a spawned DUT on udp_multicast: a group no other live session (process, xdist
        # worker) on this host uses, claimed until this process ends (a board's bus,
        # target hil, is the bench file's, as given)
        from drivers.can_channels import session_group
        changes["can_channel"] = session_group(req.worker_index)
    bench = replace(bench, **changes)
    if bench.link_type is None:
        bench = replace(bench, link_type=row.default_link(bench.dut_command))
    row.check(req, bench)
    if bench.timing == "realtime":
        _check_budget(bench)
    return CheckedRequest(req, kind, bench)


def open_target(req: TargetRequest | CheckedRequest) -> Target:
    """Check the request (unless already checked) and make its target: its row of
    :data:`~hil.targets.kinds.TARGET_KINDS` opens it.

    The SIL firmware is built there (:class:`hil.targets.sil_build.SilUnavailable`
    without a compiler), the PIL firmware too (:class:`hil.targets.pil_build.PilUnavailable`
    without the cross compiler or QEMU).
    """
    checked = req if isinstance(req, CheckedRequest) else check_request(req)
    return TARGET_KINDS[checked.kind].open(checked)


def _check_budget(bench) -> None:
    """Refuse a real-time setup the link cannot carry (pty links have no wire: skipped)."""
    from drivers.link_budget import link_budget
    if not TARGET_KINDS[bench.target].board:
        return
    rate = bench.baudrate if bench.link_type == "serial" else bench.can_bitrate or 1_000_000
    budget = link_budget(bench.link_type, rate, bench.fs_hz)
    if not budget.feasible:
        raise ConfigError(f"{bench.path}: {budget.explain()}")
