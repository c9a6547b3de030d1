"""Benchmark jaxrot against its peers and against the memory-bandwidth limit.

Usage:

    python benchmarks/run.py                      # full run (see below for the time)
    python benchmarks/run.py --quick              # smoke test (seconds)
    python benchmarks/run.py --json benchmarks/results.json --plot benchmarks/plot.png \\
        --markdown benchmarks/table.md --update-results benchmarks/RESULTS.md
    python benchmarks/run.py --parts vmap,startup --repeats 15 --min-time 0.05 \\
        --update-results benchmarks/RESULTS.md

`--parts` picks what runs: `ops` (the op table below), `fit` (fitting), `primitives`
(XLA:CPU's cost per element of a few primitives), `hlo` (kernels and bytes of each op's
optimised HLO), `vmap` (`jax.vmap(f)` against `f` on the batched array) and `startup`
(`import jaxrot` and `jaxrot --help` against `import jax`); `--update-results` rewrites
the section of each part that ran between its markers in RESULTS.md. The op table took
about 5 minutes on 2 idle cores (2026-12-13); `vmap` and `startup` with 15 repeats took
8 minutes together at a load average of 11 on 2 cores (2026-12-19).

Modules: `_cases.py` (inputs, ops, peers, the streaming baseline), `_timing.py` (the
timing loop and the alternation of two sides), `_ops.py` (the op table, SciPy's JAX
backend, primitives), `_fitting.py`, `_ratios.py` (the vmap and start-up rows), `_hlo.py`
(what XLA made of an op) and `_report.py` (Markdown, plot, targets).

Every figure of the op table is the median of `--repeats` (default 7) timed runs after a
warm-up call; each run is the mean of enough back-to-back calls (each one waited for
with `jax.block_until_ready`) to last at least `--min-time` seconds, so tiny batches are
not dominated by the timer. Everything runs in this process except SciPy's JAX backend,
which needs `SCIPY_ARRAY_API=1` before SciPy is first imported and so runs in a
subprocess (this same script with `--scipy-jax-worker`).

Columns:

- `jaxrot`: the op under `jax.jit`.
- `stream`: the streaming baseline, a jitted elementwise op on flat float32 arrays that
  reads exactly the bytes of the op's inputs and writes exactly the bytes of its output
  (see `streaming`). It does no arithmetic worth the name, so it is what the memory
  system allows: an op cannot be faster than this.
- `jaxlie`, `jax.scipy` (`jax.scipy.spatial.transform.Rotation`), `scipy` (SciPy
  `Rotation`, NumPy backend) and `scipy-jax` (SciPy `Rotation` on JAX arrays under
  `jax.jit`): the peers, each fed its native layout (scalar-last quaternions for the
  SciPys, prepared outside the timed region); "n/a" where a peer is not installed or has
  no such op.

Ratios: `jaxrot/stream`, `jaxrot/peer` (against the fastest peer), `grad/fwd`
(`jax.value_and_grad` of `sum(op(x))` with respect to every input, over jaxrot's forward
time) and `compile` (wall time of the first call of a freshly jitted op: trace, lower,
compile and one run, at the smallest N).

Ratio rows (`vmap`, `startup`): the two sides are timed by one process, in turns
(A B, B A, A B, ...; for `startup` each run a fresh subprocess), and the ratio of each
pair is kept; the tables give its median and
its range, so that a slow phase of a shared machine shows as spread, not as a ratio.

Allocator: a fresh output of a few tens of MB is above glibc's mmap threshold, so every
call would page-fault its output in (2-4x on the (N, 3, 3) ops at N = 10^6, for jaxrot,
the baseline and the peers alike, and bimodal from call to call). The script therefore
re-executes itself once with `MALLOC_MMAP_MAX_=0` and a large `MALLOC_TRIM_THRESHOLD_`,
so that freed buffers are reused, as in a long-running program; `--default-malloc` keeps
the environment as it is.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
from _cases import OPS, PEERS, QUICK_OPS
from _fitting import bench_fitting
from _hlo import hlo_profile
from _ops import bench_ops, bench_primitives, run_scipy_jax, scipy_jax_worker
from _ratios import bench_eager_fit, bench_startup, bench_vmap
from _report import (
    COLUMNS,
    machine_info,
    markdown,
    markdown_sections,
    plot,
    print_table,
    targets,
    update_results,
)
from _timing import block, use_cpu_clock

PARTS = ("ops", "fit", "primitives", "hlo", "vmap", "startup", "eager")
QUICK_PARTS = ("ops", "fit", "vmap")


def _csv(text):
    return tuple(x for x in text.split(",") if x)


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="tiny smoke run (seconds)")
    p.add_argument("--json", metavar="PATH", help="write all figures as JSON")
    p.add_argument("--plot", metavar="PATH", help="write a PNG of time per op and library")
    p.add_argument("--markdown", metavar="PATH", help="write the tables as Markdown")
    p.add_argument(
        "--update-results",
        metavar="PATH",
        help="replace the sections of the parts that ran between their markers in PATH "
        "(benchmarks/RESULTS.md)",
    )
    p.add_argument(
        "--parts",
        help="comma-separated subset of: " + ", ".join(PARTS) + " (default: all; with "
        "--quick: " + ",".join(QUICK_PARTS) + ")",
    )
    p.add_argument("--ops", help="comma-separated subset of: " + ", ".join(OPS))
    p.add_argument("--sizes", help="comma-separated batch sizes (default 10000,1000000)")
    p.add_argument("--repeats", type=int, help="timed runs per figure (default 7)")
    p.add_argument(
        "--startup-repeats", type=int, default=5, help="runs of each start-up command (5)"
    )
    p.add_argument("--min-time", type=float, default=None, help="seconds per timed run")
    p.add_argument("--peers", help="comma-separated subset of: " + ", ".join(PEERS))
    p.add_argument("--no-grad", action="store_true", help="skip value_and_grad timings")
    p.add_argument(
        "--clock", choices=("wall", "cpu"), default="wall", help="wall (default) or CPU time"
    )
    p.add_argument(
        "--default-malloc",
        action="store_true",
        help="do not re-execute with glibc's mmap disabled (see the module docstring)",
    )
    p.add_argument("--scipy-jax-worker", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    a.ops = _csv(a.ops) if a.ops else (QUICK_OPS if a.quick else OPS)
    for op in a.ops:
        if op not in OPS:
            p.error(f"unknown op {op!r}; choose from {', '.join(OPS)}")
    a.parts = _csv(a.parts) if a.parts else (QUICK_PARTS if a.quick else PARTS)
    for part in a.parts:
        if part not in PARTS:
            p.error(f"unknown part {part!r}; choose from {', '.join(PARTS)}")
    a.sizes = (
        tuple(int(float(s)) for s in _csv(a.sizes))
        if a.sizes
        else ((1000,) if a.quick else (10_000, 1_000_000))
    )
    a.repeats = a.repeats or (2 if a.quick else 7)
    if a.min_time is None:
        a.min_time = 0.0 if a.quick else 0.02
    a.peers = (
        _csv(a.peers)
        if a.peers is not None
        else (("jaxlie", "jax.scipy", "scipy") if a.quick else PEERS)
    )
    return a


def _op_rows(rows):
    out = []
    for r in rows:
        best, who = r.best_peer()
        jr = r.times["jaxrot"]
        out.append(
            {
                "op": r.op,
                "n": r.n,
                "times": {c: r.times.get(c) for c in COLUMNS},
                "vs_stream": r.ratio("jaxrot", "stream"),
                "best_peer": who,
                "vs_best_peer": None if best is None else jr / best,
                "grad": r.grad,
                "grad_over_fwd": None if r.grad is None else r.grad / jr,
                "compile": r.compile,
            }
        )
    return out


def main(argv=None):
    a = parse_args(argv)
    if argv is None and not a.default_malloc and "MALLOC_MMAP_MAX_" not in os.environ:
        env = dict(os.environ, MALLOC_MMAP_MAX_="0", MALLOC_TRIM_THRESHOLD_="4000000000")
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    use_cpu_clock(a.clock == "cpu")
    if a.scipy_jax_worker:
        scipy_jax_worker(a.ops, a.sizes, a.repeats, a.min_time)
        return 0
    parts = set(a.parts)

    load_before = os.getloadavg()[0]
    print(f"load average {load_before:.2f} on {os.cpu_count()} cores", flush=True)
    if load_before > 0.5 * (os.cpu_count() or 1):
        print("  warning: the machine is busy; timings will be noisy", flush=True)
    info = machine_info()
    import jax

    # Warm JAX up, so the first op's compile time does not include JAX's own start-up.
    block(jax.jit(lambda x: x + 1)(np.ones(3, np.float32)))

    rows = []
    if "ops" in parts:
        print("ops:", flush=True)
        rows = bench_ops(a.ops, a.sizes, a.repeats, a.min_time, a.peers, grads=not a.no_grad)
        if "scipy-jax" in a.peers:
            print("scipy-jax (subprocess, SCIPY_ARRAY_API=1):", flush=True)
            sj = run_scipy_jax(a.ops, a.sizes, a.repeats, a.min_time)
            for r in rows:
                r.times["scipy-jax"] = sj.get(f"{r.op}|{r.n}")
    fitting = {}
    if "fit" in parts:
        print("fitting:", flush=True)
        fitting = bench_fitting(a.repeats, a.min_time, quick=a.quick)
    primitives = None
    if "primitives" in parts:
        print("primitives (N = 1,000,000 elements):", flush=True)
        primitives = bench_primitives(1_000_000, a.repeats, a.min_time)
    profile = None
    if "hlo" in parts:
        print("HLO (N = 1,000,000):", flush=True)
        profile = hlo_profile(a.ops, 1_000_000)
    vmap_rows = None
    if "vmap" in parts:
        print("vmap (jax.vmap(f) against f on the batched array):", flush=True)
        vmap_rows = bench_vmap(a.ops, a.sizes, a.repeats, a.min_time)
    startup = None
    if "startup" in parts:
        print("start-up (subprocesses):", flush=True)
        startup = bench_startup(a.startup_repeats)

    eager = None
    if "eager" in parts:
        print("eager fit_rotation (against jax.jit of the same call):", flush=True)
        eager = bench_eager_fit(a.repeats, a.min_time)

    result = {
        "machine": info,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "repeats": a.repeats,
        "min_time": a.min_time,
        "clock": a.clock,
        "parts": list(a.parts),
        "rows": _op_rows(rows),
        "fitting": fitting,
        "primitives": primitives,
        "hlo": profile,
        "vmap": vmap_rows,
        "startup": startup,
        "eager": eager,
        "malloc": (
            "glibc, MALLOC_MMAP_MAX_=" + os.environ["MALLOC_MMAP_MAX_"]
            if "MALLOC_MMAP_MAX_" in os.environ
            else "default"
        ),
    }
    result["missed_targets"] = targets(result)
    print()
    print_table(result)
    if result["missed_targets"]:
        print("\ntargets missed:")
        for m in result["missed_targets"]:
            print("  -", m)
    else:
        print("\nall targets met")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(markdown(result) + "\n")
    if a.plot and result["rows"]:
        plot(result, a.plot)
    if a.update_results:
        update_results(a.update_results, markdown_sections(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
