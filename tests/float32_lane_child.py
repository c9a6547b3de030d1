"""The child of `test_float32_lane`: run with JAX_ENABLE_X64=0 (the users' default), as
`python -m tests.float32_lane_child`. Calls every registry function on its example
arguments given as Python lists and floats and as float32 arrays, the traceable ones in
jitted programs of `registry.CHUNK` functions, and prints one JSON report: per function
and way of passing the arguments, the output leaves (dtype, shape, values; complex ones
as [re, im] pairs) or the error.
"""

import json
import sys

import jax
import numpy as np

from . import registry

# Each program runs once: compiled without backend optimisation (as tests/helpers.py,
# which this process cannot import: it turns x64 on).
FAST = {"xla_backend_optimization_level": 0, "xla_cpu_use_fusion_emitters": False}


def _as_lists(a):
    """An example argument as a user would type it: nested lists of Python numbers."""
    return a.tolist() if isinstance(a, np.ndarray) else a


def _as_float32(a):
    if not isinstance(a, np.ndarray):
        return a
    return a.astype(np.complex64 if np.iscomplexobj(a) else np.float32)


def _report(leaves):
    out = []
    for x in leaves:
        is_jax = isinstance(x, jax.Array)
        x = np.asarray(x)
        values = np.stack([x.real, x.imag], -1) if np.iscomplexobj(x) else x
        out.append(
            {
                "dtype": x.dtype.name,
                "jax": is_jax,
                "shape": list(x.shape),
                "values": np.asarray(values, np.float64).tolist(),
            }
        )
    return out


def main():
    assert not jax.config.jax_enable_x64, "run with JAX_ENABLE_X64=0"
    ways = {"lists": _as_lists, "float32": _as_float32}
    args = {
        way: {e.name: tuple(conv(a) for a in registry.example(e)) for e in registry.ENTRIES}
        for way, conv in ways.items()
    }
    try:
        jax.jit(lambda x: x + 1, compiler_options=FAST)(1.0)
        options = FAST
    except Exception:  # an XLA without these options
        options = None
    # programs of registry.CHUNK functions each (cheaper to compile than one of all)
    out = {way: {} for way in ways}
    for chunk in registry.chunks(e for e in registry.ENTRIES if e.jit):

        def run_traced(args, chunk=chunk):
            return {way: {e.name: e(*args[way][e.name]) for e in chunk} for way in ways}

        chunk_args = {way: {e.name: args[way][e.name] for e in chunk} for way in ways}
        res = jax.device_get(jax.jit(run_traced, compiler_options=options)(chunk_args))
        for way in ways:
            out[way].update(res[way])
    report = {}
    for way in ways:
        for e in registry.ENTRIES:
            try:
                res = out[way][e.name] if e.jit else e(*args[way][e.name])
                report.setdefault(e.name, {})[way] = _report(registry.leaves(res))
            except Exception as ex:  # reported, so that the test names the function
                report.setdefault(e.name, {})[way] = f"{type(ex).__name__}: {ex}"
    json.dump(report, sys.stdout, allow_nan=True)


if __name__ == "__main__":
    main()
