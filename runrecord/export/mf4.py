"""MDF4 (ASAM MDF 4.10, ``.mf4``) with asammdf, for asammdf's GUI, CANape and the like.

One channel group ``pmsm-hil run``: the master channel ``time_s`` [s] and one float64
channel per per-period column, each with its name, SI unit and comment. The run's
metadata: the header comment (``<HDcomment>``: a one-line summary in ``<TX>``, the
headline fields as ``<e name=…>`` in ``<common_properties>``, the metrics in a
``<tree name="metrics">``), the header's project/subject/start time, and the whole
export document as the embedded attachment ``run.json`` (application/json).

Streams: the group is appended with the first chunk and extended with every further
one; asammdf keeps the samples in its temporary file, not in memory, and writes them
in data blocks of :data:`WRITE_FRAGMENT_BYTES` (a DL list of DT blocks).
"""

from __future__ import annotations

import datetime as _dt
import xml.etree.ElementTree as ET
from pathlib import Path

from runrecord.export.channels import TIME, comment_of, unit_of
from runrecord.export.document import headline, text, to_json

GROUP_NAME = "pmsm-hil run"
ATTACHMENT = "run.json"
_SYNC_TIME = 1               # MDF4 cn_sync_type: time
#: size of the data blocks asammdf writes (and so buffers); its default is 4 MiB
WRITE_FRAGMENT_BYTES = 1 << 20


def header_comment(doc: dict) -> str:
    """The ``<HDcomment>`` XML: summary, headline fields and metrics."""
    root = ET.Element("HDcomment")
    ET.SubElement(root, "TX").text = summary_line(doc)
    common = ET.SubElement(root, "common_properties")
    for key, value in headline(doc).items():
        ET.SubElement(common, "e", name=key).text = value
    metrics = ET.SubElement(common, "tree", name="metrics")
    for key, value in doc["metrics"].items():
        ET.SubElement(metrics, "e", name=str(key)).text = text(value)
    return ET.tostring(root, encoding="unicode")


def summary_line(doc: dict) -> str:
    run = doc["run"]
    words = [f"pmsm-hil run {run.get('experiment', '?')} {run.get('case', '')} "
             f"{run.get('point', '')} {run.get('controller', '?')}".replace("  ", " "),
             f"target {run.get('target', '?')}", f"git {run.get('git_revision', '?')}"]
    if not doc["complete"]:
        words.append(f"INCOMPLETE: {doc['incomplete_reason']}")
    return "; ".join(words) + f"; from {doc['source']} (full metadata: attachment "\
                              f"{ATTACHMENT})"


def _start_time(doc: dict):
    started = doc["run"].get("started_utc")
    try:
        t = _dt.datetime.fromisoformat(started)
    except (TypeError, ValueError):
        return None
    return t if t.tzinfo else t.replace(tzinfo=_dt.timezone.utc)


def write(spool, out: str | Path, doc: dict, chunk_rows: int) -> None:
    from asammdf import MDF, Signal
    names = [n for n in spool.names if n != TIME]
    mdf = MDF(version="4.10")
    mdf.configure(write_fragment_size=WRITE_FRAGMENT_BYTES)
    try:
        for i0, chunk in spool.chunks(chunk_rows):
            t = chunk[TIME]
            if i0 == 0:
                mdf.append([Signal(chunk[n], t, name=n, unit=unit_of(n), comment=comment_of(n),
                                   master_metadata=(TIME, _SYNC_TIME)) for n in names],
                           acq_name=GROUP_NAME, comment=summary_line(doc))
                mdf.groups[0].channels[0].comment = comment_of(TIME)     # the master
            else:
                mdf.extend(0, [(t, None)] + [(chunk[n], None) for n in names])
        mdf.header.comment = header_comment(doc)
        mdf.header.project = "pmsm-hil"
        mdf.header.subject = f"{doc['run'].get('experiment', '')} " \
                             f"{doc['run'].get('controller', '')}".strip()
        start = _start_time(doc)
        if start is not None:
            mdf.header.start_time = start
        mdf.attach(to_json(doc, indent=1).encode(), file_name=ATTACHMENT,
                   comment="pmsm-hil run metadata, measurements, events (JSON)",
                   mime="application/json", embedded=True)
        mdf.save(out, overwrite=True, compression=0)
    finally:
        mdf.close()
