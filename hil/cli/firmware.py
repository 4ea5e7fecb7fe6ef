"""``hil sil`` and ``hil pil``: build the C reference firmware, run an experiment on PIL.

    hil sil build [--numeric float|fixed|both] [--force]   # prints the binary path(s)
    hil pil build [--numeric float|fixed|both] [--force]   # prints the ELF path(s)
    hil pil run E1 [--numeric fixed] [hil run options]      # = hil run … --target pil

A front end: the builds themselves are :mod:`hil.targets.sil_build` and
:mod:`hil.targets.pil_build` (the targets use them; they never call the CLI back).
"""

from __future__ import annotations

import argparse
import sys

from plant_rt.errors import HilError

from hil.targets import pil_build, sil_build
from hil.targets.sil_build import NUMERICS, SilUnavailable


def _build_parser(prog: str, description: str, what: str):
    """The parser of ``PROG build`` and its subcommands (the caller may add more)."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    sub = ap.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help=f"build the {what} and print their paths")
    b.add_argument("--numeric", choices=(*NUMERICS, "both"), default="both",
                   help="which numeric build (default: both)")
    b.add_argument("--force", action="store_true", help="rebuild even if up to date")
    return ap, sub


def sil_main(argv=None) -> int:
    """``hil sil build [--numeric float|fixed|both] [--force]``: print the binary paths."""
    ap, _ = _build_parser("hil sil", "the C reference firmware's host (SIL) build "
                       "(docs/firmware.md)", "host binaries")
    args = ap.parse_args(argv)
    return print_builds(sil_build.build, args.numeric, args.force, "hil sil")


def pil_run_argv(rest: list[str]) -> list[str]:
    """``hil pil run EXP [--numeric N] …`` as the ``hil run`` it stands for."""
    numeric = None
    if "--numeric" in rest:
        k = rest.index("--numeric")
        numeric = rest[k + 1] if k + 1 < len(rest) else None
        rest = rest[:k] + rest[k + 2:]
    return ["run", *rest, "--target", "pil", *(["--sil-numeric", numeric] if numeric else [])]


def pil_main(argv=None) -> int:
    """``hil pil build [--numeric …] [--force]`` (``hil pil run`` is ``hil run``'s:
    :func:`pil_run_argv`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ap, sub = _build_parser("hil pil", "the C reference firmware bare metal on an emulated "
                            "Cortex-M4F, or a Cortex-M7 with PMSM_PIL_BOARD=mps2-an500 "
                            "(docs/firmware.md)", "PIL ELFs (cross-compiled)")
    sub.add_parser(
        "run", help="hil run EXP … on the PIL target (--numeric float|fixed)")
    args = ap.parse_args(argv)
    return print_builds(pil_build.build, args.numeric, args.force, "hil pil")


def print_builds(build_one, numeric: str, force: bool, prog: str) -> int:
    """Build ``numeric`` (or ``both``) with ``build_one`` and print the paths; exit 2 when
    the tools are missing, 1 when a build fails (``hil sil build``, ``hil pil build``)."""
    numerics = NUMERICS if numeric == "both" else (numeric,)
    try:
        for one in numerics:
            print(build_one(one, force=force))
    except SilUnavailable as err:
        print(f"{prog}: {err}", file=sys.stderr)
        return 2
    except HilError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    return 0
