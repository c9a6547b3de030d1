"""Rows measured as ratios of two sides timed in turns: `jax.vmap(f)` against `f` on the
batched array, and the start-up time of `import jaxrot` and `jaxrot --help` against
`import jax`."""

from __future__ import annotations

import os
import sys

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
