"""Inverter vectors, encoder and ADC models, and load schedules of plant_rt.

The expected values are derived here from first principles (bridge leg states → phase
voltages → amplitude-invariant Clarke; floor-quantised encoder; rounding bipolar ADC),
not copied from the implementation.
"""

import math

import numpy as np
import pytest
from numba import njit

import plant_rt as P
from plant_rt import layout as L
from plant_rt.inverter import SWITCH_TABLE, switching_voltage_ab, vector_table_ab
from plant_rt.load import load_torque_at
from plant_rt.sensors import gaussian_noise, adc_code, encoder_count

TWO_PI = 2.0 * math.pi


# ------------------------------------------------------------------------------- inverter

@njit(cache=False)
def _all_vectors_jit(vdc):
    """switching_voltage_ab as the kernel uses it: inlined into another jitted function."""
    out = np.zeros((8, 2))
    for s in range(8):
        a, b = switching_voltage_ab(s, vdc)
        out[s, 0] = a
        out[s, 1] = b
    return out


@pytest.mark.parametrize("vdc", [540.0, 24.0])
def test_active_vectors_hexagon(vdc):
    """V1…V6 have |v| = 2/3·Vdc at 0°, 60°, …, 300°; V0 and V7 are exactly 0 V.

    Checked for the numba function (called from Python and inlined in a jitted caller)
    and for the NumPy table. Consecutive active vectors 1→2→…→6→1 turn by +60°
    (counter-clockwise, the positive electrical direction).
    """
    direct = np.array([switching_voltage_ab(s, vdc) for s in range(8)])
    for table in (direct, _all_vectors_jit(vdc), vector_table_ab(vdc)):
        assert table.shape == (8, 2)
        assert np.all(table[0] == 0.0) and np.all(table[7] == 0.0)
        active = table[1:7]
        mag = np.hypot(active[:, 0], active[:, 1])
        np.testing.assert_allclose(mag, 2.0 / 3.0 * vdc, rtol=1e-14)
        ang = np.arctan2(active[:, 1], active[:, 0])
        np.testing.assert_allclose(np.mod(ang, TWO_PI), np.radians([0, 60, 120, 180, 240, 300]),
                                   atol=1e-14)
        step = np.mod(np.diff(np.append(ang, ang[0])), TWO_PI)
        np.testing.assert_allclose(step, math.pi / 3.0, atol=1e-14)
    np.testing.assert_array_equal(direct, vector_table_ab(vdc))
    np.testing.assert_array_equal(_all_vectors_jit(vdc), vector_table_ab(vdc))


def test_vectors_from_leg_voltages():
    """v_αβ = amplitude-invariant Clarke of the phase-to-neutral voltages of the bridge.

    Leg x sits at S_x·Vdc; the star point floats at the mean of the three, so
    v_xn = Vdc·(S_x − mean S); v_α = 2/3·(v_a − v_b/2 − v_c/2), v_β = (v_b − v_c)/√3.
    Also pins the state numbering of the wire protocol: V1 = (1,0,0), V2 = (1,1,0), …
    """
    vdc = 300.0
    expected_legs = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                     (0, 1, 1), (0, 0, 1), (1, 0, 1), (1, 1, 1)]
    np.testing.assert_array_equal(SWITCH_TABLE, np.array(expected_legs, dtype=float))
    for s, legs in enumerate(expected_legs):
        v = vdc * (np.array(legs, dtype=float) - np.mean(legs))
        alpha = 2.0 / 3.0 * (v[0] - 0.5 * v[1] - 0.5 * v[2])
        beta = (v[1] - v[2]) / math.sqrt(3.0)
        got = switching_voltage_ab(s, vdc)
        assert got[0] == pytest.approx(alpha, abs=1e-12)
        assert got[1] == pytest.approx(beta, abs=1e-12)


# -------------------------------------------------------------------------------- encoder

@njit(cache=False)
def _counts(theta_e, pole_pairs, cpr):
    out = np.empty(theta_e.shape[0])
    for i in range(theta_e.shape[0]):
        out[i] = encoder_count(theta_e[i], pole_pairs, cpr)
    return out


