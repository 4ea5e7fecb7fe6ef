"""The ``signals`` fixture: signal assertions as measurements (part of the ``hil`` plugin).

Each method runs one check of :mod:`hil.run.signals` on a run's samples and records its
figure with the ``measure`` fixture, so it is a Measurement like every other: its
limit comes from the thresholds file (``[E2."in_band_fraction[load step]".aave]
min = 0.95``), or it is INFO with ``info=True``; it goes into the run's MCAP log with
its plot (``attachment=``: the signal and its band, at most 600 points, drawn by the
report when the measurement fails) and the check's parameters and figures in its note.

    def test_recovers_after_the_load_step(runs, signals):
        r = runs.get(controller="aave", case="+")
        d = r.data
        m = signals.in_band("in_band_fraction[load step]", d["time_s"], d["theta_rad"],
                            d["theta_ref_rad"], abs_tol=1.1, time_tol_s=0.0044,
                            window=(0.3, 0.8), experiment="E2", controller="aave", run=r,
                            label="θ", signal_unit="rad")
        assert m.passed, m.describe()

Every method takes ``name`` (the measurement, i.e. the thresholds key's metric), the
samples, the check's parameters (keywords, in the signal's unit and seconds), and
``experiment``, ``controller``, ``run``, ``info``, ``note``, ``label`` (the signal's
name on the plot) and ``signal_unit``. The figure's unit is the check's (a share of
time has none, times are s, overshoot %); a thresholds entry in another unit is an
error, not a silent rescaling. The method returns the Measurement; the test asserts
on ``.passed``.
"""

from __future__ import annotations

import pytest

from plant_rt.errors import ConfigError

#: figure of :func:`hil.run.signals.step_info` → its unit
STEP_FIGURES = {"overshoot_pct": "%", "settling_time_s": "s", "rise_time_s": "s",
                "undershoot_pct": "%", "peak_time_s": "s"}


def _sig():
    """hil.run.signals, imported when a check runs (the plugin loads in every pytest run:
    numpy only when needed)."""
    from hil.run import signals
    return signals


