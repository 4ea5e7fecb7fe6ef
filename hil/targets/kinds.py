"""The rungs of the target ladder: one class each, one row each in :data:`TARGET_KINDS`.

Like ``drivers.registry.Transport``: a row knows its name and help, whether a bench
file may name it, which links it allows and which it takes by default, what the runs
it makes are labelled with, the checks a request for it must pass and how to open its
target. The CLI's and pytest's ``--target`` choices, bench files and the factory all
read this table; nothing outside it compares target kinds as strings.

A new rung is one subclass of :class:`TargetKind` (usually with an ``open``) and one
row below (docs/architecture.md, "The tables you extend").
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from plant_rt.errors import ConfigError

#: a spawned DUT program of the user's (``--dut-cmd`` / ``[dut] command``) instead of
#: the reference build: the rung its runs are labelled with
EXTERNAL_RUNG = "external-sil"


@dataclass(frozen=True)
class TargetKind:
    """One rung. The base is a rung with a DUT process the bench starts."""

    name: str
    help: str
    #: allowed as ``[target] kind`` in a bench file
    in_bench_file: bool = True
    #: a DUT on a link (False: in-process, no link, no bench file)
    has_dut: bool = True
    #: the DUT is a board the bench file's [link] names (not a process the bench starts)
    board: bool = False
    #: the link our own DUT program gets when neither the bench file nor --link names one
    own_link: str = "socket"
    #: a program of the user's may take the reference build's place (its rung is then
    #: :data:`EXTERNAL_RUNG`)
    user_program: bool = True
    #: a bench file naming this kind must name the program too (``[dut] command``)
    bench_needs_command: bool = False

    def rung(self, dut_command: str | None) -> str:
        """What the runs are labelled with (``RunResult.target``, logs, the report)."""
        return EXTERNAL_RUNG if dut_command and self.user_program else self.name

    def default_link(self, dut_command: str | None) -> str:
        """Our own DUT programs get :attr:`own_link` (the local socket: the same COBS frames
        as a pty, lockstep 2.5–3× faster, docs/performance.md); a program of the user's
        gets a pty, which any serial code opens; a board is reached over serial."""
        return "serial" if dut_command else self.own_link

    def check(self, request, bench) -> None:
        """Checks of this rung beyond the bench file's own (a ConfigError naming the
        option); ``bench`` is the effective BenchConfig."""

    def open(self, checked):
        """The target of a checked request (builds what it needs first)."""
        from hil.targets.emulated import EmulatedTarget
        return EmulatedTarget(emulated_options(checked.bench), name=self.rung(
            checked.bench.dut_command))

    def describe_request(self, bench, *, link=None, timing=None, bench_file=None) -> str:
        """The request as given, before the target exists (the report header, pytest's
        header line); ``bench``: the checked, effective BenchConfig, if any."""
        rung = self.rung(getattr(bench, "dut_command", None))
        link = getattr(bench, "link_type", None) or link or "serial"
        timing = getattr(bench, "timing", None) or timing or "lockstep"
        return (f"target {rung}, link {link}, timing {timing}"
                + (f", bench {bench_file}" if bench_file else ""))


@dataclass(frozen=True)
class ModelKind(TargetKind):
    """The reference controller in this process: no link, no bench file."""

    def check(self, request, bench) -> None:
        used = [f"--{name.replace('_', '-')}" for name in ("link", "timing", "dut_cmd")
                if getattr(request, name)]
        if used or bench is not None:
            what = used[0] if used else f"--bench {request.bench}"
            raise ConfigError(f"{what} applies to a target with a DUT (emulated, sil, hil), "
                              "not to the model target")

    def open(self, checked):
        from hil.targets.model import ModelTarget
        return ModelTarget()

    def describe_request(self, bench, *, link=None, timing=None, bench_file=None) -> str:
        return "target model (in-process)"


@dataclass(frozen=True)
class SilKind(TargetKind):
    """The C firmware's host build (built here), unless a program of the user's runs."""

    def open(self, checked):
        if checked.bench.dut_command:       # the user's own program: the external-sil rung
            return super().open(checked)
        from hil.targets.emulated import EmulatedTarget
        from hil.targets.sil_build import build, dut_argv
        binary = build(checked.request.sil_numeric)
        options = emulated_options(checked.bench)
        options = replace(options, dut=replace(
            options.dut, dut_argv=lambda link, spin_us: dut_argv(binary, link, spin_us)))
        return EmulatedTarget(options, name=self.name)


@dataclass(frozen=True)
class PilKind(TargetKind):
    """The same firmware cross-compiled for a Cortex-M4F (or M7: $PMSM_PIL_BOARD), run by
    QEMU on a pty."""

    def check(self, request, bench) -> None:
        if bench.dut_command:
            raise ConfigError("--target pil runs the reference firmware's PIL build under "
                              "QEMU; --dut-cmd / [dut] command is for --target emulated or "
                              "sil")
        if bench.link_type != "serial":
            raise ConfigError("--target pil talks to the firmware over its UART: use "
                              f"--link serial (a pty), not --link {bench.link_type}")

    def open(self, checked):
        from hil.targets.emulated import EmulatedTarget
        from hil.targets.pil_build import build, pil_board, pil_link, qemu_argv
        kind = pil_link()                  # $PMSM_PIL_LINK: semihosting (default) | usart
        board = pil_board().name           # $PMSM_PIL_BOARD: netduinoplus2 | mps2-an500
        elf = build(checked.request.sil_numeric, need_qemu=True, link=kind, board=board)
        # (QEMU has no polling knob; and a bench polling for QEMU's answer only takes the
        # second core from it)
        options = emulated_options(checked.bench)
        options = replace(options, spin_us=0.0, dut=replace(
            options.dut, dut_argv=lambda link, spin_us: qemu_argv(elf, link, kind, board)))
        return EmulatedTarget(options, name=self.name)


@dataclass(frozen=True)
class BoardKind(TargetKind):
    """A board on the bench file's [link]: it must have a bench file."""

    def check(self, request, bench) -> None:
        if bench.path == "<defaults>":
            raise ConfigError(f"--target {self.name} (--hil) needs a bench file with "
                              f"[target] kind = \"{self.name}\" and the board's [link] (see "
                              "bench.example.toml); no --bench given")


