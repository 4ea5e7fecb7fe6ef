"""``hil export [RUNS...] --format mf4|mat|csv|parquet [-o OUTDIR]``: run logs for the lab's tools.

One file per run log, named after it (``E1_sine_nominal_aave.mcap`` →
``E1_sine_nominal_aave.mf4``), in OUTDIR (default: ``export-<format>/`` in the log's
session folder). Without RUNS: the latest session under ``--runs-dir``; logs of
several session folders need ``--merge`` (as ``hil report``). MDF4 for asammdf and
CANape, MAT for MATLAB, CSV and Parquet for pandas: channels, units and metadata in
docs/logs-and-reports.md ("Export"). The writers are :mod:`runrecord.export`.

Exit status: 0 when every log was exported (an incomplete run is exported with what
it has, and said so); 2 for a usage error — a missing path, an unknown format, a
format whose library is not installed, a file that is not a run log of this bench
(named; the other logs are exported), two logs that would write the same file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

EXIT_OK, EXIT_USAGE = 0, 2
PROG = "hil export"


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line naming the option (and exit 2)."""

    def error(self, message):
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def build_parser(prog: str = PROG) -> argparse.ArgumentParser:
    from reports.cli import DEFAULT_RUNS_DIR
    from runrecord.export import FORMATS
    p = _Parser(prog=prog, description="export run logs (MCAP) as MDF4, MAT, CSV or Parquet: "
                                       "one file per run log, every per-period column with "
                                       "its unit, the run's metadata",
                epilog="formats: " + "; ".join(f"{f.name} = {f.text}"
                                               for f in FORMATS.values())
                + f". examples: {prog} --format mf4 (the latest session); "
                  f"{prog} runs/latest/E7_sine_nominal_aave.mcap --format mat -o out/")
    p.add_argument("runs", nargs="*", help="MCAP run logs or folders holding them (default: "
                                           "the latest session under --runs-dir)")
    p.add_argument("--format", required=True, choices=tuple(FORMATS), dest="fmt",
                   help="output format")
    p.add_argument("-o", "--output", default=None, metavar="OUTDIR",
                   help="folder for the files (default: export-<format>/ in each log's "
                        "session folder)")
    p.add_argument("--runs-dir", default=DEFAULT_RUNS_DIR,
                   help="where the sessions are when no RUNS are given (default: runs)")
    p.add_argument("--merge", action="store_true",
                   help="export the logs of several session folders in one go")
    return p


def _error(msg: str) -> None:
    print(f"{PROG}: error: {msg}", file=sys.stderr)


def main(argv=None) -> int:
    from reports.cli import UsageError, resolve_runs
    from reports.loading import collect_mcap
    from runrecord import RunLogError
    from runrecord.export import FORMATS, export_run, missing_library
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_:          # --help (0) or a usage error (2), already printed
        return exit_.code if isinstance(exit_.code, int) else EXIT_USAGE
    fmt = FORMATS[args.fmt]
    why = missing_library(args.fmt)
    if why:
        _error(why)
        return EXIT_USAGE
    try:
        runs, _session = resolve_runs(args.runs, args.runs_dir, args.merge,
                                     judging=False)
    except UsageError as err:
        _error(str(err))
        return EXIT_USAGE
    files = collect_mcap(runs)
    targets: dict[Path, Path] = {}
    seen: dict[Path, Path] = {}              # resolved output → the log that writes it
    for f in map(Path, files):
        folder = Path(args.output) if args.output else f.resolve().parent / f"export-{fmt.name}"
        out = folder / (f.stem + fmt.suffix)
        if out.resolve() in seen:
            _error(f"{seen[out.resolve()]} and {f} would both be exported to {out}: export "
                   "them with separate -o folders")
            return EXIT_USAGE
        seen[out.resolve()] = f
        targets[f] = out
    status = EXIT_OK
    for f, out in targets.items():
        try:
            done = export_run(f, fmt.name, out)
        except RunLogError as err:
            _error(str(err))
            status = EXIT_USAGE
            continue
        note = "" if done.complete else f"; INCOMPLETE: {done.incomplete_reason}"
        print(f"export: {done.path} ({done.periods} periods, {done.columns} columns, "
              f"{done.path.stat().st_size / 1e6:.2f} MB){note}")
    return status


if __name__ == "__main__":
    sys.exit(main())