class Signals:
    """What the ``signals`` fixture gives a test (see the module docstring)."""

    def __init__(self, request):
        self._request = request

    # ------------------------------------------------------------ recording

    def _record(self, name, value, unit, payload, description, *, experiment,
                controller, run, info, note):
        measure = self._request.getfixturevalue("measure")
        session = self._request.getfixturevalue("hil_session")
        thr = session.thresholds.get((experiment, name, controller))
        if thr is not None and thr.unit != unit:
            raise ConfigError(
                f"signals: [{experiment}.\"{name}\".{controller}] has unit {thr.unit!r} in "
                f"{session.settings.thresholds}, but the check gives {unit!r}: write the "
                "limit in the check's unit")
        text = "; ".join(x for x in (note, description) if x)
        return measure(name, value, experiment=experiment, controller=controller, run=run,
                       unit=unit, note=text, info=info, attachment=payload)

    def _band(self, name, result, *, label, signal_unit, **kw):
        payload = result.plot_data(label=label, unit=signal_unit)
        return self._record(name, result.value, result.unit, payload, result.describe(),
                            **kw)

    # ------------------------------------------------------------ band checks

    def in_band(self, name, t, y, reference, *, experiment, controller="", run=None,
                abs_tol=0.0, rel_tol=0.0, time_tol_s=0.0, window=None, label="",
                signal_unit="", info=False, note=""):
        """Share of time (0 … 1) ``y`` is in the band around ``reference``
        (:func:`hil.run.signals.in_band`)."""
        r = _sig().in_band(t, y, reference, abs_tol=abs_tol, rel_tol=rel_tol,
                        time_tol_s=time_tol_s, window=window)
        return self._band(name, r, label=label, signal_unit=signal_unit,
                          experiment=experiment, controller=controller, run=run, info=info,
                          note=note)

    def constant_within(self, name, t, y, *, window, tol, experiment, controller="",
                        run=None, at_value=None, label="", signal_unit="", info=False,
                        note=""):
        """Share of the window (0 … 1) ``y`` stays within ±tol of ``at_value`` (default
        its mean over the window) (:func:`hil.run.signals.constant_within`)."""
        r = _sig().constant_within(t, y, window, tol, at_value=at_value)
        return self._band(name, r, label=label, signal_unit=signal_unit,
                          experiment=experiment, controller=controller, run=run, info=info,
                          note=note)

    def settles_within(self, name, t, y, target, *, tol, experiment, controller="",
                       run=None, t_from=None, label="", signal_unit="", info=False,
                       note=""):
        """Time (s) after ``t_from`` from which ``y`` stays within ±tol of ``target``;
        NaN (fails any limit) when it never does (:func:`hil.run.signals.settles_within`)."""
        r = _sig().settles_within(t, y, target, tol, t_from=t_from)
        return self._band(name, r, label=label, signal_unit=signal_unit,
                          experiment=experiment, controller=controller, run=run, info=info,
                          note=note)

    def follows(self, name, t, y, reference, *, max_lag_s, tol, experiment, controller="",
                run=None, window=None, figure="lag_s", label="", signal_unit="",
                info=False, note=""):
        """``figure="lag_s"``: the lag (s) that best aligns ``y`` with ``reference``;
        ``figure="fraction"``: the share of time within ±tol of the reference delayed by
        that lag (:func:`hil.run.signals.follows`)."""
        if figure not in ("lag_s", "fraction"):
            raise ConfigError(f"signals.follows(figure={figure!r}): choose 'lag_s' or "
                              "'fraction'")
        r = _sig().follows(t, y, reference, max_lag_s=max_lag_s, tol=tol, window=window)
        payload = r.plot_data(label=label, unit=signal_unit)
        value, unit = (r.value, "s") if figure == "lag_s" else (r.fraction, "")
        payload.update(figure=figure, value=float(value))
        return self._record(name, value, unit, payload, r.describe(), experiment=experiment,
                            controller=controller, run=run, info=info, note=note)

    # ------------------------------------------------------------ step information

    def step(self, name, t, y, *, figure, initial, final, t_step, experiment,
             controller="", run=None, settle_pct=2.0, rise_pct=(10.0, 90.0), label="",
             signal_unit="", info=False, note=""):
        """One figure of :func:`hil.run.signals.step_info` — ``overshoot_pct`` (%),
        ``settling_time_s``, ``rise_time_s``, ``peak_time_s`` (s from ``t_step``) or
        ``undershoot_pct`` — with the step plot (the response and its settling band)."""
        if figure not in STEP_FIGURES:
            raise ConfigError(f"signals.step(figure={figure!r}): choose one of "
                              f"{', '.join(STEP_FIGURES)}")
        s = _sig().step_info(t, y, initial, final, t_step, settle_pct=settle_pct,
                          rise_pct=rise_pct)
        payload = s.plot_data(label=label, unit=signal_unit, figure=figure)
        return self._record(name, s.figures[figure], STEP_FIGURES[figure], payload,
                            s.describe(), experiment=experiment, controller=controller,
                            run=run, info=info, note=note)

    def overshoot(self, name, t, y, **kw):
        """:meth:`step` with ``figure="overshoot_pct"``."""
        return self.step(name, t, y, figure="overshoot_pct", **kw)

    def settling_time(self, name, t, y, **kw):
        """:meth:`step` with ``figure="settling_time_s"``."""
        return self.step(name, t, y, figure="settling_time_s", **kw)

    def rise_time(self, name, t, y, **kw):
        """:meth:`step` with ``figure="rise_time_s"``."""
        return self.step(name, t, y, figure="rise_time_s", **kw)


@pytest.fixture
def signals(request) -> Signals:
    """Signal assertions recorded as measurements (``hil.pytest_plugin.signals.Signals``)."""
    return Signals(request)
