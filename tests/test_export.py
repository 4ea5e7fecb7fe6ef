"""``hil export``: run logs → MDF4 / MAT / CSV / Parquet, read back with the same libraries.

Every column of every format must equal ``runrecord.read_run(path).data`` bit for bit
(float64, NaN where the log has none), with its unit and comment; the run's metadata
must be there; bad input is one error line and exit 2; memory must not grow with the
run's length.
"""

import csv
import dataclasses
import json
import math
import subprocess
import sys
import tracemalloc
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hil.cli import main as hil_main
from hil.plan.experiments import EXPERIMENTS
from hil.run.log_run import write_run_log
from hil.targets.model import run_once
from runrecord import BLOCK_CHANNELS, RunLog, RunLogError, read_run
from runrecord.export import FORMATS, export_run
from runrecord.export.channels import TIME, csv_header, unit_of
from runrecord.export.spool import Spool
from runrecord.measurements import Limit, Measurement
from runrecord.reader import iter_blocks
from runrecord.session_log import SessionLog

ALL_FIELDS = [n for names in BLOCK_CHANNELS.values() for n in names]
SESSION = "20260102-030405-42"
STEM = "E1_sine_nominal_aave"


@pytest.fixture(scope="module")
def runs_dir(tmp_path_factory):
    """A runs folder with one session: a real E1 log (model target, 0.2 s = 2000
    periods, one measurement) and the session log pytest would leave beside it."""
    root = tmp_path_factory.mktemp("runs")
    exp = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.2)
    r = run_once(exp, exp.cases[0], exp.points()[0], "aave")
    log = write_run_log(r, exp, root / SESSION / f"{STEM}.mcap", {"test": "test_export"})
    log.measurement(Measurement("itae_pos", r.metrics["itae_pos"], "rad·s²", Limit(high=1.0),
                                0.7771, "E1", "aave"))
    log.finish()
    SessionLog(root / SESSION / "session.mcap", {"session": SESSION}).finish({"exit": 0})
    return root


@pytest.fixture(scope="module")
def e1_log(runs_dir):
    return runs_dir / SESSION / f"{STEM}.mcap"


def synthetic_data(n, seed=0):
    """Every per-period field, awkward values included (−0.0, subnormal, huge, NaN)."""
    rng = np.random.default_rng(seed)
    data = {"time_s": np.arange(n) * 1e-4}
    for i, name in enumerate(ALL_FIELDS):
        v = rng.standard_normal(n) * 10.0 ** (i % 7 - 3)
        v[rng.random(n) < 0.05] = np.nan
        data[name] = v
    data["theta_rad"][:4] = [-0.0, 5e-324, 1.7976931348623157e308, 0.1]
    data["horizon"] = rng.integers(1, 101, n).astype(float)
    return data


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory):
    """A log of every field (link fields too, as emulated/hil runs have them): 2 550
    periods, so the writers see several chunks and a short last block."""
    path = tmp_path_factory.mktemp("syn") / "E7_sine_nominal_aave.mcap"
    log = RunLog(path, {"experiment": "E7", "controller": "aave", "target": "emulated",
                        "git_revision": "abc123", "started_utc": "2026-01-02T03:04:05+00:00"})
    log.write_blocks(synthetic_data(2550), 2550, 1e-4)
    log.event(0.1, "late", "period 1000 late")
    log.write_result({"complete": True, "periods": 2550, "metrics": {"itae_pos": 0.5,
                                                                     "undefined": None}})
    log.finish()
    return path