def _assert_within_one_count_below(theta_e, counts, pole_pairs, cpr):
    """0 ≤ θ_m − count·2π/CPR < 2π/CPR, with θ_m = θ_e/p (a 1e-9-count slack for rounding)."""
    assert np.all(counts == np.round(counts)), "counts must be integers"
    frac = (theta_e / pole_pairs - counts * TWO_PI / cpr) / (TWO_PI / cpr)   # in counts
    assert np.all(frac >= -1e-9), f"decoded angle above the true one: {frac.min()}"
    assert np.all(frac < 1.0 + 1e-9), f"more than one count below: {frac.max()}"


@pytest.mark.parametrize("pole_pairs, cpr", [(4, 10_000), (1, 4096), (7, 2500)])
def test_encoder_quantisation_both_signs(pole_pairs, cpr):
    """count = floor(θ_m·CPR/2π): the decoded mechanical angle is within one count *below*.

    floor (not truncation toward 0, not rounding) is what a quadrature counter that
    started at zero gives in both directions, so negative angles are checked as much as
    positive ones. Exact count boundaries are probed too (θ_m = k·2π/CPR → count k).
    """
    rng = np.random.default_rng(1)
    theta_e = rng.uniform(-60.0, 60.0, 20_000)
    assert (theta_e < 0).sum() > 5000 and (theta_e > 0).sum() > 5000
    counts = _counts(theta_e, float(pole_pairs), float(cpr))
    _assert_within_one_count_below(theta_e, counts, pole_pairs, cpr)
    # just below zero is count −1 (truncation toward zero would give 0)
    assert encoder_count(-1e-9, pole_pairs, cpr) == -1
    assert encoder_count(0.0, pole_pairs, cpr) == 0
    assert encoder_count(1e-9, pole_pairs, cpr) == 0
    # a full mechanical revolution is exactly CPR counts, either way
    one_rev = TWO_PI * pole_pairs
    assert encoder_count(one_rev * (1 + 1e-12), pole_pairs, cpr) == cpr
    assert encoder_count(-one_rev * (1 - 1e-12), pole_pairs, cpr) == -cpr


def test_encoder_forward_then_reverse_trajectory():
    """θ_m(t) rises from −4 to +2 rad and falls back: the count follows monotonically.

    While θ rises the counts never fall, while θ falls they never rise, every sample
    stays within one count below the truth, and the count returns to its start value
    when θ does (no hysteresis or lost counts at the reversal).
    """
    p, cpr = 4, 10_000
    t = np.linspace(-0.5 * math.pi, 1.5 * math.pi, 40_001)
    theta_m = -1.0 + 3.0 * np.sin(t)
    counts = _counts(theta_m * p, float(p), float(cpr))
    _assert_within_one_count_below(theta_m * p, counts, p, cpr)
    top = np.argmax(theta_m)
    rise, fall = np.diff(counts[: top + 1]), np.diff(counts[top:])
    assert np.all(rise >= 0) and np.all(fall <= 0)
    assert counts[top] - counts[0] == pytest.approx(6.0 * cpr / TWO_PI, abs=1.0)
    assert counts[-1] == counts[0]


def test_encoder_zero_offset_moves_the_edges_not_the_zero():
    """With the counter's edges φ of a count ahead of the rotor's zero (0 ≤ φ < 1) the
    count is still 0 at θ = 0 and −1 just below it, but the next edge comes φ earlier:
    every count stays within (φ − 1, φ] of the true angle in counts. Through the plant
    (EncoderParams.zero_offset_counts) the sample's count is the same function."""
    p, cpr, phi = 4, 10_000, 0.7
    per_count = TWO_PI * p / cpr               # θ_e of one count
    assert encoder_count(0.0, p, cpr, phi) == 0
    assert encoder_count(-1e-9, p, cpr, phi) == 0      # less than φ below zero: still 0
    assert encoder_count(-(phi + 1e-6) * per_count, p, cpr, phi) == -1
    assert encoder_count((1 - phi - 1e-6) * per_count, p, cpr, phi) == 0
    assert encoder_count((1 - phi + 1e-6) * per_count, p, cpr, phi) == 1
    rng = np.random.default_rng(3)
    for theta in rng.uniform(-60.0, 60.0, 2000):
        c = encoder_count(theta, p, cpr, phi)
        x = theta / per_count
        assert phi - 1 < c - x <= phi
    cfg = P.PlantConfig(encoder=P.EncoderParams(zero_offset_counts=phi))
    assert cfg.as_array()[L.P_ENC_OFFSET] == phi
    assert P.PlantConfig().as_array()[L.P_ENC_OFFSET] == 0.0
    for bad in (1.0, -0.1, float("nan")):
        with pytest.raises(P.ConfigError, match="EncoderParams.zero_offset_counts"):
            P.EncoderParams(zero_offset_counts=bad)


