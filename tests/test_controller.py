"""The reference controller picks the argmin of eq. 14 — checked against a plain NumPy version.

The NumPy re-implementation below is deliberately written from the paper, not from
the numba code: bridge leg voltages → Clarke matrix → Park matrix, Heun with
vectors, cost with Q_j = 1/(1 + j), ``np.argmin`` (first index on ties).
"""

import numpy as np
import pytest

from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import controller_reset, controller_step
from dsp_sim.controllers.decode import adc_to_amps, count_difference_speed, counts_to_theta_e
from dsp_sim.controllers.loop_time import f2812_cycles, f2812_loop_time_us
from dsp_sim.controllers.settings import ControllerParams
from plant_rt import layout as PL
from plant_rt.errors import ConfigError
from plant_rt.params import MotorParams

BRIDGE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                   [0, 1, 1], [0, 0, 1], [1, 0, 1], [1, 1, 1]], dtype=float)


def plain_choice(motor: MotorParams, ts, lam_w, lam_i, vdc, x0, theta, omega_ref, horizon):
    """(argmin, costs) of eq. 14 for all 8 vectors, plain NumPy."""
    clarke = 2.0 / 3.0 * np.array([[1.0, -0.5, -0.5], [0.0, np.sqrt(3) / 2, -np.sqrt(3) / 2]])
    park = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    R, L, J, B, p, psi = (motor.rs_ohm, motor.ls_h, motor.j_kgm2, motor.b_nms,
                          motor.pole_pairs, motor.psi_m_wb)

    def h(x, u):
        i_d, i_q, w = x
        return np.array([-(R / L) * i_d + w * i_q + u[0] / L,
                         -(R / L) * i_q - w * i_d - (psi / L) * w + u[1] / L,
                         (3 * p * p * psi / (2 * J)) * i_q - (B / J) * w])

    costs = np.zeros(8)
    for s in range(8):
        v_leg = BRIDGE[s] * vdc
        v_abc = v_leg - v_leg.mean()
        u = park @ (clarke @ v_abc)
        x = np.array(x0, dtype=float)
        g = 0.0
        for j in range(1, horizon + 1):
            f1 = h(x, u)
            xp = x + ts * f1
            x = x + ts / 2 * (f1 + h(xp, u))
            g += 1.0 / (1 + j) * (lam_w * (x[2] - omega_ref) ** 2 + lam_i * x[0] ** 2)
        costs[s] = g
    return int(np.argmin(costs)), costs


def run_controller(cp: ControllerParams, x0, theta, omega_ref, horizon, vdc):
    c = cp.as_array()
    x = np.zeros(CL.NX)
    controller_reset(c, x)
    x[CL.X_HORIZON] = horizon
    meas = np.zeros(PL.NM)
    meas[PL.M_ID], meas[PL.M_IQ], meas[PL.M_OMEGA_E], meas[PL.M_THETA_E] = x0[0], x0[1], x0[2], theta
    meas[PL.M_VDC] = vdc
    out = np.zeros(CL.NO)
    theta_ref = theta + omega_ref / cp.kp
    chosen = controller_step(c, x, theta_ref, meas, out)
    return chosen, out


def test_chosen_vector_is_argmin_of_eq14_on_random_states():
    rng = np.random.default_rng(20211123)
    model = MotorParams(rs_ohm=3.1, ls_h=0.9e-3, psi_m_wb=0.17)  # not the defaults
    agree, margins = 0, []
    for _ in range(300):
        horizon = int(rng.integers(1, 25))
        cp = ControllerParams(controller="nmpsc", model=model, n2=horizon,
                              lambda_omega=float(rng.uniform(0.1, 1)),
                              lambda_i=float(rng.uniform(0.1, 1)))
        x0 = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-600, 600))
        theta = rng.uniform(-4 * np.pi, 4 * np.pi)
        omega_ref = rng.uniform(-600, 600)
        vdc = rng.uniform(100, 600)
        expected, costs = plain_choice(model, cp.ts_s, cp.lambda_omega, cp.lambda_i, vdc, x0,
                                       theta, omega_ref, horizon)
        chosen, out = run_controller(cp, x0, theta, omega_ref, horizon, vdc)
        srt = np.sort(costs)
        margins.append((srt[1] - srt[0]) / max(srt[0], 1e-12))
        if chosen == expected:
            agree += 1
            assert out[CL.O_COST] == pytest.approx(costs[expected], rel=1e-9)
        else:
            # only a numerical near-tie may differ
            assert costs[chosen] == pytest.approx(costs[expected], rel=1e-9)
    assert agree >= 295