@pytest.fixture(scope="module")
def odd_log(tmp_path_factory):
    """Blocks as no writer of ours makes them but read_run accepts: a topic that starts
    late, a block that rewrites earlier periods, topics that disagree on the time."""
    path = tmp_path_factory.mktemp("odd") / "odd.mcap"
    log = RunLog(path, {"experiment": "X"})
    add = log._add
    add("/plant_state", 0.0, {"k0": 0, "t0_s": 0.0, "ts_s": 0.5,
                              "theta_rad": [1.0, None, 3.0], "i_d_a": [4.0, 5.0, 6.0]})
    add("/horizon", 0.0, {"k0": 0, "t0_s": 10.0, "ts_s": 1.0, "horizon": [7.0, 8.0]})
    add("/plant_state", 1.5, {"k0": 3, "t0_s": 1.5, "ts_s": 0.5, "theta_rad": [9.0, 10.0]})
    add("/reference", 2.0, {"k0": 4, "t0_s": 2.0, "ts_s": 0.5, "theta_ref_rad": [11.0, 12.0]})
    add("/plant_state", 0.5, {"k0": 1, "t0_s": 0.5, "ts_s": 0.5, "theta_rad": [2.0]})
    add("/horizon", 0.0, {"k0": 99, "t0_s": 0.0, "ts_s": 1.0, "horizon": [1.0]})  # skipped
    log.finish({"complete": True})
    return path


def _logs(request, names):
    return [request.getfixturevalue(n) for n in names]


# --- the block iterator and the spool give read_run's arrays ---------------------------

@pytest.mark.parametrize("fixture", ["e1_log", "synthetic_log", "odd_log"])
def test_spool_columns_equal_read_run(request, fixture):
    path = request.getfixturevalue(fixture)
    rec = read_run(path)
    with Spool(path) as spool:
        assert set(spool.names) == set(rec.data)
        assert spool.names[0] == TIME
        for name in spool.names:
            np.testing.assert_array_equal(spool.read(name), rec.data[name], err_msg=name)
            pieces = list(spool.column_chunks(name, 7))
            np.testing.assert_array_equal(np.concatenate(pieces), rec.data[name])
        assert spool.record.meta == rec.meta and spool.record.result == rec.result
        assert spool.record.malformed == rec.malformed and spool.record.complete == rec.complete


def test_iter_blocks_yields_the_valid_blocks_in_file_order(odd_log):
    rec = read_run(odd_log)
    got = [(topic, m["k0"]) for topic, m in iter_blocks(odd_log)]
    assert got == [("/plant_state", 0), ("/horizon", 0), ("/plant_state", 3),
                   ("/reference", 4), ("/plant_state", 1)]
    assert rec.malformed == 1                       # the block at k0 = 99
    np.testing.assert_array_equal(rec.data["theta_rad"], [1, 2, 3, 9, 10, np.nan])
    # the time: every topic's blocks laid over each other in the order they first came
    np.testing.assert_array_equal(rec.data["time_s"], [10.0, 11.0, 1.0, 1.5, 2.0, 2.5])


def test_iter_blocks_refuses_a_file_that_is_not_a_run_log(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"not an mcap file at all")
    with pytest.raises(RunLogError, match="not an MCAP run log"):
        list(iter_blocks(p))


