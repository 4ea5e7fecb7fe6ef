"""Acceptance metrics computed from a run's per-period arrays (docs/metrics.md).

Definitions (also in docs/metrics.md):

* ITAE (eq. 23): ∫ (t − t0)·|e(t)| dt from the window start t0, by the
  rectangle rule on the period samples (e sampled at the start of each period).
* max delay: level-crossing delay. For nine levels between the 10 % and 90 %
  points of θ*'s range, every time θ* crosses a level, the time until θ next
  crosses it in the same direction; the largest such time. Also reported: the
  lag of best cross-correlation (least-squares shift of θ against θ*).
* max static error: max |θ* − θ| after ``steady_after_s`` (start transient excluded).
* servo stiffness (eq. 24): K = |T_L / Δθ| with Δθ the position deviation after
  the load step, once settled: mean |Δθ| ("average") and RMS Δθ ("mean-square").
* horizon: mean and max of P, and the convergence time — the first time after
  which P never changes again.
"""

from __future__ import annotations

import numpy as np


def itae(t_s: np.ndarray, error: np.ndarray, ts_s: float, t0_s: float = 0.0) -> float:
    """∫ (t − t0)·|e| dt over t ≥ t0."""
    m = t_s >= t0_s - 1e-12
    return float(np.sum((t_s[m] - t0_s) * np.abs(error[m])) * ts_s)


def _crossings(t_s, y, level):
    """Times where y crosses ``level`` (linear interpolation) and their directions (+1/−1)."""
    d = y - level
    idx = np.nonzero((d[:-1] < 0) & (d[1:] >= 0) | (d[:-1] > 0) & (d[1:] <= 0))[0]
    if idx.size == 0:
        return np.empty(0), np.empty(0)
    d0, d1 = d[idx], d[idx + 1]
    frac = np.where(d1 != d0, d0 / (d0 - d1), 0.0)
    times = t_s[idx] + frac * (t_s[idx + 1] - t_s[idx])
    return times, np.sign(d1 - d0)


def level_crossing_delays(t_s: np.ndarray, ref: np.ndarray, y: np.ndarray,
                          n_levels: int = 9) -> np.ndarray:
    """All θ* → θ level-crossing delays (s); see the module docstring."""
    lo, hi = float(np.min(ref)), float(np.max(ref))
    if not hi > lo:
        return np.empty(0)
    delays = []
    for level in np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), n_levels):
        rt, rd = _crossings(t_s, ref, level)
        yt, yd = _crossings(t_s, y, level)
        for tc, dc in zip(rt, rd):
            later = yt[(yt >= tc) & (yd == dc)]
            if later.size:
                delays.append(later[0] - tc)
    return np.asarray(delays)


def max_delay(t_s, ref, y) -> float:
    d = level_crossing_delays(t_s, ref, y)
    return float(d.max()) if d.size else float("nan")


def xcorr_delay(ref: np.ndarray, y: np.ndarray, ts_s: float, max_lag_s: float = 0.05) -> float:
    """Shift (s) of y behind ref that minimises the mean squared difference."""
    n_max = min(int(round(max_lag_s / ts_s)), ref.size // 2)
    best, best_lag = np.inf, 0
    for lag in range(n_max + 1):
        err = np.mean((ref[: ref.size - lag] - y[lag:]) ** 2)
        if err < best:
            best, best_lag = err, lag
    return best_lag * ts_s


def max_static_error(t_s, error, steady_after_s) -> float:
    m = t_s >= steady_after_s
    return float(np.max(np.abs(error[m]))) if np.any(m) else float("nan")


def servo_stiffness(load_nm: np.ndarray, deviation_rad: np.ndarray, t_s: np.ndarray,
                    steady_after_s: float) -> tuple[float, float]:
    """(K from mean |Δθ|, K from RMS Δθ) in N·m/rad over the settled loaded window."""
    m = (t_s >= steady_after_s) & (np.abs(load_nm) > 0)
    if not np.any(m):
        return float("nan"), float("nan")
    torque = float(np.mean(np.abs(load_nm[m])))
    mean_dev = float(np.mean(np.abs(deviation_rad[m])))
    rms_dev = float(np.sqrt(np.mean(deviation_rad[m] ** 2)))
    inf = float("inf")
    return (torque / mean_dev if mean_dev > 0 else inf, torque / rms_dev if rms_dev > 0 else inf)


def horizon_convergence_time(t_s: np.ndarray, horizon: np.ndarray) -> float:
    """First time after which P stays at its final value."""
    changed = np.nonzero(horizon != horizon[-1])[0]
    if changed.size == 0:
        return float(t_s[0])
    return float(t_s[changed[-1] + 1]) if changed[-1] + 1 < t_s.size else float("nan")


def variation_pct(values) -> float:
    """(max − min)/min·100: the spread of a metric across a sweep (E3)."""
    v = np.asarray(values, dtype=float)
    return float((v.max() - v.min()) / v.min() * 100.0)
