"""SPMSM equations in the rotating dq frame (SPEC section 1, eqs 1–4 and 8 plus load).

State: i_d, i_q (A), ω_e (electrical rad/s), θ_e (electrical rad, unwrapped).
The friction term B·ω_e/J is eq. 8's, i.e. B acts on the mechanical speed
(J·dω_m/dt = T_e − T_L − B·ω_m).
"""

from numba import njit

from .transforms import park


@njit(inline="always", cache=True)
def derivs_dq(i_d, i_q, omega_e, v_d, v_q, load_nm, rs, ls, j, b, p, psi, lock_speed):
    """Time derivatives (di_d, di_q, dω_e, dθ_e) for dq voltages held in the rotor frame."""
    did = (-rs * i_d + omega_e * ls * i_q + v_d) / ls
    diq = (-rs * i_q - omega_e * ls * i_d - psi * omega_e + v_q) / ls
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


def torque_nm(i_q: float, pole_pairs: int, psi_m_wb: float) -> float:
    """Electromagnetic torque of a surface PMSM, T_e = 3/2·p·ψm·i_q."""
    return 1.5 * pole_pairs * psi_m_wb * i_q