def test_runrecord_imports_no_export_library():
    """Only a writer imports its library (numba, below runrecord, may import scipy)."""
    code = ("import sys, runrecord; before = set(sys.modules); "
            "import runrecord.export, runrecord.export.spool, reports.export; "
            "print(sorted(m for m in set(sys.modules) - before "
            "if m.split('.')[0] in ('asammdf', 'scipy', 'pyarrow', 'pandas')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_units_come_from_the_name():
    assert [unit_of(n) for n in ("time_s", "theta_rad", "omega_rad_s", "i_q_a", "load_nm",
                                 "response_us", "horizon", "late")] == \
        ["s", "rad", "rad/s", "A", "N·m", "µs", "", ""]
    assert csv_header("omega_rad_s") == "omega_rad_s [rad/s]" and csv_header("late") == "late"
    assert all(unit_of(n) or n in ("chosen_state", "applied_state", "horizon", "late",
                                   "dut_fault", "plant_faults")
               for n in ALL_FIELDS)


# --- round trips, one per format ----------------------------------------------------

def _read_mf4(path):
    mdf_mod = pytest.importorskip("asammdf")
    mdf = mdf_mod.MDF(str(path))
    try:
        cols, units, comments = {}, {}, {}
        for name in list(mdf.channels_db):
            s = mdf.get(name)
            cols[name], units[name], comments[name] = s.samples, s.unit, s.comment
            if name != TIME:
                np.testing.assert_array_equal(s.timestamps, mdf.get(TIME).samples)
        root = ET.fromstring(mdf.header.comment)
        props = {e.get("name"): e.text or "" for e in root.find("common_properties")
                 if e.tag == "e"}
        data, name, _ = mdf.extract_attachment(0)
        assert name.name == "run.json"
        doc = json.loads(bytes(data))
        return cols, units, comments, {**props, "measurements": doc["measurements"],
                                       "doc": doc}
    finally:
        mdf.close()


def _read_mat(path):
    sio = pytest.importorskip("scipy.io")
    m = sio.loadmat(str(path), simplify_cells=True)
    names = list(m["units"])

    def text(v):
        return v if isinstance(v, str) else ""
    meta = {k: text(v) for k, v in m["meta"].items()}
    return ({n: np.atleast_1d(m[n]) for n in names}, {n: text(m["units"][n]) for n in names},
            {n: text(m["comments"][n]) for n in names},
            {**meta, "measurements": json.loads(meta["measurements_json"]),
             "doc": json.loads(meta["export_json"]), "metrics": m["metrics"]})


def _read_csv(path):
    with open(path, encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    names = [h.split(" [")[0] for h in header]
    units = {n: h[len(n) + 2:-1] if " [" in h else "" for n, h in zip(names, header)}
    cols = {n: np.array([float(r[i]) if r[i] else math.nan for r in body])
            for i, n in enumerate(names)}
    return cols, units, None, None


def _read_parquet(path):
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(str(path))
    meta = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
    units = {f.name: f.metadata[b"unit"].decode() for f in table.schema}
    comments = {f.name: f.metadata[b"comment"].decode() for f in table.schema}
    assert json.loads(meta["pmsm_hil.units"]) == units
    doc = json.loads(meta["pmsm_hil.run"])
    cols = {n: table.column(n).to_numpy() for n in table.column_names}
    return cols, units, comments, {**{k: str(v or "") for k, v in doc["run"].items()},
                                   "measurements": doc["measurements"], "doc": doc}


READERS = {"mf4": _read_mf4, "mat": _read_mat, "csv": _read_csv, "parquet": _read_parquet}
LIBRARY = {"mf4": "asammdf", "mat": "scipy", "csv": None, "parquet": "pyarrow"}


@pytest.mark.parametrize("fixture", ["e1_log", "synthetic_log"])
@pytest.mark.parametrize("fmt", list(FORMATS))
def test_round_trip_every_column_exactly(request, tmp_path, fmt, fixture):
    if LIBRARY[fmt]:
        pytest.importorskip(LIBRARY[fmt])
    log = request.getfixturevalue(fixture)
    rec = read_run(log)
    out = tmp_path / f"{log.stem}{FORMATS[fmt].suffix}"
    done = export_run(log, fmt, out, chunk_rows=700)    # several chunks, a short last one
    assert done.path == out and done.periods == len(rec.data[TIME]) and done.complete
    assert not list(tmp_path.glob(".*part*")), "the temporary file was left behind"
    cols, units, comments, meta = READERS[fmt](out)
    assert list(cols)[0] == TIME and set(cols) == set(rec.data)
    for name, values in rec.data.items():
        assert cols[name].dtype == np.float64, name
        np.testing.assert_array_equal(cols[name], values, err_msg=f"{fmt} {name}")
        assert units[name] == unit_of(name), name
        if comments is not None:
            assert comments[name], f"{name} has no comment"
    if meta is not None:
        assert meta["experiment"] == rec.meta["experiment"]
        assert meta["controller"] == rec.meta["controller"]
        assert meta["git_revision"] == rec.meta["git_revision"]
        assert meta["measurements"] == rec.measurements
        assert meta["doc"]["result"]["periods"] == rec.result["periods"]


def test_csv_reads_exactly_with_pandas(tmp_path, synthetic_log):
    pd = pytest.importorskip("pandas")
    rec = read_run(synthetic_log)
    export_run(synthetic_log, "csv", tmp_path / "s.csv")
    df = pd.read_csv(tmp_path / "s.csv", **({} if pd.__version__ >= "3" else
                                            {"float_precision": "round_trip"}))
    assert list(df.columns)[:2] == ["time_s [s]", "theta_ref_rad [rad]"]
    for name, values in rec.data.items():
        np.testing.assert_array_equal(df[csv_header(name)].to_numpy(), values, err_msg=name)


def test_mat_column_is_the_element_savemat_writes(tmp_path):
    """The streamed column element equals savemat's own, byte for byte (short names
    use MAT-5's small data element format)."""
    sio = pytest.importorskip("scipy.io")
    from runrecord.export.mat import column_header
    for name in ("late", "theta_rad", "abcdefgh"):
        values = np.array([1.5, -0.0, np.nan, 2e300, 3.0])
        ours = column_header(name, len(values)) + values.tobytes()
        with open(tmp_path / "ref.mat", "wb") as fh:
            sio.savemat(fh, {name: values}, oned_as="column")
        ref = (tmp_path / "ref.mat").read_bytes()[128:]       # after the file header
        assert ours == ref, name


def test_mf4_header_and_metrics(tmp_path, e1_log):
    mdf_mod = pytest.importorskip("asammdf")
    rec = read_run(e1_log)
    export_run(e1_log, "mf4", tmp_path / "e1.mf4")
    mdf = mdf_mod.MDF(str(tmp_path / "e1.mf4"))
    try:
        root = ET.fromstring(mdf.header.comment)
        assert "E1" in root.find("TX").text and "aave" in root.find("TX").text
        metrics = {e.get("name"): e.text for e in root.iter("e")
                   if e in list(root.find("common_properties/tree"))}
        assert float(metrics["itae_pos"]) == rec.result["metrics"]["itae_pos"]
        assert mdf.header.start_time.isoformat() == rec.meta["started_utc"]
        assert mdf.get("theta_rad").unit == "rad" and mdf.get("time_s").unit == "s"
    finally:
        mdf.close()


def test_incomplete_run_is_exported_with_what_it_has(tmp_path, e1_log):
    raw = e1_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: int(len(raw) * 0.6)])
    rec = read_run(cut)
    assert rec.truncated
    done = export_run(cut, "csv", tmp_path / "cut.csv")
    assert not done.complete and "file ends early" in done.incomplete_reason
    cols, *_ = _read_csv(tmp_path / "cut.csv")
    for name, values in rec.data.items():
        np.testing.assert_array_equal(cols[name], values)


