"""Recorded stimuli (hil/plan/recorded_stimuli.py, hil/plan/stimulus_files.py).

The acceptance: a file holding the exact samples of a function reference (or of a load
table's points) runs, on the model target, exactly as that function — equal switching
digests — from CSV and from MDF4, and an exported run replays as it ran. Every bad file
is one ConfigError naming the file, the column and the row. A plan with a recorded
stimulus is keyed by the samples' content, never by the file's path.
"""

import dataclasses
import json
import pickle
import shutil
import subprocess
import sys

import numpy as np
import pytest

from hil.plan.experiments import E1_SINE, EXPERIMENTS, Case
from hil.plan.recorded_stimuli import RecordedReference, recorded_load, with_stimulus
from hil.plan.references import ConstantReference, RampReference
from hil.plan.run_plan import plan_run
from hil.plan.stimulus_files import read_stimulus, write_stimulus_csv
from hil.session.campaign import plan_key
from hil.targets.model import ModelTarget
from plant_rt.errors import ConfigError
from plant_rt.load import LoadTable, no_load, ramp_load
from plant_rt.params import PlantConfig

TS = PlantConfig().ts_s
#: E1 cut to 0.2 s: 2000 periods, a second of model-target time for both controllers
SHORT_E1 = dataclasses.replace(EXPERIMENTS["E1"], duration_s=0.2)
N = int(round(SHORT_E1.duration_s / TS))
T = np.arange(N) * TS                        # the period starts, as RunPlan.theta_ref
#: a load profile that acts on E1: 0 → 3 N·m from 50 to 150 ms, held to the end
RAMP = ramp_load(0.05, 0.15, 0.0, 3.0)
RAMP_POINTS = ((0.0, 0.0), (0.05, 0.0), (0.15, 3.0), (0.2, 3.0))


def run(case, controller="aave", exp=SHORT_E1):
    return ModelTarget().run(plan_run(exp, case, exp.points()[0], controller))


def plan_of(case, exp=SHORT_E1, controller="aave"):
    return plan_run(exp, case, exp.points()[0], controller)


def write_mdf(path, *groups):
    """MDF4 with one channel group per ``(times, {name: (values, unit)})``."""
    from asammdf import MDF, Signal
    mdf = MDF(version="4.10")
    try:
        for times, channels in groups:
            mdf.append([Signal(np.asarray(v, dtype=np.float64), np.asarray(times, np.float64),
                               name=n, unit=u, master_metadata=("time_s", 1))
                        for n, (v, u) in channels.items()], acq_name="stimulus")
        mdf.save(path, overwrite=True, compression=0)
    finally:
        mdf.close()
    return path


# --- (a) a file of a function's samples runs as the function --------------------------

@pytest.fixture(scope="module")
def sine_runs():
    """E1's sine as the function, for both controllers."""
    return {c: run(SHORT_E1.cases[0], c) for c in ("aave", "nmpsc")}


@pytest.mark.parametrize("controller", ["aave", "nmpsc"])
def test_csv_of_the_sine_samples_runs_as_the_sine(tmp_path, sine_runs, controller):
    path = write_stimulus_csv(tmp_path / "sine.csv", T, theta_ref_rad=E1_SINE.values(T))
    ref = RecordedReference.from_file(path, duration_s=SHORT_E1.duration_s)
    case = dataclasses.replace(SHORT_E1.cases[0], reference=ref)
    np.testing.assert_array_equal(plan_of(case).theta_ref(), plan_of(SHORT_E1.cases[0]).theta_ref())
    r = run(case, controller)
    assert r.complete and r.periods_done == N
    assert r.switching_digest == sine_runs[controller].switching_digest
    assert run(Case("hold", ConstantReference(0.0)), controller).switching_digest \
        != r.switching_digest, "the digest must tell references apart"


