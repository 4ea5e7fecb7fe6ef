"""Run logs (MCAP) → files the lab's tools open: MDF4, MAT, CSV, Parquet.

``export_run(log, "mf4", "out.mf4")`` writes one file per run log: a master time
``time_s`` [s] and one float64 column per per-period field of the log
(:data:`runrecord.BLOCK_CHANNELS`), each with its SI unit and a comment
(:mod:`.channels`), and the run's metadata (:mod:`.document`) as the format allows.
The log is streamed (:class:`.spool.Spool`), so memory does not grow with the run's
length. The columns are :func:`runrecord.read_run`'s arrays exactly.

The libraries are imported only by the writer of their format (asammdf, scipy,
pyarrow), never by ``runrecord``: a report machine needs none of them.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from dataclasses import dataclass
from pathlib import Path

from runrecord.schema import RunLogError
from runrecord.export.channels import comment_of, unit_of
from runrecord.export.document import run_document
from runrecord.export.spool import DEFAULT_CHUNK_ROWS, Spool


@dataclass(frozen=True)
class Format:
    name: str
    suffix: str
    module: str              # runrecord.export.<module>.write(spool, out, doc, chunk_rows)
    library: str             # the import it needs
    package: str             # what to pip install for it
    text: str


FORMATS = {f.name: f for f in (
    Format("mf4", ".mf4", "mf4", "asammdf", "asammdf", "ASAM MDF 4.10 (asammdf, CANape)"),
    Format("mat", ".mat", "mat", "scipy", "scipy", "MATLAB 5 MAT-file (MATLAB, Octave)"),
    Format("csv", ".csv", "csvfile", "csv", "", "CSV, units in the header line (pandas, "
                                                "spreadsheets)"),
    Format("parquet", ".parquet", "parquet", "pyarrow", "pyarrow",
           "Apache Parquet, units in the schema metadata (pandas, polars, DuckDB)"),
)}


class ExportError(RunLogError):
    """A format that cannot be written here, or an export that failed."""


def missing_library(fmt: str) -> str | None:
    """Why ``fmt`` cannot be written here (its library is not installed), else None."""
    f = FORMATS[fmt]
    if importlib.util.find_spec(f.library) is None:
        return (f"--format {fmt} needs the Python package {f.package}, which is not "
                f"installed (pip install {f.package})")
    return None


@dataclass(frozen=True)
class Exported:
    path: Path
    periods: int
    columns: int
    complete: bool
    incomplete_reason: str | None


def export_run(log: str | Path, fmt: str, out: str | Path,
               chunk_rows: int = DEFAULT_CHUNK_ROWS,
               tmpdir: str | Path | None = None) -> Exported:
    """Export one run log to ``out`` in format ``fmt`` (a key of :data:`FORMATS`).

    The file appears only when it is whole (written beside it, then renamed). Raises
    :class:`~runrecord.RunLogError` for a log that is not one of ours,
    :class:`ExportError` for a format whose library is missing.
    """
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r} (one of {', '.join(FORMATS)})")
    why = missing_library(fmt)
    if why:
        raise ExportError(why)
    writer = importlib.import_module(f"{__name__}.{FORMATS[fmt].module}")
    out = Path(out)
    with Spool(log, tmpdir=tmpdir) as spool:
        columns = {n: {"unit": unit_of(n), "comment": comment_of(n)} for n in spool.names}
        doc = run_document(spool.record, log, columns)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.stem}.part-{os.getpid()}{out.suffix}")
        try:
            writer.write(spool, tmp, doc, chunk_rows)
            os.replace(tmp, out)
        finally:
            if tmp.exists():
                tmp.unlink()
        rec = spool.record
        return Exported(out, spool.periods, len(spool.names), rec.complete,
                        rec.incomplete_reason)


__all__ = ["ExportError", "Exported", "FORMATS", "Format", "export_run", "missing_library"]
