"""The C reference firmware's host (SIL) build: build it, and start it as the DUT.

    hil sil build [--numeric float|fixed|both] [--force]   # prints the binary path(s)
                                                           # (hil/cli/firmware.py)

``firmware/`` holds portable C99 controllers and the protocol's device side
(docs/firmware.md); ``firmware/host/main.c`` is a thin POSIX main that opens the pty
the bench gives it (``--link serial:/dev/pts/N``). This module finds a C compiler,
builds ``firmware/build/pmsm_fw_float`` / ``pmsm_fw_fixed`` with make (or the compiler
directly when make is missing), rebuilding when a source is newer than the binary.
The firmware's command line names only its link (:func:`dut_argv`): like a board, it
takes every setting over the wire (protocol v2 PARAM_SET, written by the bench before
each run), so the same test cases run against the C code::

    binary = build("fixed")
    DutOptions(dut_argv=lambda link, spin_us: dut_argv(binary, link, spin_us))

No compiler → :class:`SilUnavailable` ("no C compiler found: install gcc …"), which
the SIL tests turn into a skip with that reason.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
from pathlib import Path

from plant_rt.errors import HilError

from hil.errors import TargetUnavailable

REPO = Path(__file__).resolve().parents[2]
FIRMWARE = REPO / "firmware"
NUMERICS = ("float", "fixed")
#: ident name the firmware answers HELLO with, per numeric build
FIRMWARE_NAMES = {"float": "CFW0", "fixed": "CFWQ"}
FIRMWARE_VERSION = "2.0"
_DEFINES = {"float": [], "fixed": ["-DPMSM_FIXED"]}
_LIBS = {"float": ["-lm"], "fixed": []}
_CFLAGS = ["-std=c99", "-pedantic", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror"]
_SOURCES = ("src/controller.c", "src/protocol.c", "src/sin_table.c", "host/main.c",
            "host/udp_can.c")
NO_COMPILER = "no C compiler found: install gcc (apt-get install gcc)"


class SilUnavailable(TargetUnavailable):
    """The SIL build cannot be made on this machine (no C compiler)."""


class SilBuildError(HilError):
    """The compiler ran and failed: a bug in firmware/, not a missing tool."""


def compiler() -> str | None:
    """Path of the C compiler to use: ``$CC`` if set and found, else cc, gcc, clang."""
    env = os.environ.get("CC", "").strip()
    candidates = ([env.split()[0]] if env else []) + ["cc", "gcc", "clang"]
    for name in candidates:
        path = shutil.which(name)
        if path:
            return path
    return None


def build_dir() -> Path:
    """``$PMSM_SIL_BUILD_DIR`` or ``firmware/build`` (set the variable for read-only trees)."""
    env = os.environ.get("PMSM_SIL_BUILD_DIR")
    return Path(env).resolve() if env else FIRMWARE / "build"


def binary_path(numeric: str = "float") -> Path:
    _check_numeric(numeric)
    return build_dir() / f"pmsm_fw_{numeric}"


def _check_numeric(numeric: str) -> None:
    if numeric not in NUMERICS:
        raise HilError(f"numeric = {numeric!r} is not a firmware build: choose one of "
                       f"{', '.join(NUMERICS)}")


def _inputs() -> list[Path]:
    files = [FIRMWARE / "Makefile"]
    for sub in ("src", "host"):
        files += sorted((FIRMWARE / sub).glob("*.[ch]"))
    return files


def _stale(binary: Path, inputs: list[Path]) -> bool:
    """Missing, or older than one of the files it is built from."""
    if not binary.exists():
        return True
    built = binary.stat().st_mtime
    return any(f.stat().st_mtime > built for f in inputs)


def _run_build(cmd: list[str], out: Path, what: str) -> None:
    """Run one build command; SilBuildError with the tool's output when ``out`` is not
    made (the host build and the PIL build fail alike)."""
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise SilBuildError(f"cannot run {cmd[0]}: {err}") from err
    if proc.returncode != 0 or not out.exists():
        tail = (proc.stdout + proc.stderr).strip()[-3000:]
        raise SilBuildError(f"building the {what} failed (exit {proc.returncode}): "
                            f"{' '.join(cmd)}\n{tail}")


@contextlib.contextmanager
def _lock(folder: Path):
    """One build at a time (pytest-xdist workers may all ask for the binary)."""
    folder.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:       # pragma: no cover - not POSIX
        yield
        return
    with open(folder / ".build.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build(numeric: str = "float", force: bool = False) -> Path:
    """Build (if needed) and return the host binary of the ``float`` or ``fixed`` build.

    Raises :class:`SilUnavailable` without a C compiler and :class:`SilBuildError`
    with the compiler's output when the build fails.
    """
    _check_numeric(numeric)
    if not (FIRMWARE / "src" / "controller.c").exists():
        raise SilUnavailable(f"the firmware sources are not at {FIRMWARE}: install the bench "
                             "from a checkout (pip install -e .)")
    cc = compiler()
    if cc is None:
        raise SilUnavailable(NO_COMPILER)
    out = binary_path(numeric)
    with _lock(out.parent):
        if not force and not _stale(out, _inputs()):
            return out
        make = shutil.which("make")
        if make:
            cmd = [make, "--no-print-directory", "-C", str(FIRMWARE), f"CC={cc}",
                   f"BUILD={out.parent}"] + (["-B"] if force else []) + [str(out)]
        else:
            cmd = [cc, *_CFLAGS, *_DEFINES[numeric], "-I", str(FIRMWARE / "src"), "-o",
                   str(out), *(str(FIRMWARE / s) for s in _SOURCES), *_LIBS[numeric]]
        _run_build(cmd, out, f"{numeric} firmware")
    return out


def dut_argv(binary: Path, link: str, spin_us: float = 0.0) -> list[str]:
    """The firmware's command line: its link (and how long it polls it before blocking);
    no settings — they come over the wire, docs/protocol.md."""
    spin = ["--spin-us", f"{spin_us:g}"] if spin_us > 0 else []
    return [str(binary), "--link", str(link), *spin]
