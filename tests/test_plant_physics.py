"""Plant physics against closed forms and independent integrators (real numba kernels).

Everything here runs the kernels the bench runs (``plant_rt.kernel`` through
``PlantEmulator`` / ``simulate_open_loop``, or ``plant_rt.motor.derivs_dq`` called from a
small jitted RK4 loop) and compares with something derived independently: an exponential,
the steady state of the dq equations, an energy balance, the convergence rate of RK4, and
scipy's DOP853. Model (the paper's eqs 1–4, docs/conventions.md):

    di_d/dt = (−R·i_d + ω·L·i_q + v_d)/L
    di_q/dt = (−R·i_q − ω·L·i_d − ψ·ω + v_q)/L
    dω/dt   = (p/J)·(Te − T_L) − (B/J)·ω,     Te = 1.5·p·ψ·i_q,   dθ/dt = ω

with ω, θ electrical and v_dq = Park(v_αβ, θ) re-evaluated at the instantaneous θ.
"""

import math

import numpy as np
import pytest
from numba import njit
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import plant_rt as P
from plant_rt import layout as L
from plant_rt.inverter import vector_table_ab
from plant_rt.motor import derivs_dq

TS = 1e-4                      # the paper's control period
RNG_SEED = 20210511
NO_TRIP = P.ProtectionParams(max_current_a=1e4, max_speed_rpm=1e6)


def _motor_tuple(m: P.MotorParams):
    return m.rs_ohm, m.ls_h, m.j_kgm2, m.b_nms, float(m.pole_pairs), m.psi_m_wb


def _random_sequence(n, seed=RNG_SEED, p_zero=0.3):
    """Random switching states; zero vectors (0 and 7) get ``p_zero`` in total.

    With Vdc = 540 V an active vector moves the current by ≈ 43 A per period and L/R is
    ≈ 3 periods, so this keeps |i| below ≈ 100 A — the range the paper's FCS controllers
    really produce (ProtectionParams docstring).
    """
    rng = np.random.default_rng(seed)
    prob = np.full(8, (1.0 - p_zero) / 6.0)
    prob[0] = prob[7] = p_zero / 2.0
    return rng.choice(8, size=n, p=prob).astype(np.int64)


# --------------------------------------------------------------------------- locked rotor

@pytest.mark.parametrize("theta_e, state, axis", [
    (0.0, 1, "d"),               # V1 at 0°, rotor at 0°       → v_d = 2/3·Vdc, v_q = 0
    (-math.pi / 2, 1, "q"),      # V1 at 0°, rotor at −90°     → v_d = 0, v_q = +2/3·Vdc
    (math.pi / 6, 3, "q"),       # V3 at 120°, rotor at 30°    → v_d = 0, v_q = +2/3·Vdc
])
def test_locked_rotor_current_step(theta_e, state, axis):
    """Locked rotor (ω ≡ 0): the stator is a plain R-L circuit on each axis.

    v_d = v_α·cosθ + v_β·sinθ, v_q = −v_α·sinθ + v_β·cosθ; with ω = 0 the axes decouple
    and the current on the loaded axis is i(t) = V/R·(1 − exp(−t·R/L)), V = 2/3·Vdc, while
    the other axis stays at 0. RK4 with 10 sub-steps per Ts has a per-step relative error
    ≈ (hR/L)^5/120 ≈ 4e-10; measured max error 4.4e-9·V/R, asserted < 1e-8·V/R.
    This pins the Clarke scaling (2/3·Vdc), the Park sign convention and the R-L terms.
    """
    vdc = 10.0
    cfg = P.PlantConfig(inverter=P.InverterParams(vdc_v=vdc), lock_speed=True)
    m = cfg.motor
    n = 40                                            # 4 ms ≈ 14 L/R
    rec, done = P.simulate_open_loop(cfg, np.full(n, state),
                                     initial=P.InitialState(theta_e_rad=theta_e))
    assert done == n
    t = np.arange(n + 1) * TS
    v = 2.0 / 3.0 * vdc
    expected = v / m.rs_ohm * (1.0 - np.exp(-t * m.rs_ohm / m.ls_h))
    on, off = (L.S_ID, L.S_IQ) if axis == "d" else (L.S_IQ, L.S_ID)
    err = np.max(np.abs(rec[:, on] - expected))
    assert err < 1e-8 * v / m.rs_ohm, f"max |i - closed form| = {err:.3e} A"
    assert np.max(np.abs(rec[:, off])) < 1e-12
    assert np.all(rec[:, L.S_OMEGA_E] == 0.0)         # locked: speed stays at its start
    assert np.all(rec[:, L.S_THETA_E] == theta_e)     # ... and so does the angle
    # the step reaches its final value V/R (sanity of the closed form itself)
    assert rec[-1, on] == pytest.approx(v / m.rs_ohm, rel=1e-5)


