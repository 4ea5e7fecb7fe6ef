"""The one table of reference controllers: add a controller here and nowhere else.

Each entry says what the bench must know about a controller: its horizon law (the
numba kernel's ``LAW_*``), whether the horizon is pinned to 1 (MPSC), its role in
the paper's comparisons (proposed or conventional), its colour and order in the
report, and the name and value of its ``enum ctl_kind`` constant in the C firmware
(``firmware/src/controller.h``; a test reads the header against this table; the value
is the controller's code in protocol v2's parameter ``controller``). The CLI
help, ``ControllerParams`` validation, the SIL command line and the presentation
hints written into every run log all derive from it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from dsp_sim.controllers import layout as L

PROPOSED, CONVENTIONAL = "proposed", "conventional"


@dataclass(frozen=True)
class ControllerSpec:
    name: str
    description: str
    horizon_law: int              # layout.LAW_*
    role: str                     # PROPOSED | CONVENTIONAL
    colour: str                   # report plots
    c_kind: str                   # the firmware's enum ctl_kind constant
    code: int                     # its value: the controller's code on the wire (protocol v2)
    one_step: bool = False        # P ≡ 1 whatever N2 (MPSC)

    def presentation(self, rank: int) -> dict:
        """What a report needs to show runs of this controller (written into run logs)."""
        d = asdict(self)
        return {"role": d["role"], "colour": d["colour"], "rank": rank,
                "description": d["description"]}


CONTROLLERS: dict[str, ControllerSpec] = {spec.name: spec for spec in (
    ControllerSpec("aave", "AAVE-NMPSC, literal eqs 15–22: P starts at N2 and self-tunes "
                   "(paper's proposed)", L.LAW_AAVE, PROPOSED, "#1f77b4", "CTL_AAVE", 2),
    ControllerSpec("aave-rising", "AAVE-NMPSC variant: P also rises by 1 per period while "
                   "|e_k| grows", L.LAW_AAVE_RISING, PROPOSED, "#9467bd", "CTL_AAVE_RISING", 3),
    ControllerSpec("nmpsc", "conventional NMPSC: fixed horizon P = N2", L.LAW_FIXED,
                   CONVENTIONAL, "#d62728", "CTL_NMPSC", 1),
    ControllerSpec("mpsc", "MPSC: one-step prediction, P = 1", L.LAW_FIXED, CONVENTIONAL,
                   "#2ca02c", "CTL_MPSC", 0, one_step=True),
)}


def controller_spec(name: str) -> ControllerSpec:
    from plant_rt.errors import ConfigError
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ConfigError(f"unknown controller {name!r}: choose one of "
                          f"{', '.join(CONTROLLERS)}") from None


def presentation(name: str) -> dict:
    """The run-log presentation record of controller ``name`` (rank = table order)."""
    return CONTROLLERS[name].presentation(list(CONTROLLERS).index(name))
