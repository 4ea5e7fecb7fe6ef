"""The ``hil`` console script: help lists the experiments, run prints metrics, bad input exits 2."""

import json
import subprocess
import sys

import pytest

from hil.cli import EXIT_USAGE, main
from hil.plan.experiments import EXPERIMENTS


def test_run_help_lists_every_experiment_with_one_line():
    out = subprocess.run([sys.executable, "-m", "hil.cli", "run", "--help"],
                         capture_output=True, text=True, check=True).stdout
    for eid, exp in EXPERIMENTS.items():
        line = next(l for l in out.splitlines() if l.strip().startswith(eid + " "))
        assert exp.title in line


def test_run_json_has_the_required_keys(capsys):
    assert main(["run", "E2", "--controller", "aave", "--json"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert doc["experiment"] == "E2" and len(doc["runs"]) == 2
    m = doc["runs"][0]["metrics"]
    for key in ("itae_pos", "itae_speed", "max_static_error_rad", "max_delay_s",
                "mean_horizon", "loop_time_f2812_max_us"):
        assert key in m
    assert {"loop_time_f2812_mean_us", "loop_time_f2812_max_us", "loop_time_host_mean_us"} <= set(m)
    assert "E2 [1/2]" in captured.err   # progress goes to stderr


def test_run_table_shows_paper_values(capsys):
    assert main(["run", "E6", "--controller", "aave"]) == 0
    out = capsys.readouterr().out
    assert "K=" in out and "paper values" in out and "31.62" in out


def test_n2_override_reaches_the_controller(capsys):
    assert main(["run", "E1", "--controller", "nmpsc", "--n2", "3", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)["runs"][0]
    assert run["n2"] == 3 and run["metrics"]["max_horizon"] == 3


@pytest.mark.parametrize("argv, words", [
    (["run", "E99"], "unknown experiment 'E99'"),
    (["run", "E1", "--n2", "0"], "--n2 0: must be >= 1 and <= 1000"),
    (["run", "E1", "--kp", "-5"], "--kp -5: must be > 0 1/s"),
    (["run", "E1", "--link", "can"], "--link applies to a target with a DUT"),
    (["run", "E1", "--target", "hil"], "--target hil (--hil) needs a bench file"),
    (["run", "E1", "--bench", "no/such/bench.toml"], "bench file no/such/bench.toml not found"),
])
def test_bad_arguments_exit_2_with_one_line(capsys, argv, words):
    assert main(argv) == EXIT_USAGE
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_argparse_rejects_unknown_controller(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "E1", "--controller", "pid"])
    assert exc.value.code == 2
    assert "invalid choice: 'pid'" in capsys.readouterr().err


@pytest.mark.parametrize("args, words", [
    (["--n2", "0"], "--n2 0: must be >= 1 and <= 1000"),
    (["--n2", "1001"], "--n2 1001: must be >= 1 and <= 1000"),
    (["--kp", "-5"], "--kp -5: must be > 0 1/s"),
    (["--kp", "nan"], "--kp nan: must be finite"),
    (["--kp", "inf"], "--kp inf: must be finite"),
])
def test_bad_controller_option_names_the_option_not_the_field(args, words):
    """The user typed an option: the error names it, not ControllerParams' field."""
    proc = subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", *args],
                          capture_output=True, text=True)
    assert proc.returncode == EXIT_USAGE
    assert proc.stderr.strip() == f"hil: error: {words}"
    assert "ControllerParams" not in proc.stderr and "Traceback" not in proc.stderr


def test_bad_controller_option_is_refused_before_a_dut_starts(capsys, monkeypatch):
    """Checked before the target opens: no DSP process is started for a bad --n2."""
    import hil.targets.factory as factory
    monkeypatch.setattr(factory, "open_target", lambda req: pytest.fail("target opened"))
    assert main(["run", "E1", "--target", "emulated", "--n2", "0"]) == EXIT_USAGE
    assert "--n2 0: must be" in capsys.readouterr().err


def test_every_controller_option_is_a_checked_setting_and_its_help_gives_the_range():
    from hil.cli import CONTROLLER_OPTIONS, build_parser
    from dsp_sim.controllers.settings import ControllerParams
    run = build_parser()._subparsers._group_actions[0].choices["run"]
    helps = {a.option_strings[0]: a.help for a in run._actions if a.option_strings}
    for option, (field, _kind, _text) in CONTROLLER_OPTIONS.items():
        ControllerParams.check_setting(field, getattr(ControllerParams(), field))
        assert ControllerParams.setting_range(field) in helps[option]


def test_help_and_examples_stand_alone():
    """No references to files outside the clone or to work in progress."""
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    help_text = subprocess.run([sys.executable, "-m", "hil.cli", "run", "--help"],
                               capture_output=True, text=True, check=True).stdout
    for name, text in (("hil run --help", help_text),
                       ("README.md", (root / "README.md").read_text()),
                       ("bench.example.toml", (root / "bench.example.toml").read_text())):
        for words in ("SPEC.md", "SPEC section", "once the plugin lands", "../shared"):
            assert words not in text, f"{name} cites {words!r}"


def test_a_run_the_bench_cannot_stand_behind_is_inconclusive_with_its_own_exit_status(capsys):
    """A DUT that answers every second period 0.2 ms late: it falls behind, most periods
    are late, far above the default 1 % of the bench file's [timing] late_fraction_max,
    so the run is INCONCLUSIVE (exit 4), not ok, not INCOMPLETE — even when the late
    periods trip it. Not a timing test: a busy host only makes more periods late."""
    from hil.cli import EXIT_INCONCLUSIVE
    from helpers import fake_dut
    code = main(["run", "E1", "--controller", "aave", "--target", "emulated", "--timing",
                 "realtime", "--dut-cmd", fake_dut("--late-every 2 --late-s 0.0002")])
    out = capsys.readouterr().out
    assert "INCONCLUSIVE" in out, out
    assert code == EXIT_INCONCLUSIVE
    assert "periods late" in out and "late_fraction_max" in out and " ok " not in out
