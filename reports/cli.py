"""``python -m reports [RUNS...] [-o report.html]``: the HTML acceptance report from MCAP logs.

Without RUNS the report is of the latest session (``runs/latest``, see
:mod:`reports.latest`) and goes into its folder. RUNS are MCAP files or folders
(searched recursively for ``*.mcap``). Logs of more than one session folder are merged
into one report only when asked (``--merge``): a merged page mixes targets and days,
which is what a comparison is for, not an acceptance verdict.

``python -m reports --compare A B -o cmp.html`` compares two sets of logs side by side
(A and B one path each); ``--a PATH... --b PATH...`` give several paths per side.

Exit status: 0 when the page was written and says PASS; 1 when it says FAIL,
INCONCLUSIVE or NO VERDICT (the page is written all the same); 2 for a usage error
(a missing path, nothing to report on, several sessions without --merge, a side of a
comparison without MCAP files).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reports.compare import DEFAULT_COMPARE_TITLE, build_comparison
from reports.latest import latest_session
from reports.loading import collect_mcap, collect_sessions
from reports.report_page import DEFAULT_TITLE, write_report
from reports.verdict import INCOMPLETE, PASS

#: 0 PASS; 1 FAIL, INCONCLUSIVE or NO VERDICT; 2 a usage error; 3 INCOMPLETE: a session
#: did not run to its end (killed, interrupted): no verdict at all
EXIT_OK, EXIT_VERDICT, EXIT_USAGE, EXIT_INCOMPLETE = 0, 1, 2, 3
DEFAULT_RUNS_DIR = "runs"


def build_parser(prog: str = "python -m reports") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description="self-contained HTML report from MCAP run logs, or a "
                               "side-by-side comparison of two sets of them",
        epilog=f"examples: {prog} runs/latest -o report.html; {prog} runs/host1 runs/host2 "
               f"--merge (one page of several sessions); "
               f"{prog} --compare runs/v1 runs/v2 -o cmp.html; "
               f"{prog} --compare --a runs/v1a runs/v1b --b runs/v2 -o cmp.html")
    p.add_argument("runs", nargs="*", help="MCAP files or folders holding them (default: "
                                           "the latest session under --runs-dir)")
    p.add_argument("-o", "--output", default=None,
                   help="HTML file to write (default: report.html in the session's folder "
                        "for one session, else ./report.html; comparison.html with "
                        "--compare)")
    p.add_argument("--runs-dir", default=DEFAULT_RUNS_DIR,
                   help="where the sessions are when no RUNS are given (default: runs)")
    p.add_argument("--merge", action="store_true",
                   help="merge the logs of several session folders into one report")
    p.add_argument("--title", default=None, help="page title")
    g = p.add_argument_group("comparison")
    g.add_argument("--compare", nargs="*", metavar="A B", default=None,
                   help="compare two sets of logs: A and B (one path each); with --a/--b "
                        "alone for several paths per side")
    g.add_argument("--a", dest="side_a", nargs="+", default=[], metavar="PATH",
                   help="(further) MCAP files/folders of side A")
    g.add_argument("--b", dest="side_b", nargs="+", default=[], metavar="PATH",
                   help="(further) MCAP files/folders of side B")
    g.add_argument("--labels", nargs=2, metavar=("NAME_A", "NAME_B"), default=("A", "B"),
                   help="what the page calls the two sides (default: A B)")
    return p


def _usage_error(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def _missing(paths) -> list[str]:
    return [str(p) for p in paths if not Path(p).exists()]


def _compare(args) -> int:
    given = list(args.compare or [])
    if args.runs:
        return _usage_error(f"--compare takes no further RUNS ({' '.join(args.runs)}); "
                            "use --a PATH... --b PATH... for several paths per side")
    if len(given) not in (0, 2):
        return _usage_error(f"--compare takes two paths A B, got {len(given)}; use "
                            "--a PATH... --b PATH... for several paths per side")
    side_a = given[:1] + list(args.side_a)
    side_b = given[1:] + list(args.side_b)
    if not side_a or not side_b:
        return _usage_error("a comparison needs both sides: --compare A B, or --a PATH... "
                            "--b PATH...")
    counts = []
    for name, paths in ((args.labels[0], side_a), (args.labels[1], side_b)):
        try:
            counts.append(len(_logs_in(paths, f"side {name}: ")))
        except UsageError as err:
            return _usage_error(str(err))
    out = build_comparison(side_a, side_b, args.output or "comparison.html",
                           title=args.title or f"{DEFAULT_COMPARE_TITLE}: {args.labels[0]} "
                                               f"vs {args.labels[1]}",
                           labels=tuple(args.labels))
    print(f"comparison: {out} ({counts[0]} + {counts[1]} file(s), "
          f"{out.stat().st_size / 1e6:.2f} MB)")
    return EXIT_OK


class UsageError(Exception):
    """A CLI input that names no report to make; the message says which and why."""


def resolve_runs(runs: list[str], runs_dir: str, merge: bool, judging: bool = True
                 ) -> tuple[list[str], Path | None]:
    """The paths to report on and the one session folder they are in (None: several).

    No RUNS: the latest session under ``runs_dir``. Logs of several session folders
    need ``merge``. Shared by ``hil report``, ``hil judge`` and ``hil export``;
    ``judging`` (report, judge): a session log alone is a record to judge (its run logs
    are gone: INCOMPLETE), not a usage error.
    """
    if not runs:
        latest = latest_session(runs_dir)
        if latest is None:
            raise UsageError(f"no RUNS given and no session with run logs in --runs-dir "
                             f"{runs_dir}; run `pytest testcases` first, or give RUNS")
        runs = [str(latest)]
    files = _logs_in(runs, sessions_alone=judging)
    folders = sorted({str(Path(f).resolve().parent) for f in files})
    if len(folders) > 1 and not merge:
        shown = ", ".join(folders[:4]) + (f" … ({len(folders)} in all)" if len(folders) > 4
                                          else "")
        raise UsageError(f"the run logs come from {len(folders)} session folders ({shown}): "
                         "give one session folder (e.g. runs/latest), or --merge to merge "
                         "them into one report")
    return runs, Path(folders[0]) if len(folders) == 1 else None


def _logs_in(paths, what: str = "", sessions_alone: bool = False) -> list[Path]:
    """The run logs under ``paths``; a UsageError when one is missing or none is found
    (``sessions_alone``: else the session logs, when there are some)."""
    missing = _missing(paths)
    if missing:
        raise UsageError(f"{what}no such file or folder: {', '.join(missing)}")
    found = collect_mcap(paths)
    if not found and sessions_alone:
        # a session log without its run logs is a record with its evidence gone: the
        # report says so (INCOMPLETE, naming what the tests measured), it is no usage error
        found = collect_sessions(paths)
    if not found:
        raise UsageError(f"{what}no MCAP files in {' '.join(map(str, paths))}")
    return found


def verdict_exit(verdict: str) -> int:
    """0 for PASS, 3 for INCOMPLETE, 1 for FAIL, INCONCLUSIVE and NO VERDICT: only a PASS
    passes a script."""
    if verdict == INCOMPLETE:
        return EXIT_INCOMPLETE
    return EXIT_OK if verdict == PASS else EXIT_VERDICT


def main(argv: list[str] | None = None, prog: str = "python -m reports") -> int:
    args = build_parser(prog).parse_args(argv)
    if args.compare is not None or args.side_a or args.side_b:
        return _compare(args)
    try:
        runs, session = resolve_runs(args.runs, args.runs_dir, args.merge)
    except UsageError as err:
        return _usage_error(str(err))
    out = args.output or (session / "report.html" if session else "report.html")
    written = write_report(runs, out, title=args.title or DEFAULT_TITLE)
    size = written.path.stat().st_size
    print(f"report: {written.path} ({written.runs} run log(s), {written.sessions} session "
          f"log(s), {size / 1e6:.2f} MB): {written.verdict}")
    return verdict_exit(written.verdict)


if __name__ == "__main__":
    sys.exit(main())
