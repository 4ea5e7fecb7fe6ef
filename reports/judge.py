"""``hil judge [RUNS...] --thresholds new.toml``: re-judge logged measurements offline.

Every measurement a session logged carries its experiment, name, controller and
value; judging it against other limits needs the logs alone, not the bench. The page
says it is a re-judgement (old and new thresholds files with their SHA-256). Its
verdict is that of the re-judged measurements together with pytest's outcomes as the
session decided them: a re-judgement changes measurements, it cannot pass a test that
failed. Nothing is re-run and no log is changed.

Exit status as ``hil report``: 0 PASS, 1 FAIL / INCONCLUSIVE / NO VERDICT, 2 usage
errors (a thresholds file that does not load or has no entry, an experiment id the logs'
bench does not know — a typo such as E42 —, no logs), 3 INCOMPLETE. A measurement that had a
limit and finds none in the new file would silently turn INFO: it is listed on the
page and makes the exit status 1 (a typo in a key, or a dropped limit). New entries
that match no logged measurement (limits of tests this session skipped, such as the
board-only ones) are listed as a note.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from dataclasses import replace
from pathlib import Path

from plant_rt.errors import HilError
from runrecord.provenance import file_sha256

from reports.campaign_stats import is_campaign_measurement

EXIT_USAGE = 2


def build_parser(prog: str = "hil judge") -> argparse.ArgumentParser:
    from reports.cli import DEFAULT_RUNS_DIR
    p = argparse.ArgumentParser(
        prog=prog, description="re-evaluate every logged measurement against new limits, "
                               "without re-running anything; writes a report that says so",
        epilog=f"example: {prog} runs/latest --thresholds tighter.toml")
    p.add_argument("runs", nargs="*", help="session folder(s) or MCAP files (default: the "
                                           "latest session under --runs-dir)")
    p.add_argument("--thresholds", required=True, help="the new thresholds TOML")
    p.add_argument("-o", "--output", default=None,
                   help="HTML file (default: rejudged-<hash>.html in the session's folder)")
    p.add_argument("--runs-dir", default=DEFAULT_RUNS_DIR,
                   help="where the sessions are when no RUNS are given (default: runs)")
    p.add_argument("--merge", action="store_true", help="merge several session folders")
    p.add_argument("--title", default=None, help="page title")
    return p


#: what a re-judged page says of a campaign's measurement, which it leaves as it was
KEPT_NOTE = ("[not re-judged: a campaign's verdict is made from all its runs; run the "
             "campaign again with the new thresholds file — its runs come from runs/cache]")


def rejudger(new: dict, new_name: str):
    """measurement dict → the same measurement judged against ``new`` (Threshold map)."""
    from runrecord.measurements import Measurement
    used: set = set()

    def rejudge(m: dict) -> dict:
        if is_campaign_measurement(m.get("name")):
            return {**m, "note": " ".join(x for x in (str(m.get("note") or ""), KEPT_NOTE)
                                          if x)}
        try:
            old = Measurement.from_dict(m)
        except (KeyError, TypeError, ValueError, HilError):
            return m                       # not ours to judge: shown as logged
        key = (old.experiment, old.name, old.controller)
        thr = new.get(key)
        if thr is not None:
            used.add(key)
        judged = replace(old, limit=thr.limit if thr else None,
                         unit=thr.unit if thr else old.unit, why=thr.why if thr else "")
        was = f"{old.outcome} against {old.limit.text(old.unit)}" if old.limit else \
            f"{old.outcome} (no limit)"
        d = judged.to_dict()
        d["note"] = " ".join(x for x in (old.note, f"[re-judged with {new_name}; was {was}]")
                             if x)
        return d

    return rejudge, used


def main(argv=None, prog: str = "hil judge") -> int:
    from reports.cli import UsageError, resolve_runs, verdict_exit
    from reports.loading import collect_mcap, load_runs
    from reports.report_page import DEFAULT_TITLE, write_report

    from runrecord.thresholds import load_thresholds
    args = build_parser(prog).parse_args(argv)
    try:
        runs, session = resolve_runs(args.runs, args.runs_dir, args.merge)
        new = load_thresholds(args.thresholds)
    except (UsageError, HilError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    new_path = Path(args.thresholds)
    new_hash = file_sha256(new_path)
    records, _ = load_runs(collect_mcap(runs))
    known = sorted({str(e) for r in records for e in r.meta.get("known_experiments") or ()})
    typos = sorted({e for e, _, _ in new if known and e not in known})
    if typos:          # as pytest --thresholds refuses them: a limit that matches nothing
        print(f"{prog}: error: {new_path}: experiment(s) {', '.join(typos)} unknown; the "
              f"experiments are {', '.join(known)}", file=sys.stderr)
        return EXIT_USAGE
    old = sorted({(str(r.meta.get("thresholds_file") or "—"),
                   str(r.meta.get("thresholds_sha256") or "not logged")) for r in records})
    rejudge, used = rejudger(new, new_path.name)
    logged = {(m.get("experiment"), m.get("name"), m.get("controller")): bool(m.get("limit"))
              for r in records for m in r.measurements
              if not is_campaign_measurement(m.get("name"))}
    kept = sum(1 for r in records for m in r.measurements
               if is_campaign_measurement(m.get("name")))
    unmatched = sorted(f"[{e}.\"{m}\".{c}]" for (e, m, c) in new if (e, m, c) not in logged)
    lost = sorted(f"[{e}.\"{m}\".{c}]" for (e, m, c), had in logged.items()
                  if had and (e, m, c) not in new)
    banner = [("RE-JUDGEMENT", "every logged measurement re-evaluated against new limits "
                               "from the MCAP logs; nothing was re-run"),
              ("old thresholds", [f"{f} (sha256 {h})" for f, h in old] or ["—"]),
              ("new thresholds", f"{new_path} (sha256 {new_hash})"),
              ("re-judged", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))]
    if kept:
        banner.append(("campaign verdicts kept as judged", f"{kept}: a campaign's verdict "
                       "rests on all its runs and its [campaign] rules; run it again with "
                       "the new file to re-judge it (its runs come from runs/cache)"))
    if lost:
        banner.append(("measurements that lost their limit (now INFO; exit status 1)", lost))
    if unmatched:
        banner.append(("new entries matching no logged measurement", unmatched))
    out = Path(args.output) if args.output else \
        (session or Path(".")) / f"rejudged-{new_hash[:12]}.html"
    written = write_report(runs, out, title=args.title or f"{DEFAULT_TITLE} — re-judged",
                           rejudge=rejudge, banner=banner,
                           judged_with=(new_path, new_hash))
    print(f"re-judged report: {written.path} ({written.runs} run log(s) against "
          f"{new_path}): {written.verdict}")
    for key in lost:
        print(f"{prog}: error: {new_path} has no {key}: that measurement had a limit and is "
              "now INFO (a typo in the key, or a dropped limit?)", file=sys.stderr)
    for key in unmatched:
        print(f"{prog}: note: {new_path}: {key} matches no logged measurement",
              file=sys.stderr)
    return max(verdict_exit(written.verdict), 1 if lost else 0)


if __name__ == "__main__":
    sys.exit(main())
