"""The users' default, x64 off: every registry function in one subprocess with
JAX_ENABLE_X64=0 (the rest of the suite runs with x64 on), on its example arguments given
as Python lists and floats and as float32 arrays, under jit where it traces
(`tests/float32_lane_child.py`). Its outputs are float32 (bool, int32 or complex64 where
documented), finite where the float64 results are, and agree with the float64 results of
this process on the same registry arguments to float32 accuracy.
"""

import json
import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxrot

from . import registry
from .helpers import fast_jit

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: float32 results agree with float64 to this, relative to max(1, |float64 result|): the
#: inputs are rounded to float32 (a relative change of 6e-8), and the examples are away
#: from the ill-conditioned places (gimbal lock, half-turns).
TOL = 2e-5
#: Where the float32 values cannot agree: random draws differ between precisions (the
#: same key gives other bits for float32 and float64).
NOT_COMPARED = {"quat_random"}
#: The output dtypes with x64 off, by the registry's `out`.
DTYPES = {"float": "float32", "bool": "bool", "int": "int32", "complex": "complex64"}


def _float64_results():
    """registry.leaves of every function on its example arguments, in float64 (x64 on):
    the traceable ones in programs of `registry.CHUNK` functions."""
    args = {e.name: registry.example(e) for e in registry.ENTRIES}
    out = {}
    for chunk in registry.chunks(e for e in registry.ENTRIES if e.jit):
        run = fast_jit(lambda a, chunk=chunk: {e.name: e(*a[e.name]) for e in chunk})
        out.update(jax.device_get(run({e.name: args[e.name] for e in chunk})))
    return {
        e.name: registry.leaves(out[e.name] if e.jit else e(*args[e.name]))
        for e in registry.ENTRIES
    }


@pytest.fixture(scope="module")
def report():
    env = dict(os.environ, JAX_ENABLE_X64="0", JAX_PLATFORMS="cpu")
    # The jaxrot this process imported, and the tests package.
    path = [str(pathlib.Path(jaxrot.__file__).resolve().parents[1]), str(ROOT)]
    env["PYTHONPATH"] = os.pathsep.join(path + [env.get("PYTHONPATH", "")])
    child = subprocess.Popen(
        [sys.executable, "-m", "tests.float32_lane_child"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        ref = _float64_results()  # while the child runs
        out, err = child.communicate(timeout=300)
    finally:
        child.kill()
    assert child.returncode == 0, err[-3000:]
    return json.loads(out), ref


def test_float32_lane_covers_the_registry(report):
    got, _ = report
    assert set(got) == set(registry.REGISTRY)
    assert all(set(ways) == {"lists", "float32"} for ways in got.values())


@pytest.mark.parametrize("name", list(registry.REGISTRY))
def test_float32_lane(report, name):
    got, ref = report
    entry = registry.REGISTRY[name]
    ref = [np.asarray(r) for r in ref[name]]
    for way, leaves in got[name].items():
        assert isinstance(leaves, list), f"{name} ({way}): {leaves}"
        assert len(leaves) == len(ref), f"{name} ({way}): {len(leaves)} outputs"
        for i, (leaf, r) in enumerate(zip(leaves, ref, strict=True)):
            what = f"{name} ({way}) output {i}"
            values = np.asarray(leaf["values"], np.float64)
            if np.iscomplexobj(r):
                r = np.stack([r.real, r.imag], -1)
            assert list(r.shape) == list(values.shape), f"{what}: shape {values.shape}"
            # The dtype: float32 or the documented bool, int32, complex64; in objects
            # (FitResult, ...) no 64-bit JAX array either. SciPy's and Python's own
            # numbers (to_scipy, identify_euler_convention) are theirs.
            if entry.out in DTYPES:
                assert leaf["dtype"] == DTYPES[entry.out], f"{what}: {leaf['dtype']}"
            elif leaf["jax"]:
                assert leaf["dtype"] in ("float32", "bool", "int32"), f"{what}: {leaf['dtype']}"
            r = r.astype(np.float64)
            finite = np.isfinite(r)
            assert np.all(np.isfinite(values[finite])), f"{what}: not finite where float64 is"
            if name in NOT_COMPARED:
                continue
            if entry.out == "object" and leaf["dtype"].startswith("int"):
                continue  # a solver's step count: float32 may take more steps
            err = np.abs(values - r)[finite]
            bound = TOL * np.maximum(1.0, np.abs(r[finite]))
            assert np.all(err <= bound), f"{what}: float32 {values} vs float64 {r}"