def test_encoder_through_emulator_reversing_run():
    """Real plant run: a six-step drive 90° ahead of the rotor, then 90° behind (reversal).

    At Vdc = 24 V the rotor starts at θ_e = −0.3 rad, accelerates forward for 250
    periods, brakes, and runs backward to negative angles. Every sample's
    M_ENC_COUNT must be within one count below M_THETA_E/p, and the counts must move in
    the same direction as the true angle between consecutive samples.
    """
    p = P.MotorParams().pole_pairs
    cfg = P.PlantConfig(inverter=P.InverterParams(vdc_v=24.0))
    cpr = cfg.encoder.counts_per_rev
    emu = P.PlantEmulator(cfg, initial=P.InitialState(theta_e_rad=-0.3))
    s = emu.sample().copy()
    rows = [s]
    for k in range(700):
        lead = math.pi / 2 if k < 250 else -math.pi / 2
        state = int(round((s[L.M_THETA_E] + lead) / (math.pi / 3))) % 6 + 1
        s = emu.step(state).copy()
        rows.append(s)
    rows = np.array(rows)
    th, counts = rows[:, L.M_THETA_E], rows[:, L.M_ENC_COUNT]
    d_th = np.diff(th)
    assert (d_th > 0).sum() > 50 and (d_th < 0).sum() > 50          # it did reverse
    assert th.max() > 0.5 and th.min() < -0.5                        # both signs
    _assert_within_one_count_below(th, counts, p, cpr)
    d_c = np.diff(counts)
    assert np.all((d_c == 0) | (np.sign(d_c) == np.sign(d_th)))
    assert counts.max() - counts.min() > 100


# ------------------------------------------------------------------------------------ ADC

@njit(cache=False)
def _codes(currents, bits, fs, noise, offset, seed):
    """adc_code over an array with the plant's counter-based noise (sample i = period i)."""
    out = np.empty(currents.shape[0])
    for i in range(currents.shape[0]):
        out[i] = adc_code(currents[i], bits, fs, noise, offset, gaussian_noise(seed, i, 0))
    return out


def _decode(codes, bits, fs):
    half = 2.0 ** (bits - 1)
    return (codes - half) * fs / half


@pytest.mark.parametrize("bits, fs", [(12, 50.0), (10, 10.0), (16, 150.0)])
def test_adc_in_range_within_half_lsb(bits, fs):
    """In range, (code − 2^(bits−1))·fs/2^(bits−1) is within ±½ LSB of the current.

    Round-to-nearest quantiser with LSB = fs/2^(bits−1): −fs → 0, 0 A → 2^(bits−1).
    The error must also use the whole ±½ LSB (a truncating ADC would be one-sided).
    """
    lsb = fs / 2.0 ** (bits - 1)
    rng = np.random.default_rng(2)
    i = rng.uniform(-fs, fs - lsb, 50_000)
    codes = _codes(i, float(bits), fs, 0.0, 0.0, 0)
    assert np.all(codes == np.round(codes))
    err = _decode(codes, bits, fs) - i
    assert np.max(np.abs(err)) <= 0.5 * lsb * (1 + 1e-9)
    assert err.min() < -0.45 * lsb and err.max() > 0.45 * lsb
    assert adc_code(0.0, bits, fs, 0.0, 0.0) == 2 ** (bits - 1)
    assert adc_code(-fs, bits, fs, 0.0, 0.0) == 0
    assert adc_code(lsb, bits, fs, 0.0, 0.0) == 2 ** (bits - 1) + 1
    # an offset is added to the true current before quantisation
    off = 3.3 * lsb
    np.testing.assert_array_equal(_codes(i[:1000], float(bits), fs, 0.0, off, 0),
                                  _codes(i[:1000] + off, float(bits), fs, 0.0, 0.0, 0))


