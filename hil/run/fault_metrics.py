"""What a run with injected plant faults measures: when the fault came, when the DUT
reported it, and what the current did in between (docs/faults.md).

From the record alone (``plant_faults``: the mask of the faults active in each period,
``dut_fault``: the DUT's fault code in each period's answer), so the numbers are the same
on every target and can be recomputed from a log.
"""

from __future__ import annotations

import numpy as np

from drivers.protocol import DUT_FAULTS

#: the fault metrics' units (merged into run_metrics.METRIC_UNITS)
FAULT_METRIC_UNITS = {"onset_period": "", "detection_period": "", "detection_periods": "",
                      "detection_time_s": "s", "dut_fault_code": "",
                      "peak_current_after_fault_a": "A"}


def fault_windows(data: dict, plant) -> list[dict]:
    """Each injected fault of the run: its onset and end period (None: not reached /
    lasted to the end), from the recorded mask."""
    mask = np.nan_to_num(np.asarray(data.get("plant_faults", ())), nan=0.0).astype(np.int64)
    out = []
    for i, fault in enumerate(getattr(plant, "faults", ())):
        on = np.flatnonzero((mask >> i) & 1)
        onset = int(on[0]) if len(on) else None
        end = int(on[-1]) + 1 if len(on) else None
        if end is not None and end >= len(mask):
            end = None                       # still active in the last period
        out.append({"index": i, "name": fault.name, "family": fault.FAMILY,
                    "description": fault.describe(), "onset_period": onset,
                    "end_period": end,
                    "onset_s": None if onset is None else onset * plant.ts_s,
                    "end_s": None if end is None else end * plant.ts_s})
    return out


def fault_metrics(data: dict, plant) -> dict:
    """``onset_period`` (of the run's first fault), ``detection_period`` (the first
    period whose answer carries a DUT fault: before the onset means a false trip),
    ``detection_periods`` (their difference), ``dut_fault_code`` (0: none),
    ``peak_current_after_fault_a``. NaN where there is none."""
    if not getattr(plant, "faults", ()):
        return {}
    windows = fault_windows(data, plant)
    onset = windows[0]["onset_period"]
    code = np.nan_to_num(np.asarray(data["dut_fault"]), nan=0.0)
    hits = np.flatnonzero(code > 0)
    detection = int(hits[0]) if len(hits) else None
    i_abs = np.hypot(data["i_d_a"], data["i_q_a"])
    nan = float("nan")
    return {
        "onset_period": nan if onset is None else float(onset),
        "detection_period": nan if detection is None else float(detection),
        "detection_periods": (float(detection - onset)
                              if detection is not None and onset is not None else nan),
        "detection_time_s": (float(detection - onset) * plant.ts_s
                             if detection is not None and onset is not None else nan),
        "dut_fault_code": 0.0 if detection is None else float(code[detection]),
        "peak_current_after_fault_a": (float(np.max(i_abs[onset:]))
                                       if onset is not None and onset < len(i_abs) else nan),
    }


def fault_name(code) -> str:
    """A DUT fault code in words ("none" for 0)."""
    code = int(code) if code == code else 0
    return DUT_FAULTS.get(code, "none" if code == 0 else f"unknown code {code}")
