"""Key numba's on-disk cache by a hash of this project's kernel sources.

numba's ``cache=True`` checks only the timestamp of the file that holds the
cached function. A kernel that *inlines* code from another file (the closed
loop inlines the plant and the controller) keeps its stale machine code when
only that other file changes — and silently computes with the old maths. We
found exactly that: after a plant change the ``model`` target still ran the old
plant. Pointing ``numba.config.CACHE_DIR`` at a directory named after a hash of
every kernel source file makes any change start a fresh cache.

This must run before the first ``@njit(cache=True)`` decorator executes, so
``plant_rt/__init__.py`` imports it first. ``NUMBA_CACHE_DIR``, if set, is the
parent directory (CI points it into its virtual environment).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_ROOT = Path(__file__).resolve().parent.parent
#: every folder whose modules define or inline numba kernels
KERNEL_SOURCES = ("plant_rt", "hil/dsp", "hil/closed_loop.py")


def kernel_source_hash() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for entry in KERNEL_SOURCES:
        path = _ROOT / entry
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            if f.exists():
                h.update(str(f.relative_to(_ROOT)).encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "pmsm-hil", "numba")
    return Path(base) / f"kernels-{kernel_source_hash()}"


def configure() -> Path:
    path = cache_dir()
    numba.config.CACHE_DIR = str(path)
    return path


CACHE_DIR = configure()
