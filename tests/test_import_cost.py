"""Importing the packages must not compile any numba kernel (compile lazily, cache on disk)."""

import subprocess
import sys

CHECK = r"""
import sys
import numba.core.registry
import plant_rt, plant_rt.kernel, dsp_sim.controllers, hil.targets.closed_loop, hil.targets.model, hil.cli
from numba.core.dispatcher import Dispatcher
compiled = []
for name, mod in list(sys.modules.items()):
    if not name.startswith(("plant_rt", "hil")):
        continue
    for attr, obj in vars(mod).items():
        if isinstance(obj, Dispatcher) and obj.signatures:
            compiled.append(f"{name}.{attr}")
print("COMPILED:", compiled)
print("N_DISPATCHERS:", sum(isinstance(o, Dispatcher) for m in list(sys.modules.values())
      if getattr(m, '__name__', '').startswith(('plant_rt', 'hil')) for o in vars(m).values()))
"""


def test_import_compiles_nothing():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                         check=True).stdout
    assert "COMPILED: []" in out, out
    n = int(out.split("N_DISPATCHERS:")[1].strip())
    assert n >= 10, "the check found too few kernels to be meaningful"


def test_numba_cache_is_keyed_by_the_kernel_sources(tmp_path):
    """A kernel inlining code from another file must not be served stale from the cache.

    numba checks only the timestamp of the cached function's own file; we key the cache
    directory by a hash of all kernel sources, so editing any of them changes the dir.
    """
    code = ("import plant_rt.numba_cache as c, numba; "
            "print(numba.config.CACHE_DIR); print(c.kernel_source_hash())")
    env = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env).stdout.split()
    cache_dir, digest = out[0], out[1]
    assert cache_dir == str(tmp_path / f"kernels-{digest}")
    from plant_rt import numba_cache
    assert numba_cache.kernel_source_hash() == digest
    found = {f.relative_to(numba_cache._ROOT).as_posix() for f in numba_cache.kernel_source_files()}
    assert {"hil/targets/closed_loop.py", "hil/run/recorder.py", "plant_rt/layout.py", "dsp_sim/controllers/layout.py"} <= found
