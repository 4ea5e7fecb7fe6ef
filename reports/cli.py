"""``python -m reports RUNS... -o report.html``: the HTML acceptance report from MCAP logs.

RUNS are MCAP files or folders (searched recursively for ``*.mcap``); logs of several
sessions, machines or pytest-xdist workers are merged into one report (the page does
not depend on the order the paths are given in).

``python -m reports --compare A B -o cmp.html`` compares two sets of logs side by side
(A and B one path each); ``--a PATH... --b PATH...`` give several paths per side.

Exit status: 0 when the page was written, 2 for a usage error (a missing path, nothing
to report on, a side of a comparison without MCAP files).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .compare import DEFAULT_COMPARE_TITLE, build_comparison
from .loading import collect_mcap
from .report_page import DEFAULT_TITLE, build_report

EXIT_OK, EXIT_USAGE = 0, 2


def build_parser(prog: str = "python -m reports") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog, description="self-contained HTML report from MCAP run logs, or a "
                               "side-by-side comparison of two sets of them",
        epilog=f"examples: {prog} runs/ -o report.html; {prog} runs/host1 runs/host2 "
               f"(merged); {prog} --compare runs/v1 runs/v2 -o cmp.html; "
               f"{prog} --compare --a runs/v1a runs/v1b --b runs/v2 -o cmp.html")
    p.add_argument("runs", nargs="*", help="MCAP files or folders holding them")
    p.add_argument("-o", "--output", default=None,
                   help="HTML file to write (default: report.html, comparison.html with "
                        "--compare)")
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
        missing = _missing(paths)
        if missing:
            return _usage_error(f"side {name}: no such file or folder: {', '.join(missing)}")
        found = collect_mcap(paths)
        if not found:
            return _usage_error(f"side {name}: no MCAP files in {' '.join(paths)}")
        counts.append(len(found))
    out = build_comparison(side_a, side_b, args.output or "comparison.html",
                           title=args.title or f"{DEFAULT_COMPARE_TITLE}: {args.labels[0]} "
                                               f"vs {args.labels[1]}",
                           labels=tuple(args.labels))
    print(f"comparison: {out} ({counts[0]} + {counts[1]} file(s), "
          f"{out.stat().st_size / 1e6:.2f} MB)")
    return EXIT_OK


def main(argv: list[str] | None = None, prog: str = "python -m reports") -> int:
    args = build_parser(prog).parse_args(argv)
    if args.compare is not None or args.side_a or args.side_b:
        return _compare(args)
    if not args.runs:
        return _usage_error("no RUNS given (MCAP files or folders); see --help")
    missing = _missing(args.runs)
    if missing:
        return _usage_error(f"no such file or folder: {', '.join(missing)}")
    files = collect_mcap(args.runs)
    if not files:
        return _usage_error(f"no MCAP files in {' '.join(args.runs)}")
    out = build_report(files, args.output or "report.html", title=args.title or DEFAULT_TITLE)
    size = out.stat().st_size
    print(f"report: {out} ({len(files)} file(s), {size / 1e6:.2f} MB)")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