def test_adc_clips_at_rails():
    """Out-of-range currents saturate at code 0 and 2^bits − 1, never beyond."""
    bits, fs = 12, 50.0
    top = 2**bits - 1
    for i in (fs, fs * 1.01, 2 * fs, 1e3, 1e6):
        assert adc_code(i, bits, fs, 0.0, 0.0) == top, i
    for i in (-fs * 1.01, -2 * fs, -1e3, -1e6):
        assert adc_code(i, bits, fs, 0.0, 0.0) == 0, i
    codes = _codes(np.linspace(-3 * fs, 3 * fs, 10_001), float(bits), fs, 0.0, 0.0, 0)
    assert codes.min() == 0 and codes.max() == top
    assert np.all(np.diff(codes) >= 0)            # monotone transfer curve


def test_adc_noise_seeded_and_calibrated():
    """Gaussian noise: same seed → same codes, other seed → other codes, right spread.

    With σ = 5 LSB the decoded error has std √(σ² + LSB²/12) and zero mean; 20 000
    samples estimate the std to ≈ 0.5 %, so a 3 % band and a 4-standard-error mean
    band fail only on a real scaling or bias error.
    """
    bits, fs = 12, 50.0
    lsb = fs / 2.0 ** (bits - 1)
    sigma = 5 * lsb
    i = np.random.default_rng(3).uniform(-0.5 * fs, 0.5 * fs, 20_000)
    a = _codes(i, float(bits), fs, sigma, 0.0, 42)
    b = _codes(i, float(bits), fs, sigma, 0.0, 42)
    c = _codes(i, float(bits), fs, sigma, 0.0, 43)
    np.testing.assert_array_equal(a, b)
    assert np.mean(a != c) > 0.5
    err = _decode(a, bits, fs) - i
    expected_std = math.sqrt(sigma**2 + lsb**2 / 12.0)
    assert np.std(err) == pytest.approx(expected_std, rel=0.03)
    assert abs(np.mean(err)) < 4 * expected_std / math.sqrt(i.size)


def _phase_currents(i_d, i_q, th):
    """Inverse Park + inverse Clarke written out: i_a, i_b = i_dq projected on axes a, b."""
    i_a = i_d * np.cos(th) - i_q * np.sin(th)
    i_b = i_d * np.cos(th - 2 * math.pi / 3) - i_q * np.sin(th - 2 * math.pi / 3)
    return i_a, i_b


def _run_samples(cfg, seq, initial=None):
    emu = P.PlantEmulator(cfg, initial=initial)
    rows = [emu.sample().copy()]
    for s in seq:
        rows.append(emu.step(int(s)).copy())
    return np.array(rows)


def test_adc_through_emulator():
    """The plant's ADC codes are the phase currents a, b of the true i_dq, ±½ LSB.

    Noise-free run at 540 V with a ±150 A ADC range (currents up to ≈ 100 A, rotor
    turning). With noise, the same seed reproduces the codes bit for bit, another seed
    changes them, and the true-value and encoder fields are untouched by the noise.
    """
    seq = np.random.default_rng(4).choice(8, 300)
    init = P.InitialState(omega_e_rad_s=200.0, theta_e_rad=1.0)
    cfg = P.PlantConfig(adc=P.AdcParams(full_scale_a=150.0))
    rows = _run_samples(cfg, seq, init)
    i_a, i_b = _phase_currents(rows[:, L.M_ID], rows[:, L.M_IQ], rows[:, L.M_THETA_E])
    assert np.max(np.abs(i_a)) > 50.0 and np.max(np.abs(i_a)) < cfg.adc.full_scale_a
    lsb = cfg.adc.full_scale_a / 2.0 ** (cfg.adc.bits - 1)
    for code, true in ((rows[:, L.M_ADC_A], i_a), (rows[:, L.M_ADC_B], i_b)):
        err = _decode(code, cfg.adc.bits, cfg.adc.full_scale_a) - true
        assert np.max(np.abs(err)) <= 0.5 * lsb * (1 + 1e-9)
    assert np.all(rows[:, L.M_VDC] == cfg.inverter.vdc_v)

    noisy = P.PlantConfig(adc=P.AdcParams(noise_std_a=0.2), seed=7)
    r1 = _run_samples(noisy, seq, init)
    r2 = _run_samples(noisy, seq, init)
    r3 = _run_samples(P.PlantConfig(adc=P.AdcParams(noise_std_a=0.2), seed=8), seq, init)
    adc = [L.M_ADC_A, L.M_ADC_B]
    np.testing.assert_array_equal(r1, r2)
    assert np.mean(r1[:, adc] != r3[:, adc]) > 0.5
    np.testing.assert_array_equal(r1[:, :L.M_ENC_COUNT + 1], rows[:, :L.M_ENC_COUNT + 1])