TARGET_KINDS: dict[str, TargetKind] = {k.name: k for k in (
    ModelKind("model", "reference controller in this process (numba), no link",
              in_bench_file=False, has_dut=False, user_program=False),
    TargetKind("emulated", "the simulated DSP build in its own process, over a local "
                           "socket, a pty or CAN (or your program: --dut-cmd / [dut] "
                           "command)"),
    SilKind("sil", "the C firmware's host build, over a local socket, a pty or CAN "
                   "(udp_multicast)",
            bench_needs_command=True),
    PilKind("pil", "the C firmware bare metal on an emulated Cortex-M4F (QEMU), over "
                   "its UART on a pty", own_link="serial", user_program=False),
    BoardKind("hil", "the board the bench file's [link] names", board=True,
              own_link="serial", user_program=False),
)}
BENCH_TARGET_KINDS = tuple(k.name for k in TARGET_KINDS.values() if k.in_bench_file)
#: the rung ``--hil`` asks for
BOARD_KIND = next(k.name for k in TARGET_KINDS.values() if k.board)


def emulated_options(bench):
    """The emulated target's options for an effective BenchConfig (any rung with a DUT)."""
    from hil.dut.dut_process import DutOptions
    from hil.targets.emulated import EmulatedOptions
    dut = DutOptions(link=bench.link_type, can_interface=bench.can_interface,
                     can_channel=bench.can_channel, can_base_id=bench.can_base_id,
                     dut_cmd=bench.dut_command,
                     startup_timeout_s=bench.startup_timeout_s,
                     expect_name=bench.expect_name, link_spec=bench.link_spec())
    # one DUT process (or board link) per session, CONTROL RESET between runs
    return EmulatedOptions(dut=dut, timing=bench.timing,
                           response_timeout_s=bench.response_timeout_s, retries=bench.retries,
                           late_fraction_max=bench.late_fraction_max, cpu=bench.cpu,
                           keep_dut=True)


def kind_of(name: str) -> TargetKind:
    """The row of ``name``; a ConfigError naming the choices otherwise."""
    try:
        return TARGET_KINDS[name]
    except KeyError:
        raise ConfigError(f"--target {name!r}: choose one of {', '.join(TARGET_KINDS)}") \
            from None


def kinds_help() -> str:
    return "; ".join(f"{k.name}: {k.help}" for k in TARGET_KINDS.values())
