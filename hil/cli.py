"""The ``hil`` console script: run the paper's experiments from a terminal.

    hil run E1                       # proposed vs conventional on the model target
    hil run E2 --controller nmpsc --json
    hil run E3 --full                # the paper's sweep grid

Errors in the arguments print one line naming the problem and exit with 2;
a run that tripped or stopped early exits with 3 after printing what it has; a run
the bench cannot stand behind (late periods above the bench file's limit, re-sends,
bad or foreign frames) is INCONCLUSIVE and exits with 4.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from drivers.registry import KINDS as LINK_KINDS
from plant_rt.errors import HilError

from .controllers.registry import CONTROLLERS
from .experiments import EXPERIMENTS, get_experiment
from .targets.kinds import TARGET_KINDS, kinds_help

EXIT_OK, EXIT_USAGE, EXIT_INCOMPLETE, EXIT_INCONCLUSIVE = 0, 2, 3, 4

#: ``hil run`` options that set a controller setting: option → (ControllerParams field,
#: type, help). The one place that maps a user's option to the field it sets: the parser,
#: the overrides and the error texts (``--n2 0: must be >= 1 and <= 1000``, never the
#: field's internal name) all come from it. No bench-file key sets a controller or plant
#: setting (bench files choose target, link, DUT and timing; hil/bench_config.py names
#: ``[table] key`` in its own errors).
CONTROLLER_OPTIONS = {
    "--n2": ("n2", int, "maximum / fixed prediction horizon N2"),
    "--kp": ("kp", float, "position gain Kp in 1/s (paper: 150 … 400)"),
}


def _experiments_epilog() -> str:
    lines = ["experiments (docs/experiments.md):"]
    for e in EXPERIMENTS.values():
        lines.append(f"  {e.id}  {e.title}: {e.summary}")
    lines.append("")
    lines.append("controllers: " + "; ".join(f"{k} = {v.description}" for k, v in CONTROLLERS.items()))
    lines.append("")
    lines.append("targets: " + kinds_help())
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hil", description="PMSM servo-controller HIL bench")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one experiment and print its metrics",
                         epilog=_experiments_epilog(),
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("experiment", help="experiment id, E1 … E8 (see below)")
    run.add_argument("--target", choices=tuple(TARGET_KINDS),
                     help="where the controller runs (default: the --bench file's target, "
                          "else model, in-process; see below)")
    run.add_argument("--controller", choices=tuple(CONTROLLERS), action="append",
                     help="controller(s) to run; repeat for several "
                          "(default: the experiment's, proposed and conventional)")
    from .controllers.params import ControllerParams
    for option, (field, kind, text) in CONTROLLER_OPTIONS.items():
        run.add_argument(option, type=kind, dest=field,
                         help=f"{text}; {ControllerParams.setting_range(field)}")
    run.add_argument("--full", action="store_true", help="the paper's full sweep grid")
    run.add_argument("--link", choices=LINK_KINDS,
                     help="emulated/sil target: transport to the DUT process (default "
                          "socket, a local socket pair; serial: a pty; can: python-can; "
                          "a --dut-cmd program gets serial)")
    run.add_argument("--timing", choices=("lockstep", "realtime"),
                     help="emulated target: lockstep (exact) or realtime (paced at fs)")
    run.add_argument("--dut-cmd", help="emulated target: run this program as the DUT instead "
                                       "of the simulated DSP build; {link} is replaced by "
                                       "its link spec")
    run.add_argument("--bench", help="bench file (TOML), see bench.example.toml")
    run.add_argument("--sil-numeric", choices=("float", "fixed"), default="float",
                     help="--target sil / pil: the C firmware's numeric type (default float)")
    run.add_argument("--json", action="store_true", help="print the results as JSON")
    sub.add_parser("sil", add_help=False,
                   help="the C firmware's host build: hil sil build [--numeric float|fixed|both]")
    sub.add_parser("pil", add_help=False,
                   help="the C firmware bare metal on an emulated Cortex-M4F (QEMU): "
                        "hil pil build [--numeric float|fixed|both] | hil pil run EXP …")
    sub.add_parser("report", add_help=False,
                   help="HTML acceptance report from MCAP run logs (see hil report --help)")
    sub.add_parser("judge", add_help=False,
                   help="re-judge logged measurements against new thresholds, offline "
                        "(see hil judge --help)")
    sub.add_parser("export", add_help=False,
                   help="run logs as MDF4 / MAT / CSV / Parquet (see hil export --help)")
    dsp = sub.add_parser("dsp-sim", add_help=False,
                         help="the simulated DSP build as a process (see hil dsp-sim --help)")
    dsp.add_argument("rest", nargs=argparse.REMAINDER)
    return parser


def _fmt(v, spec=".4g"):
    if isinstance(v, float) and math.isnan(v):
        return "—"
    return format(v, spec) if isinstance(v, (int, float)) else str(v)


def _print_table(results, exp, out) -> None:
    cols = ("itae_pos", "itae_speed", "max_static_error_rad", "max_delay_s", "mean_horizon",
            "horizon_convergence_s")
    header = ["case", "point", "controller", *cols, "loop_time_f2812_max_us", "status"]
    rows = []
    for r in results:
        m = r.metrics
        rows.append([r.case, r.point, r.controller, *(_fmt(m.get(c, float("nan"))) for c in cols),
                     _fmt(m.get("loop_time_f2812_max_us", float("nan"))),
                     r.status])
        if "servo_stiffness" in m:
            rows[-1][-1] += f"  K={m['servo_stiffness']:.4g} N·m/rad"
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    print(f"{exp.id} — {exp.title} ({exp.figure}); sensing: {exp.sensing}", file=out)
    for row in (header, *rows):
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths)), file=out)
    if exp.paper:
        print("paper values (proposed / conventional):", file=out)
        for p in exp.paper:
            print(f"  {p.metric}: {_fmt(p.proposed)} / {_fmt(p.conventional)} {p.unit}"
                  f"  ({p.note})", file=out)


def controller_overrides(args) -> dict:
    """The controller settings the options give, each checked under its option's name."""
    from .controllers.params import ControllerParams
    overrides = {}
    for option, (field, _kind, _text) in CONTROLLER_OPTIONS.items():
        value = getattr(args, field)
        if value is not None:
            ControllerParams.check_setting(field, value, where=option)
            overrides[field] = value
    return overrides


