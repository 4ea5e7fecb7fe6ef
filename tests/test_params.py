"""Parameter sets: Table 1 defaults and errors that name the field and the range."""

import pytest

from plant_rt import (AdcParams, ConfigError, EncoderParams, InverterParams, LoadTable,
                      MotorParams, PlantConfig, ProtectionParams, SensorTiming)


def test_table1_defaults():
    m = MotorParams()
    assert (m.rs_ohm, m.ls_h, m.j_kgm2, m.b_nms, m.pole_pairs, m.psi_m_wb) == \
        (2.875, 0.835e-3, 0.0008, 0.0008, 4, 0.175)
    assert InverterParams().vdc_v == 540.0
    assert PlantConfig().ts_s == 1e-4 and PlantConfig().substeps == 10


@pytest.mark.parametrize("cls, kwargs, message", [
    (MotorParams, {"ls_h": -0.001}, r"MotorParams.ls_h = -0.001 H is out of range: must be > 0"),
    (MotorParams, {"rs_ohm": 0.0}, r"MotorParams.rs_ohm = 0.0 Ω is out of range"),
    (MotorParams, {"pole_pairs": 2.5}, r"MotorParams.pole_pairs = 2.5 must be a whole number"),
    (MotorParams, {"j_kgm2": "big"}, r"MotorParams.j_kgm2 = 'big' must be a number"),
    (InverterParams, {"vdc_v": 0}, r"InverterParams.vdc_v = 0 V is out of range"),
    (EncoderParams, {"counts_per_rev": 1}, r"counts_per_rev = 1 is out of range: must be >= 4"),
    (AdcParams, {"bits": 40}, r"AdcParams.bits = 40 is out of range"),
    (AdcParams, {"offset_a": 60.0}, r"AdcParams.offset_a = 60.0 A is out of range"),
    (SensorTiming, {"compute_delay_periods": 9}, r"compute_delay_periods = 9 is out of range"),
    (ProtectionParams, {"max_current_a": -1}, r"max_current_a = -1 A is out of range"),
    (PlantConfig, {"substeps": 0}, r"PlantConfig.substeps = 0 is out of range"),
    (PlantConfig, {"ts_s": float("inf")}, r"PlantConfig.ts_s = inf s must be finite"),
    (PlantConfig, {"lock_speed": "yes"}, r"lock_speed = 'yes' must be true or false"),
    (LoadTable, {"times_s": (0.0, 1.0), "torques_nm": (1.0,)}, r"equal length"),
])
def test_invalid_parameters_name_field_and_range(cls, kwargs, message):
    with pytest.raises(ConfigError, match=message):
        cls(**kwargs)


def test_bool_is_not_accepted_as_a_number():
    with pytest.raises(ConfigError, match="must be a number"):
        MotorParams(pole_pairs=True)


def test_frozen():
    with pytest.raises(Exception):
        MotorParams().rs_ohm = 1.0


def test_scaled_mismatch_copy():
    m = MotorParams().scaled(rs=10, psi_m=0.5)
    assert m.rs_ohm == pytest.approx(28.75) and m.psi_m_wb == pytest.approx(0.0875)
    assert m.ls_h == MotorParams().ls_h


@pytest.mark.parametrize("field, value, where, message", [
    ("n2", 0, "--n2", "--n2 0: must be >= 1 and <= 1000"),
    ("n2", 2.5, "--n2", "--n2 2.5: must be a whole number"),
    ("kp", -5.0, "--kp", "--kp -5: must be > 0 1/s"),
    ("kp", float("nan"), "--kp", "--kp nan: must be finite"),
    ("sensing", "perfect", "[controller] sensing", "[controller] sensing 'perfect': choose one of"),
])
def test_a_setting_checked_under_the_users_name_does_not_name_the_field(field, value, where,
                                                                         message):
    from dsp_sim.controllers.settings import ControllerParams
    with pytest.raises(ConfigError) as err:
        ControllerParams.check_setting(field, value, where=where)
    assert str(err.value).startswith(message)
    assert "ControllerParams" not in str(err.value)


def test_check_setting_applies_the_constructors_rule():
    """One rule per field: check_setting refuses exactly what the constructor refuses."""
    from dsp_sim.controllers.settings import _RANGES, ControllerParams
    for field in _RANGES:
        for value in (0, -1, 1e-4, 0.5, 1, 1000, 1001, float("inf")):
            try:
                ControllerParams.check_setting(field, value)
                checked = None
            except ConfigError as e:
                checked = str(e)
            try:
                ControllerParams(**{field: value})
                built = None
            except ConfigError as e:
                built = str(e)
            if checked is not None:
                assert built == checked, (field, value)
            else:
                assert built is None or "both 0" in built, (field, value, built)


def test_where_leaves_the_default_message_unchanged():
    from plant_rt.validation import check_range
    with pytest.raises(ConfigError, match=r"^MotorParams.ls_h = -0.001 H is out of range: "
                                          r"must be > 0 H$"):
        check_range("MotorParams", "ls_h", -0.001, unit="H", gt=0)
    with pytest.raises(ConfigError, match=r"^--ls -0.001: must be > 0 H$"):
        check_range("MotorParams", "ls_h", -0.001, unit="H", gt=0, where="--ls")
