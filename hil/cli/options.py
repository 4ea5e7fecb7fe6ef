"""What ``hil run``'s options mean, in one place: the exit statuses, where sessions go,
the options that set a controller setting and their checks. The parser
(:mod:`hil.cli`) and the command (:mod:`hil.cli.run_command`) both read it."""

from __future__ import annotations

from pathlib import Path

#: the checkout this package runs from (its testcases/ holds the default thresholds)
CHECKOUT = Path(__file__).resolve().parents[2]

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INCOMPLETE, EXIT_INCONCLUSIVE, EXIT_REFUSED = \
    0, 1, 2, 3, 4, 5
#: where ``hil run`` writes its sessions unless --runs-dir says: $HIL_RUNS_DIR, else runs/
RUNS_DIR_ENV = "HIL_RUNS_DIR"

#: ``hil run`` options that set a controller setting: option → (ControllerParams field,
#: type, help). The one place that maps a user's option to the field it sets: the parser,
#: the overrides and the error texts (``--n2 0: must be >= 1 and <= 1000``, never the
#: field's internal name) all come from it. No bench-file key sets a controller or plant
#: setting (bench files choose target, link, DUT and timing; hil/targets/bench_config.py names
#: ``[table] key`` in its own errors).
CONTROLLER_OPTIONS = {
    "--n2": ("n2", int, "maximum / fixed prediction horizon N2"),
    "--kp": ("kp", float, "position gain Kp in 1/s (paper: 150 … 400)"),
}


def controller_overrides(args) -> dict:
    """The controller settings the options give, each checked under its option's name."""
    from dsp_sim.controllers.settings import ControllerParams
    overrides = {}
    for option, (field, _kind, _text) in CONTROLLER_OPTIONS.items():
        value = getattr(args, field)
        if value is not None:
            ControllerParams.check_setting(field, value, where=option)
            overrides[field] = value
    return overrides