# --------------------------------------------------------------- steady speed, constant v_q

@njit(cache=False)
def _rk4_dq_constant_voltage(v_d, v_q, load_nm, rs, ls, j, b, p, psi, h, n):
    """Plain RK4 on plant_rt.motor.derivs_dq with v_dq held in the rotor frame."""
    i_d = 0.0
    i_q = 0.0
    w = 0.0
    th = 0.0
    for _ in range(n):
        a1, a2, a3, a4 = derivs_dq(i_d, i_q, w, v_d, v_q, load_nm, rs, ls, j, b, p, psi, False)
        b1, b2, b3, b4 = derivs_dq(i_d + 0.5 * h * a1, i_q + 0.5 * h * a2, w + 0.5 * h * a3,
                                   v_d, v_q, load_nm, rs, ls, j, b, p, psi, False)
        c1, c2, c3, c4 = derivs_dq(i_d + 0.5 * h * b1, i_q + 0.5 * h * b2, w + 0.5 * h * b3,
                                   v_d, v_q, load_nm, rs, ls, j, b, p, psi, False)
        d1, d2, d3, d4 = derivs_dq(i_d + h * c1, i_q + h * c2, w + h * c3,
                                   v_d, v_q, load_nm, rs, ls, j, b, p, psi, False)
        s = h / 6.0
        i_d += s * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        i_q += s * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        w += s * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        th += s * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
    return i_d, i_q, w, th


def _steady_state_closed_form(m: P.MotorParams, v_q, load_nm):
    """Steady state of the dq equations for v_d = 0, constant v_q and load T_L.

    dω/dt = 0:  1.5·p·ψ·i_q = T_L + B·ω/p          → i_q = (T_L + B·ω/p)/(1.5·p·ψ)
    di_d = 0:   i_d = ω·L·i_q/R
    di_q = 0:   v_q = R·i_q + ω·L·i_d + ψ·ω = (R + ω²L²/R)·i_q + ψ·ω
    No load: i_q = B·ω/(1.5p²ψ), so  (L²B/(1.5p²ψR))·ω³ + (RB/(1.5p²ψ) + ψ)·ω − v_q = 0
    — a depressed *cubic* (the ω·L·i_d term is ω²·i_q ∝ ω³), monotone in ω, one real root.
    """
    rs, ls, _, b, p, psi = _motor_tuple(m)

    def iq_of(w):
        return (load_nm + b * w / p) / (1.5 * p * psi)

    def residual(w):
        return (rs + w * w * ls * ls / rs) * iq_of(w) + psi * w - v_q

    w = brentq(residual, 0.0, v_q / psi * 1.001, xtol=1e-14, rtol=1e-15)
    if load_nm == 0.0:   # cross-check brentq with the cubic's coefficients
        k = 1.5 * p * p * psi
        c3, c1 = ls * ls * b / (k * rs), rs * b / k + psi
        assert c3 * w**3 + c1 * w - v_q == pytest.approx(0.0, abs=1e-9)
    iq = iq_of(w)
    return w, w * ls * iq / rs, iq


