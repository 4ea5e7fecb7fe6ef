"""SPMSM equations in the rotating dq frame (the paper's eqs 1–4 and 8, plus load).

State: i_d, i_q (A), ω_e (electrical rad/s), θ_e (electrical rad, unwrapped).
The friction term B·ω_e/J is eq. 8's, i.e. B acts on the mechanical speed
(J·dω_m/dt = T_e − T_L − B·ω_m).
"""

from numba import njit

from plant_rt.transforms import park


@njit(inline="always", cache=True)
def derivs_dq(i_d, i_q, omega_e, v_d, v_q, load_nm, rs, ls, j, b, p, psi, lock_speed):
    """Time derivatives (di_d, di_q, dω_e, dθ_e) for dq voltages held in the rotor frame.

    Written with reciprocals (1/Ls, p/J, B/J) rather than divisions: once inlined
    into an integration loop the compiler hoists them out of it, which halves the
    cost of a step (a division costs ≈ 10× a multiplication).
    """
    inv_ls = 1.0 / ls
    did = (-rs * i_d + v_d) * inv_ls + omega_e * i_q
    diq = (-rs * i_q - psi * omega_e + v_q) * inv_ls - omega_e * i_d
    if lock_speed:
        dw = 0.0
    else:
        te = 1.5 * p * psi * i_q
        dw = (p / j) * (te - load_nm) - (b / j) * omega_e
    return did, diq, dw, omega_e


@njit(inline="always", cache=True)
def derivs_ab(i_d, i_q, omega_e, theta_e, v_alpha, v_beta, load_nm,
              rs, ls, j, b, p, psi, lock_speed):
    """Derivatives for a stator-frame (inverter) voltage, re-Parked at the current angle.

    This is what the motor really sees: the inverter holds v_αβ over the period
    while the rotor turns, so v_dq rotates within the period.
    """
    v_d, v_q = park(v_alpha, v_beta, theta_e)
    return derivs_dq(i_d, i_q, omega_e, v_d, v_q, load_nm, rs, ls, j, b, p, psi, lock_speed)


@njit(inline="always", cache=True)
def derivs_cs(i_d, i_q, omega_e, cos_th, sin_th, v_alpha, v_beta, load_nm,
              rs, ls, j, b, p, psi, lock_speed):
    """:func:`derivs_ab` with cos θ_e and sin θ_e given (the integrator computes them)."""
    v_d = v_alpha * cos_th + v_beta * sin_th
    v_q = -v_alpha * sin_th + v_beta * cos_th
    return derivs_dq(i_d, i_q, omega_e, v_d, v_q, load_nm, rs, ls, j, b, p, psi, lock_speed)


def torque_nm(i_q: float, pole_pairs: int, psi_m_wb: float) -> float:
    """Electromagnetic torque of a surface PMSM, T_e = 3/2·p·ψm·i_q."""
    return 1.5 * pole_pairs * psi_m_wb * i_q
