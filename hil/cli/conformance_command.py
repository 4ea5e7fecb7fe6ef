"""``hil conformance``: check a DUT against every clause of docs/protocol.md.

    hil conformance                                   # the simulated DSP, local socket
    hil conformance --dut-cmd "./my_fw --link {link}" --link serial
    hil conformance --target sil --sil-numeric fixed  # the C firmware's Q24 build
    hil conformance --bench my_board.toml --quick     # a board, no idle time-out clause

One line per clause (and per parameter, controller, estimator) with the section of
docs/protocol.md it checks; ``--json`` prints the same as a document. The report
(conformance.json and conformance.html, a page a lab can file) goes to
RUNS_DIR/conformance-<time>/, printed at the end. Exit status: 0 every clause the DUT
claims passed; 1 a clause failed; 2 a usage error; 3 the DUT could not be reached or
started. A clause the DUT does not claim is listed as NOT CLAIMED, never as passed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from drivers.registry import DUT_LINK_SPECS, KINDS as LINK_KINDS
from plant_rt.errors import HilError

from hil.cli.options import EXIT_FAILED, EXIT_INCOMPLETE, EXIT_OK, EXIT_USAGE, RUNS_DIR_ENV
from hil.errors import BenchSetupError, DutError
from hil.targets.kinds import TARGET_KINDS

#: the relative itae_pos distance a fixed-point build of ours is held to when its
#: switching digest differs (tests/test_sil_estimators.py measures < 2 % on 0.4 s of E7)
FIXED_POINT_TOLERANCE = 0.02


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hil conformance", description=__doc__.split("\n\n")[0],
                                 epilog=__doc__.split("\n\n", 2)[2],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--target", choices=[k for k, row in TARGET_KINDS.items() if row.has_dut],
                    help="the DUT's rung (default: the --bench file's target, else emulated)")
    ap.add_argument("--bench", help="bench file (TOML), see bench.example.toml")
    ap.add_argument("--link", choices=LINK_KINDS,
                    help="transport to the DUT process: " + DUT_LINK_SPECS)
    ap.add_argument("--dut-cmd", help="run this program as the DUT; {link} is replaced by its "
                                      "link spec (see --link)")
    ap.add_argument("--sil-numeric", choices=("float", "fixed"), default="float",
                    help="--target sil / pil: the C firmware's numeric type (default float)")
    ap.add_argument("--itae-tolerance", type=float, metavar="REL",
                    help="a fixed-point DUT: a short run whose switching digest differs from "
                         "the model target's passes when its itae_pos is within REL of the "
                         f"model's (default 0: exact; {FIXED_POINT_TOLERANCE:g} for "
                         "--sil-numeric fixed)")
    ap.add_argument("--idle-timeout-s", type=float, default=30.0, metavar="S",
                    help="the DUT program's idle time-out: the clause waits S + 5 s for it "
                         "to exit (default 30, the reference DUTs')")
    ap.add_argument("--quick", action="store_true",
                    help="leave out the slow clauses (the idle time-out), listed as SKIPPED")
    ap.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    ap.add_argument("--runs-dir", help=f"where the report folder goes (default: "
                                       f"${RUNS_DIR_ENV}, else runs/ here)")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    tolerance = args.itae_tolerance
    if tolerance is None:
        tolerance = FIXED_POINT_TOLERANCE if args.sil_numeric == "fixed" else 0.0
    if not 0 <= tolerance < 1:
        print(f"hil conformance: error: --itae-tolerance {tolerance:g}: must be 0 … < 1",
              file=sys.stderr)
        return EXIT_USAGE
    if not 0 < args.idle_timeout_s <= 3600:
        print(f"hil conformance: error: --idle-timeout-s {args.idle_timeout_s:g}: must be "
              "> 0 and <= 3600 s", file=sys.stderr)
        return EXIT_USAGE
    from hil.conformance.kit import check_conformance
    from hil.session.settings import check_runs_dir
    from hil.targets.factory import TargetRequest, check_request, open_target
    try:
        given = args.runs_dir or os.environ.get(RUNS_DIR_ENV)
        runs_dir = Path(given or "runs")
        check_runs_dir(runs_dir, "--runs-dir" if args.runs_dir else
                       RUNS_DIR_ENV if given else "the default runs folder")
        checked = check_request(TargetRequest(kind=args.target, default_kind="emulated",
                                              bench=args.bench, link=args.link,
                                              timing="lockstep", dut_cmd=args.dut_cmd,
                                              sil_numeric=args.sil_numeric))
    except HilError as err:
        print(f"hil conformance: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    lines = sys.stderr if args.json else sys.stdout
    try:
        target = open_target(checked)
    except HilError as err:
        print(f"hil conformance: error: {err}", file=sys.stderr)
        return EXIT_INCOMPLETE
    try:
        print(f"checking the DUT of {target.describe()} against docs/protocol.md …",
              file=lines, flush=True)
        result = check_conformance(target, quick=args.quick, itae_tolerance=tolerance,
                                   idle_timeout_s=args.idle_timeout_s,
                                   progress=lambda o: print(o.line, file=lines, flush=True))
    except (DutError, BenchSetupError) as err:
        print(f"hil conformance: the DUT could not be checked: {err}", file=sys.stderr)
        return EXIT_INCOMPLETE
    finally:
        target.close()
    doc = result.as_dict()
    folder = write_report(doc, runs_dir)
    if args.json:
        print(json.dumps(doc, indent=1))
    n = result.counts()
    print(f"{result.dut} (build {result.build}): "
          f"{'CONFORMS' if result.passed else 'DOES NOT CONFORM'} — "
          + ", ".join(f"{v} {k}" for k, v in n.items() if v)
          + f" in {result.wall_s:.1f} s", file=lines)
    print(f"conformance report: {folder / 'conformance.html'}", file=sys.stderr)
    return EXIT_OK if result.passed else EXIT_FAILED


def write_report(doc: dict, runs_dir: Path) -> Path:
    """conformance.json and conformance.html in a new folder of ``runs_dir``."""
    from reports.conformance_page import render_conformance
    stamp = time.strftime("%Y%m%d-%H%M%S")
    folder = runs_dir / f"conformance-{stamp}"
    n = 1
    while folder.exists():
        n += 1
        folder = runs_dir / f"conformance-{stamp}-{n}"
    folder.mkdir(parents=True)
    (folder / "conformance.json").write_text(json.dumps(doc, indent=1) + "\n")
    (folder / "conformance.html").write_text(render_conformance(doc), encoding="utf-8")
    return folder
