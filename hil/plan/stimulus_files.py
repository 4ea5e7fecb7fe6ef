"""Stimulus files: θ*(t) and T_L(t) as a lab recorded them, read strictly (CSV, MDF4).

The format is the bench's own export format (``hil export``), so a logged run can be
replayed as it is; docs/writing-test-cases.md, §8 says it for users.

**CSV** — UTF-8 (a BOM is fine), comma-separated, one header line, then one line per
sample. The header names the columns: ``time_s`` and at least one of ``theta_ref_rad``
(θ*, **electrical** rad) and ``load_nm`` (load torque, N·m). A title may carry its unit
in brackets, ``time_s [s],theta_ref_rad [rad],load_nm [N·m]`` (what ``hil export
--format csv`` writes); a unit given must be the column's. Other columns are ignored
(an exported run has many), every cell of the columns used must be a plain decimal
number. **MDF4** — channels named ``theta_ref_rad`` and/or ``load_nm``, each timed by
the master channel of its group (a time master, unit ``s``); a channel's unit, when the
file sets one, must be the name's (``rad``, ``N·m``). Both: the times are the run's
(t = 0 is the run's start), ≥ 0, strictly increasing, at least two samples, every value
finite.

Every problem is one :class:`ConfigError` naming the file, the column (channel) and the
row: the 1-based line of the CSV file (line 1 is the header), or the 0-based sample
index of the MDF4 channel. What the samples mean for a run (interpolation, coverage of
its duration) is :mod:`hil.plan.recorded_stimuli`'s.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plant_rt.errors import ConfigError

TIME = "time_s"
THETA_REF = "theta_ref_rad"
LOAD = "load_nm"
STIMULI = (THETA_REF, LOAD)
#: the units a title or a channel may give each column (none given: the name says it)
UNITS = {TIME: ("s",), THETA_REF: ("rad",),
         LOAD: ("N·m", "N⋅m", "Nm", "N m", "N*m", "N.m")}
_UNIT_WORDS = {TIME: "seconds", THETA_REF: "electrical radians",
               LOAD: "newton-metres"}
CSV_SUFFIXES = (".csv",)
MDF_SUFFIXES = (".mf4", ".mdf")
#: a period start this close to a file time is that time: 0.0003 written in a file is
#: not 3 × 1e-4 computed in binary (they differ by an ulp), and the run must still take
#: that row's value exactly, and count it as covered
TIME_SNAP_S = 1e-12

#: a plain decimal number, as ``repr(float)`` writes one (no ``1_000``, ``0x1p3``, ``nan``)
_NUMBER = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
#: ``name`` or ``name [unit]``
_TITLE = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[([^\]]*)\])?")


def _g(x: float) -> str:
    return f"{x:.6g}"


@dataclass(frozen=True)
class StimulusColumn:
    """One stimulus of a file: its samples and where each came from (for the errors).

    ``rows``: where each sample is, the CSV line number (1-based) or the MDF4 sample
    index (0-based); ``label``: "column theta_ref_rad" or "channel theta_ref_rad
    (group 0)". The samples are tuples of floats, so that what holds them hashes and
    prints by content.
    """

    path: str
    name: str
    label: str
    times_s: tuple
    values: tuple
    rows: tuple = field(repr=False)
    row_word: str = "line"

    def where(self, i: int) -> str:
        """``lab.csv: column theta_ref_rad, line 17`` for sample ``i``."""
        return f"{self.path}: {self.label}, {self.row_word} {self.rows[i]}"

    def span_text(self) -> str:
        """What the file covers, in words: its first and last time and rows."""
        t0, t1 = self.times_s[0], self.times_s[-1]
        return (f"the file covers t = {_g(t0)} … {_g(t1)} s ({_g(t1 - t0)} s long, "
                f"{self.row_word}s {self.rows[0]} … {self.rows[-1]})")

    def check_covers(self, duration_s: float, ts_s: float) -> None:
        """The run samples the stimulus at its period starts 0 … (N − 1)·Ts; the file
        must hold them all: a recorded stimulus is never extrapolated (the plant holds
        the last torque over the final period only, as every load table)."""
        n = int(round(duration_s / ts_s))
        last = (n - 1) * ts_s
        t0, t1 = self.times_s[0], self.times_s[-1]
        if t0 <= TIME_SNAP_S and t1 >= last - TIME_SNAP_S:
            return
        i = 0 if t0 > TIME_SNAP_S else len(self.times_s) - 1
        raise ConfigError(
            f"{self.where(i)}: does not cover the run: the run is {_g(duration_s)} s long "
            f"({n} periods of {_g(ts_s * 1e6)} µs) and takes {self.name} at every period "
            f"start, t = 0 … {_g(last)} s; {self.span_text()}")


@dataclass(frozen=True)
class StimulusFile:
    """What a stimulus file holds: its columns by name (``theta_ref_rad``, ``load_nm``)."""

    path: str
    columns: dict
    #: the names the file has (its header, its channels), for a missing column's error
    found: tuple = ()
    #: where those names are ("the header, line 1", "its channels")
    found_where: str = ""

    def column(self, name: str) -> StimulusColumn:
        """The column ``name``; its absence is an error naming the file and what it has."""
        if name in self.columns:
            return self.columns[name]
        hint = _near_miss(self.found, (name,))
        shown = ", ".join(self.found[:20]) + (" …" if len(self.found) > 20 else "")
        raise ConfigError(f"{self.path}: no column {name} ({self.found_where}, has: "
                          f"{shown or 'nothing'}){hint}")


def _near_miss(found, names) -> str:
    """A hint for a column that is almost one of ``names`` (another unit, mechanical)."""
    near = [f for f in found if f not in names
            and any(f.startswith(n.rsplit("_", 1)[0]) for n in names)]
    return (f"; {', '.join(near)} is not it: θ* is theta_ref_rad in electrical rad "
            "(θ = p·θ_m), the load load_nm in N·m") if near else ""


def read_stimulus(path) -> StimulusFile:
    """A stimulus file by its suffix: ``.csv`` or ``.mf4`` / ``.mdf``."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in CSV_SUFFIXES + MDF_SUFFIXES:
        raise ConfigError(f"{path}: a stimulus file is .csv or .mf4 (MDF4), not "
                          f"{suffix or 'a file without a suffix'}")
    if not p.is_file():
        raise ConfigError(f"{path}: no such stimulus file")
    return read_stimulus_csv(p) if suffix in CSV_SUFFIXES else read_stimulus_mdf(p)


