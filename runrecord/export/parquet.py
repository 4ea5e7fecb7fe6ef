"""Parquet (``.parquet``) with pyarrow, for pandas, polars, DuckDB, Spark.

One float64 column per per-period column, ``time_s`` first; every field's metadata
has ``unit`` and ``comment``; the schema metadata has ``pmsm_hil.units`` (JSON: name →
unit) and ``pmsm_hil.run`` (the whole export document, JSON). A missing value is NaN
(as in :func:`runrecord.read_run`), not null.

Streams: one row group per chunk (``ParquetWriter.write_table``).
"""

from __future__ import annotations

import json
from pathlib import Path

from runrecord.export.channels import TIME, comment_of, unit_of
from runrecord.export.document import to_json

UNITS_KEY = "pmsm_hil.units"
RUN_KEY = "pmsm_hil.run"


def write(spool, out: str | Path, doc: dict, chunk_rows: int) -> None:
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq
    names = spool.names or [TIME]
    schema = pa.schema(
        [pa.field(n, pa.float64(), metadata={"unit": unit_of(n), "comment": comment_of(n)})
         for n in names],
        metadata={UNITS_KEY: json.dumps({n: unit_of(n) for n in names}, ensure_ascii=False),
                  RUN_KEY: to_json(doc)})
    with pq.ParquetWriter(str(out), schema) as w:
        wrote = False
        for _i0, chunk in spool.chunks(chunk_rows):
            w.write_table(pa.table({n: pa.array(chunk[n], pa.float64()) for n in names},
                                   schema=schema))
            wrote = True
        if not wrote:
            w.write_table(pa.table({n: pa.array(np.empty(0), pa.float64()) for n in names},
                                   schema=schema))
