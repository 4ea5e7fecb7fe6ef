"""thresholds.toml: the shipped file loads; bad entries name the entry and the key."""

from pathlib import Path

import pytest

from runrecord.measurements import Limit, Measurement
from hil.plan.experiments import paper_value
from runrecord.thresholds import load_thresholds, parse_thresholds
from plant_rt.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_thresholds_load_and_every_limit_has_its_paper_value():
    t = load_thresholds(ROOT / "testcases" / "thresholds.toml")
    e1 = t[("E1", "itae_pos", "aave")]
    assert paper_value("E1", "itae_pos", "aave") == 0.7771
    assert e1.limit.low == pytest.approx(0.7771 * 0.9, abs=1e-4)
    assert all(th.why for th in t.values())
    # the fault-reaction experiments are not in the paper: their limits come from the
    # drive protection's specification, and say so
    from hil.plan.fault_experiments import FAULT_EXPERIMENTS
    missing = [k for k in t if paper_value(*k) is None and k[0] not in FAULT_EXPERIMENTS]
    assert not missing, f"thresholds without a paper value in hil/plan/experiments.py: {missing}"
    faults = [th for k, th in t.items() if k[0] in FAULT_EXPERIMENTS]
    assert faults and all("docs/faults.md" in th.why or "hard trip" in th.why for th in faults)


def test_a_paper_value_in_the_thresholds_file_is_refused_and_says_where_they_live():
    doc = {"E1": {"itae_pos": {"aave": {"max": 1, "unit": "x", "why": "y", "paper": 0.7}}}}
    with pytest.raises(ConfigError, match="paper values live in one place"):
        parse_thresholds(doc, "t.toml")


@pytest.mark.parametrize("doc, words", [
    ({"E1": {"itae_pos": {"aave": {"max": 1.0, "unit": "x"}}}}, "needs why"),
    ({"E1": {"itae_pos": {"aave": {"unit": "x", "why": "y"}}}}, "a limit needs low, high"),
    ({"E1": {"itae_pos": {"aave": {"min": 2, "max": 1, "unit": "x", "why": "y"}}}},
     "inverted limit"),
    ({"E1": {"itae_pos": {"aave": {"max": "1", "unit": "x", "why": "y"}}}},
     "max = '1' must be a number"),
    ({"E1": {"itae_pos": {"aave": {"max": 1, "unit": "x", "why": "y", "tol": 2}}}},
     "unknown key(s) tol"),
    ({"E1": 3}, "[E1] must be a table"),
])
def test_bad_threshold_entries_name_entry_and_key(doc, words):
    with pytest.raises(ConfigError) as exc:
        parse_thresholds(doc, "thr.toml")
    assert "thr.toml" in str(exc.value) and words in str(exc.value)


def test_malformed_thresholds_file(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text("[E1\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_thresholds(p)
    with pytest.raises(ConfigError, match="not found"):
        load_thresholds(tmp_path / "missing.toml")


def test_measurement_outcomes_and_limit_text():
    lim = Limit(low=0.7, high=0.85)
    assert str(lim) == "0.7 … 0.85" and Limit(high=1).text("s") == "≤ 1 s"
    assert Measurement("m", 0.8, "", lim).outcome == "PASS"
    assert Measurement("m", 0.9, "", lim).outcome == "FAIL"
    assert Measurement("m", float("nan"), "", lim).outcome == "FAIL"     # NaN never passes
    assert Measurement("m", 5.0).outcome == "INFO"
    back = Measurement.from_dict({**Measurement("m", float("nan"), "", lim).to_dict(),
                                  "value": None})
    assert back.outcome == "FAIL"
