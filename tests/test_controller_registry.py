"""The controller table is the one source: firmware headers, the SIL command line and
the CLI all agree with it (a new controller or setting cannot be half-added)."""

import dataclasses
import re
from pathlib import Path

from hil.cli import build_parser
from hil.controllers.params import ControllerParams
from hil.controllers.registry import CONTROLLERS, CONVENTIONAL, PROPOSED
from hil.sil import SIL_NOT_PASSED, SIL_OPTIONS, dut_argv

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


def _leaf_fields(cls, prefix=""):
    for f in dataclasses.fields(cls):
        nested = f.default_factory
        if nested is not dataclasses.MISSING and dataclasses.is_dataclass(nested):
            yield from _leaf_fields(nested, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name


def test_sil_command_line_covers_every_controller_setting():
    passed = {name for name, _ in SIL_OPTIONS}
    fields = set(_leaf_fields(ControllerParams))
    assert fields == passed | set(SIL_NOT_PASSED), \
        f"not passed to the firmware and not explained: {fields - passed - set(SIL_NOT_PASSED)}"
    main_c = (FIRMWARE / "host" / "main.c").read_text()
    for _, option in SIL_OPTIONS:
        assert f'"{option}"' in main_c, f"firmware/host/main.c has no option {option}"


def test_sil_argv_is_exact_for_the_default_settings():
    argv = dut_argv(Path("fw"), ControllerParams(controller="mpsc"), "serial:/dev/pts/9")
    pairs = dict(zip(argv[1::2], argv[2::2]))
    assert pairs["--controller"] == "mpsc" and pairs["--n2"] == "100"
    assert pairs["--ls"] == repr(0.835e-3) and pairs["--cpr"] == "10000"


def test_cli_offers_exactly_the_registered_controllers():
    parser = build_parser()
    run = parser._subparsers._group_actions[0].choices["run"]
    action = next(a for a in run._actions if a.dest == "controller")
    assert tuple(action.choices) == tuple(CONTROLLERS)
    assert all(spec.description in run.epilog for spec in CONTROLLERS.values())
