"""``python -m reports RUNS... -o report.html``: the HTML acceptance report from MCAP logs.

RUNS are MCAP files or folders (searched recursively for ``*.mcap``). Exit status:
0 when the page was written, 2 for a usage error (a missing path, nothing to report on).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .html_report import DEFAULT_TITLE, build_report, collect_mcap

EXIT_OK, EXIT_USAGE = 0, 2


def build_parser(prog: str = "python -m reports") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog,
                                description="self-contained HTML report from MCAP run logs")
    p.add_argument("runs", nargs="+", help="MCAP files or folders holding them")
    p.add_argument("-o", "--output", default="report.html",
                   help="HTML file to write (default: report.html)")
    p.add_argument("--title", default=DEFAULT_TITLE, help="page title")
    return p


def main(argv: list[str] | None = None, prog: str = "python -m reports") -> int:
    args = build_parser(prog).parse_args(argv)
    missing = [p for p in args.runs if not Path(p).exists()]
    if missing:
        print(f"error: no such file or folder: {', '.join(missing)}", file=sys.stderr)
        return EXIT_USAGE
    files = collect_mcap(args.runs)
    if not files:
        print(f"error: no MCAP files in {' '.join(args.runs)}", file=sys.stderr)
        return EXIT_USAGE
    out = build_report(files, args.output, title=args.title)
    size = out.stat().st_size
    print(f"report: {out} ({len(files)} file(s), {size / 1e6:.2f} MB)")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