def test_adc_noise_independent_of_other_emulators():
    """Two emulators with the same seed, stepped alternately, see the same noise as alone."""
    cfg = P.PlantConfig(adc=P.AdcParams(noise_std_a=0.5), seed=5)
    seq = [1, 2, 0, 3, 4] * 4
    alone = _run_samples(cfg, seq)
    e1, e2 = P.PlantEmulator(cfg), P.PlantEmulator(cfg)
    r1, r2 = [e1.sample().copy()], [e2.sample().copy()]
    for s in seq:
        r1.append(e1.step(s).copy())
        r2.append(e2.step(s).copy())
    np.testing.assert_array_equal(np.array(r1), alone)
    np.testing.assert_array_equal(np.array(r2), alone)


# ------------------------------------------------------------------------- load schedules

def test_step_load_values():
    """step_load(t_s, T, T0): T0 before t_s, T at t_s and after (right-continuous step)."""
    load = P.step_load(0.3, 2.0, initial_nm=0.5)
    assert load.at(0.0) == 0.5
    assert load.at(0.3 - 1e-12) == 0.5
    assert load.at(0.3) == 2.0
    assert load.at(0.3 + 1e-12) == 2.0
    assert load.at(10.0) == 2.0
    assert P.step_load(0.1, -1.5).at(0.05) == 0.0
    assert P.no_load().at(0.7) == 0.0


def test_ramp_and_table_interpolation():
    """ramp_load interpolates linearly and holds its end values; a table may contain a step.

    ramp 1 → 3 N·m over 0.1…0.3 s: 1 before, 1.5 at 0.15, 2 at 0.2, 3 at and after 0.3.
    Table (0, 1, 1, 2) s → (0, 1, 3, 3) N·m: rises to 1, jumps to 3 at t = 1 s, holds.
    The jitted kernel function gives the same numbers as LoadTable.at.
    """
    ramp = P.ramp_load(0.1, 0.3, 1.0, 3.0)
    for t, v in ((0.0, 1.0), (0.1, 1.0), (0.15, 1.5), (0.2, 2.0), (0.25, 2.5), (0.3, 3.0),
                 (5.0, 3.0)):
        assert ramp.at(t) == pytest.approx(v, abs=1e-12), t
    table = P.LoadTable((0.0, 1.0, 1.0, 2.0), (0.0, 1.0, 3.0, 3.0))
    for t, v in ((0.0, 0.0), (0.5, 0.5), (1.0 - 1e-9, 1.0), (1.0, 3.0), (1.5, 3.0), (9.0, 3.0)):
        assert table.at(t) == pytest.approx(v, abs=1e-8), t
    tt, tv = table.arrays()
    for t in np.linspace(0.0, 2.5, 101):
        assert load_torque_at(t, tt, tv) == table.at(t)


def test_load_table_rejects_bad_input():
    """Invalid schedules raise ConfigError naming the field (the user can fix the input)."""
    with pytest.raises(P.ConfigError, match=r"LoadTable\.times_s.*non-decreasing"):
        P.LoadTable((0.0, 0.2, 0.1), (0.0, 1.0, 2.0))
    with pytest.raises(P.ConfigError, match=r"times_s\[0\]"):
        P.LoadTable((-0.1, 0.2), (0.0, 1.0))
    with pytest.raises(P.ConfigError, match="equal length"):
        P.LoadTable((0.0, 0.2), (0.0,))
    with pytest.raises(P.ConfigError, match="end_s"):
        P.ramp_load(0.3, 0.3, 0.0, 1.0)
    assert isinstance(P.ConfigError("x"), ValueError)


def test_non_integer_switching_states_are_rejected():
    """A float state would be silently truncated by the kernel: refuse it up front."""
    emu = P.PlantEmulator()
    with pytest.raises(P.ConfigError, match="must be an integer 0 … 7"):
        emu.step(2.5)
    with pytest.raises(P.ConfigError, match="must be an integer 0 … 7"):
        emu.step(8)
    with pytest.raises(P.ConfigError, match="integers 0 … 7"):
        P.simulate_open_loop(P.PlantConfig(), [1.0, 2.5])
