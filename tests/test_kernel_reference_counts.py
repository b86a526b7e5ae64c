"""No compiled part returns an array across the boundary between counted and uncounted code.

The kernel's per-agent loop runs without reference counting (``_nrt=False``).
numba compiles a called function with its caller's choice of counting, and
keys a function's compiled versions (in memory and on disk) by signature alone:
so a part that returns an array, compiled as an ordinary call, is shared by the
kernel and by counting callers (the python path, ``normalize.apply``, a test)
— one of them then frees an array still in use (heap corruption, seen as
``malloc(): unaligned tcache chunk`` long after) or leaks it.  Parts that
return arrays are therefore inlined at numba IR level.  This test runs every
dense encoder and scaling on both engines in one process, then checks that no
compiled function of tdlab's modules returns an array from code compiled
without counting.
"""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys

import numpy as np
import pytest

#: CI's second command runs this module (it compiles every dense part in an empty numba cache: no faster
#: equivalent; pyproject.toml, marker ``ci``).
pytestmark = pytest.mark.ci

def _holds_array(numba_type) -> bool:
    from numba.core import types

    if isinstance(numba_type, types.Array):
        return True
    return isinstance(numba_type, types.BaseTuple) and any(_holds_array(t) for t in numba_type.types)


def uncounted_array_returns() -> list[str]:
    """Compiled versions of tdlab's own functions (not the assembled kernels) returning arrays without counting."""
    from numba.core.registry import CPUDispatcher

    found = []
    for dispatcher in (o for o in gc.get_objects() if isinstance(o, CPUDispatcher)):
        module = getattr(dispatcher.py_func, "__module__", "") or ""
        if not module.startswith("tdlab."):
            continue
        for result in dispatcher.overloads.values():
            if _holds_array(result.signature.return_type) and not result.target_context.enable_nrt:
                found.append(f"{module}.{dispatcher.py_func.__name__}{result.signature}")
    return found


def run_every_dense_part_on_both_engines() -> None:
    """Every dense encoder and scaling on both engines, then a counting caller of the shared scalings."""
    import tdlab
    from tdlab.features import normalize

    features = [
        {"kind": "random_units", "scales": [1.0], "units_per_scale": 8, "normalize": "standardize"},
        {"kind": "random_units", "scales": [1.0], "units_per_scale": 8},
        {"kind": "polynomial", "order": 2},
        {"kind": "fourier", "order": 2},
        {"kind": "rbf", "centres": 3},
        {"kind": "tiles", "tilings": 2, "tiles": 4, "iht_size": 256},
    ]
    study = {"name": "refcounts", "env": {"id": "MountainCar-v0", "max_episode_steps": 20},
             "learner": {"kind": "linear", "alpha": 0.01, "gamma": 1.0}, "exploration": {"epsilon": 0.1},
             "features": features[0], "episodes": 2, "seeds": 1, "seed": 5, "test_episodes": 1,
             "cases": [{"label": f"case {i}", "features": f} for i, f in enumerate(features)]}
    for engine in ("compiled", "python"):
        tdlab.run(study, engine=engine, plots=False)
    # A counting caller of the shared scaling functions, after the kernels used them: the arrays survive.
    obs, shift, scale, out = np.array([-0.5, 0.01]), np.array([-0.3, 0.0]), np.array([0.9, 0.07]), np.zeros(2)
    for _ in range(1000):
        normalize.apply(normalize.AFFINE, obs, shift, scale, out)
    assert np.allclose(out, (obs - shift) / scale, rtol=1e-15)


CHILD = """
import json, sys
sys.path.insert(0, sys.argv[1])
import test_kernel_reference_counts as check
check.run_every_dense_part_on_both_engines()
print(json.dumps(check.uncounted_array_returns()))
"""


def test_parts_returning_arrays_are_never_compiled_as_uncounted_calls(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    done = subprocess.run([sys.executable, "-c", CHILD, os.path.dirname(__file__)], env=env, cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []
