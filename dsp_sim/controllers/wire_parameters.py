"""The one table of settable DUT parameters (protocol v2), derived from ControllerParams.

Every setting the controller is configured with has a parameter id, a wire name, a
unit, a wire type, a range and a default. Names of fields, defaults and ranges come
from :class:`~dsp_sim.controllers.settings.ControllerParams` (its fields, ``_RANGES`` and
``_CHOICES``) and from the nested ``MotorParams`` / ``EncoderParams`` / ``AdcParams``
``RULES``; only the ids, wire names and wire types are written here. From this table
come: the bench's and the simulated DSP's value codec (:func:`encode_value`,
:func:`decode_value`), the C header ``firmware/src/parameters.h``
(:func:`c_header`), the PARAM_SET_* / PARAM_VALUE_* messages of
``drivers/pmsm_hil.dbc`` (:func:`dbc_section`) and the parameter table of
docs/protocol.md (:func:`markdown_table`); tests/test_parameters.py checks each of
them against it.

    python -m dsp_sim.controllers.wire_parameters header|dbc|markdown   # a generated part

Wire value (8 bytes, little-endian): ``f64`` IEEE-754 binary64; ``u8``/``u16``/``u32``
the unsigned integer in the first 1/2/4 bytes, the rest 0x00; ``enum`` a ``u8`` code
(the ``choices``' codes). Vdc is not a parameter: the controller takes it from every
SENSOR_CUR (``vdc``, 0.1 V).
"""

from __future__ import annotations

import math
import struct
import sys
from dataclasses import dataclass, fields

from plant_rt.errors import ConfigError
from plant_rt.params import AdcParams, EncoderParams, MotorParams
from plant_rt.validation import range_text

from dsp_sim.controllers.settings import (_CHOICES, _RANGES, SENSING, SPEED_ESTIMATORS,
                                          ControllerParams)
from dsp_sim.controllers.registry import CONTROLLERS

#: wire types: struct format of the value in the 8 payload bytes
TYPES = {"f64": "<d", "u8": "<B7x", "u16": "<H6x", "u32": "<I4x", "enum": "<B7x"}
#: the bytes of the 8 that carry the value (the rest must be 0x00)
WIDTHS = {"f64": 8, "u8": 1, "u16": 2, "u32": 4, "enum": 1}
_NESTED = {"model": MotorParams, "encoder": EncoderParams, "adc": AdcParams}
#: ControllerParams fields that are not DUT parameters, and why
NOT_PARAMETERS = {
    "adc.noise_std_a": "plant-side ADC noise: the plant adds it before coding",
    "adc.offset_a": "plant-side ADC offset: the plant adds it before coding",
    "encoder.zero_offset_counts": "plant-side: where the encoder's edges lie against the "
                                  "rotor's zero; a DUT counts from 0 and cannot know it",
}
#: (id, wire name, ControllerParams field (dotted), wire type, description). Ids are
#: stable: append new parameters, never renumber (a board's firmware knows them).
_IDS = (
    (0, "controller", "controller", "enum", "controller kind (horizon law), see docs/controllers.md"),
    (1, "n2", "n2", "u16", "maximum / fixed prediction horizon N2 (MPSC: P = 1 whatever N2)"),
    (2, "lambda_omega", "lambda_omega", "f64", "cost weight of the speed error, eq. 14"),
    (3, "lambda_i", "lambda_i", "f64", "cost weight of i_d, eq. 14"),
    (4, "kp", "kp", "f64", "position-loop gain: omega* = Kp (theta* - theta)"),
    (5, "k1", "k1", "f64", "horizon law K1 (eqs 15-22)"),
    (6, "k2", "k2", "f64", "horizon law K2"),
    (7, "m", "m", "f64", "horizon law M"),
    (8, "rs", "model.rs_ohm", "f64", "controller model: stator resistance"),
    (9, "ls", "model.ls_h", "f64", "controller model: stator inductance Ld = Lq"),
    (10, "psi_m", "model.psi_m_wb", "f64", "controller model: PM flux linkage"),
    (11, "j", "model.j_kgm2", "f64", "controller model: inertia"),
    (12, "b", "model.b_nms", "f64", "controller model: viscous friction (N m per mech. rad/s)"),
    (13, "pole_pairs", "model.pole_pairs", "u8", "controller model: pole pairs p"),
    (14, "ts", "ts_s", "f64", "control period used in the prediction (HELLO carries it in ns too)"),
    (15, "sensing", "sensing", "enum", "ideal: use TRUTH_*; codes: decode encoder and ADC codes"),
    (16, "cpr", "encoder.counts_per_rev", "u32", "encoder counts per mechanical revolution"),
    (17, "adc_bits", "adc.bits", "u8", "phase-current ADC bits (code 2^(bits-1) = 0 A)"),
    (18, "adc_fs", "adc.full_scale_a", "f64", "phase-current ADC full scale (+-)"),
    (19, "speed_estimator", "speed_estimator", "enum",
     "codes: how omega is estimated from the encoder count, see docs/controllers.md"),
    (20, "speed_window", "speed_window", "u8", "window estimator: periods N of the count difference"),
    (21, "speed_tau", "speed_tau_s", "f64", "lowpass estimator: time constant of the low-pass"),
    (22, "speed_bw", "speed_bw_rad_s", "f64",
     "observer estimator: both observer poles at exp(-bw Ts)"),
    (23, "oc_trip", "protect_overcurrent_a", "f64",
     "protection: over-current trip on the measured phase currents (0: off)"),
    (24, "still_current", "protect_no_motion_a", "f64",
     "protection: current above which an unmoving encoder is a fault (0: off)"),
    (25, "still_periods", "protect_no_motion_periods", "u16",
     "protection: samples of current without a count change before the no-motion fault"),
    (26, "vdc_min", "protect_vdc_min_v", "f64", "protection: DC-link under-voltage trip (0: off)"),
    (27, "vdc_max", "protect_vdc_max_v", "f64", "protection: DC-link over-voltage trip (0: off)"),
)
MAX_PARAMETERS = 32                 # ids 0 ... 31: PARAM_SET 0x40 + id, PARAM_VALUE 0x60 + id


@dataclass(frozen=True)
class Parameter:
    pid: int
    name: str
    field: str                      # ControllerParams field, dotted for nested ones
    type: str                       # a key of TYPES
    unit: str
    default: object
    rule: dict                      # gt/ge/lt/le bounds ({} for enums)
    choices: tuple = ()             # enum: (name, code) pairs
    description: str = ""

    @property
    def c_name(self) -> str:
        return f"PFW_PARAM_{self.name.upper()}"

    def range_text(self) -> str:
        if self.choices:
            return ", ".join(f"{code} = {name}" for name, code in self.choices)
        return range_text(**self.rule) or "any finite number"

    def value_of(self, control: ControllerParams):
        obj = control
        for part in self.field.split("."):
            obj = getattr(obj, part)
        return obj


def _rule(field: str) -> tuple[str, dict]:
    if "." in field:
        group, name = field.split(".")
        rule = dict(_NESTED[group].RULES[name])
    else:
        rule = dict(_RANGES.get(field, {}))
    unit = rule.pop("unit", "")
    rule.pop("integer", None)
    return unit, rule


def _choices(field: str) -> tuple:
    if field == "controller":
        return tuple((spec.name, spec.code) for spec in CONTROLLERS.values())
    if field == "sensing":
        return tuple((name, code) for code, name in enumerate(SENSING))
    if field == "speed_estimator":
        return tuple((name, code) for code, name in enumerate(SPEED_ESTIMATORS))
    raise KeyError(field)


def _build() -> tuple[Parameter, ...]:
    defaults = ControllerParams()
    out = []
    for pid, name, field, type_, text in _IDS:
        unit, rule = ("", {}) if field in _CHOICES else _rule(field)
        p = Parameter(pid, name, field, type_, unit, None, rule,
                      _choices(field) if type_ == "enum" else (), text)
        out.append(Parameter(pid, name, field, type_, unit, p.value_of(defaults), rule,
                             p.choices, text))
    return tuple(out)


PARAMETERS: tuple[Parameter, ...] = _build()
BY_ID = {p.pid: p for p in PARAMETERS}
BY_NAME = {p.name: p for p in PARAMETERS}