def test_decimal_times_take_the_rows_exactly(tmp_path, sine_runs):
    """A lab writes 0.0003, not 3 × 1e-4's binary value: those period starts still take
    their row's value, and the file still covers the run."""
    lines = ["time_s,theta_ref_rad"] + [f"{k / 10000:.4f},{v!r}"
                                        for k, v in enumerate(E1_SINE.values(T).tolist())]
    (tmp_path / "decimal.csv").write_text("\n".join(lines) + "\n")
    ref = RecordedReference.from_file(tmp_path / "decimal.csv", duration_s=SHORT_E1.duration_s)
    assert any(a != b for a, b in zip(ref.times_s, T.tolist())), "no time differs: no test"
    np.testing.assert_array_equal(ref.values(T), E1_SINE.values(T))
    case = dataclasses.replace(SHORT_E1.cases[0], reference=ref)
    assert run(case).switching_digest == sine_runs["aave"].switching_digest


def test_between_samples_the_reference_is_linear():
    ref = RecordedReference((0.0, 1.0, 3.0), (0.0, 2.0, -2.0))
    np.testing.assert_allclose(ref.values(np.array([0.0, 0.25, 1.0, 2.0, 3.0])),
                               [0.0, 0.5, 2.0, 0.0, -2.0])
    assert ref.values(np.array(1.5)).shape == ()


def test_csv_of_a_load_profile_runs_as_the_load_table(tmp_path):
    """The ramp's corners in a file (with the start and end rows) are the same load: the
    LoadTable of the file's points gives the plant the same torque at every stage."""
    t, q = zip(*RAMP_POINTS)
    path = write_stimulus_csv(tmp_path / "load.csv", t, load_nm=q)
    load = recorded_load(path, duration_s=SHORT_E1.duration_s)
    assert load == LoadTable(t, q)
    case = SHORT_E1.cases[0]
    function = run(dataclasses.replace(case, load=RAMP))
    recorded = run(dataclasses.replace(case, load=load))
    assert recorded.complete and recorded.switching_digest == function.switching_digest
    assert run(case).switching_digest != function.switching_digest, "the load must act"
    np.testing.assert_array_equal(recorded.data["load_nm"], function.data["load_nm"])


def test_mdf4_of_the_samples_runs_as_the_functions(tmp_path):
    """θ* and the load from MDF4, each timed by its own group (as a logger writes them)."""
    t, q = zip(*RAMP_POINTS)
    path = write_mdf(tmp_path / "lab.mf4",
                     (T, {"theta_ref_rad": (E1_SINE.values(T), "rad")}),
                     (t, {"load_nm": (q, "N·m")}))
    exp = with_stimulus(SHORT_E1, path)
    assert exp.cases[0].reference == RecordedReference(T, E1_SINE.values(T))
    assert exp.cases[0].load == LoadTable(t, q)
    assert exp.paper == () and "lab.mf4" in exp.summary and "lab.mf4" in exp.figure
    function = run(dataclasses.replace(SHORT_E1.cases[0], load=RAMP))
    assert run(exp.cases[0], exp=exp).switching_digest == function.switching_digest


