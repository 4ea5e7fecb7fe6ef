"""Which plots a page has, from run records: :mod:`reports.svg` draws them.

A :class:`Figure` carries its SVG as :class:`markupsafe.Markup`, the one place where
markup made outside the templates enters a page. That is sound because svg.py escapes
every piece of text it writes (titles, legend names, axis and tick labels, category
labels, colours, dash patterns) and formats every number itself; the captions stay
plain text and are escaped by the templates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from markupsafe import Markup

from reports import model, svg
from reports.hints import Hints

#: dash patterns of the curves of one run key logged by several sessions / workers
ORIGIN_DASHES = (None, "6 3", "2 2", "8 3 2 3", "4 4")
#: the DUT's measured loop time, drawn beside the F2812 model's in the same colour
DUT_DASH = "2 2"


@dataclass(frozen=True)
class Figure:
    caption: str
    svg: Markup


def figure(caption: str, svg_text: str) -> Figure:
    return Figure(caption, Markup(svg_text))   # safe: svg.py escapes all its text


@dataclass(frozen=True)
class Plots:
    """The figures of one block; ``compact`` stacks them in one column."""

    figures: list
    compact: bool = False


def _labels_for(runs: list) -> dict:
    out, seen = {}, {}
    dup = model.duplicate_keys(runs)
    for r in runs:
        lab = model.run_label(r)
        if model.run_key(r) in dup:
            lab = f"{lab} [{model.origin(r)}]"
        seen[lab] = seen.get(lab, 0) + 1
        if seen[lab] > 1:
            lab = f"{lab} #{seen[lab]}"
        if not r.complete:
            lab += " (INCOMPLETE)"
        out[id(r)] = lab
    return out


#: injected plant faults (the run's /faults topic) and the DUT's fault state, as bands
FAULT_COLOUR = "#d62728"
DUT_FAULT_COLOUR = "#ff7f0e"


def fault_bands(run, panel_series: list) -> list:
    """Bands over the y range of ``panel_series``: each injected fault of ``run`` from
    its onset to its end, and the DUT's fault state from its first faulty answer on."""
    ys = [np.asarray(s.y, dtype=float) for s in panel_series]
    ys = [y[np.isfinite(y)] for y in ys]
    ys = [y for y in ys if y.size]
    t = run.data.get("time_s")
    if not ys or t is None or not len(t):
        return []
    lo, hi = min(float(y.min()) for y in ys), max(float(y.max()) for y in ys)
    t_end = float(t[-1])
    bands = []
    for f in getattr(run, "faults", ()) or ():
        if f.get("onset_s") is None:
            continue
        x = [f["onset_s"], f["end_s"] if f.get("end_s") is not None else t_end]
        bands.append(svg.Band(f"fault {f.get('index', '')}: {f.get('name', '')}", x,
                              [lo, lo], [hi, hi], FAULT_COLOUR))
    code = run.data.get("dut_fault")
    if code is not None and np.any(np.nan_to_num(code) > 0):
        k = int(np.argmax(np.nan_to_num(code) > 0))
        bands.append(svg.Band("DUT fault state", [float(t[k]), t_end], [lo, lo], [hi, hi],
                              DUT_FAULT_COLOUR))
    return bands