def leaf_fields(cls=ControllerParams, prefix: str = "") -> list[str]:
    """Every ControllerParams field, nested ones dotted (``model.rs_ohm``)."""
    out = []
    for f in fields(cls):
        if f.name in _NESTED and not prefix:
            out += leaf_fields(_NESTED[f.name], f"{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


# --- value codec ---
def encode_value(p: Parameter, value) -> bytes:
    """The 8 payload bytes of ``value`` (a ControllerParams value: float, int or name)."""
    if p.type == "enum":
        codes = dict(p.choices)
        if value not in codes:
            raise ConfigError(f"parameter {p.name}: {value!r} is not one of {', '.join(codes)}")
        value = codes[value]
    elif p.type != "f64":
        value = int(value)
    else:
        value = float(value)
    try:
        return struct.pack(TYPES[p.type], value)
    except struct.error as err:
        raise ConfigError(f"parameter {p.name}: {value!r} does not fit {p.type}: {err}") from None


def decode_value(p: Parameter, raw: bytes):
    """The ControllerParams value of 8 payload bytes (an enum code not in the table: the
    code as an int, so that a caller can say what came)."""
    (value,) = struct.unpack(TYPES[p.type], bytes(raw)[:8].ljust(8, b"\0"))
    if p.type == "enum":
        names = {code: name for name, code in p.choices}
        return names.get(value, value)
    return value


def wire_settings(control: ControllerParams) -> dict[int, bytes]:
    """id → the 8 bytes the bench writes for a run with ``control``."""
    return {p.pid: encode_value(p, p.value_of(control)) for p in PARAMETERS}


def planned_settings(control: ControllerParams) -> dict:
    """Parameter name → the value a DUT reads back after the bench wrote ``control``
    (what :func:`wire_settings` encodes, decoded: the form of ``dut_settings``)."""
    return {BY_ID[pid].name: decode_value(BY_ID[pid], raw)
            for pid, raw in wire_settings(control).items()}


def shown(p: Parameter, raw: bytes) -> str:
    value = decode_value(p, raw)
    return repr(value) if isinstance(value, float) else str(value)


def check_value(p: Parameter, value) -> str | None:
    """Why a DUT would refuse ``value`` for ``p`` (None: in range). For DUT sides."""
    if p.type == "enum":
        return None if isinstance(value, str) else "not a known code"
    if isinstance(value, float) and not math.isfinite(value):
        return "not finite"
    try:
        ControllerParams.check_setting(p.field, value) if p.field in _RANGES else \
            _NESTED[p.field.split(".")[0]](**{p.field.split(".")[1]: value})
    except ConfigError as err:
        return str(err)
    return None


def control_with(control: ControllerParams, p: Parameter, value) -> ControllerParams:
    """``control`` with parameter ``p`` set to ``value`` (ConfigError if invalid)."""
    return control_with_values(control, {p.pid: value})


def control_with_values(control: ControllerParams, values: dict) -> ControllerParams:
    """``control`` with every parameter id → value of ``values`` set at once, the whole
    set checked together (a transactional COMMIT): ConfigError if invalid."""
    from dataclasses import replace
    top, nested = {}, {}
    for pid, value in values.items():
        group, _, name = BY_ID[pid].field.rpartition(".")
        if group:
            nested.setdefault(group, {})[name] = value
        else:
            top[name] = value
    for group, changes in nested.items():
        top[group] = replace(getattr(control, group), **changes)
    return control.with_(**top)


def refusal(p: Parameter, raw: bytes):
    """The NACK reason a DUT gives a PARAM_SET of ``raw`` for ``p`` on its own (None:
    taken), by docs/protocol.md: a non-zero byte beyond a narrow type's width is refused
    (OUT_OF_RANGE for an integer, BAD_VALUE for an enum), as are NaN/inf and an unknown
    enum code (BAD_VALUE) and a value outside the range (OUT_OF_RANGE)."""
    from drivers.protocol import NackReason
    if any(bytes(raw)[WIDTHS[p.type]:8]):
        return NackReason.BAD_VALUE if p.type == "enum" else NackReason.OUT_OF_RANGE
    value = decode_value(p, raw)
    if check_value(p, value) is None:
        return None
    if p.choices or (isinstance(value, float) and not math.isfinite(value)):
        return NackReason.BAD_VALUE
    return NackReason.OUT_OF_RANGE


# --- generated artefacts ---
_C_TYPES = {"f64": "PFW_T_F64", "u8": "PFW_T_U8", "u16": "PFW_T_U16", "u32": "PFW_T_U32",
            "enum": "PFW_T_ENUM"}


def c_header() -> str:
    """``firmware/src/parameters.h``: ids, types and the parameter count."""
    lines = ["/*", " * parameters.h - GENERATED from dsp_sim/controllers/wire_parameters.py by",
             " *   python -m dsp_sim.controllers.wire_parameters header > firmware/src/parameters.h",
             " * Do not edit: tests/test_parameters.py checks it against the table.",
             " * Protocol v2 parameter ids (PARAM_SET = 0x40 + id, PARAM_VALUE = 0x60 + id)",
             " * and wire types; units, ranges and defaults are in docs/protocol.md.", " */",
             "#ifndef PMSM_PARAMETERS_H", "#define PMSM_PARAMETERS_H", "",
             "#define PFW_T_F64 0", "#define PFW_T_U8 1", "#define PFW_T_U16 2",
             "#define PFW_T_U32 3", "#define PFW_T_ENUM 4", ""]
    for p in PARAMETERS:
        lines.append(f"#define {p.c_name} {p.pid}  /* {p.type} {ascii_unit(p.unit) or '-'}: "
                     f"{p.field} */")
    lines += ["", f"#define PFW_N_PARAMS {len(PARAMETERS)}",
              "#define PFW_PARAM_SET_BASE 0x40", "#define PFW_PARAM_VALUE_BASE 0x60",
              f"#define PFW_MAX_PARAMS {MAX_PARAMETERS}", "",
              "/* wire type of each id, PFW_PARAM_TYPES[id] */",
              "#define PFW_PARAM_TYPES { " + ", ".join(_C_TYPES[p.type] for p in PARAMETERS)
              + " }", "", "#endif /* PMSM_PARAMETERS_H */", ""]
    return "\n".join(lines)


def ascii_unit(unit: str) -> str:
    """The unit in ASCII (C comments, DBC): Ω → Ohm, · → space, ² → 2."""
    return unit.replace("Ω", "Ohm").replace("·", " ").replace("²", "2")


def _dbc_signal(p: Parameter) -> str:
    unit = ascii_unit(p.unit)
    if p.type == "f64":
        return f' SG_ {p.name} : 0|64@1- (1,0) [0|0] "{unit}" '
    bits = {"u8": 8, "enum": 8, "u16": 16, "u32": 32}[p.type]
    return f' SG_ {p.name} : 0|{bits}@1+ (1,0) [0|{(1 << bits) - 1}] "{unit}" '


def dbc_section() -> str:
    """The BO_/CM_/SIG_VALTYPE_/VAL_ lines of every PARAM_SET_* and PARAM_VALUE_*."""
    bo, cm, val, vt = [], [], [], []
    for p in PARAMETERS:
        for base, prefix, sender, receiver in ((0x140, "PARAM_SET", "BENCH", "DUT"),
                                               (0x160, "PARAM_VALUE", "DUT", "BENCH")):
            fid = base + p.pid
            bo += [f"BO_ {fid} {prefix}_{p.name.upper()}: 8 {sender}",
                   _dbc_signal(p) + receiver, ""]
            cm.append(f'CM_ SG_ {fid} {p.name} "{p.description}; {p.field}; default '
                      f'{p.default}; range {p.range_text()}.";')
            if p.type == "f64":
                vt.append(f"SIG_VALTYPE_ {fid} {p.name} : 2;")
            if p.choices:
                val.append(f"VAL_ {fid} {p.name} " + " ".join(
                    f'{code} "{name}"' for name, code in p.choices) + " ;")
    return "\n".join(bo), "\n".join(cm), "\n".join(val), "\n".join(vt)


def markdown_table() -> str:
    """The parameter table of docs/protocol.md (between its GENERATED markers)."""
    rows = ["| id | name | type | unit | default | range | ControllerParams field | meaning |",
            "|---|---|---|---|---|---|---|---|"]
    for p in PARAMETERS:
        default = repr(p.default) if isinstance(p.default, float) else str(p.default)
        rows.append(f"| {p.pid} | `{p.name}` | {p.type} | {p.unit or '—'} | `{default}` | "
                    f"{p.range_text()} | `{p.field}` | {p.description} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    what = (argv if argv is not None else sys.argv[1:])[:1]
    if what == ["header"]:
        print(c_header(), end="")
    elif what == ["dbc"]:
        print("\n\n".join(dbc_section()))
    elif what == ["markdown"]:
        print(markdown_table())
    else:
        print("usage: python -m dsp_sim.controllers.wire_parameters header|dbc|markdown",
              file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
