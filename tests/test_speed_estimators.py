"""The DUT's speed estimators (ControllerParams.speed_estimator, docs/controllers.md) against
closed forms: constant speed, a speed ramp (constant acceleration) and one quantisation step.

The reference controller's decode (dsp_sim/controllers/controller.py decode_sample) is driven
with encoder counts chosen so that the true angle is exact in counts; the C firmware's
estimators are checked against these (tests/test_sil.py)."""

import math

import numpy as np
import pytest

from dsp_sim.controllers import layout as CL
from dsp_sim.controllers.controller import controller_reset, decode_sample
from dsp_sim.controllers.settings import SPEED_ESTIMATORS, ControllerParams
from plant_rt.errors import ConfigError
from plant_rt.layout import M_ADC_A, M_ADC_B, M_ENC_COUNT, NM

P, CPR, TS = 4, 10_000, 1e-4
K = P * 2 * math.pi / (CPR * TS)            # electrical rad/s per count of one-period difference
Q = P * 2 * math.pi / CPR                   # electrical rad per count


def estimates(counts, **settings):
    control = ControllerParams(sensing="codes", **settings)
    c, x = control.as_array(), np.zeros(CL.NX)
    controller_reset(c, x)
    meas = np.zeros(NM)
    meas[M_ADC_A] = meas[M_ADC_B] = 2048.0
    out = []
    for n in counts:
        meas[M_ENC_COUNT] = float(n)
        out.append(decode_sample(c, x, meas)[1])
    return np.array(out)


def observer_matrices(bw):
    z = math.exp(-bw * TS)
    l1, l2 = 1 - z * z, (1 - z) ** 2 / TS
    a = np.array([[1.0, TS], [0.0, 1.0]])
    i_lc = np.eye(2) - np.outer([l1, l2], [1.0, 0.0])
    return z, i_lc, i_lc @ a


def lowpass_a(tau):
    return TS / (tau + TS)


def test_defaults_are_todays_difference_estimator():
    control = ControllerParams()
    assert control.speed_estimator == "difference"
    assert SPEED_ESTIMATORS == ("difference", "window", "lowpass", "observer")
    with pytest.raises(ConfigError):
        ControllerParams(speed_estimator="kalman")
    with pytest.raises(ConfigError):
        ControllerParams(speed_window=0)


# --- constant speed: d counts per period ---
D = 7
CONST = np.arange(600) * D
W0 = K * D


def test_constant_speed_difference_and_window():
    assert estimates(CONST)[0] == 0.0
    np.testing.assert_allclose(estimates(CONST)[1:], W0, rtol=1e-13)
    for n in (1, 4, 64):
        w = estimates(CONST, speed_estimator="window", speed_window=n)
        assert w[0] == 0.0
        np.testing.assert_allclose(w[1:], W0, rtol=1e-13)     # also while the window fills


def test_constant_speed_lowpass():
    tau = 1e-3
    a = lowpass_a(tau)
    k = np.arange(len(CONST))
    w = estimates(CONST, speed_estimator="lowpass", speed_tau_s=tau)
    np.testing.assert_allclose(w, W0 * (1 - (1 - a) ** k), rtol=1e-12, atol=1e-9)


def test_constant_speed_observer():
    bw = 1000.0
    z, _, m = observer_matrices(bw)
    nil = m - z * np.eye(2)
    assert np.abs(nil @ nil).max() < 1e-9 * np.abs(m).max()     # a double pole at z
    w = estimates(CONST, speed_estimator="observer", speed_bw_rad_s=bw)
    eps, want = np.array([0.0, W0]), [0.0]
    for _ in range(1, len(CONST)):
        eps = m @ eps                                    # ε_k = M ε_k−1 (no input)
        want.append(W0 - eps[1])
    np.testing.assert_allclose(w, want, rtol=1e-9, atol=1e-7 * W0)
    assert abs(w[-1] - W0) < 1e-9 * W0                  # type 2: no steady error