@pytest.mark.parametrize("motor, load_nm", [
    (P.MotorParams(), 0.0),                                # Table 1 motor
    (P.MotorParams(ls_h=10e-3, b_nms=0.01), 0.0),          # ω³ term ≈ 11 % of v_q
    (P.MotorParams(), 1.5),                                # loaded
], ids=["table1", "heavy-L-B", "table1-loaded"])
def test_steady_speed_under_constant_vq(motor, load_nm):
    """ω_e, i_d, i_q after a long run at v_d = 0, v_q = 100 V equal the steady state.

    Closed form in ``_steady_state_closed_form`` (a cubic in ω with no load). Integrating
    0.5 s (> 100 mechanical time constants J·R/(1.5p²ψ²) ≈ 3 ms) with h = 2 µs leaves
    only round-off (measured ≤ 3e-13 on ω, ≤ 4e-11 on i_dq): asserted < 1e-11 on ω and
    < 1e-9 on i_dq. Dropping the ω³ term would be
    off by 8.5e-5 relative on the Table 1 motor and 11 % on the heavy one, so the test
    sees the ω·L cross-coupling terms, B acting on the mechanical speed, and Te = 1.5pψi_q.
    """
    v_q = 100.0
    h = 2e-6
    i_d, i_q, w, _ = _rk4_dq_constant_voltage(0.0, v_q, load_nm, *_motor_tuple(motor),
                                              h, int(0.5 / h))
    w_ref, id_ref, iq_ref = _steady_state_closed_form(motor, v_q, load_nm)
    assert w == pytest.approx(w_ref, rel=1e-11)
    assert i_d == pytest.approx(id_ref, rel=1e-9)
    assert i_q == pytest.approx(iq_ref, rel=1e-9)
    if load_nm == 0.0:   # the ω³ term matters at this tolerance
        rs, ls, _, b, p, psi = _motor_tuple(motor)
        w_linear_only = v_q / (rs * b / (1.5 * p * p * psi) + psi)
        assert abs(w_linear_only - w) / w > 1e-5


# --------------------------------------------------------------------------- energy balance