def test_memory_does_not_grow_with_the_run(tmp_path):
    """Exporting 40 000 periods (5.8 MB as arrays) allocates less than the data (read_run
    alone takes several times it): the log is streamed block by block and the file
    written chunk by chunk. (Measured: mf4 3.7, mat 0.3, csv 3.2, parquet 1.4 MB.)"""
    n = 40_000
    path = tmp_path / "long.mcap"
    log = RunLog(path, {"experiment": "X"})
    log.write_blocks(synthetic_data(n), n, 1e-4)
    log.finish({"complete": True})
    data_bytes = n * (len(ALL_FIELDS) + 1) * 8
    for fmt in FORMATS:
        if LIBRARY[fmt]:
            pytest.importorskip(LIBRARY[fmt])
            __import__(LIBRARY[fmt])          # the library's own import is not the export's
        tracemalloc.start()
        try:
            export_run(path, fmt, tmp_path / f"long{FORMATS[fmt].suffix}", chunk_rows=4096)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < data_bytes, f"{fmt}: peak {peak / 1e6:.1f} MB for " \
                                      f"{data_bytes / 1e6:.1f} MB of data"


# --- the command line ---------------------------------------------------------------

def test_cli_exports_the_latest_session_by_default(runs_dir, capsys):
    assert hil_main(["export", "--runs-dir", str(runs_dir), "--format", "csv"]) == 0
    out = capsys.readouterr().out
    target = runs_dir / SESSION / "export-csv" / f"{STEM}.csv"
    assert target.is_file() and str(target) in out and "2000 periods" in out
    assert [p.name for p in target.parent.iterdir()] == [f"{STEM}.csv"]   # no session.mcap


