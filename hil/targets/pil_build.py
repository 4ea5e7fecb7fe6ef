"""Processor in the loop: the C reference firmware bare metal on an emulated Cortex-M4F
(or, ``PMSM_PIL_BOARD=mps2-an500``, a Cortex-M7 with a double-precision FPU).

    hil pil build [--numeric float|fixed|both] [--force]   # prints the ELF paths
    hil pil run E1 [--numeric fixed] [hil run options]      # = hil run … --target pil

``firmware/pil/`` (startup code, linker script, USART + SysTick drivers, a main) links
the same ``firmware/src/`` as the host SIL build for an STM32F405 (Cortex-M4F) with
``arm-none-eabi-gcc`` and newlib-nano, and ``qemu-system-arm -machine netduinoplus2``
runs it, with the bench's pty as its link (:func:`qemu_argv`), and ``-icount shift=0``
makes one guest instruction one nanosecond of virtual time, so the firmware's SysTick
counts instructions (docs/firmware.md, "Processor in the loop").

Two links (``PMSM_PIL_LINK``, :data:`LINKS`): ``semihosting`` (the default) moves the
bytes by semihosting host-file I/O on the pty, a whole period per call; ``usart`` is
USART1 itself, which QEMU's model feeds one byte per main-loop turn (20–25 µs a byte:
2.1–2.5 ms a lockstep period, against 0.07–0.19 ms over semihosting, same switching
digests; ``python benchmarks/pil.py``). The firmware, its protocol code and its step
are the same; only the board's three link functions differ (firmware/pil/board.h).

The firmware reports its loop time as instructions / 170 MHz (a motor-control M4F at
one cycle per instruction; firmware/pil/main.c): :func:`instructions_per_step` turns
the bench's ``loop_time_dut_*`` figures back into instructions, :func:`mcu_time_us`
into µs at a clock and CPI.

Two boards (``PMSM_PIL_BOARD``, :data:`BOARDS`): QEMU's ``netduinoplus2`` (STM32F405,
the default, both links) and ``mps2-an500`` (a Cortex-M7 with FPv5 double precision,
semihosting link only), on which the float build's binary64 runs on the FPU rather than
in libgcc's software routines: 2 720 instead of 114 577 instructions a step at most, the
same switching digests.

No cross compiler or no QEMU → :class:`PilUnavailable` (a :class:`~hil.targets.sil_build.SilUnavailable`),
which the tests and ``--target pil`` turn into a skip with that reason.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from plant_rt.errors import HilError

from hil.targets.sil_build import (FIRMWARE, SilUnavailable, _check_numeric, _lock,
                                   _run_build, _stale)

PIL_DIR = FIRMWARE / "pil"


@dataclass(frozen=True)
class PilBoard:
    """A QEMU machine the PIL build runs on (its name is QEMU's ``-machine``)."""

    name: str
    #: what it models, in words
    mcu: str
    #: the ELF's name after ``pmsm_pil_<numeric>`` for each bench link its build has
    #: (:data:`LINKS`)
    suffixes: dict

    @property
    def links(self) -> tuple:
        """The bench links its build has."""
        return tuple(self.suffixes)


#: ``PMSM_PIL_BOARD``: the STM32F405 (default) or the Cortex-M7, whose double-precision
#: FPU runs the float build's binary64 arithmetic that the M4F does in software
BOARDS = {b.name: b for b in (
    PilBoard("netduinoplus2", "STM32F405, Cortex-M4F, single-precision FPU, 168 MHz "
             "SysTick clock", {"semihosting": "_semihosting", "usart": ""}),
    PilBoard("mps2-an500", "MPS2 AN500, Cortex-M7, double-precision FPU, 25 MHz SysTick "
             "clock", {"semihosting": "_mps2_an500"}),
)}
BOARD_ENV = "PMSM_PIL_BOARD"
#: the default board's QEMU machine
MACHINE = "netduinoplus2"
#: the MCU the reported loop time stands for: Hz, at one cycle per instruction
MCU_HZ = 170e6
#: cycles per instruction assumed for the "fits?" answer (docs/firmware.md)
CPI_ASSUMED = 1.25
CROSS = "arm-none-eabi-"
NO_CROSS = ("no ARM cross compiler found: install gcc-arm-none-eabi and "
            "libnewlib-arm-none-eabi (apt-get install gcc-arm-none-eabi "
            "libnewlib-arm-none-eabi)")
NO_NEWLIB = ("arm-none-eabi-gcc has no newlib-nano (nano.specs): install "
             "libnewlib-arm-none-eabi (apt-get install libnewlib-arm-none-eabi)")
NO_QEMU = "qemu-system-arm not found: install qemu-system-arm (apt-get install qemu-system-arm)"
NO_MAKE = "make not found: install make (apt-get install make)"
#: the bench link of the PIL build: semihosting host-file I/O (default) or USART1
LINKS = ("semihosting", "usart")
LINK_ENV = "PMSM_PIL_LINK"


class PilUnavailable(SilUnavailable):
    """The PIL build or run cannot be made here (no cross compiler, newlib or QEMU)."""


def cross_compiler() -> str | None:
    return shutil.which(CROSS + "gcc")


def qemu() -> str | None:
    return shutil.which(os.environ.get("PMSM_PIL_QEMU", "qemu-system-arm"))


def unavailable_reason(need_qemu: bool = True) -> str | None:
    """Why the PIL target cannot run here (None: it can)."""
    cc = cross_compiler()
    if cc is None:
        return NO_CROSS
    if shutil.which("make") is None:
        return NO_MAKE
    try:
        specs = subprocess.run([cc, "-print-file-name=nano.specs"], capture_output=True,
                               text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        specs = ""
    if not specs or not os.path.isabs(specs):
        return NO_NEWLIB
    if need_qemu and qemu() is None:
        return NO_QEMU
    return None


def build_dir() -> Path:
    env = os.environ.get("PMSM_SIL_BUILD_DIR")
    return (Path(env).resolve() if env else FIRMWARE / "build") / "pil"


def pil_link(link: str | None = None) -> str:
    """The PIL build's bench link: ``link``, else $PMSM_PIL_LINK, else semihosting."""
    link = link or os.environ.get(LINK_ENV) or LINKS[0]
    if link not in LINKS:
        raise HilError(f"{LINK_ENV}={link!r}: the PIL build's link is one of "
                       f"{', '.join(LINKS)}")
    return link


def pil_board(board: str | None = None) -> PilBoard:
    """The PIL build's board: ``board``, else $PMSM_PIL_BOARD, else the STM32F405."""
    name = board or os.environ.get(BOARD_ENV) or MACHINE
    if name not in BOARDS:
        raise HilError(f"{BOARD_ENV}={name!r}: the PIL build's board is one of "
                       + "; ".join(f"{b.name} ({b.mcu})" for b in BOARDS.values()))
    return BOARDS[name]


def elf_path(numeric: str = "float", link: str | None = None,
             board: str | None = None) -> Path:
    _check_numeric(numeric)
    kind, where = pil_link(link), pil_board(board)
    if kind not in where.links:
        raise HilError(f"{LINK_ENV}={kind!r}: the {where.name} PIL build has no such link "
                       f"(it has {', '.join(where.links)}; {BOARD_ENV} picks the board)")
    return build_dir() / f"pmsm_pil_{numeric}{where.suffixes[kind]}.elf"


def _inputs() -> list[Path]:
    files = [PIL_DIR / "Makefile", *sorted(PIL_DIR.glob("*.ld"))]
    for folder in (FIRMWARE / "src", PIL_DIR):
        files += sorted(folder.glob("*.[ch]"))
    return files


def build(numeric: str = "float", force: bool = False, need_qemu: bool = False,
          link: str | None = None, board: str | None = None) -> Path:
    """Build (if needed) and return the ELF of the ``float`` or ``fixed`` PIL build with
    its bench ``link`` (:func:`pil_link`) for its ``board`` (:func:`pil_board`)."""
    _check_numeric(numeric)
    why = unavailable_reason(need_qemu=need_qemu)
    if why:
        raise PilUnavailable(why)
    out = elf_path(numeric, link, board)
    with _lock(out.parent):
        if not force and not _stale(out, _inputs()):
            return out
        cmd = ["make", "--no-print-directory", "-C", str(PIL_DIR), f"BUILD={out.parent}"] \
            + (["-B"] if force else []) + [str(out)]
        _run_build(cmd, out, f"{numeric} PIL firmware")
    return out


def qemu_argv(elf: Path, link: str, pil_link_kind: str | None = None,
              board: str | None = None) -> list[str]:
    """QEMU running ``elf`` on the bench's pty (``serial:/dev/pts/N``): as USART1, or
    (``semihosting``) as the host file the firmware opens by semihosting, whose path it
    reads from the semihosting command line. The semihosting console (exit status, the
    counters line) goes to stderr either way."""
    kind = pil_link(pil_link_kind)
    binary = qemu()
    if binary is None:
        raise PilUnavailable(NO_QEMU)
    path = str(link)
    if path.startswith("serial:"):
        path = path[len("serial:"):]
    if path.startswith("can:") or not path.startswith("/"):
        raise HilError(f"the PIL build speaks serial only (a pty), not {link!r}: "
                       "use --link serial")
    head = [binary, "-machine", pil_board(board).name, "-nodefaults", "-display", "none",
            "-icount", "shift=0", "-chardev", "file,id=console,path=/dev/stderr"]
    if kind == "usart":
        return head + ["-semihosting-config", "enable=on,target=native,chardev=console",
                       "-serial", path, "-kernel", str(elf)]
    _wake_every_second(path)
    return head + ["-semihosting-config",
                   f"enable=on,target=native,chardev=console,arg={path}",
                   "-kernel", str(elf)]


def _wake_every_second(tty_path: str) -> None:
    """A semihosting read waits with the guest stopped, so the firmware's idle timer
    (virtual time) would never run out: the pty returns an empty read after 1 s of
    silence instead (VMIN 0, VTIME 10; the setting stays with the tty when QEMU opens
    it), and the firmware counts those seconds (firmware/pil/board_stm32f4.c)."""
    import termios
    try:
        fd = os.open(tty_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError as err:
        raise HilError(f"cannot open the PIL link {tty_path}: {err}") from None
    try:
        attrs = termios.tcgetattr(fd)
        attrs[6][termios.VMIN], attrs[6][termios.VTIME] = 0, 10
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except termios.error as err:
        raise HilError(f"the PIL link {tty_path} is not a tty: {err}") from None
    finally:
        os.close(fd)


#: ACTUATION carries the loop time in 0.1 µs, truncated (firmware/src/protocol.c)
WIRE_STEP_US = 0.1


def instructions_per_step(loop_time_us: float) -> float:
    """The firmware's loop time (instructions / 170 MHz, truncated to the wire's 0.1 µs)
    back in instructions, plus half a wire step (8.5 instructions) so that the estimate
    is unbiased; the resolution is 17 instructions per period."""
    return (loop_time_us + WIRE_STEP_US / 2) * MCU_HZ / 1e6


def mcu_time_us(instructions: float, clock_hz: float = MCU_HZ,
                cpi: float = CPI_ASSUMED) -> float:
    """µs that many instructions take at ``clock_hz`` and ``cpi`` cycles per instruction."""
    return instructions * cpi / clock_hz * 1e6