def _simpson_weights(m, h):
    w = np.ones(m + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return w * h / 3.0


def test_energy_balance_random_switching():
    """Electrical input = copper + friction + load work + Δ kinetic + Δ magnetic energy.

    From the model: d/dt[¾L(i_d²+i_q²)] = 1.5(v_d·i_d + v_q·i_q) − 1.5R(i_d²+i_q²) − Te·ω_m
    (the ω·L cross terms cancel) and d/dt[½Jω_m²] = Te·ω_m − T_L·ω_m − B·ω_m², ω_m = ω_e/p.

    Scheme: 2000 random periods of 100 µs at Vdc = 540 V with a step load (0.5 → 2 N·m at
    10 ms). The plant runs with ts_s = 10 µs, substeps = 1 and each state repeated 10
    times, so every RK4 step is recorded; the powers are integrated per 100 µs period
    (where v_αβ and T_L are constant and the integrand is smooth) with composite Simpson
    over the 10 recorded points. RK4 and Simpson are both O(h⁴): the measured relative
    imbalance is 5.8e-7 at h = 10 µs (−8.1e-4 J of 1393 J) and ≈ 1e-8 at h = 5 µs. We
    assert < 1e-5 (relative to the electrical input) — tight enough that friction on ω_e
    instead of ω_m (an error of 3.4 J here, 2.4e-3 relative), a wrong 3/2 factor or a
    wrong load sign would fail (all three were tried on a mutated copy of plant_rt).
    """
    n_per, m = 2000, 10
    h = TS / m
    seq = _random_sequence(n_per)
    load = P.step_load(100 * TS, 2.0, 0.5)
    vdc = 540.0
    cfg = P.PlantConfig(inverter=P.InverterParams(vdc_v=vdc), ts_s=h, substeps=1,
                        protection=NO_TRIP)
    rec, done = P.simulate_open_loop(cfg, np.repeat(seq, m), load=load)
    assert done == n_per * m
    mot = cfg.motor
    rs, ls, j, b, p, _ = _motor_tuple(mot)

    win = np.arange(n_per)[:, None] * m + np.arange(m + 1)[None, :]   # (periods, m + 1)
    i_d, i_q, w_e, th = (rec[win, c] for c in (L.S_ID, L.S_IQ, L.S_OMEGA_E, L.S_THETA_E))
    v_ab = vector_table_ab(vdc)[seq]
    va, vb = v_ab[:, 0:1], v_ab[:, 1:2]
    v_d = va * np.cos(th) + vb * np.sin(th)
    v_q = -va * np.sin(th) + vb * np.cos(th)
    t_l = np.array([load.at((k + 0.5) * TS) for k in range(n_per)])[:, None]
    w_m = w_e / p
    ws = _simpson_weights(m, h)

    e_in = np.sum((1.5 * (v_d * i_d + v_q * i_q)) @ ws)
    e_cu = np.sum((1.5 * rs * (i_d**2 + i_q**2)) @ ws)
    e_fr = np.sum((b * w_m**2) @ ws)
    e_load = np.sum((t_l * w_m) @ ws)
    d_kin = 0.5 * j * ((rec[-1, L.S_OMEGA_E] / p) ** 2 - (rec[0, L.S_OMEGA_E] / p) ** 2)
    i2 = rec[:, L.S_ID] ** 2 + rec[:, L.S_IQ] ** 2
    d_mag = 0.75 * ls * (i2[-1] - i2[0])
    imbalance = e_in - (e_cu + e_fr + e_load + d_kin + d_mag)

    # the run is not trivial: real currents and speeds, every term present
    assert np.max(np.abs(rec[:, :2])) > 50.0 and np.max(np.abs(rec[:, 2])) > 100.0
    assert e_in > 100.0 and abs(e_load) > 1.0 and e_fr > 0.01
    assert abs(imbalance) / e_in < 1e-5, (
        f"E_in={e_in:.6f} J, Cu={e_cu:.6f}, fr={e_fr:.6f}, load={e_load:.6f}, "
        f"dK={d_kin:.6f}, dM={d_mag:.6f}, imbalance={imbalance:.3e} J")


# ----------------------------------------------------------------------- convergence order

def test_rk4_convergence_order():
    """Global error of the plant's integrator falls as h⁴ (classical RK4).

    Same random sequence (300 periods, Vdc = 540 V, no load, ω_e(0) = 100 rad/s), substeps
    n = 1, 2, 4, 8 against n = 256. The inverter voltage only changes at period boundaries,
    which are sub-step boundaries for every n, so the RHS is smooth inside each RK4 step
    and the observed order log2(e_n/e_2n) must be ≈ 4 for every state. Measured:
    ≈ 4.2, 4.1, 4.05 (currents and speed), max error at n = 1 ≈ 8e-3 A.
    A first-order leak (e.g. v_dq frozen at the start of the sub-step) would give ≈ 1–2.
    """
    seq = _random_sequence(300)
    init = P.InitialState(omega_e_rad_s=100.0)

    def run(n):
        rec, done = P.simulate_open_loop(P.PlantConfig(substeps=n, protection=NO_TRIP),
                                         seq, initial=init)
        assert done == seq.size
        return rec

    ref = run(256)
    errs = np.array([np.max(np.abs(run(n) - ref), axis=0) for n in (1, 2, 4, 8)])
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all(errs[-1] > 1e-11), "errors reached round-off: the order is meaningless"
    assert np.all((orders > 3.5) & (orders < 4.5)), f"errors {errs}, orders {orders}"


# ------------------------------------------------------------------------------- scipy DOP853

def _dop853_period_by_period(motor, vdc, seq, x0, load_t, load_v):
    """Reference: DOP853 restarted at every period, v_αβ held, re-Parked inside the RHS."""
    rs, ls, j, b, p, psi = _motor_tuple(motor)
    vt = vector_table_ab(vdc)

    def rhs(t, x, va, vb):
        i_d, i_q, w, th = x
        c, s = math.cos(th), math.sin(th)
        v_d = va * c + vb * s
        v_q = -va * s + vb * c
        t_l = np.interp(t, load_t, load_v)
        return [(-rs * i_d + w * ls * i_q + v_d) / ls,
                (-rs * i_q - w * ls * i_d - psi * w + v_q) / ls,
                (p / j) * (1.5 * p * psi * i_q - t_l) - (b / j) * w,
                w]

    x = np.array(x0, dtype=float)
    out = [x.copy()]
    for k, s in enumerate(seq):
        sol = solve_ivp(rhs, (k * TS, (k + 1) * TS), x, method="DOP853", rtol=1e-11,
                        atol=1e-12, args=tuple(vt[s]))
        assert sol.success
        x = sol.y[:, -1]
        out.append(x.copy())
    return np.array(out)


def test_agrees_with_scipy_dop853():
    """The plant's RK4 trajectory matches scipy DOP853 (rtol 1e-11) at every period boundary.

    300 random periods at Vdc = 540 V from ω_e = 100 rad/s, with a load ramp 0.5 → 2 N·m
    between periods 100 and 200 (continuous, so no RK4 step straddles a jump). The
    reference is written from the paper's equations, not from plant_rt. Measured max errors:
    substeps = 10 (the default): 6.9e-7 A, 9.7e-7 rad/s, 1.6e-9 rad; substeps = 40:
    2.6e-9 A, 3.7e-9 rad/s, 6e-12 rad — 4⁴ times smaller, i.e. the difference is RK4
    truncation, not a modelling difference. Asserted: < 3e-6 A / rad/s at 10 sub-steps
    and < 2e-8 at 40 (θ_e 100× tighter).
    """
    seq = _random_sequence(300, seed=3)
    load = P.ramp_load(100 * TS, 200 * TS, 0.5, 2.0)
    init = P.InitialState(omega_e_rad_s=100.0)
    motor = P.MotorParams()
    ref = _dop853_period_by_period(motor, 540.0, seq, init.as_tuple(), *load.arrays())
    assert np.max(np.abs(ref[:, :2])) > 50.0       # a realistic, not a gentle, run
    for n, tol in ((10, 3e-6), (40, 2e-8)):
        rec, done = P.simulate_open_loop(P.PlantConfig(substeps=n), seq, initial=init,
                                         load=load)
        assert done == seq.size
        err = np.max(np.abs(rec - ref), axis=0)
        assert np.all(err[:3] < tol), f"substeps={n}: max |error| [i_d,i_q,ω_e,θ_e] = {err}"
        assert err[3] < tol / 100.0, f"substeps={n}: max |error| [i_d,i_q,ω_e,θ_e] = {err}"


def test_step_load_does_not_act_before_its_time():
    """Causality: a load that starts at t_s cannot change the state at t ≤ t_s.

    With a step to 3 N·m at t_s = 0.015 s (= period 150, the way experiment files give
    load times), the state at every period boundary up to and including period 150 must
    equal the no-load run bit for bit.
    """
    seq = _random_sequence(160)
    cfg = P.PlantConfig()
    loaded, _ = P.simulate_open_loop(cfg, seq, load=P.step_load(0.015, 3.0))
    free, _ = P.simulate_open_loop(cfg, seq)
    diff = np.max(np.abs(loaded[:151] - free[:151]))
    assert diff == 0.0, f"state before the load step differs by {diff:.3e}"


# ------------------------------------------------------------------------------- protection

def test_overcurrent_trip():
    """An always-V1 drive at 540 V would reach ≈ 125 A: with a 20 A limit the plant trips.

    The trip must raise PlantTrip naming over-current, latch (the next step raises
    again), stop inside period 0 (43 A per period) and leave |i_dq| just above the limit.
    Just below the locked-rotor final value (V/R = 2.32 A at 10 V) nothing trips, just
    above it something does — so the threshold is the |i_dq| magnitude.
    """
    emu = P.PlantEmulator(P.PlantConfig(protection=P.ProtectionParams(max_current_a=20.0)))
    with pytest.raises(P.PlantTrip) as info:
        for _ in range(10):
            emu.step(1)
    assert "over-current" in str(info.value) and "over-current" in info.value.reason
    assert info.value.period == 0 and 0.0 < info.value.time_s < TS
    i_mag = math.hypot(*emu.electrical_state[:2])
    assert 20.0 < i_mag < 30.0
    with pytest.raises(P.PlantTrip):
        emu.step(0)

    v = 2.0 / 3.0 * 10.0
    i_final = v / P.MotorParams().rs_ohm
    for limit, trips in ((i_final * 1.01, False), (i_final * 0.99, True)):
        cfg = P.PlantConfig(inverter=P.InverterParams(vdc_v=10.0), lock_speed=True,
                            protection=P.ProtectionParams(max_current_a=limit))
        _, done = P.simulate_open_loop(cfg, np.full(60, 1))
        assert (done < 60) == trips, (limit, done)


def test_overspeed_trip():
    """Over-speed is |ω_e| > max_speed_rpm·2π/60·p: 2 % above trips at once, 2 % below not.

    The 2 % margin around the limit also checks the rpm → electrical rad/s conversion
    (forgetting p would make the "below" case trip too). Negative speed trips likewise.
    """
    rpm = 1000.0
    w_lim = rpm * 2.0 * math.pi / 60.0 * P.MotorParams().pole_pairs
    cfg = P.PlantConfig(protection=P.ProtectionParams(max_speed_rpm=rpm))
    for w0 in (1.02 * w_lim, -1.02 * w_lim):
        emu = P.PlantEmulator(cfg, initial=P.InitialState(omega_e_rad_s=w0))
        with pytest.raises(P.PlantTrip) as info:
            emu.step(0)
        assert "over-speed" in str(info.value)
        assert info.value.period == 0
    emu = P.PlantEmulator(cfg, initial=P.InitialState(omega_e_rad_s=0.98 * w_lim))
    for _ in range(20):
        emu.step(0)                      # zero vector: the motor brakes, never trips
    assert 0.0 < emu.electrical_state[L.S_OMEGA_E] < 0.98 * w_lim


# ------------------------------------------------------------------------------------ delays

@pytest.mark.parametrize("delay", [0, 1, 2, 3, 4])
def test_compute_delay(delay):
    """With compute_delay_periods = d the state applied in period k is the one chosen in k − d.

    The first d periods apply the zero vector V0. d = 4 is the ring's maximum
    (RING = MAX_DELAY_PERIODS + 1), so an off-by-one in the ring would show there.
    """
    cfg = P.PlantConfig(inverter=P.InverterParams(vdc_v=24.0),
                        timing=P.SensorTiming(compute_delay_periods=delay))
    emu = P.PlantEmulator(cfg)
    seq = _random_sequence(50, seed=11, p_zero=0.0)
    applied = []
    for s in seq:
        emu.step(int(s))
        applied.append(emu.applied_state)
    expected = [0] * delay + list(seq[: seq.size - delay])
    assert applied == expected
    # and the motor really got the delayed sequence: same as an undelayed open-loop run
    rec, _ = P.simulate_open_loop(P.PlantConfig(inverter=P.InverterParams(vdc_v=24.0)),
                                  np.array(expected))
    assert np.array_equal(emu.electrical_state, rec[-1])


@pytest.mark.parametrize("delay", [1, 2, 4])
def test_sample_delay(delay):
    """With sample_delay_periods = d the controller gets the sample taken d periods earlier.

    Compared with an undelayed emulator driven by the same sequence: the delayed one's
    output after step k equals the undelayed one's output d steps earlier (the reset
    sample before that). The motor itself is unaffected by the sample delay.
    """
    base = dict(inverter=P.InverterParams(vdc_v=24.0))
    fast = P.PlantEmulator(P.PlantConfig(**base))
    slow = P.PlantEmulator(P.PlantConfig(timing=P.SensorTiming(sample_delay_periods=delay),
                                         **base))
    first = fast.reset().copy()
    assert np.array_equal(slow.reset(), first)
    seq = _random_sequence(40, seed=12, p_zero=0.0)
    out_fast, out_slow = [], []
    for s in seq:
        out_fast.append(fast.step(int(s)).copy())
        out_slow.append(slow.step(int(s)).copy())
        assert np.array_equal(slow.sample(), out_slow[-1])
    history = [first] * delay + out_fast
    for k in range(seq.size):
        assert np.array_equal(out_slow[k], history[k]), f"period {k}"
    assert np.array_equal(fast.electrical_state, slow.electrical_state)
    assert not np.array_equal(out_slow[-1], out_fast[-1])   # the delay is visible


# ------------------------------------------------------------------------------ determinism

def test_emulator_and_batch_are_bit_identical():
    """PlantEmulator stepping, simulate_open_loop and a rerun give the same bits.

    They share plant_advance, so any divergence (a different parameter array, a missed
    reset of the rings, state carried over between runs) shows as a non-zero difference.
    """
    seq = _random_sequence(500, seed=13)
    cfg = P.PlantConfig(timing=P.SensorTiming(compute_delay_periods=0))
    init = P.InitialState(i_d_a=1.0, i_q_a=-2.0, omega_e_rad_s=50.0, theta_e_rad=0.3)
    load = P.step_load(0.02, 1.0)
    rec, done = P.simulate_open_loop(cfg, seq, initial=init, load=load)
    assert done == seq.size
    emu = P.PlantEmulator(cfg, load=load, initial=init)
    states = [emu.electrical_state]
    for s in seq:
        emu.step(int(s))
        states.append(emu.electrical_state)
    assert np.array_equal(np.array(states), rec)
    rec2, _ = P.simulate_open_loop(cfg, seq, initial=init, load=load)
    assert np.array_equal(rec, rec2)
    emu.reset(init)
    for s in seq:
        emu.step(int(s))
    assert np.array_equal(emu.electrical_state, rec[-1])
