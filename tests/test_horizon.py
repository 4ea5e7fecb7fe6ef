"""AAVE horizon self-tuning: each of eqs 15–22 on its own, then the composed laws."""

import math

import pytest

from dsp_sim.controllers.horizon import (clamp_horizon, direction_factor, horizon_increment,
                                         next_horizon, next_horizon_rising, speed_error,
                                         tuning_sign, virtual_speed)

K1, K2, M, N2 = 0.05, 1.0, 2.0, 100


def test_eq15_speed_error_is_reference_minus_measured():
    assert speed_error(120.0, 100.0) == 20.0
    assert speed_error(-5.0, 3.0) == -8.0


@pytest.mark.parametrize("e, v", [(3.0, -1.0), (-3.0, 0.0), (0.0, -0.5), (1e-300, -1.0)])
def test_eq16_direction_factor_including_sign_of_zero(e, v):
    """v = −1/2 − 1/2·sign(e); sign(0) = 0 makes v = −1/2 exactly at e = 0."""
    assert direction_factor(e) == v


def test_eq17_virtual_speed():
    assert virtual_speed(K2, M, 50.0, -1.0) == 50.0 - 100.0
    assert virtual_speed(0.5, 3.0, 10.0, -0.5) == 5.0 - 15.0


@pytest.mark.parametrize("w_rv, w, u", [(10.0, 5.0, 1.0), (5.0, 10.0, -1.0), (7.0, 7.0, 0.0)])
def test_eq18_tuning_sign(w_rv, w, u):
    assert tuning_sign(w_rv, w) == u


def test_eq19_horizon_increment():
    assert horizon_increment(K1, 200.0, -1.0) == pytest.approx(-10.0)
    assert horizon_increment(K1, -200.0, -1.0) == pytest.approx(10.0)
    assert horizon_increment(K1, 200.0, 0.0) == 0.0


@pytest.mark.parametrize("raw, expected", [
    (5.2, 6),      # ceil rounds up
    (5.0, 5),      # integers stay
    (1.0, 1), (0.3, 1), (-7.5, 1),   # ceil ≤ 1 → 1
    (100.0, 100), (100.01, 100), (250.0, 100),   # ceil > N2 → N2
])
def test_eq20_22_ceil_and_clamp(raw, expected):
    assert clamp_horizon(raw, N2) == expected


def test_literal_law_lowers_p_by_k1_omega_when_accelerating():
    """e > 0 (speed below reference): v = −1, ΔP = −K1·|ω| → P drops by ⌊K1·|ω|⌋."""
    assert next_horizon(100, 300.0, 200.0, K1, K2, M, N2) == 90
    # a small ΔP is swallowed by ceil: P stays
    assert next_horizon(100, 300.0, 10.0, K1, K2, M, N2) == 100


def test_literal_law_never_raises_p_with_k2_equal_one():
    """docs/controllers.md: with K2 = 1, ΔP ∈ {−K1·|ω|, 0}, whatever the signs."""
    for w_ref in (-400.0, -1.0, 0.0, 1.0, 400.0):
        for w in (-300.0, -20.0, 0.0, 20.0, 300.0):
            assert next_horizon(50, w_ref, w, K1, K2, M, N2) <= 50


def test_literal_law_holds_p_when_decelerating():
    """e < 0 → v = 0 → ω_rv = ω → u = 0 → ΔP = 0."""
    assert next_horizon(37, 100.0, 300.0, K1, K2, M, N2) == 37


def test_literal_law_at_zero_error_uses_v_minus_half():
    """e = 0 → v = −½: ω_rv − ω = −M/2·ω, so P drops by K1·|ω| as for e > 0."""
    assert next_horizon(100, 200.0, 200.0, K1, K2, M, N2) == 90


def test_rising_variant_raises_p_by_one_while_error_grows():
    assert next_horizon_rising(3, 100.0, 0.0, 50.0, K1, K2, M, 4) == 4
    assert next_horizon_rising(4, 100.0, 0.0, 50.0, K1, K2, M, 4) == 4   # clamped at N2
    # error not growing: literal law
    assert next_horizon_rising(4, 100.0, 90.0, 50.0, K1, K2, M, 4) == \
        next_horizon(4, 100.0, 90.0, K1, K2, M, 4)


def test_ceil_is_math_ceil():
    for raw in (1.0000001, 2.5, 99.999):
        assert clamp_horizon(raw, 1000) == math.ceil(raw)