# --- ramp: count_k = C·k², true ω(t_k) = 2·K·C·k ---
C = 3
RAMP = C * np.arange(800) ** 2


def test_ramp_difference_and_window():
    k = np.arange(len(RAMP))
    np.testing.assert_allclose(estimates(RAMP)[1:], (K * C * (2 * k - 1))[1:], rtol=1e-12)
    n = 8
    w = estimates(RAMP, speed_estimator="window", speed_window=n)
    np.testing.assert_allclose(w[n:], (K * C * (2 * k - n))[n:], rtol=1e-12)


def test_ramp_lowpass_lags_by_slope_times_tau():
    tau = 1e-3
    a = lowpass_a(tau)
    k = np.arange(len(RAMP))
    raw = K * C * (2 * k - 1)
    w = estimates(RAMP, speed_estimator="lowpass", speed_tau_s=tau)
    slope = 2 * K * C                                   # rad/s per period
    np.testing.assert_allclose(w[400:], (raw - slope * (1 - a) / a)[400:], rtol=1e-10)


def test_ramp_observer_steady_error_is_the_closed_form():
    bw = 1000.0
    _, i_lc, m = observer_matrices(bw)
    alpha = 2 * Q * C / TS ** 2                        # θ = Q·C·k² = ½·α·(k·Ts)²
    wvec = np.array([0.5 * alpha * TS ** 2, alpha * TS])
    eps_ss = np.linalg.solve(np.eye(2) - m, i_lc @ wvec)
    k = np.arange(len(RAMP))
    w = estimates(RAMP, speed_estimator="observer", speed_bw_rad_s=bw)
    true = alpha * TS * k
    np.testing.assert_allclose((true - w)[600:], eps_ss[1], rtol=1e-6)


# --- one quantisation step at rest: count 0 … 0, 1 … 1 from period S ---
S = 100
STEP = np.where(np.arange(400) >= S, 1, 0)


def test_quantisation_step_difference_and_window():
    w = estimates(STEP)
    assert w[S] == pytest.approx(K, rel=1e-13) and not np.any(np.delete(w, S))
    n = 5
    w = estimates(STEP, speed_estimator="window", speed_window=n)
    np.testing.assert_allclose(w[S:S + n], K / n, rtol=1e-13)
    assert not np.any(w[:S]) and not np.any(w[S + n:])


def test_quantisation_step_lowpass():
    tau = 5e-4
    a = lowpass_a(tau)
    w = estimates(STEP, speed_estimator="lowpass", speed_tau_s=tau)
    k = np.arange(len(STEP)) - S
    want = np.where(k >= 0, a * K * (1 - a) ** np.maximum(k, 0), 0.0)
    np.testing.assert_allclose(w, want, rtol=1e-12, atol=1e-12)


def test_quantisation_step_observer():
    bw = 2000.0
    _, i_lc, m = observer_matrices(bw)
    w = estimates(STEP, speed_estimator="observer", speed_bw_rad_s=bw)
    assert not np.any(w[:S])
    eps = i_lc @ np.array([Q, 0.0])                     # the step enters as a θ error
    want = []
    for _ in range(S, len(STEP)):
        want.append(-eps[1])
        eps = m @ eps
    np.testing.assert_allclose(w[S:], want, rtol=1e-9, atol=1e-9 * K)


def test_wire_codes_are_the_firmware_enum():
    import re
    from pathlib import Path

    from dsp_sim.controllers.wire_parameters import BY_NAME
    header = (Path(__file__).resolve().parent.parent / "firmware" / "src" / "controller.h"
              ).read_text()
    body = re.search(r"enum\s+ctl_speed_est\s*\{([^}]*)\}", header).group(1)
    codes = {k.strip(): int(v) for k, v in (i.split("=") for i in body.split(","))}
    assert dict(BY_NAME["speed_estimator"].choices) == {
        name: codes[f"CTL_SPEED_{name.upper()}"] for name in SPEED_ESTIMATORS}
