"""What an exported file says about its run, besides the columns: one JSON document.

Every format carries it whole (MDF4: an embedded attachment ``run.json``; MAT: JSON
strings in the ``meta`` struct; Parquet: the schema metadata key ``pmsm_hil.run``), and
the often-read fields also as plain strings (:func:`headline`).
"""

from __future__ import annotations

import json
from pathlib import Path

from runrecord.reader import RunRecord
from runrecord.schema import _finite_or_none, _json_default, _plain

FORMAT_VERSION = 1
#: the ``run`` metadata fields shown as plain strings (MDF4 header, MAT ``meta``)
HEADLINE = ("experiment", "title", "case", "point", "controller", "target", "timing", "link",
            "dut", "git_revision", "started_utc", "host", "sensing")


def run_document(rec: RunRecord, source: str | Path, columns: dict) -> dict:
    """The run as exported: the log's metadata records, measurements, events, link
    statistics, the injected plant faults (onset and end period) and the triggered
    captures' windows (the columns are the run's own), completeness, and the exported
    ``columns`` (name → {unit, comment})."""
    return {
        "format": "pmsm-hil run export", "format_version": FORMAT_VERSION,
        "source": Path(source).name,
        "complete": rec.complete, "incomplete_reason": rec.incomplete_reason,
        "run": rec.meta, "result": rec.result, "metrics": rec.result.get("metrics") or {},
        "measurements": rec.measurements, "events": rec.events,
        "link_stats": rec.link_stats,
        "faults": rec.faults,
        "captures": [{k: v for k, v in c.items() if k != "columns"} for c in rec.captures],
        "columns": columns,
    }


def to_json(doc: dict, indent: int | None = None) -> str:
    """Strict JSON (NaN/inf become null, NumPy values plain)."""
    return json.dumps(_finite_or_none(_plain(doc)), default=_json_default, allow_nan=False,
                      indent=indent, ensure_ascii=False)


def text(value) -> str:
    """A metadata value as one string: strings as they are, None as '', else JSON."""
    if value is None:
        return ""
    if isinstance(value, str):
        return value
    return to_json(value)


def headline(doc: dict) -> dict[str, str]:
    """The often-read fields as strings: the ``run`` record's :data:`HEADLINE` fields,
    the source file, completeness and the number of periods."""
    run = doc["run"]
    out = {k: text(run.get(k)) for k in HEADLINE}
    out["source"] = doc["source"]
    out["complete"] = "true" if doc["complete"] else "false"
    out["incomplete_reason"] = text(doc["incomplete_reason"])
    out["periods"] = text(doc["result"].get("periods"))
    return out


__all__ = ["FORMAT_VERSION", "HEADLINE", "headline", "run_document", "text", "to_json"]
