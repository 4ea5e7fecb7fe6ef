"""Metric definitions on synthetic signals with known answers."""

import numpy as np
import pytest

from hil.run import metrics as M

TS = 1e-4
T = np.arange(0, 1.0, TS)


def test_itae_of_constant_error_is_e_times_half_t_squared():
    """∫0^T t·|e| dt = |e|·T²/2 (rectangle rule error O(Ts))."""
    assert M.itae(T, np.full_like(T, -2.0), TS) == pytest.approx(2.0 * 0.5, rel=1e-3)


def test_itae_window_starts_the_clock_at_t0():
    e = np.ones_like(T)
    assert M.itae(T, e, TS, t0_s=0.5) == pytest.approx(0.5 ** 2 / 2, rel=1e-3)


def test_level_crossing_delay_of_a_shifted_sine():
    ref = np.sin(2 * np.pi * 5 * T)
    y = np.sin(2 * np.pi * 5 * (T - 0.004))
    d = M.level_crossing_delays(T, ref, y)
    assert d.size > 10
    np.testing.assert_allclose(d, 0.004, atol=1e-6)
    assert M.xcorr_delay(ref, y, TS) == pytest.approx(0.004, abs=TS)


def test_level_crossing_delay_of_a_ramp():
    ref = 200.0 * T
    y = 200.0 * (T - 0.0033)
    assert M.max_delay(T, ref, y) == pytest.approx(0.0033, abs=1e-6)


def test_delay_of_a_constant_reference_is_undefined():
    assert np.isnan(M.max_delay(T, np.zeros_like(T), np.zeros_like(T)))


def test_static_error_ignores_the_start_transient():
    e = np.where(T < 0.1, 5.0, 0.3)
    assert M.max_static_error(T, e, 0.1) == pytest.approx(0.3)


def test_servo_stiffness_mean_and_rms():
    load = np.where(T >= 0.2, 2.0, 0.0)
    dev = np.where(T >= 0.2, 0.05 + 0.05 * np.sign(np.sin(2 * np.pi * 50 * T)), 0.0)
    k_mean, k_rms = M.servo_stiffness(load, dev, T, 0.3)
    assert k_mean == pytest.approx(2.0 / 0.05, rel=0.02)
    assert k_rms == pytest.approx(2.0 / np.sqrt(0.5 * 0.1 ** 2), rel=0.02)
    assert k_rms < k_mean


def test_horizon_convergence_time():
    p = np.concatenate([np.full(100, 100.0), np.full(50, 40.0), np.full(850, 1.0)])
    t = np.arange(p.size) * TS
    assert M.horizon_convergence_time(t, p) == pytest.approx(150 * TS)
    assert M.horizon_convergence_time(t, np.ones_like(t)) == 0.0


def test_variation_pct():
    assert M.variation_pct([1.0, 1.5, 1.2]) == pytest.approx(50.0)
