"""Names, SI units and descriptions of the exported columns (one per per-period field).

The unit comes from the name's suffix (docs/conventions.md: names carry their unit),
longest suffix first; names without one are dimensionless (switching-state indices,
the horizon, the late flag). Angles and speeds are **electrical**.
"""

from __future__ import annotations

from runrecord.schema import BLOCK_CHANNELS

TIME = "time_s"

#: name suffix → SI unit, tried in this order (``_rad_s`` before ``_rad`` and ``_s``)
SUFFIX_UNITS = (
    ("_rad_s", "rad/s"),
    ("_rad", "rad"),
    ("_nm", "N·m"),
    ("_us", "µs"),
    ("_a", "A"),
    ("_s", "s"),
)
#: names whose unit the suffix does not give ("" = dimensionless)
UNITS = {"chosen_state": "", "applied_state": "", "horizon": "", "late": "", "dut_fault": "",
         "plant_faults": ""}

COMMENTS = {
    TIME: "time at the start of period k (master channel)",
    "theta_ref_rad": "position reference θ* (electrical)",
    "omega_ref_rad_s": "speed reference ω* = Kp·(θ* − θ_meas) the bench computes "
                       "(electrical)",
    "theta_rad": "true rotor angle θ at the start of the period (electrical)",
    "omega_rad_s": "true rotor speed ω at the start of the period (electrical)",
    "i_d_a": "true d-axis current i_d",
    "i_q_a": "true q-axis current i_q",
    "load_nm": "load torque T_L",
    "theta_meas_rad": "rotor angle as the bench decodes the sample it sent (electrical)",
    "omega_meas_rad_s": "rotor speed as the bench decodes the sample it sent (electrical)",
    "chosen_state": "switching state the controller chose, index of V0 … V7",
    "applied_state": "switching state the plant applied (after the computation delay or "
                     "a late answer), index of V0 … V7",
    "horizon": "prediction horizon P the controller used (steps of Ts); NaN while the DUT "
               "is in its fault state",
    "plant_faults": "bit mask of the injected plant faults active in the period (bit i: "
                    "fault i of the run's plant config, the run's /faults topic)",
    "dut_fault": "the DUT's fault code (docs/protocol.md, Drive protection): 0 while it "
                 "runs, 1 over-current, 2 no motion, 3 under-voltage, 4 over-voltage, "
                 "5 bench trip",
    "f2812_model_us": "loop time of the TMS320F2812 model for the horizon P",
    "loop_time_dut_us": "the DUT's own loop time from its ACTUATION frame (NaN without a "
                        "link)",
    "response_us": "time from sending the sample to the DUT's answer (NaN without a link)",
    "late": "1 where the DUT's answer missed its deadline (real time), else 0",
    "bench_lateness_us": "how late the bench itself started the period (real time)",
}


def unit_of(name: str) -> str:
    """The SI unit of a column, '' when it is dimensionless."""
    if name in UNITS:
        return UNITS[name]
    for suffix, unit in SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def topic_of(name: str) -> str:
    """The run-log topic a column comes from ('' for the time)."""
    return next((t for t, names in BLOCK_CHANNELS.items() if name in names), "")


def comment_of(name: str) -> str:
    """What the column is, and the run-log topic it comes from."""
    text = COMMENTS.get(name, name)
    topic = topic_of(name)
    return f"{text}; run log {topic}" if topic else text


def csv_header(name: str) -> str:
    """A CSV column title: ``name [unit]``, the bare name when dimensionless."""
    unit = unit_of(name)
    return f"{name} [{unit}]" if unit else name


__all__ = ["COMMENTS", "SUFFIX_UNITS", "TIME", "UNITS", "comment_of", "csv_header",
           "topic_of", "unit_of"]
