"""Recorded stimuli: a run's θ*(t) and load torque T_L(t) replayed from a file.

A lab replays the trajectory and the load measured on its own machine instead of the
paper's sine: ``Case(label, RecordedReference.from_file(path), recorded_load(path))``,
or every case of an experiment at once with :func:`with_stimulus`. The files (CSV,
MDF4) and their checks are :mod:`hil.plan.stimulus_files`'; docs/writing-test-cases.md,
§8 is the user's page.

**Interpolation.** θ* is linear between the file's samples (``np.interp``) at the
period starts k·Ts where the bench samples it; a period start on a file time (within
:data:`TIME_SNAP_S`) takes that row's value exactly, so a file of the samples of a
function reference at the period starts runs exactly as that function. The load becomes
a :class:`~plant_rt.load.LoadTable` of the file's points, which the plant interpolates
linearly at every RK4 stage, as any load table. Neither is ever extrapolated: the file
must cover the run's period starts 0 … (N − 1)·Ts (the plant holds the last torque over
the final period, as every load table does).

**Identity.** A plan is cached and keyed by its repr (hil/session/campaign.py): a
recorded reference prints as the SHA-256 of its samples and compares by them — never by
the file's path — so the same samples from a copy, or from MDF4 instead of CSV, are the
same run, and a file changed in one sample is another.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from plant_rt.errors import ConfigError
from plant_rt.load import LoadTable
from plant_rt.params import PlantConfig

from hil.plan.stimulus_files import (LOAD, THETA_REF, TIME_SNAP_S, StimulusColumn,
                                     read_stimulus)

__all__ = ["RecordedReference", "recorded_load", "with_stimulus", "read_stimulus",
           "TIME_SNAP_S"]


def samples_sha256(times_s: tuple, values: tuple) -> str:
    """SHA-256 over the samples as little-endian float64 (the count first): the same
    numbers on any machine, whatever file or format they came from, give the same
    digest."""
    h = hashlib.sha256()
    h.update(len(times_s).to_bytes(8, "little"))
    h.update(np.asarray(times_s, dtype="<f8").tobytes())
    h.update(np.asarray(values, dtype="<f8").tobytes())
    return h.hexdigest()


@dataclass(frozen=True)
class RecordedReference:
    """θ*(t) through recorded samples (electrical rad), linear between them.

    ``times_s``/``theta_ref_rad``: the samples (tuples of floats; arrays given are
    converted); ``sha256``: computed from them, the reference's printed identity;
    ``origin``: the file column they came from, for the errors and ``describe()`` only
    (it takes no part in ==, hash or repr).
    """

    times_s: tuple = field(repr=False)
    theta_ref_rad: tuple = field(repr=False)
    sha256: str = field(init=False)
    origin: StimulusColumn | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        t = tuple(float(x) for x in np.asarray(self.times_s, dtype=np.float64).ravel())
        v = tuple(float(x) for x in np.asarray(self.theta_ref_rad, dtype=np.float64).ravel())
        o = type(self).__name__
        if len(t) != len(v) or len(t) < 2:
            raise ConfigError(f"{o}: times_s and theta_ref_rad must be of equal length, at "
                              f"least 2 (got {len(t)} and {len(v)})")
        ta, va = np.asarray(t), np.asarray(v)
        for name, arr in (("times_s", ta), ("theta_ref_rad", va)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ConfigError(f"{o}.{name}[{bad[0]}] = {float(arr[bad[0]])!r} is not "
                                  "finite")
        back = np.flatnonzero(np.diff(ta) <= 0)
        if back.size:
            i = int(back[0]) + 1
            raise ConfigError(f"{o}.times_s[{i}] = {t[i]!r} s must be > times_s[{i - 1}] "
                              f"= {t[i - 1]!r} s (strictly increasing)")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "theta_ref_rad", v)
        object.__setattr__(self, "sha256", samples_sha256(t, v))

    @classmethod
    def from_file(cls, path, *, duration_s: float | None = None,
                  ts_s: float | None = None) -> "RecordedReference":
        """The ``theta_ref_rad`` column of a stimulus file; with ``duration_s``, also
        checked to cover a run that long (period ``ts_s``, default the plant's)."""
        col = read_stimulus(path).column(THETA_REF)
        if duration_s is not None:
            col.check_covers(duration_s, _ts(ts_s))
        return cls(col.times_s, col.values, origin=col)

    def values(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        flat = t.ravel()
        xp, fp = np.asarray(self.times_s), np.asarray(self.theta_ref_rad)
        if flat.size:
            lo, hi = float(flat.min()), float(flat.max())
            if lo < xp[0] - TIME_SNAP_S or hi > xp[-1] + TIME_SNAP_S:
                raise ConfigError(self._not_covered(lo, hi))
        out = np.interp(flat, xp, fp)
        # a time within TIME_SNAP_S of a sample's is that sample's (np.interp gives the
        # exact value only on the very same float)
        j = np.clip(np.searchsorted(xp, flat), 1, len(xp) - 1)
        j = np.where(flat - xp[j - 1] <= xp[j] - flat, j - 1, j)
        on = np.abs(flat - xp[j]) <= TIME_SNAP_S
        out[on] = fp[j[on]]
        return out.reshape(t.shape)

    def _not_covered(self, lo: float, hi: float) -> str:
        need = f"the run takes θ* at t = {lo:.6g} … {hi:.6g} s (its period starts)"
        if self.origin is None:
            return (f"{type(self).__name__}: {need}; the samples cover "
                    f"t = {self.times_s[0]:.6g} … {self.times_s[-1]:.6g} s")
        i = 0 if lo < self.times_s[0] - TIME_SNAP_S else len(self.times_s) - 1
        return (f"{self.origin.where(i)}: does not cover the run: {need}; "
                f"{self.origin.span_text()}")

    def describe(self) -> str:
        src = f" from {Path(self.origin.path).name}" if self.origin is not None else ""
        return (f"θ* recorded{src}: {len(self.times_s)} samples, t = {self.times_s[0]:g} … "
                f"{self.times_s[-1]:g} s, linear between (sha256 {self.sha256[:12]})")


def _ts(ts_s: float | None) -> float:
    return PlantConfig().ts_s if ts_s is None else float(ts_s)


def _load_table(col: StimulusColumn) -> LoadTable:
    """The file's points as a LoadTable; a point LoadTable refuses (its own checks: a
    torque beyond ±1000 N·m, …) is named by file, column and row."""
    try:
        return LoadTable(col.times_s, col.values)
    except ConfigError as err:
        for i, (t, q) in enumerate(zip(col.times_s, col.values)):
            try:
                LoadTable((t,), (q,))
            except ConfigError as one:       # "LoadTable.torques_nm[0] = 2000.0 N·m is …"
                why = re.sub(r"^LoadTable\.\w+\[0\] = ", "", str(one))
                raise ConfigError(f"{col.where(i)}: {why} (a load table's limit)") from None
        raise ConfigError(f"{col.path}: {col.label}: {err}") from None


def recorded_load(path, *, duration_s: float | None = None,
                  ts_s: float | None = None) -> LoadTable:
    """The ``load_nm`` column of a stimulus file as the LoadTable of its points; with
    ``duration_s``, also checked to cover a run that long (period ``ts_s``, default the
    plant's). Without it nothing stops a short file: the table holds its last torque."""
    col = read_stimulus(path).column(LOAD)
    if duration_s is not None:
        col.check_covers(duration_s, _ts(ts_s))
    return _load_table(col)


def with_stimulus(exp, path, *, ts_s: float | None = None):
    """``exp`` with every case's reference and/or load replaced by the file's columns
    (whichever it has), each checked to cover ``exp.duration_s``; the paper's values are
    dropped (they are not of this stimulus) and the figure and summary name the file.

    Give it an id of its own to register it: ``register(replace(with_stimulus(E1,
    "lab.csv"), id="LAB1"))``, then ``hil run LAB1 --experiments that_file.py``."""
    stim = read_stimulus(path)
    ts = _ts(ts_s)
    ref = load = None
    if THETA_REF in stim.columns:
        col = stim.columns[THETA_REF]
        col.check_covers(exp.duration_s, ts)
        ref = RecordedReference(col.times_s, col.values, origin=col)
    if LOAD in stim.columns:
        col = stim.columns[LOAD]
        col.check_covers(exp.duration_s, ts)
        load = _load_table(col)
    cases = tuple(replace(c, reference=c.reference if ref is None else ref,
                          load=c.load if load is None else load) for c in exp.cases)
    what = " and ".join(w for w, x in (("θ*", ref), ("the load", load)) if x is not None)
    name = Path(path).name
    return replace(exp, cases=cases, paper=(),
                   figure=f"not in the paper: {exp.id} with {what} from {name}",
                   summary=f"{exp.summary}; {what} recorded, from {name}")
