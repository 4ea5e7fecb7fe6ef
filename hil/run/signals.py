"""Signal assertions on sampled signals: tolerance bands, step information, tracking.

Pure numpy, no pytest: every function takes sample times ``t`` (seconds, strictly
increasing, finite) and the samples ``y`` (any unit, finite, the same length), and
returns a small result object with the *figure* a test judges (``.value``, unit in
``.unit``), the other figures it found (``.figures``), what was asked (``.params``)
and the data to plot (``.plot_data()``: plain JSON, at most 600 points, the payload of
``measure(..., attachment=...)``).

    from hil.run.signals import in_band, step_info
    r = in_band(t, theta, theta_ref, abs_tol=1.1, time_tol_s=0.0044, window=(0.3, 0.8))
    r.value            # share of the window's time theta spends in the band, 0 … 1
    s = step_info(t, theta, initial=0.0, final=10.0, t_step=0.0)
    s.rise_time_s, s.settling_time_s, s.overshoot_pct

Conventions (the same in every function):

* **share of time**: each sample holds until the next one, the last one for the
  interval before it; on uniform samples the share is (samples in band) / (samples).
* **tolerance band** around a reference r(t): ``tol(t) = abs_tol + rel_tol·|r(t)|``
  (numpy's isclose convention); with a **time tolerance** τ the reference may be
  shifted by up to ±τ, so the band at t is
  ``[min over |s − t| ≤ τ of (r − tol)(s), max over |s − t| ≤ τ of (r + tol)(s)]``
  (r linearly interpolated at the window ends; the window is clipped to the data).
* ``window=(t0, t1)``: only the samples with t0 ≤ t ≤ t1 are judged; the band still
  looks at the reference outside the window within ±τ.
* bad input — empty, NaN or infinite samples, t not strictly increasing, lengths that
  differ, a negative tolerance, an empty window — is a :class:`ValueError` that says
  which argument and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: most points a plot payload carries (the report draws it inline)
MAX_PLOT_POINTS = 600

__all__ = ["BandResult", "StepInfo", "MAX_PLOT_POINTS", "in_band", "constant_within",
           "settles_within", "follows", "step_info", "decimate_indices"]


# ------------------------------------------------------------------ checks of the input

def _series(t, y, name: str = "y") -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.ndim != 1:
        raise ValueError(f"t and {name} must be one-dimensional arrays "
                         f"(got shapes {t.shape} and {y.shape})")
    if t.size == 0:
        raise ValueError("t is empty: a signal check needs at least 2 samples")
    if t.size != y.size:
        raise ValueError(f"t has {t.size} samples but {name} has {y.size}")
    if t.size < 2:
        raise ValueError("a signal check needs at least 2 samples (got 1)")
    _finite(t, "t")
    _finite(y, name)
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise ValueError(f"t must be strictly increasing: t[{i + 1}] = {t[i + 1]:g} s "
                         f"follows t[{i}] = {t[i]:g} s")
    return t, y


def _finite(a: np.ndarray, name: str) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name} has {int(bad.sum())} non-finite sample(s) (NaN or inf), "
                         f"the first at index {i}: a gap in the data cannot be judged")


def _like(t: np.ndarray, v, name: str) -> np.ndarray:
    """A reference given as a number (constant) or as samples at ``t``."""
    a = np.asarray(v, dtype=float)
    if a.ndim == 0:
        a = np.full(t.size, float(a))
    if a.ndim != 1 or a.size != t.size:
        raise ValueError(f"{name} must be a number or have one sample per t "
                         f"({t.size}); got shape {a.shape}")
    _finite(a, name)
    return a


def _nonneg(name: str, v) -> float:
    v = float(v)
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} = {v!r} must be a finite number ≥ 0")
    return v


def _window_mask(t: np.ndarray, window) -> np.ndarray:
    if window is None:
        return np.ones(t.size, dtype=bool)
    try:
        t0, t1 = (float(x) for x in window)
    except (TypeError, ValueError):
        raise ValueError(f"window = {window!r} must be (t0, t1) in seconds") from None
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
        raise ValueError(f"window = ({t0:g}, {t1:g}) s must be finite with t0 ≤ t1")
    mask = (t >= t0) & (t <= t1)
    if mask.sum() < 2:
        raise ValueError(f"window = ({t0:g}, {t1:g}) s holds {int(mask.sum())} sample(s) "
                         f"of t = {t[0]:g} … {t[-1]:g} s: at least 2 are needed")
    return mask


def _hold_weights(t: np.ndarray) -> np.ndarray:
    """How long each sample holds: until the next; the last for the interval before."""
    d = np.diff(t)
    return np.append(d, d[-1])


def _share(t: np.ndarray, ok: np.ndarray) -> float:
    w = _hold_weights(t)
    return float(np.sum(w * ok) / np.sum(w))


# ------------------------------------------------------------------ sliding min / max

def _range_extreme(v: np.ndarray, lo: np.ndarray, hi: np.ndarray, op) -> np.ndarray:
    """``op`` (np.minimum / np.maximum) of v[lo[i] … hi[i]] (inclusive) for every i:
    a sparse table, O(n log n), pure numpy."""
    table = [v]
    k = 1
    while 2 * k <= v.size:
        prev = table[-1]
        table.append(op(prev[:-k], prev[k:]))
        k *= 2
    length = hi - lo + 1
    level = np.floor(np.log2(np.maximum(length, 1))).astype(int)
    out = np.empty(lo.size)
    for lev in np.unique(level):
        sel = level == lev
        row = table[lev]
        a, b = lo[sel], hi[sel] - (1 << int(lev)) + 1
        out[sel] = op(row[a], row[b])
    return out


def _band(t: np.ndarray, ref: np.ndarray, abs_tol: float, rel_tol: float,
          time_tol_s: float) -> tuple[np.ndarray, np.ndarray]:
    tol = abs_tol + rel_tol * np.abs(ref)
    low, high = ref - tol, ref + tol
    if time_tol_s <= 0:
        return low, high
    lo = np.searchsorted(t, t - time_tol_s, side="left")
    hi = np.searchsorted(t, t + time_tol_s, side="right") - 1
    wlow = _range_extreme(low, lo, hi, np.minimum)
    whigh = _range_extreme(high, lo, hi, np.maximum)
    # the window's ends fall between samples: the interpolated reference there
    for edge in (t - time_tol_s, t + time_tol_s):
        wlow = np.minimum(wlow, np.interp(edge, t, low))
        whigh = np.maximum(whigh, np.interp(edge, t, high))
    return wlow, whigh


# ------------------------------------------------------------------ decimation

def decimate_indices(y: np.ndarray, max_points: int = MAX_PLOT_POINTS,
                     keep: np.ndarray | None = None) -> np.ndarray:
    """At most ``max_points`` sample indices in order: the first and last sample, and
    per bucket the minimum and the maximum of ``y`` (and of ``keep``, e.g. how far the
    signal is out of its band), so that peaks and excursions stay visible."""
    n = int(np.asarray(y).size)
    if n <= max_points:
        return np.arange(n)
    per = 2 if keep is None else 4
    nb = max(1, (max_points - 2) // per)
    edges = np.linspace(0, n, nb + 1).astype(int)
    idx = {0, n - 1}
    for a, b in zip(edges[:-1], edges[1:]):
        if b <= a:
            continue
        seg = y[a:b]
        idx.update((a + int(np.argmin(seg)), a + int(np.argmax(seg))))
        if keep is not None:
            k = keep[a:b]
            idx.update((a + int(np.argmin(k)), a + int(np.argmax(k))))
    return np.asarray(sorted(idx))


def _json_list(a) -> list:
    return [float(v) if math.isfinite(v) else None for v in np.asarray(a, dtype=float)]


def _json_value(v):
    if isinstance(v, (bool, str)) or v is None:
        return v
    if isinstance(v, (int, float, np.integer, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, (tuple, list)):
        return [_json_value(x) for x in v]
    return str(v)


# ------------------------------------------------------------------ results

@dataclass(frozen=True)
class BandResult:
    """A signal judged against a band ``low(t) ≤ y(t) ≤ high(t)`` over a window.

    ``value`` is the figure named by ``figure`` in ``unit``: ``fraction`` (share of the
    window's time in band, 0 … 1; the *strictness* a limit asks for), ``settling_time_s``
    or ``lag_s``; ``figures`` holds every figure found, among them ``fraction``,
    ``worst_excursion`` (largest distance outside the band, in the signal's unit; 0
    when always in band) and ``first_exit_s`` (time of the first sample out of band,
    None when none is).
    """

    kind: str                   # what made it: in_band / constant_within / ...
    figure: str
    value: float
    unit: str
    figures: dict
    params: dict
    time_s: np.ndarray = field(repr=False)
    signal: np.ndarray = field(repr=False)
    low: np.ndarray = field(repr=False)
    high: np.ndarray = field(repr=False)
    reference: np.ndarray | None = field(default=None, repr=False)

    @property
    def fraction(self) -> float:
        return float(self.figures["fraction"])

    def describe(self) -> str:
        """The figures and parameters in one line (the note of a measurement)."""
        return _describe(self.kind, self.figures, self.params)

    def plot_data(self, label: str = "", unit: str = "",
                  max_points: int = MAX_PLOT_POINTS) -> dict:
        """``{"kind": "band", "time_s", "signal", "low", "high"[, "reference"], "label",
        "unit", "figure", "value", "params"}``: plain JSON, at most ``max_points``
        samples (min/max per bucket of the signal and of its excursion)."""
        out_of = np.maximum(self.signal - self.high, self.low - self.signal)
        idx = decimate_indices(self.signal, max_points, keep=out_of)
        d = {"kind": "band", "time_s": _json_list(self.time_s[idx]),
             "signal": _json_list(self.signal[idx]), "low": _json_list(self.low[idx]),
             "high": _json_list(self.high[idx]), "label": str(label), "unit": str(unit),
             "figure": self.figure, "value": _json_value(self.value),
             "check": self.kind,
             "params": {k: _json_value(v) for k, v in self.params.items()}}
        if self.reference is not None:
            d["reference"] = _json_list(self.reference[idx])
        return d


def _describe(kind: str, figures: dict, params: dict) -> str:
    def fmt(v):
        if v is None:
            return "none"
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, (tuple, list)):
            return "(" + ", ".join(fmt(x) for x in v) + ")"
        return str(v)
    p = ", ".join(f"{k} = {fmt(v)}" for k, v in params.items() if v is not None)
    f = ", ".join(f"{k} = {fmt(v)}" for k, v in figures.items())
    return f"{kind}({p}): {f}"


def _band_result(kind, figure, value, unit, extra, params, t, y, low, high, mask,
                 reference=None) -> BandResult:
    tw, yw, lw, hw = t[mask], y[mask], low[mask], high[mask]
    ok = (yw >= lw) & (yw <= hw)
    excursion = np.maximum(np.maximum(yw - hw, lw - yw), 0.0)
    out = np.flatnonzero(~ok)
    figures = {"fraction": _share(tw, ok), "worst_excursion": float(excursion.max()),
               "first_exit_s": float(tw[out[0]]) if out.size else None, **extra}
    if figure == "fraction":
        value = figures["fraction"]
    return BandResult(kind, figure, float(value), unit, figures, params, tw, yw, lw, hw,
                      None if reference is None else reference[mask])


# ------------------------------------------------------------------ the checks

def in_band(t, y, reference, *, abs_tol: float = 0.0, rel_tol: float = 0.0,
            time_tol_s: float = 0.0, window=None) -> BandResult:
    """Share of time ``y`` spends in the tolerance band around ``reference``.

    ``reference``: a number or one sample per t, in y's unit; ``abs_tol`` in y's unit,
    ``rel_tol`` a fraction of |reference| (0.05 = 5 %), ``time_tol_s`` in s (the
    reference may lead or lag by up to that much). ``value`` = ``fraction`` in 0 … 1
    (1: always in band). At least one tolerance must be > 0.
    """
    t, y = _series(t, y)
    ref = _like(t, reference, "reference")
    a, r, tau = (_nonneg("abs_tol", abs_tol), _nonneg("rel_tol", rel_tol),
                 _nonneg("time_tol_s", time_tol_s))
    if a == 0 and r == 0 and tau == 0:
        raise ValueError("in_band: give abs_tol, rel_tol or time_tol_s > 0 (a band of zero "
                         "width holds only by accident of rounding)")
    mask = _window_mask(t, window)
    low, high = _band(t, ref, a, r, tau)
    params = {"abs_tol": a, "rel_tol": r, "time_tol_s": tau,
              "window_s": tuple(window) if window is not None else None}
    return _band_result("in_band", "fraction", 0.0, "", {}, params, t, y, low, high, mask,
                        reference=ref)


def constant_within(t, y, window, tol: float, *, at_value: float | None = None) -> BandResult:
    """Share of the ``window`` (t0, t1) during which ``y`` stays within ±``tol`` of
    ``at_value`` (default: y's mean over the window), both in y's unit.

    ``figures`` adds ``peak_to_peak`` and ``center`` (the value the band is around).
    ``value`` = ``fraction`` (1: constant within tol the whole window).
    """
    t, y = _series(t, y)
    tol = _nonneg("tol", tol)
    if window is None:
        raise ValueError("constant_within needs window = (t0, t1): the time y must hold")
    mask = _window_mask(t, window)
    if at_value is None:
        w = _hold_weights(t[mask])
        center = float(np.sum(w * y[mask]) / np.sum(w))
    else:
        center = float(at_value)
        if not math.isfinite(center):
            raise ValueError(f"at_value = {at_value!r} must be finite")
    low, high = np.full(t.size, center - tol), np.full(t.size, center + tol)
    params = {"tol": tol, "window_s": tuple(window),
              "at_value": None if at_value is None else center}
    extra = {"center": center, "peak_to_peak": float(np.ptp(y[mask]))}
    return _band_result("constant_within", "fraction", 0.0, "", extra, params, t, y, low,
                        high, mask)


def _last_entry_time(t: np.ndarray, ok: np.ndarray, dist: np.ndarray) -> float:
    """The time from which every sample is in band (``ok``): the last entry, linearly
    interpolated between the last sample outside and the first inside (``dist`` > 0
    inside, < 0 outside); NaN when the last sample is outside."""
    if not ok[-1]:
        return math.nan
    out = np.flatnonzero(~ok)
    if out.size == 0:
        return float(t[0])
    i = int(out[-1])                      # last outside; i + 1 is inside for good
    d0, d1 = dist[i], dist[i + 1]
    frac = 0.0 if d1 == d0 else float(np.clip(-d0 / (d1 - d0), 0.0, 1.0))
    return float(t[i] + frac * (t[i + 1] - t[i]))


def settles_within(t, y, target, tol: float, *, t_from: float | None = None) -> BandResult:
    """Time after ``t_from`` (s; default the first sample) from which ``y`` stays within
    ±``tol`` of ``target`` (a number or one sample per t, y's unit) to the end of the data.

    ``value`` = ``settling_time_s`` in s, measured from ``t_from``, interpolated between
    samples; NaN when the last sample is still outside (it never settles — NaN passes
    no limit). 0 when y is in band from ``t_from`` on.
    """
    t, y = _series(t, y)
    tol = _nonneg("tol", tol)
    ref = _like(t, target, "target")
    t_from = float(t[0]) if t_from is None else float(t_from)
    mask = _window_mask(t, (t_from, t[-1]))
    low, high = ref - tol, ref + tol
    tw = t[mask]
    dist = tol - np.abs(y[mask] - ref[mask])
    entry = _last_entry_time(tw, dist >= 0, dist)
    settle = entry - t_from if math.isfinite(entry) else math.nan
    params = {"tol": tol, "t_from_s": t_from}
    extra = {"settling_time_s": settle, "settled": bool(math.isfinite(settle))}
    return _band_result("settles_within", "settling_time_s", settle, "s", extra, params, t,
                        y, low, high, mask, reference=ref)


def follows(t, y, reference, *, max_lag_s: float, tol: float, window=None) -> BandResult:
    """How well ``y`` follows ``reference`` allowing a lag: the lag 0 … ``max_lag_s``
    (s) that best aligns them (least mean square of y(t) − reference(t − lag), searched
    on the sample grid and refined by a parabola through the best three), and the share
    of time y is within ±``tol`` (y's unit) of the reference delayed by that lag.

    Judged are the samples with t ≥ t[0] + max_lag_s (so that every lag sees reference
    data) within ``window``. ``value`` = ``lag_s`` in s; ``figures`` adds ``fraction``
    and ``rms_error`` (at the best lag, y's unit).
    """
    t, y = _series(t, y)
    ref = _like(t, reference, "reference")
    max_lag = _nonneg("max_lag_s", max_lag_s)
    tol = _nonneg("tol", tol)
    mask = _window_mask(t, window) & (t >= t[0] + max_lag)
    if mask.sum() < 2:
        raise ValueError(f"follows: max_lag_s = {max_lag:g} s leaves fewer than 2 samples "
                         f"to judge in t = {t[0]:g} … {t[-1]:g} s")
    tw, yw = t[mask], y[mask]
    step = float(np.median(np.diff(t)))
    lags = np.arange(0.0, max_lag + step / 2, step) if max_lag > 0 else np.zeros(1)
    lags = lags[lags <= max_lag + 1e-12]
    mse = np.array([np.mean((yw - np.interp(tw - lag, t, ref)) ** 2) for lag in lags])
    k = int(np.argmin(mse))
    best = float(lags[k])
    if 0 < k < lags.size - 1:                      # parabola through the best three
        a, b, c = mse[k - 1], mse[k], mse[k + 1]
        den = a - 2 * b + c
        if den > 0:
            best = float(np.clip(best + 0.5 * step * (a - c) / den, 0.0, max_lag))
    shifted = np.interp(t - best, t, ref)
    low, high = shifted - tol, shifted + tol
    rms = float(np.sqrt(np.mean((yw - shifted[mask]) ** 2)))
    params = {"max_lag_s": max_lag, "tol": tol,
              "window_s": tuple(window) if window is not None else None}
    return _band_result("follows", "lag_s", best, "s", {"lag_s": best, "rms_error": rms},
                        params, t, y, low, high, mask, reference=shifted)


# ------------------------------------------------------------------ step information

@dataclass(frozen=True)
class StepInfo:
    """Step information of a response from ``initial`` to ``final`` after ``t_step``.

    Times in s from ``t_step``; ``overshoot_pct`` in % of the step |final − initial|
    beyond ``final`` (0 when it never passes it); ``undershoot_pct`` likewise below
    ``initial`` against the step's direction. A figure the data do not reach is NaN
    (rise time of a response that never reaches 90 %, settling time of one that ends
    outside the band).
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    undershoot_pct: float
    peak: float
    peak_time_s: float
    initial: float
    final: float
    t_step: float
    params: dict
    time_s: np.ndarray = field(repr=False)
    signal: np.ndarray = field(repr=False)

    @property
    def figures(self) -> dict:
        return {"rise_time_s": self.rise_time_s, "settling_time_s": self.settling_time_s,
                "overshoot_pct": self.overshoot_pct, "undershoot_pct": self.undershoot_pct,
                "peak": self.peak, "peak_time_s": self.peak_time_s}

    UNITS = {"rise_time_s": "s", "settling_time_s": "s", "overshoot_pct": "%",
             "undershoot_pct": "%", "peak_time_s": "s", "peak": ""}

    @property
    def settled(self) -> bool:
        return math.isfinite(self.settling_time_s)

    def describe(self) -> str:
        return _describe("step_info", self.figures,
                         {"initial": self.initial, "final": self.final,
                          "t_step_s": self.t_step, **self.params})

    def band(self) -> tuple[float, float]:
        """The settling band around ``final`` (y's unit)."""
        half = self.params["settle_pct"] / 100.0 * abs(self.final - self.initial)
        return self.final - half, self.final + half

    def plot_data(self, label: str = "", unit: str = "",
                  max_points: int = MAX_PLOT_POINTS, figure: str = "") -> dict:
        """``{"kind": "step", "time_s", "signal", "low", "high" (the settling band),
        "initial", "final", "t_step_s", the figures, "label", "unit"}``: plain JSON, at
        most ``max_points`` samples."""
        idx = decimate_indices(self.signal, max_points)
        lo, hi = self.band()
        n = idx.size
        return {"kind": "step", "time_s": _json_list(self.time_s[idx]),
                "signal": _json_list(self.signal[idx]), "low": _json_list(np.full(n, lo)),
                "high": _json_list(np.full(n, hi)), "initial": self.initial,
                "final": self.final, "t_step_s": self.t_step, "label": str(label),
                "unit": str(unit), "figure": figure, "check": "step_info",
                "value": _json_value(self.figures.get(figure)) if figure else None,
                **{k: _json_value(v) for k, v in self.figures.items()},
                "params": {k: _json_value(v) for k, v in self.params.items()}}


def _crossing(t: np.ndarray, z: np.ndarray, level: float) -> float:
    """First time z reaches ``level`` (rising), linearly interpolated; NaN if never."""
    above = np.flatnonzero(z >= level)
    if above.size == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(t[0])
    z0, z1 = z[i - 1], z[i]
    frac = 0.0 if z1 == z0 else float((level - z0) / (z1 - z0))
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def step_info(t, y, initial: float, final: float, t_step: float, *,
              settle_pct: float = 2.0, rise_pct: tuple = (10.0, 90.0)) -> StepInfo:
    """Rise time, settling time and overshoot of ``y`` stepping ``initial`` → ``final``
    (y's unit) at ``t_step`` (s).

    * rise time: from the first time y reaches ``rise_pct[0]`` % of the step to the first
      time it reaches ``rise_pct[1]`` % (default 10–90 %), interpolated between samples;
      a first-order lag of time constant τ gives ln 9 · τ = 2.197 τ;
    * settling time: from ``t_step`` until y stays within ±``settle_pct`` % of the step
      around ``final`` (default 2 %) to the end of the data; a first-order lag gives
      ln 50 · τ = 3.912 τ;
    * overshoot: how far y passes ``final`` in % of the step (second order with
      damping ζ: 100·exp(−πζ/√(1 − ζ²)), 16.3 % at ζ = 0.5).

    Only the samples at t ≥ ``t_step`` count.
    """
    t, y = _series(t, y)
    initial, final, t_step = float(initial), float(final), float(t_step)
    for name, v in (("initial", initial), ("final", final), ("t_step", t_step)):
        if not math.isfinite(v):
            raise ValueError(f"step_info: {name} = {v!r} must be finite")
    step = final - initial
    if step == 0:
        raise ValueError("step_info: final = initial, there is no step to judge")
    settle = _nonneg("settle_pct", settle_pct)
    if settle == 0:
        raise ValueError("step_info: settle_pct must be > 0")
    r0, r1 = (float(x) for x in rise_pct)
    if not (0 <= r0 < r1 <= 100):
        raise ValueError(f"step_info: rise_pct = {rise_pct!r} must be (low, high) with "
                         "0 ≤ low < high ≤ 100")
    mask = _window_mask(t, (t_step, t[-1]))
    tw, yw = t[mask], y[mask]
    z = (yw - initial) / step                   # 0 … 1 whatever the step's sign
    rise = _crossing(tw, z, r1 / 100) - _crossing(tw, z, r0 / 100)
    half = settle / 100.0
    dist = half - np.abs(z - 1.0)
    entry = _last_entry_time(tw, dist >= 0, dist)
    settling = entry - t_step if math.isfinite(entry) else math.nan
    k = int(np.argmax(z))
    over = max(0.0, float(z[k] - 1.0)) * 100.0
    under = max(0.0, float(-z.min())) * 100.0
    return StepInfo(rise_time_s=float(rise), settling_time_s=float(settling),
                    overshoot_pct=over, undershoot_pct=under, peak=float(yw[k]),
                    peak_time_s=float(tw[k] - t_step), initial=initial, final=final,
                    t_step=t_step, params={"settle_pct": settle, "rise_pct": (r0, r1)},
                    time_s=tw, signal=yw)
