"""Benchmark of `jaxrot.synchronize_rotations`: angle error against the truth and time on
synthetic graphs of 1,000 and 10,000 nodes (a ring with chords, a grid, a random graph)
with 2 degrees of noise per axis on the inlier edges and 5% or 20% outlier edges
(uniformly random rotations). Writes benchmarks/SYNCHRONIZATION.md.

    python benchmarks/synchronization.py            # the full table (float32)
    python benchmarks/synchronization.py --quick    # 1,000 nodes only

Errors are measured after aligning the global rotation (the solver fixes R_0 = I; the
truth is aligned to the estimate by the L1 median of R_i^{-1} R_hat_i, so that a few
wrong nodes do not move the alignment). Times are of the compiled solve (the compile,
measured separately, excluded): the median of `--repeats` runs, device arrays blocked.
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation as SciPyRotation

import jaxrot

NOISE_DEG = 2.0
METHODS = (
    ("spectral", "cauchy"),
    ("chordal", "cauchy"),
    ("chordal", "l2"),
)


def ring_with_chords(n, rng):
    """A ring and n/2 random chords (average degree 3)."""
    ring = np.stack([np.arange(n), (np.arange(n) + 1) % n], 1)
    chords = rng.integers(0, n, size=(n // 2, 2))
    return np.concatenate([ring, chords[chords[:, 0] != chords[:, 1]]])


def grid(n, rng):
    """A side x side grid, side = round(sqrt(n)), 4-neighbours (average degree ~4)."""
    side = round(np.sqrt(n))
    idx = np.arange(side * side).reshape(side, side)
    right = np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)
    down = np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1)
    return np.concatenate([right, down])


def random_graph(n, rng):
    """Erdos-Renyi-like: 4 n random pairs (average degree 8), plus a random spanning
    path so that it is connected."""
    pairs = rng.integers(0, n, size=(4 * n, 2))
    perm = rng.permutation(n)
    path = np.stack([perm[:-1], perm[1:]], 1)
    return np.concatenate([path, pairs[pairs[:, 0] != pairs[:, 1]]])


GRAPHS = {"ring + chords": ring_with_chords, "grid": grid, "random": random_graph}


def make_problem(graph, n, outliers, seed):
    rng = np.random.default_rng(seed)
    edges = GRAPHS[graph](n, rng)
    n = int(edges.max()) + 1
    truth = SciPyRotation.random(n, random_state=seed)
    i, j = edges.T
    rel = SciPyRotation.from_rotvec(np.deg2rad(NOISE_DEG) * rng.normal(size=(len(edges), 3)))
    rel = rel * truth[j] * truth[i].inv()
    q = rel.as_quat(scalar_first=True)
    bad = rng.random(len(edges)) < outliers
    q[bad] = SciPyRotation.random(int(bad.sum()), random_state=seed + 1).as_quat(scalar_first=True)
    return edges.astype(np.int32), q.astype(np.float32), truth, n


def errors_deg(est_wxyz, truth):
    est = jaxrot.Rotation.from_quat(np.asarray(est_wxyz, np.float64), scalar_first=True)
    t = jaxrot.Rotation.from_quat(truth.as_quat(scalar_first=True), scalar_first=True)
    # R_hat_i = R_i G: G = median of R_i^{-1} R_hat_i.
    g = jaxrot.average_rotations(t.inv() * est, method="median")
    err = (est.inv() * t * g).magnitude()
    return np.rad2deg(np.asarray(err))


def run_one(edges, q, n, init, loss, repeats):
    @jax.jit
    def solve(e, q):
        r = jaxrot.Rotation.from_quat(q, scalar_first=True)
        return jaxrot.synchronize_rotations(e, r, n, init=init, loss=loss).wxyz

    e, qd = jnp.asarray(edges), jnp.asarray(q)
    t0 = time.perf_counter()
    compiled = solve.lower(e, qd).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(e, qd))
        times.append(time.perf_counter() - t0)
    return np.asarray(out), statistics.median(times), compile_s


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="1,000 nodes only")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--machine", default="2-core AMD EPYC VM, shared, noisy")
    parser.add_argument(
        "--out", default=str(pathlib.Path(__file__).with_name("SYNCHRONIZATION.md"))
    )
    args = parser.parse_args()
    sizes = (1000,) if args.quick else (1000, 10000)
    rows = []
    for n in sizes:
        for graph in GRAPHS:
            for outliers in (0.05, 0.2):
                edges, q, truth, nodes = make_problem(graph, n, outliers, seed=n + len(rows))
                for init, loss in METHODS:
                    reps = args.repeats if n <= 1000 else max(1, args.repeats - 2)
                    out, t, c = run_one(edges, q, nodes, init, loss, reps)
                    err = errors_deg(out, truth)
                    row = (graph, nodes, len(edges), outliers, init, loss, err, t, c)
                    rows.append(row)
                    print(
                        f"{graph:14s} N={nodes:6d} E={len(edges):6d} out={outliers:.0%} "
                        f"{init:8s} {loss:6s} mean {np.mean(err):7.3f} median "
                        f"{np.median(err):6.3f} max {np.max(err):7.2f} deg  {t:7.3f} s "
                        f"(compile {c:.1f} s)",
                        flush=True,
                    )
    write(rows, args)


def write(rows, args):
    lines = [
        "# Rotation synchronisation benchmark",
        "",
        "`jaxrot.synchronize_rotations` (default options but `init` and `loss`: 30",
        "Gauss-Newton steps, the first 10 L1 for Cauchy) on synthetic graphs, float32 (x64",
        f"off), {NOISE_DEG:g} degrees of Gaussian noise per axis on the inlier edges, the",
        "outlier edges uniformly random rotations. Error: the angle between each node's",
        "estimate and the truth after aligning the global rotation (L1 median), in degrees.",
        "Time: the compiled solve (median of runs; compile excluded, listed apart).",
        "Generated by `python benchmarks/synchronization.py`.",
        "",
        f"Machine: {args.machine}; {platform.processor() or platform.machine()}, "
        f"{jax.devices()[0].platform.upper()}, JAX {jax.__version__}. Times on this shared "
        "machine vary by a factor of up to 2 between runs.",
        "",
        "| graph | N | E | outliers | init | loss | mean err (deg) | median err (deg) "
        "| nodes off > 10 deg | time (s) | compile (s) |",
        "| --- | ---: | ---: | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for graph, n, m, outliers, init, loss, err, t, c in rows:
        lines.append(
            f"| {graph} | {n:,} | {m:,} | {outliers:.0%} | {init} | {loss} | "
            f"{np.mean(err):.3f} | {np.median(err):.3f} | {np.mean(err > 10):.1%} | {t:.3f} | "
            f"{c:.1f} |"
        )
    lines += [
        "",
        "Reading the table: the random graphs (average degree 10) are solved to about the",
        "noise level at 5% and at 20% outliers, Cauchy against L2's 5-20 degrees. The ring",
        "with chords (average degree 3) and the grid (degree 4) have few cycles per edge:",
        "a node of degree 2 with one outlier edge cannot be told from its other edge (its",
        "two edges' errors cost the same whichever carries it), so some nodes are off",
        "however good the solver (the mean and the share above 10 degrees, at 5%); at 20%",
        "outliers the L2 starts are far off on these graphs and the local refinement",
        "does not recover. The spectral start needs many subspace steps on large-diameter",
        "graphs (the grid: its spectral gap shrinks as 1/N), the chordal start's conjugate",
        "gradients fewer; on the grid at 20% the spectral start is the better one.",
    ]
    pathlib.Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
