"""Campaigns: seeded draws, statistics from scipy.stats, a resumable cache, Dask clusters.

The runs are E1 on the model target (a fraction of a second each), so the campaign
machinery is what is under test: the same campaign gives the same digests serially, on
a local cluster, through a real ``dask scheduler`` with two ``dask worker`` processes,
and after a SIGKILL half way and a resume.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from hil.plan.experiments import get_experiment
from hil.plan.perturbations import Perturbations, draw, perturbed
from hil.plan.run_plan import plan_experiment
from hil.session.campaign import campaign_plans, plan_key
from hil.session.campaign_rules import CampaignRules, campaign_rules
from hil.targets.model import ModelTarget
from plant_rt.errors import ConfigError
from reports import campaign_stats as cs
from runrecord import read_run

RUNS = 3


def hil_run(*args, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hil.cli", "run", *args],
                          capture_output=True, text=True, timeout=timeout)


def campaign_json(runs_dir: Path, *extra: str) -> dict:
    p = hil_run("E1", "--target", "model", "--campaign", str(RUNS), "--runs-dir",
                str(runs_dir), "--json", *extra)
    assert p.returncode in (0, 1), p.stderr[-3000:]
    return json.loads(p.stdout)


def digests(doc: dict) -> list:
    return [(r["draw"], r["controller"], r["switching_digest"]) for r in doc["runs"]]


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> dict:
    """The reference: the campaign in the hil process, one run after another."""
    return campaign_json(tmp_path_factory.mktemp("serial"), "--campaign-workers", "0")


#: the campaign the kill tests cut short: long enough that a kill lands half way
KILLED_RUNS = 8


@pytest.fixture(scope="module")
def serial_whole(tmp_path_factory) -> dict:
    """What an uninterrupted serial campaign of KILLED_RUNS draws gives: the kill tests'
    reference, made once for both."""
    return campaign_json(tmp_path_factory.mktemp("whole"), "--campaign-workers", "0",
                         "--campaign", str(KILLED_RUNS))


# ------------------------------------------------------------------ draws and plans

def test_draws_depend_on_seed_and_index_only():
    p = Perturbations()
    assert draw(p, 0, 5) == draw(p, 0, 5)
    assert draw(p, 0, 5) != draw(p, 0, 6) and draw(p, 0, 5) != draw(p, 1, 5)
    exp = get_experiment("E2")                # a load step to move
    a = campaign_plans(exp, 4, CampaignRules())
    b = campaign_plans(exp, 4, CampaignRules())
    assert [plan_key(x, "model") for x in a] == [plan_key(x, "model") for x in b]
    # every controller of a draw gets the same plant: the gain is paired
    by_draw = {}
    for plan in a:
        by_draw.setdefault((plan.draw.index, plan.case.label), set()).add(
            (plan.plant, plan.case.load))
    assert all(len(v) == 1 for v in by_draw.values())
    # and the controller's model stays the nameplate motor
    nominal = plan_experiment(exp)[0]
    assert all(plan.control.model == nominal.control.model for plan in a)
    assert any(plan.plant.motor != nominal.plant.motor for plan in a)
    shifted = [plan.case.load.times_s for plan in a]
    assert len(set(shifted)) > 1 and nominal.case.load.times_s not in shifted[:1]


def test_every_perturbation_switched_off_gives_the_experiment_s_own_run():
    off = Perturbations(noise_std_a=0.0, load_jitter_s=0.0, substeps=(),
                        tolerance_pct={k: 0.0 for k in ("rs", "ls", "psi_m", "j", "b")},
                        encoder_offset_counts=0.0)
    for exp_id in ("E1", "E7"):                 # ideal sensing; encoder counts and ADC
        exp = replace(get_experiment(exp_id), duration_s=0.2)
        plan = plan_experiment(exp, ("aave",))[0]
        twin = perturbed(plan, draw(off, 7, 3), off)
        assert twin.plant.motor == plan.plant.motor and twin.case == plan.case
        assert twin.plant.encoder == plan.plant.encoder
        target = ModelTarget()
        assert target.run(twin).switching_digest == target.run(plan).switching_digest


def test_the_encoder_zero_offset_is_drawn_within_one_count_and_last():
    """Each draw puts the encoder's edges elsewhere within one count (an incremental
    counter starts at 0 wherever the rotor stands); it is drawn after everything else,
    so switching it off leaves every other draw — and the campaigns measured before it
    existed — as they were. In E7 (2 500 lines) it changes the run."""
    on, off = Perturbations(), Perturbations(encoder_offset_counts=0.0)
    assert on.encoder_offset_counts == 1.0                  # on by default
    offsets = [draw(on, 0, i).encoder_offset_counts for i in range(64)]
    assert all(0.0 <= x < 1.0 for x in offsets) and max(offsets) - min(offsets) > 0.8
    for i in range(16):
        a, b = draw(on, 0, i), draw(off, 0, i)
        assert b.encoder_offset_counts == 0.0
        assert replace(a, encoder_offset_counts=0.0) == b
    half = Perturbations(encoder_offset_counts=0.25)
    assert all(draw(half, 0, i).encoder_offset_counts < 0.25 for i in range(32))
    exp = replace(get_experiment("E7"), duration_s=0.2)
    plan = plan_experiment(exp, ("aave",))[0]
    d = draw(on, 0, 0)
    moved = perturbed(plan, d, on)
    assert moved.plant.encoder.zero_offset_counts == d.encoder_offset_counts > 0.5
    assert moved.plant.encoder.counts_per_rev == plan.plant.encoder.counts_per_rev
    still = perturbed(plan, replace(d, encoder_offset_counts=0.0), on)
    target = ModelTarget()
    assert target.run(moved).switching_digest != target.run(still).switching_digest
    with pytest.raises(ConfigError, match=r"t\.toml: perturbation encoder_offset_counts = "
                                          r"1\.5 must be 0 … 1"):
        Perturbations.from_table({"encoder_offset_counts": 1.5}, "t.toml")


def test_perturbation_tables_are_checked_and_name_the_key():
    with pytest.raises(ConfigError, match=r"t\.toml: \[campaign\.perturbations\] has "
                                          r"unknown key\(s\) noise_std"):
        Perturbations.from_table({"noise_std": 0.1}, "t.toml")
    with pytest.raises(ConfigError, match="tolerance_pct.rs = 80"):
        Perturbations.from_table({"tolerance_pct": {"rs": 80}}, "t.toml")
    with pytest.raises(ConfigError, match=r"\[campaign\] confidence = 1.5"):
        campaign_rules({"confidence": 1.5}, "t.toml")
    with pytest.raises(ConfigError, match=r"\[campaign.claims.E99\]: no such experiment"):
        campaign_rules({"claims": {"E99": {}}}, "t.toml")
    for table, words in (({"claims": "x"}, r"\[campaign.claims\] must be a table"),
                         ({"claims": {"E1": {"metric": "itae_pos", "proposed": "aave",
                                             "baseline": "nmpsc", "min_gain_pct": "a"}}},
                          "min_gain_pct = 'a' must be a number"),
                         ({"claims": {"E1": {"metric": "itae_pos", "proposed": "avae",
                                             "baseline": "nmpsc"}}},
                          "proposed = 'avae': E1 runs aave, nmpsc"),
                         ({"claims": {"E1": {"metric": "itea_pos", "proposed": "aave",
                                             "baseline": "nmpsc"}}},
                          "metric = 'itea_pos': not a run metric"),
                         ({"perturbations": {"substeps": 5}}, "substeps = 5 must be a list"),
                         ({"perturbations": {"noise_std_a": True}}, "noise_std_a = True"),
                         ({"perturbations": {"noise_std_a": float("inf")}}, "noise_std_a = inf")):
        with pytest.raises(ConfigError, match=words):
            campaign_rules(table, "t.toml")
    rules = campaign_rules({"runs": 8, "perturbations": {"tolerance_pct": {"rs": 1.0}}},
                           "t.toml")
    assert rules.runs == 8 and rules.perturbations.tolerance_pct["rs"] == 1.0
    assert rules.perturbations.tolerance_pct["ls"] == 5.0      # the others keep defaults


def test_a_bad_campaign_table_is_one_usage_error_naming_the_file(tmp_path):
    bad = tmp_path / "thresholds.toml"
    bad.write_text('[E1.itae_pos.aave]\nmax = 1.0\nunit = "rad·s²"\nwhy = "x"\n\n'
                   '[campaign]\nconfidance = 0.9\n', encoding="utf-8")
    p = hil_run("E1", "--target", "model", "--thresholds", str(bad), "--runs-dir",
                str(tmp_path / "runs"))
    assert p.returncode == 2
    assert f"{bad}: [campaign] has unknown key(s) confidance" in p.stderr
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").rglob("*.mcap"))


# ------------------------------------------------------------------ statistics

def test_clopper_pearson_bound_of_runs_that_all_passed():
    assert cs.pass_rate(22, 22, 0.90).lower_bound == pytest.approx(0.1 ** (1 / 22))
    assert cs.runs_needed(0.90, 0.90) == 22
    assert cs.pass_rate(21, 21, 0.90).lower_bound < 0.90 <= cs.pass_rate(22, 22, 0.90).lower_bound
    assert math.isnan(cs.pass_rate(0, 0, 0.9).lower_bound)


def test_a_claim_holds_fails_or_lies_within_the_noise():
    base = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    better = cs.paired_gain([0.80, 0.81, 0.79, 0.80, 0.82, 0.78], base, 0.9)
    assert better.verdict == cs.HOLDS and better.low_pct > 0
    worse = cs.paired_gain([1.20, 1.21, 1.19, 1.2, 1.22, 1.18], base, 0.9)
    assert worse.verdict == cs.FAILS and worse.high_pct < 0
    noisy = cs.paired_gain([0.95, 1.04, 0.99, 1.03, 0.97, 1.01], base, 0.9)
    assert noisy.verdict == cs.WITHIN_NOISE and noisy.low_pct < 0 < noisy.high_pct
    assert noisy.text().startswith("INCONCLUSIVE (within noise: gain ")
    one = cs.paired_gain([0.8], [1.0], 0.9)
    assert one.verdict == cs.WITHIN_NOISE and "1 paired runs" in one.text()
    # a tripped draw has no ITAE: it leaves the pair out
    assert cs.paired_gain([0.8, None, 0.8], [1.0, 1.0, float("nan")], 0.9).n == 1


def test_the_median_s_interval_comes_from_order_statistics():
    d = cs.distribution(list(range(1, 23)), 0.90)
    assert d.n == 22 and d.median == 11.5 and d.low < 11.5 < d.high
    assert math.isnan(cs.quantile_bound([1.0, 2.0, 3.0], 0.95, 0.90, upper=True))


# ------------------------------------------------------------------ end to end

def test_hil_run_campaign_lists_every_run_with_its_draw_and_digest(serial, tmp_path):
    runs = serial["runs"]
    assert [(r["draw"], r["controller"]) for r in runs] == [
        (i, c) for i in range(RUNS) for c in ("aave", "nmpsc")]
    assert len({r["switching_digest"] for r in runs}) == len(runs)   # the draws differ
    session = Path(serial["session"])
    logs = sorted(p.name for p in session.glob("E1_*.mcap"))
    assert logs == sorted(r["log"] for r in runs) and len(logs) == 2 * RUNS
    rec = read_run(session / runs[0]["log"])
    assert rec.meta["campaign"]["draw"]["index"] == 0 and rec.complete
    assert (session / "campaign_E1.mcap").is_file() and (session / "report.html").is_file()
    gain = next(m for m in serial["measurements"] if "gain over nmpsc" in m["name"])
    assert gain["outcome"] == "PASS" and "HOLDS: gain +" in gain["note"]
    rate = next(m for m in serial["measurements"] if m["name"].startswith("itae_pos pass"))
    # 3 runs cannot show 90 % at 90 % confidence, however well they did
    assert rate["outcome"] == "FAIL" and "22 can" in rate["note"]
    page = (session / "report.html").read_text(encoding="utf-8")
    assert "Campaign" in page and "HOLDS" in page and serial["verdict"] == "FAIL"
    assert "on campaigns ([campaign] in the name), each judged with its confidence" in page
    # the same campaign again, in another runs folder (nothing cached): the same runs
    again = campaign_json(tmp_path / "runs", "--campaign-workers", "0")
    assert digests(again) == digests(serial) and again["statistics"] == serial["statistics"]


def test_a_local_cluster_gives_exactly_the_serial_campaign(serial, tmp_path):
    doc = campaign_json(tmp_path / "runs", "--campaign-workers", "2")
    assert digests(doc) == digests(serial)
    assert doc["statistics"] == serial["statistics"] and doc["gains"] == serial["gains"]


def test_a_campaign_killed_half_way_resumes_with_the_runs_it_lacks(tmp_path, serial_whole):
    """SIGKILL while it runs; started again, it takes the finished runs from the cache,
    makes the others, and ends as an uninterrupted campaign would, each run once."""
    n = KILLED_RUNS
    runs_dir = tmp_path / "runs"
    args = ["E1", "--target", "model", "--campaign", str(n), "--campaign-workers", "0",
            "--runs-dir", str(runs_dir), "--json"]
    proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cache = runs_dir / "cache"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if cache.is_dir() and len(list(cache.glob("*.json"))) >= n // 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the campaign ended before it could be killed half way"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    cached = len(list(cache.glob("*.json")))
    assert n // 2 <= cached < 2 * n
    p = hil_run(*args)
    assert p.returncode in (0, 1), p.stderr[-3000:]
    resumed = json.loads(p.stdout)
    assert resumed["campaign"]["cached"] == cached
    assert resumed["campaign"]["ran"] == 2 * n - cached
    whole = serial_whole
    assert digests(resumed) == digests(whole)
    assert resumed["statistics"] == whole["statistics"] and resumed["gains"] == whole["gains"]
    session = Path(resumed["session"])
    logs = sorted(session.glob("E1_*.mcap"))
    assert len(logs) == 2 * n            # each run logged once in the resumed session
    assert len({read_run(f).meta["campaign"]["key"] for f in logs}) == 2 * n
    # the resumed session's report stands on its own: the runs it took from the cache
    # are booked by its campaign, not by the killed session
    assert resumed["verdict"] == whole["verdict"]


def _dask(*args) -> list[str]:
    """The `dask` command installed beside this interpreter (the project's dependency)."""
    exe = Path(sys.executable).with_name("dask")
    if not exe.is_file():
        pytest.skip(f"no `dask` command beside {sys.executable}: pip install -e '.[dev]'")
    return [str(exe), *args]


class DaskCluster:
    """A `dask scheduler` and ``workers`` `dask worker` processes on localhost, started
    from the installed command line, as a lab starts them."""

    def __init__(self, folder: Path, workers: int = 2, *worker_args: str):
        self.folder, self.procs = folder, []
        try:
            self._start_all(workers, worker_args)
        except BaseException:
            self.close()            # nothing of a failed start left running
            raise

    def _start_all(self, workers: int, worker_args) -> None:
        folder = self.folder
        sched_file = folder / "scheduler.json"
        self.procs.append(self._start("scheduler", "--host", "127.0.0.1", "--port", "0",
                                      "--no-dashboard", "--scheduler-file", str(sched_file)))
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.is_file(), "dask scheduler did not start in 60 s"
        self.address = json.loads(sched_file.read_text())["address"]
        self.workers = [self._start("worker", self.address, "--nthreads", "1",
                                    "--no-dashboard", "--local-directory", str(folder),
                                    *worker_args) for _ in range(workers)]
        self.procs += self.workers
        if workers:
            from distributed import Client
            with Client(self.address, timeout="30s") as client:
                client.wait_for_workers(workers, timeout=120)

    def _start(self, *args):
        return subprocess.Popen(_dask(*args), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, cwd=self.folder)

    def close(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_scheduler_and_two_dask_workers_give_exactly_the_serial_campaign(serial, tmp_path):
    cluster = DaskCluster(tmp_path)
    try:
        doc = campaign_json(tmp_path / "runs", "--scheduler", cluster.address)
        assert digests(doc) == digests(serial)
        assert doc["statistics"] == serial["statistics"] and doc["gains"] == serial["gains"]
    finally:
        cluster.close()


def test_a_worker_killed_mid_campaign_loses_no_run_and_logs_none_twice(tmp_path, serial_whole):
    """SIGKILL one of two workers (no nanny to bring it back) while the campaign runs:
    the scheduler makes its runs on the other, the campaign ends whole, and every run is
    logged once, with the digests of the serial campaign."""
    n = KILLED_RUNS
    cluster = DaskCluster(tmp_path, 2, "--no-nanny")
    try:
        runs_dir = tmp_path / "runs"
        args = ["E1", "--target", "model", "--campaign", str(n), "--runs-dir", str(runs_dir),
                "--json", "--scheduler", cluster.address]
        proc = subprocess.Popen([sys.executable, "-m", "hil.cli", "run", *args],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        cache = runs_dir / "cache"
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if cache.is_dir() and len(list(cache.glob("*.json"))) >= 3:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the campaign ended before a worker could be killed"
        assert cluster.workers[0].poll() is None
        os.kill(cluster.workers[0].pid, signal.SIGKILL)
        out, _ = proc.communicate(timeout=300)
        assert proc.returncode in (0, 1), out[-2000:]
        doc = json.loads(out)
        assert doc["campaign"]["ran"] == 2 * n and len(doc["runs"]) == 2 * n
        logs = sorted(Path(doc["session"]).glob("E1_*.mcap"))
        assert len(logs) == 2 * n
        assert len({read_run(f).meta["campaign"]["key"] for f in logs}) == 2 * n
    finally:
        cluster.close()
    whole = serial_whole
    assert digests(doc) == digests(whole) and doc["statistics"] == whole["statistics"]


def test_campaign_options_without_a_campaign_are_a_usage_error(tmp_path):
    p = hil_run("E1", "--scheduler", "tcp://127.0.0.1:1", "--runs-dir", str(tmp_path))
    assert p.returncode == 2 and "--scheduler applies to a campaign: add --campaign N" in p.stderr
    p = hil_run("E1", "--campaign", "0", "--runs-dir", str(tmp_path))
    assert p.returncode == 2 and "argument --campaign: 0: give 1 … 10000 runs" in p.stderr


def test_an_unreachable_scheduler_is_a_usage_error_naming_it(tmp_path):
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    p = subprocess.run([sys.executable, "-m", "hil.cli", "run", "E1", "--target", "model",
                        "--campaign", "2", "--scheduler", "tcp://127.0.0.1:9", "--runs-dir",
                        str(tmp_path)], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 2, p.stderr[-2000:]
    assert "--scheduler tcp://127.0.0.1:9: cannot reach a Dask scheduler" in p.stderr


PYTEST_CAMPAIGN = '''
import pytest

@pytest.mark.campaign(runs=3)
def test_gain_beyond_noise(campaign):
    m = campaign("E1").get("itae_pos gain over nmpsc", "aave")
    assert m.passed, m.describe()
'''


def test_a_claim_within_the_noise_makes_its_pytest_test_inconclusive(tmp_path):
    """The claim's threshold set on the measured gain itself: the interval straddles it,
    so the test is neither PASS nor FAIL, in pytest's summary and in the report."""
    thresholds = tmp_path / "thresholds.toml"
    thresholds.write_text('[E1.itae_pos.aave]\nmax = 1.0\nunit = "rad·s²"\nwhy = "x"\n\n'
                          '[campaign.claims.E1]\nmetric = "itae_pos"\nproposed = "aave"\n'
                          'baseline = "nmpsc"\nmin_gain_pct = 22.7\n', encoding="utf-8")
    (tmp_path / "test_claim.py").write_text(PYTEST_CAMPAIGN, encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q",
                        str(tmp_path / "test_claim.py"), "--target", "model",
                        "--thresholds", str(thresholds), "--runs-dir", str(tmp_path / "runs"),
                        "--campaign-workers", "0", "--rootdir", str(tmp_path)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    out = p.stdout + p.stderr
    assert "1 inconclusive" in out, out[-3000:]
    assert "within noise: gain +22." in out
    page = next((tmp_path / "runs").glob("2*/report.html")).read_text(encoding="utf-8")
    assert "Overall: INCONCLUSIVE" in page or ">INCONCLUSIVE<" in page


def test_hil_judge_keeps_a_campaign_s_verdicts_and_says_so(serial, tmp_path):
    session = Path(serial["session"])
    thresholds = Path(__file__).resolve().parent.parent / "testcases" / "thresholds.toml"
    out = tmp_path / "rejudged.html"
    p = subprocess.run([sys.executable, "-m", "hil.cli", "judge", str(session),
                        "--thresholds", str(thresholds), "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert "that measurement had a limit and is now INFO" not in p.stderr, p.stderr
    page = out.read_text(encoding="utf-8")
    assert "campaign verdicts kept as judged" in page
    assert "not re-judged: a campaign&#39;s verdict is made from all its runs" in page \
        or "not re-judged: a campaign's verdict is made from all its runs" in page


def test_the_summary_says_what_each_verdict_rests_on():
    from reports.report_page import noise_floor_text
    assert noise_floor_text(3, 0) == (
        "Noise floor: 3 judged measurement(s) rest on a single run per configuration: no "
        "noise floor (a campaign, --campaign N, gives one).")
    assert "; 2 on campaigns" in noise_floor_text(1, 2) and noise_floor_text(0, 0) == ""


def test_a_scheduler_without_workers_is_an_error_not_a_wait(tmp_path, monkeypatch):
    from hil.session import campaign_exec
    monkeypatch.setattr(campaign_exec, "WORKER_WAIT_S", 2.0)
    cluster = DaskCluster(tmp_path, 0)
    try:
        with pytest.raises(ConfigError, match=rf"--scheduler {cluster.address}: no Dask "
                                              r"worker joined it in 2 s; start one with"):
            campaign_exec.DaskRuns(None, scheduler=cluster.address, workers=0)
    finally:
        cluster.close()


def test_a_campaign_names_the_limits_it_does_not_judge(tmp_path):
    """E2 has two cases: its entries are its test case's to judge, and the campaign
    says so instead of passing over them."""
    p = hil_run("E2", "--target", "model", "--campaign", "2", "--campaign-workers", "0",
                "--runs-dir", str(tmp_path), "--json")
    doc = json.loads(p.stdout)
    assert any(u.startswith('[E2."itae_pos[+]".aave]: 2 cells of aave') for u in doc["unjudged"])
    page = Path(doc["report"]).read_text(encoding="utf-8")
    assert "not judged" in page


TWO_CAMPAIGNS = '''
def test_two_campaigns_of_one_experiment(campaign):
    campaign("E1")
    campaign("E1", overrides={"n2": 6})
'''


def test_two_campaigns_in_one_session_keep_every_run_and_the_cache_true(tmp_path):
    """An override the run labels do not show: the two campaigns' logs are distinct
    files, and every cache entry's summary is its log's own result."""
    (tmp_path / "test_two.py").write_text(TWO_CAMPAIGNS, encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q",
                        str(tmp_path / "test_two.py"), "--target", "model", "--campaign", "2",
                        "--campaign-workers", "0", "--runs-dir", str(tmp_path / "runs"),
                        "--rootdir", str(tmp_path)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stdout[-3000:]
    session = next(d for d in (tmp_path / "runs").glob("2*") if d.is_dir())
    logs = sorted(session.glob("E1_*.mcap"))
    assert len(logs) == 8
    for entry in (tmp_path / "runs" / "cache").glob("*.json"):
        d = json.loads(entry.read_text())
        rec = read_run(entry.with_suffix(".mcap"))
        assert rec.meta["campaign"]["key"] == d["key"]
        assert rec.result["metrics"]["itae_pos"] == d["metrics"]["itae_pos"]


def test_a_cache_entry_whose_log_is_not_whole_is_not_taken(tmp_path):
    """A log cut short (a power cut after its entry was written: the bench does not
    fsync) or replaced is never handed back for its plan."""
    from hil.run.log_run import write_run_log
    from hil.session.campaign import CampaignRun, RunCache
    exp = get_experiment("E1")
    plan = campaign_plans(exp, 1, CampaignRules(), ("aave",))[0]
    import dataclasses
    short = dataclasses.replace(plan, experiment=dataclasses.replace(exp, duration_s=0.05))
    r = ModelTarget().run(short)
    log = tmp_path / "run.mcap"
    write_run_log(r, short.experiment, log).finish()
    cache = RunCache(tmp_path / "cache")
    cache.put("k" * 24, log, CampaignRun.of("k" * 24, short, r, log))
    assert cache.get("k" * 24) is not None
    cached = tmp_path / "cache" / ("k" * 24 + ".mcap")
    data = cached.read_bytes()
    cached.unlink()                      # (a new file: the session's log stays whole)
    cached.write_bytes(data[:-100])
    assert cache.get("k" * 24) is None
    cached.unlink()
    cached.write_bytes(data[:-8] + b"\0" * 8)
    assert cache.get("k" * 24) is None