def time_plots(runs: list, case: str, hints: Hints, max_points: int = 1500,
               compact: bool = False) -> Plots | None:
    """θ*/θ/error, ω (+ load), i_q/i_d, horizon P, loop time and its histogram; only
    the first in ``compact`` form. None when no run logged per-period data."""
    runs = [r for r in runs if model.has_periods(r)]
    if not runs:
        return None
    col = hints.colours([(id(r), model.controller(r)) for r in runs])
    lab = _labels_for(runs)
    longest = max(runs, key=lambda r: len(r.data["time_s"]))
    figs = []

    def series(name, dash=None, width=1.2, step=False):
        out = []
        for r in runs:
            sd = model.series(r, name)
            if sd is not None:
                out.append(svg.Series(lab[id(r)], sd[0], sd[1], col[id(r)], step=step,
                                      dash=dash, width=width))
        return out

    pos = []
    ref = model.series(longest, "theta_ref_rad")
    if ref is not None:
        pos.append(svg.Series("θ* (reference)", ref[0], ref[1], "#000000", dash="5 3",
                              width=1.6))
    pos += series("theta_rad")
    err = [svg.Series(lab[id(r)], e[0], e[1], col[id(r)]) for r in runs
           if (e := model.position_error(r)) is not None]
    faulted = len(runs) == 1 and (getattr(runs[0], "faults", None)
                                  or np.any(np.nan_to_num(runs[0].data.get("dut_fault",
                                                                          [0])) > 0))
    figs.append(figure(f"{case}: position θ*, θ and error θ* − θ (electrical)"
                       + ("; injected faults and the DUT's fault state shaded" if faulted
                          else ""), svg.line_plot(
        [svg.Panel(pos, "θ", "rad", bands=fault_bands(runs[0], pos) if faulted else []),
         svg.Panel(err, "θ* − θ", "rad", height=150)],
        title=f"position {case}", max_points=max_points)))
    if compact:
        return Plots(figs, compact=True)
    speed = series("omega_rad_s")
    panels = [svg.Panel(speed, "ω", "rad/s")]
    load = model.series(longest, "load_nm")
    if load is not None and np.nanmax(np.abs(load[1])) > 0:
        panels.append(svg.Panel([svg.Series("load T_L", load[0], load[1], "#555555",
                                            step=True)], "T_L", "N·m", height=90))
    figs.append(figure(f"{case}: speed ω (electrical)"
                       + (" and load torque" if len(panels) > 1 else ""),
                       svg.line_plot(panels, title=f"speed {case}", max_points=max_points)))
    iq, idd = series("i_q_a", width=1.0), series("i_d_a", width=1.0)
    if iq or idd:
        figs.append(figure(f"{case}: currents i_q (top) and i_d (bottom)", svg.line_plot(
            [svg.Panel(iq, "i_q", "A", bands=fault_bands(runs[0], iq) if faulted else []),
             svg.Panel(idd, "i_d", "A", height=150)],
            title=f"currents {case}", max_points=max_points)))
    hor = series("horizon", step=True, width=1.6)
    if hor:
        figs.append(figure(f"{case}: prediction horizon P", svg.step_plot(
            hor, ylabel="P", yunit="", title=f"horizon {case}", max_points=max_points)))
    lt = series("f2812_model_us", step=True, width=1.4)
    dut = [svg.Series(lab[id(r)] + " DUT", sd[0], sd[1], col[id(r)], dash=DUT_DASH, width=0.9)
           for r in runs if (sd := model.series(r, "loop_time_dut_us")) is not None]
    if lt or dut:
        for s in lt:
            s.name += " F2812 model"
        figs.append(figure(f"{case}: loop time per period (Ts = 100 µs)", svg.line_plot(
            svg.Panel(lt + dut, "loop time", "µs"), title=f"loop time {case}",
            max_points=max_points)))
        hist = [(s.name, s.y) for s in lt + dut]
        figs.append(figure(f"{case}: loop-time histogram", svg.histogram(
            hist, title=f"loop time histogram {case}", xlabel="loop time", xunit="µs",
            colors={s.name: s.color for s in lt + dut},
            dashes={s.name: s.dash for s in dut}, bins=50)))
    resp = series("response_us", width=0.9)
    if resp:
        figs.append(figure(f"{case}: link response time", svg.line_plot(
            svg.Panel(resp, "response", "µs"), title=f"link response {case}",
            max_points=max_points)))
    for r in runs:
        figs += capture_figures(r, lab[id(r)], col[id(r)], case)
    return Plots(figs)


def capture_figures(run, label: str, colour: str, case: str) -> list:
    """One zoomed figure per triggered capture of ``run`` (its ``/capture`` messages):
    currents, position and the switching state at full rate around the trigger, the
    trigger period shaded."""
    out = []
    for c in getattr(run, "captures", ()) or ():
        cols = c.get("columns") or {}
        ts, k0 = float(c.get("ts_s") or 0.0), int(c.get("k0", 0))
        n = len(cols.get("time_s") or ())
        if not n or not ts:
            continue
        t = (k0 + np.arange(n)) * ts

        def arr(name):
            return np.array([np.nan if v is None else v for v in cols.get(name, [None] * n)],
                            dtype=float)

        tk = float(c.get("trigger_period", k0)) * ts
        i_panel = [svg.Series(f"{label} i_q", t, arr("i_q_a"), colour),
                   svg.Series(f"{label} i_d", t, arr("i_d_a"), colour, dash="4 2")]
        pos = [svg.Series("θ*", t, arr("theta_ref_rad"), "#000000", dash="5 3"),
               svg.Series(f"{label} θ", t, arr("theta_rad"), colour)]
        states = [svg.Series(f"{label} applied state", t, arr("applied_state"), colour,
                             step=True)]

        def trigger_band(series):
            ys = np.concatenate([np.asarray(s.y, dtype=float) for s in series])
            ys = ys[np.isfinite(ys)]
            lo, hi = (float(ys.min()), float(ys.max())) if ys.size else (0.0, 1.0)
            return [svg.Band("trigger period", [tk, tk + ts], [lo, lo], [hi, hi],
                             FAULT_COLOUR)]

        out.append(figure(
            f"{case}: capture “{c.get('name', '')}” — {c.get('trigger', '')} at period "
            f"{c.get('trigger_period')}, {c.get('pre_s', 0) * 1e3:g} ms before to "
            f"{c.get('post_s', 0) * 1e3:g} ms after, every period",
            svg.line_plot([svg.Panel(i_panel, "i", "A", bands=trigger_band(i_panel)),
                           svg.Panel(pos, "θ", "rad", height=120),
                           svg.Panel(states, "state", "", height=90)],
                          title=f"capture {c.get('name', '')}", max_points=4000)))
    return out


