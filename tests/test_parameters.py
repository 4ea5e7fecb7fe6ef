"""Protocol v2's parameter table is the one source: ControllerParams, the Python codec,
the C header, the DBC and the docs' table all agree with it."""

import math
import re
from pathlib import Path

import pytest

from dsp_sim.controllers.wire_parameters import (BY_NAME, MAX_PARAMETERS, NOT_PARAMETERS,
                                                 PARAMETERS, TYPES, c_header, check_value,
                                                 control_with, decode_value, encode_value,
                                                 leaf_fields, markdown_table, wire_settings)
from dsp_sim.controllers.settings import ControllerParams
from dsp_sim.controllers.registry import CONTROLLERS
from plant_rt.errors import ConfigError

REPO = Path(__file__).resolve().parent.parent


def test_every_controller_setting_is_a_parameter_or_explained():
    fields = set(leaf_fields())
    params = {p.field for p in PARAMETERS}
    assert fields == params | set(NOT_PARAMETERS), fields ^ (params | set(NOT_PARAMETERS))
    assert not params & set(NOT_PARAMETERS)


def test_ids_names_and_types_are_unique_and_fit():
    assert [p.pid for p in PARAMETERS] == list(range(len(PARAMETERS)))
    assert len(PARAMETERS) <= MAX_PARAMETERS
    assert len({p.name for p in PARAMETERS}) == len(PARAMETERS)
    for p in PARAMETERS:
        assert p.type in TYPES and re.fullmatch(r"[a-z][a-z0-9_]*", p.name)


def test_defaults_are_controller_params_defaults_and_round_trip():
    defaults = ControllerParams()
    for p in PARAMETERS:
        assert p.default == p.value_of(defaults)
        raw = encode_value(p, p.default)
        assert len(raw) == 8 and decode_value(p, raw) == p.default


def test_every_setting_of_an_experiment_round_trips_bit_for_bit():
    control = ControllerParams(controller="mpsc", kp=123.456789, sensing="codes",
                               lambda_omega=0.1, lambda_i=3.0, n2=7).with_(
        model=ControllerParams().model.scaled(rs=10.0, ls=0.1, psi_m=25.0))
    for pid, raw in wire_settings(control).items():
        p = PARAMETERS[pid]
        value = decode_value(p, raw)
        assert value == p.value_of(control)
        if isinstance(value, float):
            assert math.copysign(1, value) == math.copysign(1, p.value_of(control))
        assert control_with(control, p, value) == control


def test_ranges_are_the_constructors_rules():
    """A value the table calls out of range is one ControllerParams refuses, and back."""
    for p in PARAMETERS:
        if p.choices:
            continue
        for bound in ("gt", "ge", "lt", "le"):
            if bound not in p.rule:
                continue
            edge = p.rule[bound]
            inside = edge if bound in ("ge", "le") else None
            outside = edge if bound in ("gt", "lt") else \
                (edge - 1 if bound == "ge" else edge + 1)
            assert check_value(p, outside) is not None, (p.name, bound, outside)
            with pytest.raises(ConfigError):
                control_with(ControllerParams(), p, outside)
            if inside is not None:
                assert check_value(p, inside) is None, (p.name, bound, inside)


def test_enum_codes_are_the_firmware_enums():
    header = (REPO / "firmware" / "src" / "controller.h").read_text()

    def enum(name):
        body = re.search(r"enum\s+" + name + r"\s*\{([^}]*)\}", header).group(1)
        return {k.strip(): int(v) for k, v in (i.split("=") for i in body.split(","))}

    kinds = enum("ctl_kind")
    assert dict(BY_NAME["controller"].choices) == {s.name: kinds[s.c_kind]
                                                   for s in CONTROLLERS.values()}
    sensing = enum("ctl_sensing")
    assert dict(BY_NAME["sensing"].choices) == {"ideal": sensing["CTL_SENSING_IDEAL"],
                                                "codes": sensing["CTL_SENSING_CODES"]}
    with pytest.raises(ConfigError):
        encode_value(BY_NAME["controller"], "pid")


def test_c_header_is_generated_from_the_table():
    path = REPO / "firmware" / "src" / "parameters.h"
    assert path.read_text() == c_header(), \
        "regenerate: python -m dsp_sim.controllers.wire_parameters header > firmware/src/parameters.h"
    assert c_header().isascii()


def test_docs_table_is_the_table():
    text = (REPO / "docs" / "protocol.md").read_text()
    m = re.search(r"<!-- parameters: generated -->\n(.*?)\n<!-- end of parameters -->", text,
                  re.S)
    assert m, "docs/protocol.md has no generated parameter table"
    assert m.group(1) == markdown_table(), \
        "regenerate: python -m dsp_sim.controllers.wire_parameters markdown"


def test_dbc_parameter_messages_are_the_table():
    import cantools

    from drivers.can_link import DEFAULT_BASE_ID
    from drivers.protocol import PARAM_SET_BASE, PARAM_VALUE_BASE
    db = cantools.database.load_file(str(REPO / "drivers" / "pmsm_hil.dbc"))
    names = {m.name for m in db.messages if m.name.startswith("PARAM_") and m.name != "PARAM_GET"}
    assert names == {f"{kind}_{p.name.upper()}" for p in PARAMETERS
                     for kind in ("PARAM_SET", "PARAM_VALUE")}
    for p in PARAMETERS:
        for base, kind, sender in ((PARAM_SET_BASE, "PARAM_SET", "BENCH"),
                                   (PARAM_VALUE_BASE, "PARAM_VALUE", "DUT")):
            frame = db.get_message_by_frame_id(DEFAULT_BASE_ID + base + p.pid)
            assert frame.name == f"{kind}_{p.name.upper()}" and frame.senders == [sender]
            (sig,) = frame.signals
            assert sig.name == p.name and sig.is_float == (p.type == "f64")
            raw = encode_value(p, p.default)
            decoded = db.decode_message(frame.frame_id, raw, decode_choices=True)[p.name]
            assert (str(decoded) if p.choices else decoded) == p.default
            assert db.encode_message(frame.frame_id, {p.name: decoded}) == raw


def test_docs_settings_per_experiment_are_the_experiments():
    from hil.plan.settings_table import experiments_table
    text = (REPO / "docs" / "protocol.md").read_text()
    m = re.search(r"<!-- experiments: generated -->\n(.*?)\n<!-- end of experiments -->",
                  text, re.S)
    assert m and m.group(1) == experiments_table(), \
        "regenerate: python -m hil.plan.settings_table"