def test_cli_writes_into_outdir(e1_log, tmp_path, capsys):
    pytest.importorskip("scipy")
    assert hil_main(["export", str(e1_log), "--format", "mat", "-o", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / f"{STEM}.mat").is_file()


def _foreign_mcap(path):
    from mcap.writer import Writer
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="other", library="someone else")
        w.finish()


@pytest.mark.parametrize("case", ["session_log", "foreign_mcap", "text_file", "missing",
                                  "unknown_format", "no_format"])
def test_cli_bad_input_is_one_line_and_exit_2(case, runs_dir, tmp_path, capsys):
    args, named = ["--format", "csv", "-o", str(tmp_path / "out")], None
    if case == "session_log":
        named = runs_dir / SESSION / "session.mcap"
    elif case == "foreign_mcap":
        named = tmp_path / "foreign.mcap"
        _foreign_mcap(named)
    elif case == "text_file":
        named = tmp_path / "notes.mcap"
        named.write_text("not a log")
    elif case == "missing":
        named = tmp_path / "nowhere.mcap"
    elif case == "unknown_format":
        args = [str(runs_dir / SESSION), "--format", "xlsx"]
    else:
        args = [str(runs_dir / SESSION)]
    rc = hil_main(["export", *([str(named)] if named else []), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("hil export: error: ")
    assert (str(named) if named else "--format") in err[0]
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_cli_exports_the_good_logs_and_names_the_bad_one(e1_log, tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"garbage")
    rc = hil_main(["export", str(bad), str(e1_log), "--merge", "--format", "csv",
                   "-o", str(tmp_path / "o")])
    captured = capsys.readouterr()
    assert rc == 2 and str(bad) in captured.err and (tmp_path / "o" / f"{STEM}.csv").is_file()


def test_cli_refuses_two_logs_that_would_write_one_file(e1_log, tmp_path, capsys):
    twin = tmp_path / "other-session" / e1_log.name
    twin.parent.mkdir()
    twin.write_bytes(e1_log.read_bytes())
    rc = hil_main(["export", str(e1_log), str(twin), "--merge", "--format", "csv",
                   "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "would both be exported" in err and not (tmp_path / "o").exists()


def test_cli_several_sessions_need_merge(e1_log, tmp_path, capsys):
    twin = tmp_path / "other-session" / "E1_other.mcap"
    twin.parent.mkdir()
    twin.write_bytes(e1_log.read_bytes())
    assert hil_main(["export", str(e1_log), str(twin), "--format", "csv"]) == 2
    assert "--merge" in capsys.readouterr().err
    assert hil_main(["export", str(e1_log), str(twin), "--format", "csv", "--merge"]) == 0
    assert (twin.parent / "export-csv" / "E1_other.csv").is_file()


def test_cli_names_a_missing_library(monkeypatch, e1_log, capsys):
    import runrecord.export as ex
    real = ex.importlib.util.find_spec
    monkeypatch.setattr(ex.importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyarrow" else real(name, *a))
    assert hil_main(["export", str(e1_log), "--format", "parquet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("hil export: error: --format parquet needs the Python package pyarrow, "
                   "which is not installed (pip install pyarrow)")
