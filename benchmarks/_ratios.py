"""Rows measured as ratios of two sides timed in turns: `jax.vmap(f)` against `f` on the
batched array, the start-up time of `import jaxrot` and `jaxrot --help` against
`import jax`, and eager calls of `fit_rotation` (and of its gradient) against jitted ones."""

from __future__ import annotations

import os
import sys
import time

import numpy as np
from _cases import jaxrot_fn, make_inputs, to_device
from _hlo import compare
from _timing import alternate, alternate_commands


def bench_vmap(ops, sizes, repeats, min_time):
    """`jax.jit(jax.vmap(f))` over the batch axis against `jax.jit(f)` on the same batched
    arrays: time per call of both, the ratio vmap / batched of each alternated pair, the
    kernels of both optimised HLO modules, and the largest difference of the outputs."""
    import jax

    rows = []
    for n in sizes:
        for op in ops:
            args = to_device(make_inputs(op, n)["wxyz"])
            f = jaxrot_fn(op)
            mapped, batched = jax.jit(jax.vmap(f)), jax.jit(f)
            t = alternate(mapped, args, batched, args, repeats, min_time)
            hlo = compare(jax.vmap(f), f, args)
            diff = float(np.max(np.abs(np.asarray(mapped(*args)) - np.asarray(batched(*args)))))
            row = {
                "op": op,
                "n": n,
                "vmap": t["a"],
                "batched": t["b"],
                "ratio": t["ratio"],
                "kernels": hlo["kernels"],
                "transposes": hlo["transposes"],
                "same_hlo": hlo["same_hlo"],
                "max_abs_diff": diff,
            }
            rows.append(row)
            r = t["ratio"]
            print(
                f"  {op:22s} N={n:<8d} vmap/batched {r['median']:.2f} "
                f"({r['min']:.2f}-{r['max']:.2f}), kernels {hlo['kernels'][0]} vs "
                f"{hlo['kernels'][1]}, transposes {hlo['transposes'][0]} vs "
                f"{hlo['transposes'][1]}, "
                f"same HLO: {hlo['same_hlo']}, max |diff| {diff:.1e}",
                flush=True,
            )
    return rows


def bench_startup(repeats):
    """Wall time of `python -c "import jaxrot"` and of `python -m jaxrot --help` (the entry
    point of the `jaxrot` command), each against `python -c "import jax"` in turns."""
    py = sys.executable
    base = [py, "-c", "import jax"]
    env = dict(os.environ)
    rows = {}
    for name, cmd in (
        ("import jaxrot", [py, "-c", "import jaxrot"]),
        ("jaxrot --help", [py, "-m", "jaxrot", "--help"]),
    ):
        t = alternate_commands(cmd, base, repeats, env=env)
        rows[name] = {"time": t["a"], "import_jax": t["b"], "ratio": t["ratio"]}
        r = t["ratio"]
        print(
            f"  {name:14s} {t['a']:.2f} s against import jax {t['b']:.2f} s: "
            f"{r['median']:.2f} ({r['min']:.2f}-{r['max']:.2f})",
            flush=True,
        )
    return {"repeats": repeats, "rows": rows}


EAGER_FIT = dict(loss="cauchy", with_translation=True, with_scale=True)


def _hlo_instructions(compiled):
    """Instructions of an optimised HLO module (every computation, fusions included)."""
    return sum(" = " in line for line in compiled.as_text().splitlines())


def bench_eager_fit(repeats, min_time, n=1000):
    """`fit_rotation` (Cauchy, with translation and scale, float32, N points) called as the
    docs call it, without `jax.jit`, against `jax.jit` of the same call, and `jax.grad`
    through it eagerly against the jitted gradient: both after their first call, in turns.
    Also the first-call (trace + compile + run) time of the jitted forward and gradient
    and the instructions of their optimised HLO, measured first, on empty caches."""
    import jax

    import jaxrot

    rng = np.random.default_rng(11)
    src = rng.normal(size=(n, 3)).astype(np.float32)
    # a cyclic permutation of the axes is a rotation (a reversal would be a reflection)
    dst = (1.5 * src[:, [1, 2, 0]] + 0.3 + 0.01 * rng.normal(size=src.shape)).astype(np.float32)
    args = to_device((src, dst))

    def fwd(a, b):
        return jaxrot.fit_rotation(a, b, **EAGER_FIT).matrix

    def loss(a, b):
        return jax.numpy.sum(jaxrot.fit_rotation(a, b, **EAGER_FIT).matrix)

    grad = jax.grad(loss, argnums=(0, 1))
    jax.clear_caches()
    out = {"n": n, "options": dict(EAGER_FIT)}
    for name, fn in (("forward", fwd), ("gradient", grad)):
        t0 = time.perf_counter()
        lowered = jax.jit(fn).lower(*args)
        compiled = lowered.compile()
        jax.block_until_ready(compiled(*args))
        out[f"first_call_{name}"] = time.perf_counter() - t0
        out[f"hlo_{name}"] = _hlo_instructions(compiled)
    rows = {}
    for name, fn in (("forward", fwd), ("gradient", grad)):
        t = alternate(fn, args, jax.jit(fn), args, repeats, min_time)
        rows[name] = {"eager": t["a"], "jit": t["b"], "ratio": t["ratio"]}
        r = t["ratio"]
        print(
            f"  fit_rotation {name:8s} eager {t['a'] * 1e3:.2f} ms, jit {t['b'] * 1e3:.2f} ms: "
            f"{r['median']:.2f} ({r['min']:.2f}-{r['max']:.2f}); first jitted call "
            f"{out[f'first_call_{name}']:.2f} s, {out[f'hlo_{name}']} HLO instructions",
            flush=True,
        )
    out["rows"] = rows
    return out
