"""Provenance of a run: the bench's git revision and the versions of what it ran on."""

from __future__ import annotations

import os
from pathlib import Path


def file_sha256(path) -> str | None:
    """SHA-256 of a file a verdict depends on (bench, thresholds); None when no path is
    given or the file cannot be read."""
    if not path:
        return None
    import hashlib
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def git_revision(root: str | Path | None = None) -> str:
    """Current git commit of the bench (``unknown`` outside a checkout)."""
    import subprocess
    root = Path(root or Path(__file__).resolve().parent.parent)
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        rev = out.stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions() -> dict:
    from importlib import metadata
    out = {}
    for name in ("pmsm-hil", "numpy", "numba", "pyserial", "python-can", "mcap", "pytest"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["python"] = ".".join(map(str, os.sys.version_info[:3]))
    return out
