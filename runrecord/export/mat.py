"""MAT (MATLAB 5 format, ``.mat``) with scipy.io.savemat, for MATLAB/Octave.

Variables: one n×1 double per column (``time_s``, ``theta_rad``, …); ``units`` and
``comments``, structs with one string field per column; ``meta``, a struct of strings
(the headline fields, and ``run_json``, ``result_json``, ``measurements_json``,
``events_json``, ``link_stats_json``, ``faults_json``, ``export_json``: JSON text for
``jsondecode``);
``metrics``, a struct of doubles (NaN where a metric is undefined).

Streams: savemat writes the file header and the structs; each column is then appended
as a MAT-5 ``miMATRIX`` element whose header says its length and whose data come
chunk by chunk (savemat would need the whole column in memory). The element is the one
savemat writes for an n×1 double, byte for byte (tests/test_export.py checks).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from runrecord.export.channels import comment_of, unit_of
from runrecord.export.document import headline, to_json

# MAT-5 data types and the double array class (MATLAB "MAT-File Format", ch. 1)
MI_INT8, MI_INT32, MI_UINT32, MI_DOUBLE, MI_MATRIX = 1, 5, 6, 9, 14
MX_DOUBLE_CLASS = 6
_FIELD = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")


def _tag(mdtype: int, nbytes: int) -> bytes:
    return np.array([mdtype, nbytes], dtype=np.uint32).tobytes()


def _pad8(n: int) -> int:
    return (8 - n % 8) % 8


def column_header(name: str, rows: int) -> bytes:
    """Everything of an n×1 double ``miMATRIX`` element before its 8·rows data bytes."""
    raw = name.encode("latin1")
    flags = _tag(MI_UINT32, 8) + np.array([MX_DOUBLE_CLASS, 0], dtype=np.uint32).tobytes()
    dims = _tag(MI_INT32, 8) + np.array([rows, 1], dtype=np.int32).tobytes()
    if len(raw) <= 4:            # the small data element format, as savemat writes it
        label = np.array([MI_INT8 | (len(raw) << 16)], dtype=np.uint32).tobytes() \
            + raw + b"\0" * (4 - len(raw))
    else:
        label = _tag(MI_INT8, len(raw)) + raw + b"\0" * _pad8(len(raw))
    body = flags + dims + label + _tag(MI_DOUBLE, 8 * rows)
    total = len(body) + 8 * rows
    if total >= 2**32:
        raise ValueError(f"column {name}: {rows} rows are beyond the MAT-5 format's 4 GiB "
                         "per variable")
    return _tag(MI_MATRIX, total) + body


def _fields(values: dict) -> dict:
    """Struct fields: keys that are MATLAB field names (others stay in the JSON text)."""
    return {k: v for k, v in values.items() if isinstance(k, str) and _FIELD.match(k)}


def _number(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan


def write(spool, out: str | Path, doc: dict, chunk_rows: int) -> None:
    from scipy.io import savemat
    meta = headline(doc)
    for key in ("run", "result", "measurements", "events", "link_stats", "faults"):
        meta[f"{key}_json"] = to_json(doc[key])
    meta["export_json"] = to_json(doc)
    structs = {
        "units": {n: unit_of(n) for n in spool.names},
        "comments": {n: comment_of(n) for n in spool.names},
        "meta": _fields(meta),
        "metrics": _fields({k: _number(v) for k, v in doc["metrics"].items()}),
    }
    with open(out, "wb") as fh:
        savemat(fh, structs, long_field_names=True, do_compression=False, oned_as="column")
        for name in spool.names:
            fh.write(column_header(name, spool.periods))
            for values in spool.column_chunks(name, chunk_rows):
                fh.write(np.ascontiguousarray(values, dtype=np.float64).tobytes())