@dataclass(frozen=True)
class Curves:
    """One set of runs drawn as its own curve per controller: ``suffix`` ends the
    legend name, ``dash`` the line style (sessions of a merged report, sides A/B)."""

    suffix: str
    runs: list
    dash: str | None = None


def by_origin(case_runs: list) -> list[Curves]:
    """One curve per session / worker where a run key was logged more than once."""
    if not model.duplicate_keys(case_runs):
        return [Curves("", case_runs, ORIGIN_DASHES[0])]
    origins = sorted({model.origin(r) for r in case_runs})
    return [Curves(f" [{o}]", [r for r in case_runs if model.origin(r) == o],
                   ORIGIN_DASHES[i % len(ORIGIN_DASHES)]) for i, o in enumerate(origins)]


def sweep_plots(exp: str, runs: list, hints: Hints, curves=by_origin,
                caption_suffix: str = "") -> Plots | None:
    """One figure per case, x axis and sweep metric: each controller's metric over the
    sweep points, drawn once per :class:`Curves` that ``curves(case_runs)`` gives.
    None when no run has any of the sweep metrics (runs incomplete?)."""
    runs = hints.sort_runs(runs)
    metrics = hints.sweep_metrics(exp, runs)
    if not metrics:
        return None
    figs = []
    for case in dict.fromkeys(model.case(r) for r in runs):
        cr = [r for r in runs if model.case(r) == case]
        ctrls = hints.sort_controllers(model.controller(r) for r in cr)
        col = hints.colours((c, c) for c in ctrls)
        sets = curves(cr)
        for axis, pts, xs in model.sweep_groups(cr):
            numeric = not isinstance(xs[0], str)
            logx = bool(numeric and min(xs) > 0 and max(xs) / min(xs) > 20)
            for metric in metrics:
                ser = []
                for c in ctrls:
                    for cs in sets:
                        ys = model.sweep_values(cs.runs, c, pts, metric)
                        if any(math.isfinite(y) for y in ys):
                            ser.append(svg.Series(c + cs.suffix, xs, ys, col[c],
                                                  dash=cs.dash))
                if not ser:
                    continue
                cap = f"{exp} {case}: {metric} vs {axis}"
                figs.append(figure(cap + caption_suffix, svg.sweep_plot(
                    xs, ser, title=cap + caption_suffix, xlabel=axis, ylabel=metric,
                    yunit=hints.unit(metric), logx=logx)))
    return Plots(figs)


@dataclass(frozen=True)
class Side:
    """How one side of an overlay is drawn."""

    label: str
    rec: object
    colour: str
    dash: str | None
    width: float


def overlay(title: str, caption: str, sides: list[Side], max_points: int = 1200) -> \
        Figure | None:
    """θ error, speed and horizon of the same run on several sides, overlaid."""
    panels = []
    for name, ylabel, unit, step, height in (("theta_err", "θ* − θ", "rad", False, 150),
                                             ("omega_rad_s", "ω", "rad/s", False, 150),
                                             ("horizon", "P", "", True, 110)):
        ser = []
        for s in sides:
            xy = (model.position_error(s.rec) if name == "theta_err"
                  else model.series(s.rec, name))
            if xy is not None:
                ser.append(svg.Series(s.label, xy[0], xy[1], s.colour, step=step,
                                      dash=s.dash, width=s.width))
        if ser:
            panels.append(svg.Panel(ser, ylabel, unit, height=height))
    if not panels:
        return None
    return figure(caption, svg.line_plot(panels, title=title, max_points=max_points))


__all__ = ["Figure", "Plots", "Curves", "Side", "ORIGIN_DASHES", "figure", "time_plots",
           "sweep_plots", "by_origin", "overlay"]
