"""CSV (``.csv``), for pandas, spreadsheets and MATLAB's readtable.

One header line, then one line per period. Each column title is ``name [unit]``
(``time_s [s],theta_ref_rad [rad],…,horizon,…``); a title without brackets is
dimensionless. UTF-8 (``µs``, ``N·m``), comma-separated, ``\\n`` line ends. Values are
Python's shortest round-trip form of the float64 (``float(text)`` gives the logged
value back bit for bit); an empty field is a missing value (NaN). The CSV carries no
further metadata: use MF4, MAT or Parquet for that.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from runrecord.export.channels import csv_header

DEFAULT_CSV_ROWS = 2048      # rows formatted at a time (≈ 3 MB of strings)


def _cells(values) -> list[str]:
    return ["" if math.isnan(v) else repr(v) for v in values.tolist()]


def write(spool, out: str | Path, doc: dict, chunk_rows: int) -> None:
    rows = min(chunk_rows, DEFAULT_CSV_ROWS)
    with open(out, "w", encoding="utf-8", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow([csv_header(n) for n in spool.names] or [csv_header("time_s")])
        for _i0, chunk in spool.chunks(rows):
            w.writerows(zip(*(_cells(chunk[n]) for n in spool.names)))
