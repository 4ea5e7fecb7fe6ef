"""The controller table is the one source: firmware headers, the SIL command line and
the CLI all agree with it (a new controller or setting cannot be half-added)."""

import re
from pathlib import Path

from hil.cli import build_parser
from dsp_sim.controllers.registry import CONTROLLERS, CONVENTIONAL, PROPOSED

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"


def _c_enum(header: str, name: str) -> dict[str, int]:
    body = re.search(r"enum\s+" + name + r"\s*\{([^}]*)\}", header).group(1)
    return {k.strip(): int(v) for k, v in (item.split("=") for item in body.split(","))}


def test_every_controller_has_its_firmware_kind_and_name():
    header = (FIRMWARE / "src" / "controller.h").read_text()
    kinds = _c_enum(header, "ctl_kind")
    source = (FIRMWARE / "src" / "controller.c").read_text()
    names = re.search(r"kind_names\[\d+\]\s*=\s*\{([^}]*)\}", source).group(1)
    c_names = [n.strip().strip('"') for n in names.split(",")]
    assert set(kinds) == {spec.c_kind for spec in CONTROLLERS.values()}
    for spec in CONTROLLERS.values():
        assert c_names[kinds[spec.c_kind]] == spec.name


def test_roles_and_colours_are_declared():
    for spec in CONTROLLERS.values():
        assert spec.role in (PROPOSED, CONVENTIONAL)
        assert re.fullmatch(r"#[0-9a-f]{6}", spec.colour)
    assert len({s.colour for s in CONTROLLERS.values()}) == len(CONTROLLERS)


def test_firmware_handles_every_parameter_of_the_table():
    """Protocol v2: every parameter of dsp_sim/controllers/wire_parameters.py is read and written
    by firmware/src/protocol.c (by its generated parameters.h name); the firmware's
    command line has no settings left."""
    from dsp_sim.controllers.wire_parameters import PARAMETERS
    protocol_c = (FIRMWARE / "src" / "protocol.c").read_text()
    for p in PARAMETERS:
        assert p.c_name in protocol_c, p.c_name
    main_c = (FIRMWARE / "host" / "main.c").read_text()
    for option in ("--controller", "--kp", "--n2", "--controller-json", "--rs"):
        assert f'"{option}"' not in main_c


def test_cli_offers_exactly_the_registered_controllers():
    parser = build_parser()
    run = parser._subparsers._group_actions[0].choices["run"]
    action = next(a for a in run._actions if a.dest == "controller")
    assert tuple(action.choices) == tuple(CONTROLLERS)
    assert all(spec.description in run.epilog for spec in CONTROLLERS.values())