def test_an_exported_run_replays_as_it_ran(tmp_path, sine_runs):
    """``hil export`` writes the stimulus format: its CSV and MF4 (every channel of the
    run, NaN cells in columns the reader skips) replay E1 to the same switching."""
    from hil.run.log_run import write_run_log
    from runrecord.export import export_run
    log = write_run_log(sine_runs["aave"], SHORT_E1, tmp_path / "e1.mcap", {})
    log.finish()
    for fmt, suffix in (("csv", ".csv"), ("mf4", ".mf4")):
        out = export_run(tmp_path / "e1.mcap", fmt, tmp_path / f"e1{suffix}").path
        exp = with_stimulus(SHORT_E1, out)          # θ* and the (zero) load of the run
        # the log's times are not all k × Ts's float (0.0101 vs 0.010100000000000001):
        # a period start within TIME_SNAP_S of a row takes that row
        np.testing.assert_allclose(exp.cases[0].reference.times_s, T, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(exp.cases[0].reference.values(T), E1_SINE.values(T))
        assert run(exp.cases[0], exp=exp).switching_digest \
            == sine_runs["aave"].switching_digest, fmt


def test_a_ramp_reference_with_a_recorded_load_on_a_coarse_grid(tmp_path):
    """θ* sampled every 10 ms (E2's + ramp): linear between samples is the ramp itself,
    to rounding; the run completes and follows it."""
    tc = np.arange(0, 0.21, 0.01)
    path = write_stimulus_csv(tmp_path / "coarse.csv", tc, theta_ref_rad=200.0 * tc)
    ref = RecordedReference.from_file(path)
    np.testing.assert_allclose(ref.values(T), RampReference(200.0).values(T), rtol=1e-12,
                               atol=1e-12)
    assert run(Case("+", ref)).complete


# --- (b) every bad file: one error naming file, column, row ---------------------------

GOOD = "time_s,theta_ref_rad,load_nm\n0,0,0\n0.1,1,1\n0.3,2,1\n"


@pytest.mark.parametrize("text, words", [
    ("time_s,theta_ref_rad\n0,0\n0.1,abc\n", ["column theta_ref_rad, line 3",
                                              "'abc' is not a number"]),
    ("time_s,theta_ref_rad\n0,0\n0.1,1_0\n", ["column theta_ref_rad, line 3", "not a number"]),
    ("time_s,theta_ref_rad\n0,0\n0.1,\n", ["column theta_ref_rad, line 3", "empty"]),
    ("time_s,theta_ref_rad\n0,0\n0.1,nan\n0.2,1\n", ["column theta_ref_rad, line 3",
                                                     "not finite"]),
    ("time_s,theta_ref_rad\n0,0\ninf,1\n", ["column time_s, line 3", "not finite"]),
    ("time_s,theta_ref_rad\n0,0\n0.1,1e999\n", ["column theta_ref_rad, line 3", "not finite"]),
    ("time_s,theta_ref_rad\n0,0\n0.1,1\n0.1,2\n", ["column time_s, line 4", "does not increase",
                                                   "line 3"]),
    ("time_s,theta_ref_rad\n0,0\n0.2,1\n0.1,2\n", ["column time_s, line 4", "does not increase"]),
    ("time_s,theta_ref_rad\n-0.1,0\n0.2,1\n", ["column time_s, line 2", "negative"]),
    ("theta_ref_rad,load_nm\n0,0\n1,1\n", ["line 1 (the header)", "no column time_s"]),
    ("time_s,omega_rad_s\n0,0\n1,1\n", ["line 1 (the header)",
                                        "no column theta_ref_rad or load_nm"]),
    ("time_s;theta_ref_rad\n0;0\n", ["line 1 (the header)", "commas, not semicolons"]),
    ("time_s,theta_ref_rad [deg]\n0,0\n1,1\n", ["column theta_ref_rad [deg], line 1",
                                                "'deg'", "rad"]),
    ("time_s [ms],theta_ref_rad\n0,0\n1,1\n", ["column time_s [ms], line 1", "'ms'"]),
    ("time_s,load_nm [Nmm]\n0,0\n1,1\n", ["column load_nm [Nmm], line 1", "'Nmm'"]),
    ("time_s,theta_ref_rad,theta_ref_rad\n0,0,0\n1,1,1\n", ["column theta_ref_rad, line 1",
                                                            "twice"]),
    ("time_s,theta_ref_rad\n0,0\n", ["column theta_ref_rad", "only line 2", "at least 2"]),
    ("time_s,theta_ref_rad\n", ["column theta_ref_rad", "after the header, line 1"]),
    ("time_s,theta_ref_rad,load_nm\n0,0,0\n0.1,1\n", ["line 3", "column load_nm",
                                                      "is missing"]),
    ("time_s,theta_ref_rad\n0,0\n\n0.1,1\n", ["line 3", "empty line"]),
    ("time_s,theta_ref_rad\n0,0\n0.1,1\n0.2,2\n\n\n", None),      # trailing blank lines: fine
])
def test_bad_csv_is_one_error_naming_file_column_and_line(tmp_path, text, words):
    path = tmp_path / "lab.csv"
    path.write_text(text, encoding="utf-8")
    if words is None:
        assert len(read_stimulus(path).column("theta_ref_rad").times_s) == 3
        return
    with pytest.raises(ConfigError) as exc:
        read_stimulus(path)
    _one_error(exc.value, path, words)


def _one_error(err, path, words):
    text = str(err)
    assert str(path) in text and "\n" not in text, text
    for w in words:
        assert w in text, (w, text)
    assert err.__cause__ is None and (err.__context__ is None or err.__suppress_context__)


@pytest.mark.parametrize("text, call, words", [
    ("time_s,load_nm\n0,0\n1,1\n", "reference", ["no column theta_ref_rad",
                                                 "the header, line 1", "load_nm"]),
    ("time_s,theta_ref_mech_rad\n0,0\n1,1\n", "reference",
     ["no column theta_ref_rad", "line 1 (the header)", "theta_ref_mech_rad is not it",
      "electrical"]),
    ("time_s,theta_ref_rad\n0,0\n1,1\n", "load", ["no column load_nm", "line 1"]),
    ("time_s,load_nm\n0,0\n0.1,2000\n0.3,1\n", "load",
     ["column load_nm, line 3: 2000.0 N·m is out of range", "<= 1000"]),
    ("time_s,theta_ref_rad\n0,0\n0.05,1\n", "reference",
     ["column theta_ref_rad, line 3", "the run is 0.2 s long", "2000 periods",
      "t = 0 … 0.1999 s", "the file covers t = 0 … 0.05 s (0.05 s long"]),
    ("time_s,load_nm\n0.01,0\n0.3,1\n", "load",
     ["column load_nm, line 2", "the run is 0.2 s long", "covers t = 0.01 … 0.3 s"]),
])
def test_a_file_that_cannot_be_this_stimulus_names_file_column_and_line(tmp_path, text, call,
                                                                       words):
    path = tmp_path / "lab.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        if call == "reference":
            RecordedReference.from_file(path, duration_s=SHORT_E1.duration_s)
        else:
            recorded_load(path, duration_s=SHORT_E1.duration_s)
    _one_error(exc.value, path, words)


def test_a_short_file_stops_the_run_before_it_starts(tmp_path):
    """Without a duration at hand (a Case built in a test), the run itself refuses a
    θ* file shorter than the run: never an extrapolated reference."""
    path = write_stimulus_csv(tmp_path / "short.csv", T[:500], theta_ref_rad=T[:500])
    case = Case("short", RecordedReference.from_file(path))
    with pytest.raises(ConfigError) as exc:
        run(case)
    _one_error(exc.value, path, ["column theta_ref_rad, line 501", "0 … 0.1999 s",
                                 "the file covers t = 0 … 0.0499 s"])


def test_bad_files_as_a_whole(tmp_path):
    for name, data, words in (
            ("lab.txt", b"x", ["a stimulus file is .csv or .mf4", ".txt"]),
            ("nothing.csv", None, ["no such stimulus file"]),
            ("latin.csv", "time_s,theta_ref_rad\n0,0\n0.1,1 °\n".encode("latin-1"),
             ["line 3", "not UTF-8"]),
            ("fake.mf4", b"time_s,theta_ref_rad\n", ["not an MDF file"])):
        path = tmp_path / name
        if data is not None:
            path.write_bytes(data)
        with pytest.raises(ConfigError) as exc:
            read_stimulus(path)
        _one_error(exc.value, path, words)


@pytest.mark.parametrize("groups, words", [
    ([((0, 1e-4, 2e-4), {"theta_ref_rad": ((0, 1, 2), "deg")})],
     ["channel theta_ref_rad (group 0)", "'deg'"]),
    ([((0, 1e-4, 2e-4), {"load_nm": ((0, 1, 2), "kN·m")})], ["channel load_nm (group 0)",
                                                              "'kN·m'"]),
    ([((0, 1e-4, 2e-4, 3e-4), {"theta_ref_rad": ((0, 1, np.nan, 2), "rad")})],
     ["channel theta_ref_rad (group 0), sample 2", "not finite"]),
    ([((0, 1e-4, 1e-4, 3e-4), {"theta_ref_rad": ((0, 1, 2, 3), "rad")})],
     ["master channel time_s (group 0), sample 2", "does not increase"]),
    ([((0,), {"theta_ref_rad": ((0,), "rad")})], ["channel theta_ref_rad (group 0)",
                                                  "only sample 0"]),
    ([((0, 1), {"theta_ref_rad": ((0, 1), "rad")}), ((0, 1), {"theta_ref_rad": ((0, 1), "")})],
     ["channel theta_ref_rad", "in 2 channel groups"]),
    ([((0, 1), {"speed_rad_s": ((0, 1), "rad/s")})], ["no channel theta_ref_rad or load_nm",
                                                      "speed_rad_s"]),
])
def test_bad_mdf4_is_one_error_naming_file_channel_and_sample(tmp_path, groups, words):
    path = write_mdf(tmp_path / "lab.mf4", *groups)
    with pytest.raises(ConfigError) as exc:
        read_stimulus(path)
    _one_error(exc.value, path, words)


def test_mdf4_master_in_another_unit_is_refused(tmp_path):
    path = write_mdf(tmp_path / "ms.mf4", ((0, 1, 2), {"theta_ref_rad": ((0, 1, 2), "rad")}))
    from asammdf import MDF
    mdf = MDF(str(path))
    mdf.groups[0].channels[0].unit = "ms"
    mdf.save(tmp_path / "ms2.mf4", overwrite=True)
    mdf.close()
    with pytest.raises(ConfigError) as exc:
        read_stimulus(tmp_path / "ms2.mf4")
    _one_error(exc.value, tmp_path / "ms2.mf4", ["master channel time_s (group 0)", "'ms'"])


def test_units_given_right_are_taken(tmp_path):
    for unit in ("N·m", "Nm", "N m"):
        (tmp_path / "u.csv").write_text(f"time_s [s],theta_ref_rad [rad],load_nm [{unit}]\n"
                                        "0,0,0\n0.1,1,1\n", encoding="utf-8")
        assert recorded_load(tmp_path / "u.csv").torques_nm == (0.0, 1.0)


def test_direct_construction_is_checked():
    with pytest.raises(ConfigError, match=r"times_s\[2\] = 0.1 s must be > times_s\[1\]"):
        RecordedReference((0.0, 0.1, 0.1), (0, 1, 2))
    with pytest.raises(ConfigError, match=r"theta_ref_rad\[1\] = nan is not finite"):
        RecordedReference((0.0, 0.1), (0, float("nan")))
    with pytest.raises(ConfigError, match="at least 2"):
        RecordedReference((0.0,), (0.0,))


# --- (c) a plan with a recorded stimulus is keyed by the samples' content --------------

def _key_of(ref, load=None):
    return plan_key(plan_of(Case("sine", ref, load or no_load())), "model")


def test_plan_key_is_the_content_not_the_path(tmp_path):
    t, q = zip(*RAMP_POINTS)
    a = write_stimulus_csv(tmp_path / "a.csv", T, theta_ref_rad=E1_SINE.values(T))
    (tmp_path / "elsewhere").mkdir()
    b = shutil.copy(a, tmp_path / "elsewhere" / "b.csv")
    m = write_mdf(tmp_path / "a.mf4", (T, {"theta_ref_rad": (E1_SINE.values(T), "rad")}))
    keys = {_key_of(RecordedReference.from_file(p)) for p in (a, a, b, m)}
    assert len(keys) == 1, "the same samples from a copy, or from MDF4, are the same run"
    ref = RecordedReference.from_file(a)
    plan = plan_of(Case("sine", ref))
    assert str(tmp_path) not in repr(plan) and ref.sha256 in repr(plan)
    assert len(repr(plan)) < 20_000, "the samples are in the digest, not printed"
    # one sample one ulp off: another run, another key
    v = E1_SINE.values(T)
    v[1234] = np.nextafter(v[1234], np.inf)
    changed = write_stimulus_csv(tmp_path / "c.csv", T, theta_ref_rad=v)
    assert _key_of(RecordedReference.from_file(changed)) not in keys
    # a recorded load keys by its points too
    la = write_stimulus_csv(tmp_path / "la.csv", t, load_nm=q)
    lb = write_stimulus_csv(tmp_path / "lb.csv", t, load_nm=(0.0, 0.0, 3.0, 3.0000001))
    assert _key_of(ref, recorded_load(la)) == _key_of(ref, recorded_load(la))
    assert _key_of(ref, recorded_load(la)) != _key_of(ref, recorded_load(lb))
    # a plan sent to a worker (Dask pickles it) is the same plan, with the same key
    again = pickle.loads(pickle.dumps(plan))
    assert again == plan and plan_key(again, "model") == plan_key(plan, "model")
    assert again.case.reference.describe() == ref.describe()


def test_plan_key_is_the_same_in_another_process(tmp_path):
    path = write_stimulus_csv(tmp_path / "a.csv", T, theta_ref_rad=E1_SINE.values(T))
    code = ("import dataclasses, sys; from hil.plan.experiments import EXPERIMENTS, Case; "
            "from hil.plan.recorded_stimuli import RecordedReference; "
            "from hil.plan.run_plan import plan_run; from hil.session.campaign import plan_key; "
            "from plant_rt.load import no_load; "
            "e = dataclasses.replace(EXPERIMENTS['E1'], duration_s=0.2); "
            "c = Case('sine', RecordedReference.from_file(sys.argv[1]), no_load()); "
            "print(plan_key(plan_run(e, c, e.points()[0], 'aave'), 'model'))")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == _key_of(RecordedReference.from_file(path))


# --- hil run: a recorded experiment declared in a file of --experiments ----------------

def test_hil_run_replays_a_recorded_experiment(tmp_path, capsys, sine_runs):
    from hil.cli import EXIT_USAGE, main
    good = write_stimulus_csv(tmp_path / "lab.csv", T, theta_ref_rad=E1_SINE.values(T))
    short = write_stimulus_csv(tmp_path / "short.csv", T[:100], theta_ref_rad=T[:100])
    declare = tmp_path / "lab_experiments.py"
    template = ("import dataclasses\n"
                "from hil.plan.experiments import EXPERIMENTS, register\n"
                "from hil.plan.recorded_stimuli import with_stimulus\n"
                "E = dataclasses.replace(EXPERIMENTS['E1'], duration_s=0.2)\n"
                "register(dataclasses.replace(with_stimulus(E, {path!r}), id={id!r}, "
                "title='lab replay'))\n")
    try:
        declare.write_text(template.format(path=str(good), id="XREC"))
        assert main(["run", "XREC", "--experiments", str(declare), "--controller", "aave",
                     "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["runs"][0]["switching_digest"] == sine_runs["aave"].switching_digest
        declare.write_text(template.format(path=str(short), id="XRECSHORT"))
        assert main(["run", "XRECSHORT", "--experiments", str(declare)]) == EXIT_USAGE
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "Traceback" not in err
        for w in (str(declare), str(short), "column theta_ref_rad, line 101",
                  "the run is 0.2 s long"):
            assert w in err, (w, err)
    finally:
        EXPERIMENTS.pop("XREC", None)
        EXPERIMENTS.pop("XRECSHORT", None)
