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

from .base import Target
from .kinds import TARGET_KINDS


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
    if req.kind is not None and req.kind not in TARGET_KINDS:
        raise ConfigError(f"--target {req.kind!r}: choose one of {', '.join(TARGET_KINDS)}")
    if req.kind is None:
        return bench_kind or req.default_kind
    if bench_kind is not None and bench_kind != req.kind and req.kind != "model":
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
    from ..bench_config import BenchConfig, load_bench
    bench = load_bench(req.bench) if req.bench else None
    kind = resolve_kind(req, bench.target if bench else None)
    if kind == "model":
        used = [f"--{name.replace('_', '-')}" for name in ("link", "timing", "dut_cmd")
                if getattr(req, name)]
        if used or bench is not None:
            what = used[0] if used else f"--bench {req.bench}"
            raise ConfigError(f"{what} applies to a target with a DUT (emulated, sil, hil), "
                              "not to the model target")
        return CheckedRequest(req, kind)
    if kind == "hil" and bench is None:      # (a bench of another kind: resolve_kind said so)
        raise ConfigError("--target hil (--hil) needs a bench file with [target] kind = "
                          "\"hil\" and the board's [link] (see bench.example.toml); no "
                          "--bench given")
    bench = bench or BenchConfig(path="<defaults>")
    changes = {key: value for key, value in (("link_type", req.link), ("timing", req.timing),
                                             ("dut_command", req.dut_cmd)) if value}
    if (req.link or bench.link_type) == "can" and bench.target != "hil" \
            and bench.can_interface == "udp_multicast":
        # a spawned DUT on udp_multicast: a group no other live session (process, xdist
        # worker) on this host uses, claimed until this process ends (a board's bus,
        # target hil, is the bench file's, as given)
        from drivers.can_channels import session_group
        changes["can_channel"] = session_group(req.worker_index)
    bench = replace(bench, **changes)
    if bench.link_type is None:
        from ..bench_config import default_link
        bench = replace(bench, link_type=default_link(kind, bench.dut_command))
    if bench.timing == "realtime":
        _check_budget(bench)
    return CheckedRequest(req, kind, bench)


def open_target(req: TargetRequest | CheckedRequest) -> Target:
    """Check the request (unless already checked) and make its target.

    The SIL firmware is built here (:class:`hil.sil.SilUnavailable` without a compiler),
    the PIL firmware too (:class:`hil.pil.PilUnavailable` without the cross compiler or
    QEMU).
    """
    checked = req if isinstance(req, CheckedRequest) else check_request(req)
    if checked.kind == "model":
        from .model import ModelTarget
        return ModelTarget()
    options = emulated_options(checked.bench)
    if checked.kind == "sil" and not options.dut.dut_cmd:
        # the reference firmware's host build; a [dut] command / --dut-cmd is the user's
        # own program instead (its rung is then external-sil)
        from ..sil import build, dut_argv
        binary = build(checked.request.sil_numeric)
        options = replace(options, dut=replace(
            options.dut, dut_argv=lambda link, spin_us: dut_argv(binary, link, spin_us)))
    if checked.kind == "pil":
        # the same firmware cross-compiled for a Cortex-M4F, run by QEMU on the pty
        if options.dut.dut_cmd:
            raise ConfigError("--target pil runs the reference firmware's PIL build under "
                              "QEMU; --dut-cmd / [dut] command is for --target emulated or "
                              "sil")
        if options.dut.link != "serial":
            raise ConfigError("--target pil talks to the firmware over its UART: use "
                              "--link serial (a pty), not --link can")
        from ..pil import build as pil_build, qemu_argv
        elf = pil_build(checked.request.sil_numeric, need_qemu=True)
        # (QEMU has no polling knob; and a bench polling for QEMU's answer only takes
        # the second core from it)
        options = replace(options, spin_us=0.0, dut=replace(
            options.dut, dut_argv=lambda link, spin_us: qemu_argv(elf, link)))
    from .emulated import EmulatedTarget
    target = EmulatedTarget(options)
    if checked.kind == "pil":
        target.name = "pil"
    return target


def emulated_options(bench):
    from ..dut_process import DutOptions
    from .emulated import EmulatedOptions
    dut = DutOptions(link=bench.link_type, can_interface=bench.can_interface,
                     can_channel=bench.can_channel, dut_cmd=bench.dut_command,
                     startup_timeout_s=bench.startup_timeout_s,
                     expect_name=bench.expect_name, link_spec=bench.link_spec())
    # one DUT process (or board link) per session, CONTROL RESET between runs
    return EmulatedOptions(dut=dut, timing=bench.timing,
                           response_timeout_s=bench.response_timeout_s, retries=bench.retries,
                           late_fraction_max=bench.late_fraction_max, cpu=bench.cpu,
                           keep_dut=True)


def _check_budget(bench) -> None:
    """Refuse a real-time setup the link cannot carry (pty links have no wire: skipped)."""
    from drivers.link_budget import link_budget
    if bench.target != "hil":
        return
    rate = bench.baudrate if bench.link_type == "serial" else bench.can_bitrate or 1_000_000
    budget = link_budget(bench.link_type, rate, bench.fs_hz)
    if not budget.feasible:
        raise ConfigError(f"{bench.path}: {budget.explain()}")
