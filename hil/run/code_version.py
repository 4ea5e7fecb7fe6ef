"""Which code made a number: a hash over the sources that decide a run's results.

A campaign's run cache keys its entries with it (a cached run of other code is never
taken), a Dask worker with other code is refused, and a conformance report names the
bench that checked the DUT with it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

#: the packages and the firmware whose source decides a run's numbers
_CODE_ROOTS = ("plant_rt", "dsp_sim", "drivers", "runrecord", "hil/plan", "hil/run",
               "hil/targets", "hil/dut", "firmware/src", "firmware/host", "firmware/pil")
_CODE_VERSION = None


def code_version() -> str:
    """SHA-256 over the source files that decide a run's numbers (the installed
    packages and, in a checkout, the firmware sources): a cached run of other code is
    never taken, and a worker of a cluster with other code is refused."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import plant_rt
        top = Path(plant_rt.__file__).resolve().parent.parent
        h = hashlib.sha256()
        for root in _CODE_ROOTS:
            base = top / root
            if not base.is_dir():
                continue
            for f in sorted(base.rglob("*")):
                if f.is_file() and f.suffix in (".py", ".c", ".h", ".ld") \
                        and "__pycache__" not in f.parts:
                    h.update(f.relative_to(top).as_posix().encode())
                    h.update(b"\0")
                    h.update(f.read_bytes())
        _CODE_VERSION = h.hexdigest()[:16]
    return _CODE_VERSION
