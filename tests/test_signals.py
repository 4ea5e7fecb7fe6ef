"""hil.run.signals against closed forms: first- and second-order steps, delayed sines, bands."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hil.run.signals import (MAX_PLOT_POINTS, constant_within, decimate_indices, follows,
                             in_band, settles_within, step_info)

TAU = 0.01                       # s
DT = 1e-5                        # s: τ/1000


def first_order(t_step=0.0, initial=0.0, final=1.0, duration=10 * TAU):
    t = np.arange(0.0, duration, DT)
    y = initial + (final - initial) * (1 - np.exp(-np.clip(t - t_step, 0, None) / TAU))
    return t, y


def second_order(zeta, wn=2 * np.pi * 50, duration=0.2):
    t = np.arange(0.0, duration, DT)
    wd = wn * math.sqrt(1 - zeta ** 2)
    phi = math.acos(zeta)
    y = 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta ** 2) * np.sin(wd * t + phi)
    return t, y


# ------------------------------------------------------------------ step information

def test_first_order_step_rise_time_is_ln9_tau_and_no_overshoot():
    t, y = first_order()
    s = step_info(t, y, initial=0.0, final=1.0, t_step=0.0)
    assert s.rise_time_s == pytest.approx(math.log(9) * TAU, rel=1e-4)      # 2.197 τ
    assert s.rise_time_s == pytest.approx(2.197 * TAU, rel=1e-3)
    assert s.overshoot_pct == 0.0 and s.undershoot_pct == 0.0


def test_first_order_settling_time_is_ln50_tau():
    t, y = first_order()
    s = step_info(t, y, initial=0.0, final=1.0, t_step=0.0)
    assert s.settling_time_s == pytest.approx(math.log(50) * TAU, rel=1e-4)  # 3.912 τ
    s5 = step_info(t, y, initial=0.0, final=1.0, t_step=0.0, settle_pct=5.0)
    assert s5.settling_time_s == pytest.approx(math.log(20) * TAU, rel=1e-4)


def test_step_after_t_step_and_downward_step_give_the_same_figures():
    t, y = first_order(t_step=0.02, initial=3.0, final=-2.0, duration=0.02 + 10 * TAU)
    s = step_info(t, y, initial=3.0, final=-2.0, t_step=0.02)
    assert s.rise_time_s == pytest.approx(math.log(9) * TAU, rel=1e-3)
    assert s.settling_time_s == pytest.approx(math.log(50) * TAU, rel=1e-3)
    assert s.overshoot_pct == 0.0


def test_second_order_zeta_half_overshoots_16_3_percent():
    zeta = 0.5
    t, y = second_order(zeta)
    s = step_info(t, y, initial=0.0, final=1.0, t_step=0.0)
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert expected == pytest.approx(16.3, abs=0.05)
    assert s.overshoot_pct == pytest.approx(expected, abs=1e-3)
    wn = 2 * np.pi * 50
    assert s.peak_time_s == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta ** 2)), abs=2 * DT)
    # the 2 % settling time of a second-order response is ≈ 4 / (ζ ωn) (envelope bound)
    assert 0.5 * 4 / (zeta * wn) < s.settling_time_s < 4.6 / (zeta * wn)


def test_a_response_that_never_settles_or_rises_gives_nan():
    t = np.linspace(0, 1, 1001)
    y = 0.5 * np.ones_like(t)
    s = step_info(t, y, initial=0.0, final=1.0, t_step=0.0)
    assert math.isnan(s.rise_time_s) and math.isnan(s.settling_time_s) and not s.settled
    json.dumps(s.plot_data(label="x"), allow_nan=False)      # plain JSON, no NaN


def test_step_plot_payload_is_decimated_plain_json():
    t, y = second_order(0.3)
    s = step_info(t, y, initial=0.0, final=1.0, t_step=0.0)
    p = s.plot_data(label="θ", unit="rad", figure="overshoot_pct")
    assert p["kind"] == "step" and p["value"] == pytest.approx(s.overshoot_pct)
    assert len(p["time_s"]) <= MAX_PLOT_POINTS == 600
    assert len(p["time_s"]) == len(p["signal"]) == len(p["low"]) == len(p["high"])
    assert max(p["signal"]) == pytest.approx(s.peak)        # the peak survives decimation
    json.dumps(p, allow_nan=False)


# ------------------------------------------------------------------ bands

def test_a_signal_in_band_half_the_time_gives_one_half():
    t = np.arange(1000) * 1e-3
    y = np.where(t < 0.5, 0.0, 2.0)
    r = in_band(t, y, 0.0, abs_tol=1.0)
    assert r.value == 0.5 and r.figure == "fraction" and r.fraction == 0.5
    assert r.figures["first_exit_s"] == pytest.approx(0.5)
    assert r.figures["worst_excursion"] == pytest.approx(1.0)


def test_share_of_time_weights_uneven_samples_by_how_long_each_holds():
    t = np.array([0.0, 0.1, 0.2, 1.0])          # the third sample holds 0.8 s
    y = np.array([5.0, 5.0, 0.0, 0.0])
    r = in_band(t, y, 0.0, abs_tol=1.0)
    assert r.value == pytest.approx((0.8 + 0.8) / (0.1 + 0.1 + 0.8 + 0.8))


def test_relative_tolerance_scales_with_the_reference():
    t = np.linspace(0, 1, 101)
    ref = 10 * t
    r = in_band(t, ref * 1.04, ref, rel_tol=0.05)
    assert r.value == 1.0
    assert in_band(t, ref * 1.06 + 0.01, ref, rel_tol=0.05).value == 0.0


def test_time_tolerance_lets_a_delayed_signal_stay_in_band():
    t = np.arange(0, 1, 1e-3)
    ref = np.sin(2 * np.pi * 2 * t)
    y = np.sin(2 * np.pi * 2 * (t - 0.01))          # 10 ms late
    assert in_band(t, y, ref, abs_tol=0.01).value < 0.3
    # before 10 ms y shows the reference before the data start: the window is clipped
    assert in_band(t, y, ref, abs_tol=0.001, time_tol_s=0.0105).value == 0.99
    late = (0.02, 1.0)
    assert in_band(t, y, ref, abs_tol=0.001, time_tol_s=0.0105, window=late).value == 1.0
    assert in_band(t, y, ref, abs_tol=0.001, time_tol_s=0.005, window=late).value < 0.5


def test_time_tolerance_band_is_the_min_max_of_the_reference_over_the_window():
    t = np.arange(0, 1, 0.01)
    ref = 100.0 * t                                   # a ramp
    r = in_band(t, ref, ref, abs_tol=1.0, time_tol_s=0.025)   # not a multiple of dt
    inner = (t > 0.03) & (t < 0.96)
    assert np.allclose(r.low[inner], ref[inner] - 2.5 - 1.0)
    assert np.allclose(r.high[inner], ref[inner] + 2.5 + 1.0)


def test_window_restricts_what_is_judged():
    t = np.arange(1000) * 1e-3
    y = np.where(t < 0.5, 0.0, 2.0)
    assert in_band(t, y, 0.0, abs_tol=1.0, window=(0.0, 0.4)).value == 1.0
    assert in_band(t, y, 0.0, abs_tol=1.0, window=(0.6, 1.0)).value == 0.0


def test_band_plot_payload():
    t = np.arange(0, 3, 1e-4)                         # 30 000 samples
    ref = 200 * t
    y = ref - 0.6 + np.where((t > 1.0) & (t < 1.01), -5.0, 0.0)   # one short dip
    r = in_band(t, y, ref, abs_tol=1.0)
    p = r.plot_data(label="θ", unit="rad")
    assert p["kind"] == "band" and p["label"] == "θ" and p["unit"] == "rad"
    assert set(p) >= {"time_s", "signal", "low", "high", "reference", "params"}
    assert len(p["time_s"]) <= 600
    assert len({len(p[k]) for k in ("time_s", "signal", "low", "high", "reference")}) == 1
    assert min(np.subtract(p["signal"], p["reference"])) == pytest.approx(-5.6)  # dip kept
    assert p["params"]["abs_tol"] == 1.0
    assert np.all(np.diff(p["time_s"]) > 0)
    json.dumps(p, allow_nan=False)


def test_constant_within():
    t = np.arange(0, 1, 1e-3)
    y = 0.3 + 0.01 * np.sin(2 * np.pi * 10 * t + 0.1)    # no sample exactly at 0.3
    r = constant_within(t, y, window=(0.2, 0.8), tol=0.011)
    assert r.value == 1.0 and r.figures["center"] == pytest.approx(0.3, abs=1e-4)
    assert r.figures["peak_to_peak"] == pytest.approx(0.02, rel=1e-3)
    # six whole periods (600 samples): y > 0.30 in exactly half of them
    half = constant_within(t, y, window=(0.2, 0.7995), tol=0.01, at_value=0.31)
    assert half.value == 0.5
    assert constant_within(t, y, window=(0.2, 0.8), tol=0.005).value < 1.0


def test_settles_within():
    t, y = first_order(t_step=0.01, duration=0.01 + 10 * TAU)
    r = settles_within(t, y, 1.0, 0.02, t_from=0.01)
    assert r.value == pytest.approx(math.log(50) * TAU, rel=1e-3) and r.unit == "s"
    assert math.isnan(settles_within(t, y, 2.0, 0.1).value)            # never there
    assert settles_within(t, y, 0.5, 1.0).value == 0.0                 # always there


def test_a_delayed_sine_follows_with_the_delay():
    t = np.arange(0, 1, 1e-4)
    ref = 10 * np.sin(2 * np.pi * 5 * t)
    for delay in (0.0, 0.0032, 0.00437):         # a multiple of dt and not
        y = 10 * np.sin(2 * np.pi * 5 * (t - delay))
        r = follows(t, y, ref, max_lag_s=0.01, tol=0.05)
        assert r.value == pytest.approx(delay, abs=2e-6), delay
        assert r.figure == "lag_s" and r.fraction == 1.0
        assert r.figures["rms_error"] < 0.01


def test_follows_with_a_lag_beyond_the_search_is_not_aligned():
    t = np.arange(0, 1, 1e-4)
    ref = np.sin(2 * np.pi * 5 * t)
    y = np.sin(2 * np.pi * 5 * (t - 0.02))
    r = follows(t, y, ref, max_lag_s=0.01, tol=0.05)
    assert r.value == pytest.approx(0.01) and r.fraction < 1.0


# ------------------------------------------------------------------ bad input

GOOD_T = np.linspace(0, 1, 11)


@pytest.mark.parametrize("t, y, match", [
    ([], [], "empty"),
    ([0.0], [1.0], "at least 2"),
    (GOOD_T, np.append(np.ones(10), np.nan), "non-finite"),
    (np.append(GOOD_T[:10], np.nan), np.ones(11), "t has 1 non-finite"),
    (GOOD_T, np.ones(10), "t has 11 samples but y has 10"),
    ([0.0, 0.2, 0.1, 0.3], np.ones(4), "strictly increasing"),
    ([0.0, 0.1, 0.1, 0.3], np.ones(4), "strictly increasing"),
    (np.ones((2, 3)), np.ones((2, 3)), "one-dimensional"),
])
@pytest.mark.parametrize("check", ["in_band", "constant_within", "settles_within",
                                   "follows", "step_info"])
def test_bad_signals_are_a_clear_value_error(t, y, match, check):
    call = {"in_band": lambda: in_band(t, y, 0.0, abs_tol=1),
            "constant_within": lambda: constant_within(t, y, (0, 1), 1),
            "settles_within": lambda: settles_within(t, y, 0.0, 1),
            "follows": lambda: follows(t, y, 0.0, max_lag_s=0, tol=1),
            "step_info": lambda: step_info(t, y, 0, 1, 0)}[check]
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize("call, match", [
    (lambda: in_band(GOOD_T, GOOD_T, 0.0), "abs_tol, rel_tol or time_tol_s"),
    (lambda: in_band(GOOD_T, GOOD_T, 0.0, abs_tol=-1), "abs_tol .* ≥ 0"),
    (lambda: in_band(GOOD_T, GOOD_T, 0.0, abs_tol=float("nan")), "abs_tol"),
    (lambda: in_band(GOOD_T, GOOD_T, np.ones(3), abs_tol=1), "reference must be"),
    (lambda: in_band(GOOD_T, GOOD_T, np.full(11, np.nan), abs_tol=1), "reference has"),
    (lambda: in_band(GOOD_T, GOOD_T, 0.0, abs_tol=1, window=(2, 3)), "window"),
    (lambda: in_band(GOOD_T, GOOD_T, 0.0, abs_tol=1, window=(0.5, 0.1)), "t0 ≤ t1"),
    (lambda: constant_within(GOOD_T, GOOD_T, None, 1), "needs window"),
    (lambda: step_info(GOOD_T, GOOD_T, 1.0, 1.0, 0), "no step"),
    (lambda: step_info(GOOD_T, GOOD_T, 0, 1, 0, rise_pct=(90, 10)), "rise_pct"),
    (lambda: step_info(GOOD_T, GOOD_T, 0, 1, 0, settle_pct=0), "settle_pct"),
    (lambda: follows(GOOD_T, GOOD_T, 0.0, max_lag_s=2, tol=1), "fewer than 2"),
])
def test_bad_parameters_are_a_clear_value_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_decimation_keeps_first_last_and_extremes():
    y = np.zeros(10_000)
    y[1234], y[8765] = 7.0, -3.0
    idx = decimate_indices(y, 600)
    assert idx.size <= 600 and idx[0] == 0 and idx[-1] == 9999
    assert 1234 in idx and 8765 in idx and np.all(np.diff(idx) > 0)
