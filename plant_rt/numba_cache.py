"""Key numba's on-disk cache by a hash of this project's kernel sources.

numba's ``cache=True`` checks only the timestamp of the file that holds the
cached function. A kernel that *inlines* code from another file (the closed
loop inlines the plant and the controller) keeps its stale machine code when
only that other file changes — and silently computes with the old maths. We
found exactly that: after a plant change the ``model`` target still ran the old
plant. Pointing ``numba.config.CACHE_DIR`` at a directory named after a hash of
every source file that uses numba makes any change start a fresh cache.

This must run before the first ``@njit(cache=True)`` decorator executes, so
``plant_rt/__init__.py`` imports it first. ``NUMBA_CACHE_DIR``, if set, is the
parent directory (CI points it into its virtual environment).
"""

from __future__ import annotations

import ast
import hashlib
import os
import re
from pathlib import Path

import numba

_ROOT = Path(__file__).resolve().parent.parent
_USES_NUMBA = re.compile(r"^\s*(from numba\b|import numba\b)", re.MULTILINE)


def kernel_source_files(root: Path = _ROOT) -> list[Path]:
    """Every module that uses numba, plus every project module those import (transitively).

    Discovered, not listed: a new kernel file anywhere in a package next to this one
    (a package = a folder with ``__init__.py``) is in the key without anyone editing
    this file, and so is a module of constants that a kernel freezes into its machine
    code (``layout.py``). Costs a few milliseconds at import.
    """
    modules = {}
    for package in sorted(p.parent for p in root.glob("*/__init__.py")):
        for f in sorted(package.rglob("*.py")):
            parts = f.relative_to(root).with_suffix("").parts
            modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    todo = [f for f in modules.values()
            if _USES_NUMBA.search(f.read_text(encoding="utf-8", errors="replace"))]
    seen: set[Path] = set()
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        todo.extend(modules[m] for m in _imports(f, root) if m in modules)
    return sorted(seen)


def _imports(path: Path, root: Path) -> set[str]:
    """Absolute names of the modules that ``path`` imports (relative imports resolved)."""
    parts = path.relative_to(root).with_suffix("").parts
    package = parts[:-1]
    try:
        tree = ast.parse(path.read_text(encoding="utf-8", errors="replace"))
    except SyntaxError:
        return set()
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[:len(package) - node.level + 1]
                base = ".".join((*up, base) if base else up)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return names


def kernel_source_hash() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    for f in kernel_source_files():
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
