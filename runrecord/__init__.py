"""The run record: what one experiment run leaves on disk, and how to read it back.

This is the layer below both ``hil`` (which writes runs) and ``reports`` (which reads
them): the MCAP schema, the writer, the reader, and the measurement types with their
declared limits. It knows nothing of experiments, targets or controllers, so a report
can be built on a machine that has only this package and the log files.
"""

from runrecord.measurements import (FAIL, INCONCLUSIVE, INFO, PASS, InconclusiveRun, Limit,
    Measurement, UnjudgedMeasurement)
from runrecord.provenance import git_revision, package_versions
from runrecord.reader import RunRecord, read_run
from runrecord.schema import BLOCK, BLOCK_CHANNELS, RunLogError
from runrecord.writer import RunLog

__all__ = ["BLOCK", "BLOCK_CHANNELS", "FAIL", "INCONCLUSIVE", "INFO", "InconclusiveRun",
           "Limit", "Measurement", "PASS", "UnjudgedMeasurement",
           "RunLog", "RunLogError", "RunRecord", "git_revision", "package_versions",
           "read_run"]
