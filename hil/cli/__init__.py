"""The ``hil`` console script: run the paper's experiments from a terminal.

    hil run E1                       # proposed vs conventional on the model target
    hil run E2 --controller nmpsc --json
    hil run E3 --full                # the paper's sweep grid

Every ``hil run`` is a bench session, as ``pytest testcases`` is one
(:class:`hil.session.Session`): it leaves ``runs/<session>/`` with one MCAP log per
run, ``session.mcap`` and ``report.html``, points ``runs/latest`` there, and prints
where (stderr). Each run's metrics are judged against the thresholds entries that name
exactly that run (``--thresholds``, default ``testcases/thresholds.toml``).

A judged limit that is not met exits with 1 (the known deviations of the paper are the
test cases' to accept: ``pytest testcases``). Errors in the arguments print one line
naming the problem and exit with 2;
a run that tripped or stopped early exits with 3 after printing what it has; a run
the bench cannot stand behind (late periods above the bench file's limit, re-sends,
bad or foreign frames) is INCONCLUSIVE and exits with 4; a run the DUT refused to be
configured for is printed with the DUT's reason, the other runs are kept, and the
command exits with 5.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drivers.registry import DUT_LINK_SPECS, KINDS as LINK_KINDS
from plant_rt.errors import HilError
from hil.errors import BenchSetupError, DutError

from dsp_sim.controllers.registry import CONTROLLERS
from hil.cli.options import (CHECKOUT, CONTROLLER_OPTIONS, EXIT_FAILED,  # noqa: F401
                             EXIT_INCOMPLETE, EXIT_INCONCLUSIVE, EXIT_OK, EXIT_REFUSED,
                             EXIT_USAGE, RUNS_DIR_ENV, controller_overrides)
from hil.plan.experiments import EXPERIMENTS
from hil.targets.kinds import TARGET_KINDS, kinds_help


def _experiments_epilog() -> str:
    lines = ["experiments (docs/experiments.md):"]
    for e in EXPERIMENTS.values():
        lines.append(f"  {e.id}  {e.title}: {e.summary}")
    lines.append("")
    lines.append("controllers: " + "; ".join(f"{k} = {v.description}" for k, v in CONTROLLERS.items()))
    lines.append("")
    lines.append("targets: " + kinds_help())
    lines.append("")
    lines.append("each run is logged: RUNS_DIR/<session>/ (MCAP logs, session.mcap, report.html),"
                 " RUNS_DIR/latest points there")
    lines.append("exit status: 0 done, every judged limit met; 1 a judged limit missed; 2 usage "
                 "error; 3 a run tripped or stopped early; 4 INCONCLUSIVE (the bench broke its "
                 "own contract); 5 a run the DUT refused (the others are kept)")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hil", description="PMSM servo-controller HIL bench")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one experiment and print its metrics",
                         epilog=_experiments_epilog(),
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("experiment", help=f"experiment id: {', '.join(EXPERIMENTS)} (see below)")
    run.add_argument("--target", choices=tuple(TARGET_KINDS),
                     help="where the controller runs (default: the --bench file's target, "
                          "else model, in-process; see below)")
    run.add_argument("--controller", choices=tuple(CONTROLLERS), action="append",
                     help="controller(s) to run; repeat for several "
                          "(default: the experiment's, proposed and conventional)")
    from dsp_sim.controllers.settings import ControllerParams
    for option, (field, kind, text) in CONTROLLER_OPTIONS.items():
        run.add_argument(option, type=kind, dest=field,
                         help=f"{text}; {ControllerParams.setting_range(field)}")
    run.add_argument("--full", action="store_true", help="the paper's full sweep grid")
    run.add_argument("--link", choices=LINK_KINDS,
                     help="transport to the DUT process: " + DUT_LINK_SPECS)
    run.add_argument("--timing", choices=("lockstep", "realtime"),
                     help="emulated target: lockstep (exact) or realtime (paced at fs)")
    run.add_argument("--dut-cmd", help="emulated target: run this program as the DUT instead "
                                       "of the simulated DSP build; {link} is replaced by "
                                       "its link spec")
    run.add_argument("--bench", help="bench file (TOML), see bench.example.toml")
    run.add_argument("--sil-numeric", choices=("float", "fixed"), default="float",
                     help="--target sil / pil: the C firmware's numeric type (default float)")
    run.add_argument("--json", action="store_true", help="print the results as JSON")
    run.add_argument("--experiments", action="append", metavar="FILE",
                     help="a Python file that declares experiments of your own "
                          "(hil.plan.experiments.register), e.g. your test cases' "
                          "conftest.py; repeat for several")
    run.add_argument("--runs-dir", help=f"where the session's folder goes (default: "
                                        f"${RUNS_DIR_ENV}, else runs/ here)")
    run.add_argument("--report", help="HTML report path (default: RUNS_DIR/SESSION/report.html)")
    run.add_argument("--thresholds", help="thresholds TOML the runs are judged against "
                                          "(default: testcases/thresholds.toml here, else "
                                          "the checkout's)")
    from hil.session.campaign_rules import CAMPAIGN_OPTIONS
    for flag, kwargs in CAMPAIGN_OPTIONS:
        run.add_argument(flag, **kwargs)
    run.add_argument("--operator", help="who runs the session (the report's sign-off)")
    run.add_argument("--station", help="which bench (the report's sign-off)")
    sub.add_parser("sil", add_help=False,
                   help="the C firmware's host build: hil sil build [--numeric float|fixed|both]")
    sub.add_parser("pil", add_help=False,
                   help="the C firmware bare metal on an emulated Cortex-M4F, or M7 with "
                        "PMSM_PIL_BOARD=mps2-an500 (QEMU): "
                        "hil pil build [--numeric float|fixed|both] | hil pil run EXP …")
    sub.add_parser("report", add_help=False,
                   help="HTML acceptance report from MCAP run logs (see hil report --help)")
    sub.add_parser("judge", add_help=False,
                   help="re-judge logged measurements against new thresholds, offline "
                        "(see hil judge --help)")
    sub.add_parser("conformance", add_help=False,
                   help="check a DUT against every clause of docs/protocol.md, with an "
                        "HTML report (see hil conformance --help)")
    sub.add_parser("export", add_help=False,
                   help="run logs as MDF4 / MAT / CSV / Parquet (see hil export --help)")
    dsp = sub.add_parser("dsp-sim", add_help=False,
                         help="the simulated DSP build as a process (see hil dsp-sim --help)")
    dsp.add_argument("rest", nargs=argparse.REMAINDER)
    return parser


def _option_values(argv: list[str], option: str) -> list[str]:
    """Every value of ``option`` in ``argv`` (``--opt V`` and ``--opt=V``)."""
    out = []
    for k, arg in enumerate(argv):
        if arg == option and k + 1 < len(argv):
            out.append(argv[k + 1])
        elif arg.startswith(option + "="):
            out.append(arg.split("=", 1)[1])
    return out


def import_declarations(files: list[str]) -> None:
    """Import the user's files that declare experiments (``--experiments FILE``); any
    error in one is a usage error naming the file."""
    import importlib.util
    for name in files:
        path = Path(name)
        if not path.is_file():
            raise HilError(f"--experiments {name}: no such file")
        spec = importlib.util.spec_from_file_location(
            f"hil_declared_{abs(hash(str(path.resolve())))}", path)
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except HilError as err:
            raise HilError(f"--experiments {name}: {err}") from None
        except Exception as err:  # noqa: BLE001 — the user's code: say where, not a trace
            raise HilError(f"--experiments {name}: importing it failed: "
                           f"{type(err).__name__}: {err}") from None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["dsp-sim"]:      # its own parser, so `hil dsp-sim --help` is its help
        from dsp_sim.process import main as dsp_main
        return dsp_main(argv[1:])
    if argv[:1] == ["sil"]:          # hil/cli/firmware.py: `hil sil build [--numeric …]`
        from hil.cli.firmware import sil_main
        return sil_main(argv[1:])
    if argv[:2] == ["pil", "run"]:    # = hil run … --target pil
        from hil.cli.firmware import pil_run_argv
        argv = pil_run_argv(argv[2:])
    elif argv[:1] == ["pil"]:        # hil/cli/firmware.py: `hil pil build`
        from hil.cli.firmware import pil_main
        return pil_main(argv[1:])
    if argv[:1] == ["report"]:       # reports/cli.py: `hil report RUNS... -o report.html`
        from reports.cli import main as report_main
        return report_main(argv[1:], prog="hil report")
    if argv[:1] == ["judge"]:        # reports/judge.py: `hil judge RUNS --thresholds new.toml`
        from reports.judge import main as judge_main
        return judge_main(argv[1:])
    if argv[:1] == ["conformance"]:  # hil/cli/conformance_command.py: does a DUT conform?
        from hil.cli.conformance_command import main as conformance_main
        return conformance_main(argv[1:])
    if argv[:1] == ["export"]:       # reports/export.py: `hil export RUNS --format mf4`
        from reports.export import main as export_main
        return export_main(argv[1:])
    try:                             # before the parser: its help lists them too
        import_declarations(_option_values(argv, "--experiments"))
    except HilError as err:
        print(f"hil: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "run" and args.campaign:
            from hil.cli.campaign_command import cmd_campaign
            return cmd_campaign(args)
        if args.command == "run":
            from hil.cli.run_command import cmd_run    # deferred: `hil --help` stays quick
            return cmd_run(args)
    except DutError as err:
        if isinstance(err, BenchSetupError):    # the DUT was never reached: a setup error
            print(f"hil: error: {err}", file=sys.stderr)
            return EXIT_USAGE
        # the DUT misbehaved (e.g. reads back other settings than written): no usage
        # error of the user's; the session's report says INCOMPLETE, and so does this
        print(f"hil: the DUT failed: {err}", file=sys.stderr)
        return EXIT_INCOMPLETE
    except HilError as err:
        print(f"hil: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:        # the logs are closed by then (Session.close)
        print("hil: interrupted: the session's report says INCOMPLETE", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `hil run … | head`: the reader left, nothing to report
        sys.stderr.close()
        return EXIT_OK
    return EXIT_USAGE

