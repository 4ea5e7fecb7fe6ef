"""Importing the packages must not compile any numba kernel (compile lazily, cache on disk)."""

import subprocess
import sys

CHECK = r"""
import sys
import numba.core.registry
import plant_rt, plant_rt.kernel, hil.dsp, hil.closed_loop, hil.model_target, hil.cli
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
