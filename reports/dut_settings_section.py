"""The settings table of an experiment section: what the DUT confirmed, beside the plan.

Before each run the bench writes the run's settings to the DUT (protocol v2 PARAM_SET)
and reads every one back; the log keeps both, the plan's ``planned_settings`` (run
metadata) and the DUT's ``dut_settings`` (result record). A complete run whose readback
differed was refused before it started, so no difference is possible for one today: the
table is the evidence, for the person who signs, that the runs ran with the settings the
page labels them with. A difference, should a log ever hold one, is highlighted. Runs
without a DUT (the model target) have nothing to confirm and no row.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from reports import model

HEADERS = ("run", "DUT", "confirmed by readback", "differences from the plan", "settings")


@dataclass
class SettingsRow:
    run: str
    dut: str
    confirmed: int                  # parameters the DUT read back
    planned: int | None             # parameters the plan has (None: not logged)
    differences: list = field(default_factory=list)   # "kp: planned 300, DUT 450"
    #: (name, planned, confirmed, differs) per parameter, the plan's order
    parameters: list = field(default_factory=list)


def _shown(value) -> str:
    return "—" if value is None else str(value)


def settings_row(rec) -> SettingsRow | None:
    confirmed = model.result(rec).get("dut_settings") or model.meta(rec, "dut_settings")
    if not isinstance(confirmed, dict) or not confirmed:
        return None
    planned = model.meta(rec, "planned_settings")
    planned = planned if isinstance(planned, dict) else None
    names = list(dict.fromkeys([*(planned or {}), *confirmed]))
    params, diffs = [], []
    for name in names:
        want = planned.get(name) if planned is not None else None
        got = confirmed.get(name)
        differs = planned is not None and (name not in planned or name not in confirmed
                                           or want != got)
        params.append((name, _shown(want), _shown(got), differs))
        if differs:
            diffs.append(f"{name}: planned {_shown(want)}, DUT {_shown(got)}")
    dut = " / ".join(str(x) for x in (model.meta(rec, "dut"), model.result(rec).get(
        "dut_build") or model.meta(rec, "dut_build")) if x)
    return SettingsRow(run=model.run_label(rec), dut=dut or "—", confirmed=len(confirmed),
                       planned=len(planned) if planned is not None else None,
                       differences=diffs, parameters=params)


def settings_rows(runs: list) -> list[SettingsRow]:
    """One row per run that has DUT-confirmed settings, in the section's run order."""
    return [row for row in map(settings_row, runs) if row is not None]