def test_ties_between_zero_vectors_pick_v0():
    """V0 and V7 give identical predictions; the first index wins, as np.argmin does."""
    cp = ControllerParams(controller="nmpsc", n2=5)
    chosen, _ = run_controller(cp, (0.0, 0.0, 0.0), 0.3, 0.0, 5, 540.0)
    assert chosen == 0


def test_mpsc_uses_one_step_and_nmpsc_keeps_p_fixed():
    for name, n2, p in (("mpsc", 50, 1), ("nmpsc", 7, 7)):
        cp = ControllerParams(controller=name, n2=n2)
        c = cp.as_array()
        x = np.zeros(CL.NX)
        controller_reset(c, x)
        meas = np.zeros(PL.NM)
        meas[PL.M_VDC] = 540.0
        out = np.zeros(CL.NO)
        for k in range(5):
            meas[PL.M_OMEGA_E] = 300.0 * k
            controller_step(c, x, 1.0, meas, out)
            assert out[CL.O_HORIZON] == p


def test_aave_starts_at_n2_and_falls():
    cp = ControllerParams(controller="aave", n2=100)
    c = cp.as_array()
    x = np.zeros(CL.NX)
    controller_reset(c, x)
    meas = np.zeros(PL.NM)
    meas[PL.M_VDC] = 540.0
    meas[PL.M_OMEGA_E] = 200.0
    out = np.zeros(CL.NO)
    controller_step(c, x, 10.0, meas, out)    # ω* = 300·10 ≫ ω: e > 0
    assert out[CL.O_HORIZON] == 100
    assert x[CL.X_HORIZON] == 90               # ceil(100 − 0.05·200)


def test_codes_sensing_decodes_like_firmware():
    """Encoder count → θ_e, count difference → ω_e, ADC codes → i_dq (docs/protocol.md)."""
    cp = ControllerParams(controller="mpsc", sensing="codes")
    c = cp.as_array()
    x = np.zeros(CL.NX)
    controller_reset(c, x)
    out = np.zeros(CL.NO)
    meas = np.zeros(PL.NM)
    meas[PL.M_VDC] = 540.0
    half = 2 ** (cp.adc.bits - 1)
    meas[PL.M_ENC_COUNT], meas[PL.M_ADC_A], meas[PL.M_ADC_B] = 100, half, half
    controller_step(c, x, 0.0, meas, out)
    assert out[CL.O_OMEGA] == 0.0                      # no previous count yet
    assert out[CL.O_THETA] == pytest.approx(4 * 2 * np.pi * 100 / 10_000)
    meas[PL.M_ENC_COUNT] = 103
    controller_step(c, x, 0.0, meas, out)
    assert out[CL.O_OMEGA] == pytest.approx(4 * 2 * np.pi * 3 / (10_000 * 1e-4))
    assert out[CL.O_ID] == pytest.approx(0.0) and out[CL.O_IQ] == pytest.approx(0.0)
    assert counts_to_theta_e(-2500, 4, 10_000) == pytest.approx(-2 * np.pi)
    assert count_difference_speed(0, 1, 1, 10_000, 1e-4) == pytest.approx(-2 * np.pi)
    assert adc_to_amps(half + half // 2, 12, 50.0) == pytest.approx(25.0)


def test_f2812_loop_time_model_matches_paper_figures():
    """docs/controllers.md: 25 / 65 / 85 µs for P = 1 / 3 / 4 (750 + 3000·P cycles at 150 MHz)."""
    np.testing.assert_allclose(f2812_loop_time_us([1, 3, 4]), [25.0, 65.0, 85.0])
    assert f2812_cycles(1) == 3750


@pytest.mark.parametrize("field, value, words", [
    ("n2", 0, "n2 = 0 is out of range"),
    ("n2", 2.5, "whole number"),
    ("kp", -1.0, "kp = -1.0 1/s is out of range"),
    ("controller", "pid", "choose one of 'aave'"),
    ("sensing", "perfect", "sensing = 'perfect' is not allowed"),
    ("lambda_i", float("nan"), "must be finite"),
])
def test_invalid_controller_settings_name_the_field(field, value, words):
    with pytest.raises(ConfigError, match=words.replace("(", r"\(")):
        ControllerParams(**{field: value})


def test_both_weights_zero_is_rejected():
    with pytest.raises(ConfigError, match="both 0"):
        ControllerParams(lambda_omega=0.0, lambda_i=0.0)