# --- the checks both formats share ---------------------------------------------------

def _check_unit(path, label: str, name: str, unit: str, row: str) -> None:
    unit = unit.strip()
    if unit and unit not in UNITS[name]:
        raise ConfigError(f"{path}: {label}, {row}: the unit is {unit!r}, but {name} is "
                          f"in {UNITS[name][0]} ({_UNIT_WORDS[name]}); convert the "
                          "values: the bench never rescales them")


def _column(path, name: str, label: str, time_label: str, times, values, rows,
            row_word: str) -> StimulusColumn:
    """Check the samples of one column (times and values) and keep them as tuples."""
    t = np.asarray(times, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)

    def at(what: str, i: int) -> str:
        return f"{path}: {what}, {row_word} {rows[i]}"

    if t.size < 2:
        where = (f"only {row_word} {rows[0]}" if t.size else
                 "nothing after the header, line 1" if row_word == "line" else "none")
        raise ConfigError(f"{path}: {label}: {t.size} sample(s) ({where}); at least 2 are "
                          "needed to interpolate between them")
    for what, arr in ((time_label, t), (label, v)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ConfigError(f"{at(what, bad[0])}: {float(arr[bad[0]])!r} is not finite")
    if t[0] < 0:
        raise ConfigError(f"{at(time_label, 0)}: time {_g(t[0])} s is negative: the file's "
                          "times are the run's, which starts at t = 0")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise ConfigError(f"{at(time_label, i)}: time {float(t[i])!r} s does not increase "
                          f"({row_word} {rows[i - 1]} before it has {float(t[i - 1])!r} s): "
                          "times must increase strictly")
    return StimulusColumn(str(path), name, label, tuple(t.tolist()), tuple(v.tolist()),
                          tuple(rows), row_word)


# --- CSV -------------------------------------------------------------------------------

def _cell(path, name: str, line: int, text: str) -> float:
    s = text.strip()
    where = f"{path}: column {name}, line {line}"
    if not s:
        raise ConfigError(f"{where}: the cell is empty")
    if _NOT_FINITE.fullmatch(s):
        raise ConfigError(f"{where}: {s!r} is not finite")
    if not _NUMBER.fullmatch(s):
        raise ConfigError(f"{where}: {text!r} is not a number")
    value = float(s)
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {s!r} is not finite (beyond float64's range)")
    return value


def _header(path, titles: list[str]) -> dict:
    """Column name → its index, the units checked; duplicates are errors."""
    where = {}
    for k, title in enumerate(titles):
        m = _TITLE.fullmatch(title.strip())
        if not m or m.group(1) not in UNITS:
            continue
        name = m.group(1)
        if name in where:
            raise ConfigError(f"{path}: column {name}, line 1 (the header): given twice "
                              f"(columns {where[name] + 1} and {k + 1})")
        _check_unit(path, f"column {title.strip()}", name, m.group(2) or "",
                    "line 1 (the header)")
        where[name] = k
    return where


def read_stimulus_csv(path) -> StimulusFile:
    """A CSV stimulus file (the format: this module's docstring)."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        line = Path(path).read_bytes()[:err.start].count(b"\n") + 1
        raise ConfigError(f"{path}: line {line}: not UTF-8 text ({err.reason})") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read it ({err.strerror or err})") from None
    reader = csv.reader(io.StringIO(text))
    try:
        titles = next(reader, None)
        if not titles:
            raise ConfigError(f"{path}: line 1: no header (time_s, theta_ref_rad and/or "
                              "load_nm)")
        found = tuple(t.strip() for t in titles)
        index = _header(path, titles)
        present = [n for n in STIMULI if n in index]
        if TIME not in index or not present:
            semicolon = ("; the header is one column: separate the columns with commas, "
                         "not semicolons") if len(titles) == 1 and ";" in titles[0] else ""
            missing = TIME if TIME not in index else "theta_ref_rad or load_nm"
            raise ConfigError(f"{path}: line 1 (the header): no column {missing} "
                              f"(it has: {', '.join(found)}){semicolon}"
                              f"{_near_miss(found, STIMULI)}")
        times, lines = [], []
        values = {n: [] for n in present}
        blank = None
        for row in reader:
            line = reader.line_num
            if not row or (len(row) == 1 and not row[0].strip()):
                blank = blank or line
                continue
            if blank is not None:
                raise ConfigError(f"{path}: line {blank}: an empty line within the data "
                                  f"(line {line} follows it)")
            if len(row) != len(titles):
                short = (f"column {found[len(row)]} (column {len(row) + 1}) is missing"
                         if len(row) < len(titles) else
                         f"the header (line 1) has only {len(titles)} columns")
                raise ConfigError(f"{path}: line {line}: {len(row)} cell(s): {short}")
            times.append(_cell(path, TIME, line, row[index[TIME]]))
            for n in present:
                values[n].append(_cell(path, n, line, row[index[n]]))
            lines.append(line)
    except csv.Error as err:
        raise ConfigError(f"{path}: line {reader.line_num}: not CSV ({err})") from None
    columns = {n: _column(path, n, f"column {n}", f"column {TIME}", times, values[n],
                          lines, "line") for n in present}
    return StimulusFile(str(path), columns, found, "the header, line 1")


def write_stimulus_csv(path, time_s, *, theta_ref_rad=None, load_nm=None) -> Path:
    """A stimulus file the readers take back bit for bit (``repr`` of every float):
    to turn a function reference, a simulation or a measurement into a file."""
    cols = [(f"{TIME} [s]", time_s)]
    if theta_ref_rad is not None:
        cols.append((f"{THETA_REF} [rad]", theta_ref_rad))
    if load_nm is not None:
        cols.append((f"{LOAD} [N·m]", load_nm))
    data = [np.asarray(v, dtype=np.float64).tolist() for _, v in cols]
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([title for title, _ in cols])
        w.writerows(zip(*([repr(x) for x in d] for d in data)))
    return Path(path)


# --- MDF4 ------------------------------------------------------------------------------

_SYNC_TIME = 1          # MDF4 cn_sync_type of a time master


def read_stimulus_mdf(path) -> StimulusFile:
    """An MDF4 stimulus file (asammdf): channels ``theta_ref_rad`` / ``load_nm``."""
    from asammdf import MDF                 # deferred: importing asammdf takes a second
    try:
        mdf = MDF(str(path))
    except Exception as err:  # noqa: BLE001 — any reason asammdf has: the file is not one
        raise ConfigError(f"{path}: not an MDF file asammdf can read "
                          f"({type(err).__name__}: {err})") from None
    try:
        names = tuple(sorted(n for n in mdf.channels_db if n))
        columns = {n: _mdf_channel(mdf, path, n) for n in STIMULI if n in mdf.channels_db}
    finally:
        mdf.close()
    if not columns:
        shown = ", ".join(names[:20]) + (" …" if len(names) > 20 else "")
        raise ConfigError(f"{path}: no channel theta_ref_rad or load_nm (its channels: "
                          f"{shown or 'none'}){_near_miss(names, STIMULI)}")
    return StimulusFile(str(path), columns, names, "its channels")


def _mdf_channel(mdf, path, name: str) -> StimulusColumn:
    places = mdf.channels_db[name]
    if len(places) > 1:
        groups = ", ".join(str(g) for g, _ in places)
        raise ConfigError(f"{path}: channel {name}, sample 0: in {len(places)} channel "
                          f"groups ({groups}); a stimulus file holds it once")
    gi, ci = places[0]
    label = f"channel {name} (group {gi})"
    group = mdf.groups[gi]
    _check_unit(path, label, name, group.channels[ci].unit or "", "unit metadata")
    mi = mdf.masters_db.get(gi)
    if mi is None:
        raise ConfigError(f"{path}: {label}: its group has no master channel (the time)")
    master = group.channels[mi]
    time_label = f"master channel {master.name} (group {gi})"
    if getattr(master, "sync_type", _SYNC_TIME) != _SYNC_TIME:
        raise ConfigError(f"{path}: {time_label}: not a time channel (sync type "
                          f"{master.sync_type}): {name} must be timed in s")
    _check_unit(path, time_label, TIME, master.unit or "", "unit metadata")
    sig = mdf.get(name, group=gi, index=ci)
    samples = np.asarray(sig.samples)
    if samples.ndim != 1 or samples.dtype.kind not in "fiu":
        raise ConfigError(f"{path}: {label}, sample 0: not a numeric channel of one value "
                          f"per sample (dtype {samples.dtype}, shape {samples.shape})")
    n = len(samples)
    return _column(path, name, label, time_label, sig.timestamps, samples, range(n),
                   "sample")
