"""The op table: jaxrot against the streaming baseline and the peers, its gradient and
its compile time; SciPy's JAX backend in a subprocess; the cost of XLA:CPU primitives."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from _cases import (
    PEERS,
    jaxrot_fn,
    make_inputs,
    peer_fns,
    peer_layout,
    scipy_fns,
    streaming,
    to_device,
)
from _report import fmt_t
from _timing import CLOCK, block, first_call, safe, timeit


@dataclass
class Row:
    op: str
    n: int
    times: dict = field(default_factory=dict)  # column -> seconds or None
    grad: float | None = None
    compile: float | None = None

    def ratio(self, a, b):
        x, y = self.times.get(a), self.times.get(b)
        return None if x is None or y is None else x / y

    def best_peer(self):
        vals = [(self.times[p], p) for p in PEERS if self.times.get(p) is not None]
        return min(vals) if vals else (None, None)


def bench_ops(ops, sizes, repeats, min_time, peers, grads=True, compile_times=True):
    import jax

    jax_peers = {p: peer_fns(p) for p in peers if p in ("jaxlie", "jax.scipy")}
    np_fns = peer_fns("scipy") if "scipy" in peers else None

    rows = []
    for n in sizes:
        # One untimed call of every op first, so that the allocator's heap has grown to this
        # size's high-water mark before any figure is taken (else the first op pays for it).
        for op in ops:
            args = to_device(make_inputs(op, n)["wxyz"])
            block(jax.jit(jaxrot_fn(op))(*args))
        for op in ops:
            data = make_inputs(op, n)
            args = to_device(data["wxyz"])
            row = Row(op, n)
            fwd = jax.jit(jaxrot_fn(op))
            out = fwd(*args)
            row.times["jaxrot"] = timeit(fwd, args, repeats, min_time)
            # Twice the runs for the baseline: its large fresh output buffers make it the
            # noisiest figure (page faults), and every ratio is relative to it.
            row.times["stream"] = timeit(streaming(out.shape), args, 2 * repeats, min_time)
            for peer, fns in jax_peers.items():
                if fns is None or op not in fns:
                    row.times[peer] = None
                    continue
                pargs = to_device(data[peer_layout(peer)])
                row.times[peer] = safe(timeit, jax.jit(fns[op]), pargs, repeats, min_time)
            if "scipy" in peers:
                row.times["scipy"] = (
                    None
                    if np_fns is None or op not in np_fns
                    else safe(timeit, np_fns[op], data["xyzw"], repeats, min_time)
                )
            if grads:
                argnums = tuple(range(len(args)))
                f = jaxrot_fn(op)
                vg = jax.jit(jax.value_and_grad(lambda *a, f=f: f(*a).sum(), argnums=argnums))
                row.grad = timeit(vg, args, repeats, min_time)
            if compile_times and n == min(sizes):
                # A fresh wrapper each time: jax.jit caches compilations per function.
                f = jaxrot_fn(op)
                row.compile = first_call(lambda f=f: jax.jit(_fresh(f)), args)
            rows.append(row)
            print(f"  {op:22s} N={n:<8d} " + _row_summary(row), flush=True)
    return rows


def _fresh(f):
    return lambda *a: f(*a)


def _row_summary(row):
    parts = []
    for col, t in row.times.items():
        parts.append(f"{col}={fmt_t(t)}")
    return " ".join(parts)


# --------------------------------------------------------------------------------------
# SciPy with the JAX backend, in a subprocess
# --------------------------------------------------------------------------------------


def scipy_jax_worker(ops, sizes, repeats, min_time):
    """Runs in the subprocess: time SciPy's Rotation on JAX arrays under jax.jit."""
    import jax
    from scipy.spatial.transform import Rotation, Slerp

    fns = scipy_fns(Rotation, Slerp)
    out = {}
    for n in sizes:
        for op in ops:
            if op not in fns:
                continue
            args = to_device(make_inputs(op, n)["xyzw"])
            t = safe(timeit, jax.jit(fns[op]), args, repeats, min_time)
            out[f"{op}|{n}"] = t
    print("SCIPY_JAX_JSON " + json.dumps(out))


def run_scipy_jax(ops, sizes, repeats, min_time, timeout=900):
    env = dict(os.environ, SCIPY_ARRAY_API="1")
    script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "run.py")
    cmd = [sys.executable, script, "--scipy-jax-worker"]
    cmd += ["--ops", ",".join(ops), "--sizes", ",".join(map(str, sizes))]
    cmd += ["--repeats", str(repeats), "--min-time", str(min_time)]
    cmd += ["--clock", "wall" if CLOCK["fn"] is time.perf_counter else "cpu"]
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        print("  scipy-jax: timed out")
        return {}
    for line in proc.stdout.splitlines():
        if line.startswith("SCIPY_JAX_JSON "):
            return json.loads(line[len("SCIPY_JAX_JSON ") :])
    print("  scipy-jax: worker failed:", proc.stderr.strip().splitlines()[-1:] or proc.returncode)
    return {}


# --------------------------------------------------------------------------------------
# What the ops are made of: XLA:CPU's cost per element of a few primitives
# --------------------------------------------------------------------------------------


def bench_primitives(n, repeats, min_time):
    """Time per element of elementwise primitives on flat float32 arrays of length n, and
    of a sum over a length-3 axis (as jnp.sum and written out), under jax.jit."""
    import jax
    import jax.numpy as jnp

    from jaxrot._numerics import _trig

    rng = np.random.default_rng(3)
    x = to_device((rng.uniform(-3, 3, n).astype(np.float32),))[0]
    y = to_device((rng.uniform(-3, 3, n).astype(np.float32),))[0]
    v = to_device((rng.normal(size=(n, 3)).astype(np.float32),))[0]
    cases = {
        "copy (2x)": (lambda x: 2 * x, (x,)),
        "sqrt": (lambda x: jnp.sqrt(jnp.abs(x)), (x,)),
        "divide": (lambda x, y: x / y, (x, y)),
        "exp": (jnp.exp, (x,)),
        "tanh": (jnp.tanh, (x,)),
        "sin": (jnp.sin, (x,)),
        "cos": (jnp.cos, (x,)),
        "sin + cos": (lambda x: jnp.sin(x) + jnp.cos(x), (x,)),
        "arctan2": (jnp.arctan2, (x, y)),
        "jaxrot sincos (polynomial)": (lambda x: sum(_trig.sincos(x)), (x,)),
        "jaxrot atan2 (polynomial)": (_trig.atan2, (x, y)),
        "sum over a length-3 axis (jnp.sum)": (lambda v: jnp.sum(v * v, -1), (v,)),
        "sum over a length-3 axis (written out)": (
            lambda v: v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2],
            (v,),
        ),
    }
    out = {}
    for name, (f, args) in cases.items():
        out[name] = timeit(jax.jit(f), args, repeats, min_time) / n
    try:
        xs, ys = np.asarray(x), np.asarray(y)
        out["NumPy sin"] = timeit(np.sin, (xs,), repeats, min_time) / n
        out["NumPy arctan2"] = timeit(np.arctan2, (xs, ys), repeats, min_time) / n
    except Exception:  # noqa: BLE001
        pass
    print("  " + ", ".join(f"{k}: {t * 1e9:.2f} ns" for k, t in out.items()), flush=True)
    return {"n": n, "seconds_per_element": out}
