"""A run log's columns, streamed to temporary files: what the writers read, in chunks.

One pass over the MCAP file (:func:`runrecord.reader.iter_blocks`) writes every block's
values to one raw float64 file per column, at its period's offset; the writers then
read ``chunk_rows`` periods at a time. Memory stays bounded whatever the run's length
(one block and one chunk), and the writers know the columns, the number of periods and
every metadata record — the ``result`` record and the measurements come at the end of
a log — before they write anything.

The spool gives exactly :func:`runrecord.read_run`'s arrays: the same blocks (the
iterator's validation), the same conversion (:func:`runrecord.reader.block_arrays`),
NaN where no block wrote, and ``time_s`` from the blocks of every topic laid over each
other in the order the topics first appear, as ``read_run`` does.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from runrecord.reader import RunRecord, block_arrays, iter_blocks
from runrecord.schema import BLOCK_CHANNELS
from runrecord.export.channels import TIME

DEFAULT_CHUNK_ROWS = 65536
_FILL_ROWS = 65536           # a gap is filled this many values at a time


class _Column:
    """One column in a raw file: values at their offsets, ``fill`` where none came."""

    def __init__(self, path: Path, dtype, fill):
        self.dtype = np.dtype(dtype)
        self.fill = fill
        self.length = 0
        self._fh = open(path, "w+b")
        self._pos = 0                # the file's position, in values

    def put(self, k0: int, values: np.ndarray) -> None:
        if k0 > self.length:         # a gap: a later topic, or a block a file skipped
            self._seek(self.length)
            for i in range(self.length, k0, _FILL_ROWS):
                self._write(np.full(min(_FILL_ROWS, k0 - i), self.fill, self.dtype))
        self._seek(k0)
        self._write(np.ascontiguousarray(values, dtype=self.dtype))
        self.length = max(self.length, k0 + len(values))

    def _seek(self, k: int) -> None:
        if k != self._pos:
            self._fh.seek(k * self.dtype.itemsize)
            self._pos = k

    def _write(self, arr: np.ndarray) -> None:
        self._fh.write(arr.tobytes())
        self._pos += len(arr)

    def read(self, i0: int, i1: int) -> np.ndarray:
        """Values [i0, i1), ``fill`` beyond what was written."""
        out = np.full(i1 - i0, self.fill, self.dtype)
        j1 = min(i1, self.length)
        if j1 > i0:
            self._fh.flush()
            raw = os.pread(self._fh.fileno(), (j1 - i0) * self.dtype.itemsize,
                           i0 * self.dtype.itemsize)
            out[:j1 - i0] = np.frombuffer(raw, self.dtype)
        return out

    def close(self) -> None:
        self._fh.close()


class Spool:
    """The columns of one run log, spooled; use as a context manager (removes the files).

    ``record``: the :class:`~runrecord.RunRecord` without ``data`` (meta, result,
    events, measurements, completeness); ``names``: the columns, ``time_s`` first,
    then the fields in :data:`~runrecord.BLOCK_CHANNELS` order (those the log has);
    ``periods``: their length. Raises :class:`~runrecord.RunLogError` for a file
    that is not a run log (before any writer has written anything).
    """

    def __init__(self, path: str | Path, tmpdir: str | Path | None = None):
        self.record = RunRecord(path=str(path))
        self._tmp = tempfile.TemporaryDirectory(prefix="hil-export-", dir=tmpdir)
        self._cols: dict[str, _Column] = {}
        self._times: dict[str, tuple[_Column, _Column]] = {}   # topic → (time, covered)
        self.periods = 0
        try:
            for topic, m in iter_blocks(path, self.record):
                k0, length, values, t = block_arrays(topic, m)
                for name, vals in values.items():
                    self._column(name).put(k0, vals)
                tcol, cover = self._topic_time(topic)
                tcol.put(k0, t)
                cover.put(k0, np.ones(length, np.uint8))
                self.periods = max(self.periods, k0 + length)
        except BaseException:
            self.close()
            raise
        order = [n for names in BLOCK_CHANNELS.values() for n in names]
        self.names = ([TIME] + sorted(self._cols, key=order.index)) if self._cols else []

    def _column(self, name: str) -> _Column:
        if name not in self._cols:
            self._cols[name] = _Column(Path(self._tmp.name) / f"{name}.f8", np.float64, np.nan)
        return self._cols[name]

    def _topic_time(self, topic: str) -> tuple[_Column, _Column]:
        if topic not in self._times:
            stem = Path(self._tmp.name) / topic.strip("/")
            self._times[topic] = (_Column(stem.with_suffix(".t"), np.float64, np.nan),
                                  _Column(stem.with_suffix(".c"), np.uint8, 0))
        return self._times[topic]

    def read(self, name: str, i0: int = 0, i1: int | None = None) -> np.ndarray:
        """Column ``name``, periods [i0, i1) (default: to the end), float64."""
        i1 = self.periods if i1 is None else min(i1, self.periods)
        if name != TIME:
            return self._cols[name].read(i0, i1)
        out = np.full(i1 - i0, np.nan)
        for tcol, cover in self._times.values():   # topics in the order they first came
            mask = cover.read(i0, i1).astype(bool)
            out[mask] = tcol.read(i0, i1)[mask]
        return out

    def chunks(self, rows: int = DEFAULT_CHUNK_ROWS):
        """``(i0, {name: values})`` for consecutive ranges of at most ``rows`` periods."""
        for i0 in range(0, self.periods, rows):
            i1 = min(i0 + rows, self.periods)
            yield i0, {name: self.read(name, i0, i1) for name in self.names}

    def column_chunks(self, name: str, rows: int = DEFAULT_CHUNK_ROWS):
        """Column ``name`` in consecutive pieces of at most ``rows`` periods."""
        for i0 in range(0, self.periods, rows):
            yield self.read(name, i0, i0 + rows)

    def close(self) -> None:
        for col in self._cols.values():
            col.close()
        for tcol, cover in self._times.values():
            tcol.close()
            cover.close()
        self._cols, self._times = {}, {}
        self._tmp.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


__all__ = ["DEFAULT_CHUNK_ROWS", "Spool"]