def cmd_run(args) -> int:
    from .targets.factory import TargetRequest, open_target
    exp = get_experiment(args.experiment)
    overrides = controller_overrides(args)
    target = open_target(TargetRequest(kind=args.target, default_kind="model",
                                       bench=args.bench, link=args.link, timing=args.timing,
                                       dut_cmd=args.dut_cmd, sil_numeric=args.sil_numeric))
    from .sweep import run_experiment  # deferred: keeps `hil --help` instant

    def progress(line):
        print(line, file=sys.stderr, flush=True)

    try:
        results = run_experiment(exp, target,
                                 tuple(args.controller) if args.controller else None,
                                 full=args.full, overrides=overrides, progress=progress)
    finally:
        target.close()
    if args.json:
        json.dump({"experiment": exp.id, "target": target.name,
                   "runs": [r.summary() for r in results]}, sys.stdout, indent=2,
                  allow_nan=True)
        print()
    else:
        _print_table(results, exp, sys.stdout)
    if any(r.inconclusive for r in results):
        return EXIT_INCONCLUSIVE
    return EXIT_OK if all(r.complete for r in results) else EXIT_INCOMPLETE


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["dsp-sim"]:      # its own parser, so `hil dsp-sim --help` is its help
        from .dsp_sim import main as dsp_main
        return dsp_main(argv[1:])
    if argv[:1] == ["sil"]:          # hil/sil.py: `hil sil build [--numeric …]`
        from .sil import main as sil_main
        return sil_main(argv[1:])
    if argv[:1] == ["pil"]:          # hil/pil.py: `hil pil build` / `hil pil run EXP …`
        from .pil import main as pil_main
        return pil_main(argv[1:])
    if argv[:1] == ["report"]:       # reports/cli.py: `hil report RUNS... -o report.html`
        from reports.cli import main as report_main
        return report_main(argv[1:], prog="hil report")
    if argv[:1] == ["judge"]:        # hil/judge.py: `hil judge RUNS --thresholds new.toml`
        from .judge import main as judge_main
        return judge_main(argv[1:])
    if argv[:1] == ["export"]:       # hil/export.py: `hil export RUNS --format mf4`
        from .export import main as export_main
        return export_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            return cmd_run(args)
    except HilError as err:
        print(f"hil: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # `hil run … | head`: the reader left, nothing to report
        sys.stderr.close()
        return EXIT_OK
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
