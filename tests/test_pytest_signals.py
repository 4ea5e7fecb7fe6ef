"""The ``signals`` fixture in a real pytest session (pytester, subprocess: numba cannot be
imported twice into one process): every check is a Measurement whose limit comes from
the thresholds file, logged to the run's MCAP with its plot data and its parameters."""

from __future__ import annotations

import json
import textwrap


from runrecord import read_run

THRESHOLDS = textwrap.dedent("""
    [E2."in_band_fraction[load step]".aave]
    min = 0.0
    unit = ""
    why = "test: any share passes"

    [E2."in_band_fraction[tight]".aave]
    min = 0.99
    unit = ""
    why = "test: a band of ±0.01 rad around θ* that θ, lagging θ̇*/Kp, cannot keep"

    [E2."settling_time_s[wrong unit]".aave]
    max = 5.0
    unit = "ms"
    why = "test: a limit in another unit than the check's"
""")

SESSION = textwrap.dedent("""
    import dataclasses
    import pytest
    from hil.plan.experiments import EXPERIMENTS
    from plant_rt.errors import ConfigError

    E2 = dataclasses.replace(EXPERIMENTS["E2"], duration_s=0.4)

    @pytest.fixture(scope="module")
    def run(hil_session):
        return hil_session.run(E2, ("aave",)).get(controller="aave", case="+")

    def band(signals, run, name, abs_tol, time_tol_s=0.0044):
        d = run.data
        return signals.in_band(name, d["time_s"], d["theta_rad"], d["theta_ref_rad"],
                               abs_tol=abs_tol, time_tol_s=time_tol_s, window=(0.3, 0.4),
                               experiment="E2", controller="aave", run=run, label="θ",
                               signal_unit="rad")

    def test_a_check_takes_its_limit_from_the_thresholds_file(run, signals):
        m = band(signals, run, "in_band_fraction[load step]", 1.1)
        assert m.passed and 0 <= m.value <= 1 and str(m.limit) == "≥ 0"
        assert "abs_tol = 1.1" in m.note and "time_tol_s = 0.0044" in m.note
        assert m.attachment["kind"] == "band" and m.attachment["unit"] == "rad"

    def test_a_failing_check_is_a_fail_with_its_plot(run, signals):
        m = band(signals, run, "in_band_fraction[tight]", 0.01, time_tol_s=0.0)
        assert m.outcome == "FAIL" and m.value < 0.99
        assert len(m.attachment["time_s"]) <= 600

    def test_a_check_without_an_entry_is_an_error_naming_the_key(run, signals):
        with pytest.raises(ConfigError, match=r'no limit for \\[E2."in_band_fraction\\[x\\]".aave\\]'):
            band(signals, run, "in_band_fraction[x]", 1.0)

    def test_info_checks_and_step_figures(run, signals):
        d = run.data
        m = signals.overshoot("overshoot_pct[start]", d["time_s"], d["omega_rad_s"],
                              initial=0.0, final=200.0, t_step=0.0, experiment="E2",
                              controller="aave", run=run, label="ω", signal_unit="rad/s",
                              info=True)
        assert m.outcome == "INFO" and m.unit == "%" and m.value >= 0
        assert m.attachment["kind"] == "step" and m.attachment["final"] == 200.0
        f = signals.follows("lag_s[ramp]", d["time_s"], d["theta_rad"], d["theta_ref_rad"],
                            max_lag_s=0.01, tol=1.0, window=(0.1, 0.3), experiment="E2",
                            controller="aave", run=run, info=True)
        assert f.unit == "s" and 0 <= f.value <= 0.01

    def test_a_limit_in_another_unit_is_an_error(run, signals):
        d = run.data
        with pytest.raises(ConfigError, match="has unit 'ms'.*the check gives 's'"):
            signals.settling_time("settling_time_s[wrong unit]", d["time_s"], d["theta_rad"],
                                  initial=0.0, final=80.0, t_step=0.0, experiment="E2",
                                  controller="aave", run=run)
""")


def test_signals_fixture_records_measurements_with_limits_and_plots(pytester, tmp_path):
    pytester.makefile(".toml", thresholds=THRESHOLDS)
    pytester.makepyfile(test_signals_session=SESSION)
    runs = tmp_path / "runs"
    report = tmp_path / "report.html"
    result = pytester.runpytest_subprocess("--target", "model", "--runs-dir", str(runs),
                                           "--report", str(report),
                                           "--thresholds", "thresholds.toml")
    result.assert_outcomes(passed=5)
    logs = list(runs.rglob("E2_plus_nominal_aave.mcap"))
    assert len(logs) == 1
    ms = {m["name"]: m for m in read_run(logs[0]).measurements}
    assert set(ms) == {"in_band_fraction[load step]", "in_band_fraction[tight]",
                       "overshoot_pct[start]", "lag_s[ramp]"}
    tight = ms["in_band_fraction[tight]"]
    assert tight["outcome"] == "FAIL" and tight["limit_text"] == "≥ 0.99"
    assert "abs_tol = 0.01" in tight["note"]
    att = tight["attachment"]
    assert att["kind"] == "band" and att["label"] == "θ" and att["params"]["abs_tol"] == 0.01
    assert 2 < len(att["time_s"]) <= 600
    assert {len(att[k]) for k in ("time_s", "signal", "low", "high")} == {len(att["time_s"])}
    assert att["time_s"][0] >= 0.3 and att["time_s"][-1] <= 0.4
    json.dumps(att, allow_nan=False)
    assert ms["overshoot_pct[start]"]["attachment"]["kind"] == "step"
