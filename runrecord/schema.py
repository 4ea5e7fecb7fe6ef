"""The run-log format: one MCAP file per experiment run, its channels and JSON schemas.

Channels (JSON messages with JSON-schema, so Foxglove opens the file). Per-period
data are written in blocks of ``BLOCK`` periods: one message holds arrays, e.g.
``/plant_state`` → ``{"k0": 0, "t0_s": 0.0, "ts_s": 1e-4, "theta_rad": [...], ...}``
(in Foxglove, plot ``/plant_state.theta_rad[:]``). Blocks keep the cost at a few
µs per period instead of ≈ 18 µs per JSON message (measured with the mcap writer).

Metadata records: ``run`` (experiment, controller, target, DUT ident, git
revision, bench file, parameters, thresholds, package versions) at the start and
``result`` (complete, trip, error, periods) at the end. Chunks are small and the
file is flushed after every block, so a run killed mid-way leaves a file that
:func:`read_run` reads up to the last complete chunk and marks *incomplete*.
"""

from __future__ import annotations

import json
import math

import numpy as np

from plant_rt.errors import HilError

BLOCK = 100
CHUNK_BYTES = 32 * 1024
PROFILE = "pmsm-hil"

#: topic → (field names); every field an array of one value per period
BLOCK_CHANNELS = {
    "/reference": ("theta_ref_rad", "omega_ref_rad_s"),
    "/plant_state": ("theta_rad", "omega_rad_s", "i_d_a", "i_q_a", "load_nm"),
    "/sensor": ("theta_meas_rad", "omega_meas_rad_s"),
    "/actuation": ("chosen_state", "applied_state", "dut_fault"),
    "/horizon": ("horizon",),
    "/loop_time": ("f2812_model_us", "loop_time_dut_us"),
    "/plant_faults": ("plant_faults",),
    "/link": ("response_us", "late", "bench_lateness_us"),
}
EVENT_TOPIC = "/events"
MEASUREMENT_TOPIC = "/measurements"
LINK_STATS_TOPIC = "/link_stats"
#: one message per injected plant fault (docs/faults.md): what, onset and end period
FAULT_TOPIC = "/faults"
#: triggered captures (hil/run/capture.py): one message per window, its columns as arrays
CAPTURE_TOPIC = "/capture"


class RunLogError(HilError):
    """An MCAP file cannot be read as one of our run logs."""


def _block_schema(topic: str) -> dict:
    props = {"k0": {"type": "integer", "description": "index of the first period"},
             "t0_s": {"type": "number"}, "ts_s": {"type": "number"}}
    for name in BLOCK_CHANNELS[topic]:
        # "number", not ["number", "null"]: Foxglove's JSON-schema parser rejects a list
        # of types and drops the channel; a missing value is still written as null, which
        # its plots skip (tests/test_foxglove_layout.py)
        props[name] = {"type": "array", "items": {"type": "number"},
                       "description": "one value per period; null where none"}
    return {"title": topic.strip("/"), "type": "object", "properties": props}


_EVENT_SCHEMA = {"title": "event", "type": "object", "properties": {
    "time_s": {"type": "number"}, "kind": {"type": "string"}, "detail": {"type": "string"}}}
_MEAS_SCHEMA = {"title": "measurement", "type": "object", "properties": {
    "name": {"type": "string"}, "value": {"type": "number"}, "unit": {"type": "string"},
    "limit_text": {"type": "string"},
    "paper": {"type": "number", "description": "the paper's value; null where it has none"},
    "outcome": {"type": "string"}}}
_FAULT_SCHEMA = {"title": "fault", "type": "object", "properties": {
    "index": {"type": "integer", "description": "its place in the plant config's faults"},
    "name": {"type": "string"}, "family": {"type": "string"},
    "description": {"type": "string"},
    "onset_period": {"type": "integer", "description": "null: the trigger never fired"},
    "end_period": {"type": "integer", "description": "first period without it; null: "
                   "active to the end (or never)"},
    "onset_s": {"type": "number"}, "end_s": {"type": "number"}}}
_CAPTURE_SCHEMA = {"title": "capture", "type": "object", "properties": {
    "name": {"type": "string"}, "trigger": {"type": "string"},
    "trigger_period": {"type": "integer"}, "trigger_s": {"type": "number"},
    "k0": {"type": "integer", "description": "first period of the window"},
    "k1": {"type": "integer", "description": "first period after the window"},
    "pre_s": {"type": "number"}, "post_s": {"type": "number"}, "ts_s": {"type": "number"},
    "columns": {"type": "object", "description": "record column → one value per period "
                                                  "of the window"}}}
_STATS_SCHEMA = {"title": "link_stats", "type": "object", "properties": {
    name: {"type": "integer"} for name in ("sent", "received", "crc_errors", "framing_errors",
                                           "unknown_ids", "wrong_direction", "timeouts",
                                           "late", "stale", "foreign_frames", "echoes",
                                           "events_dropped")}}


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def _finite_or_none(obj):
    """JSON has no NaN/inf: recursively turn them into null (never crash a log)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def _metadata(values: dict) -> dict:
    """MCAP metadata is str → str: strict JSON per value (NaN/inf become null)."""
    return {k: json.dumps(_finite_or_none(_plain(v)), default=_json_default, allow_nan=False)
            for k, v in values.items()}


def _plain(obj):
    """NumPy scalars/arrays → Python, so _finite_or_none sees floats."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.ndarray)):
        return _json_default(obj)
    return obj


def _clean(values: np.ndarray) -> list:
    """JSON has no NaN: missing values become null."""
    arr = np.asarray(values, dtype=float)
    out = arr.tolist()
    if np.isnan(arr).any():
        out = [None if math.isnan(v) else v for v in out]
    return out


