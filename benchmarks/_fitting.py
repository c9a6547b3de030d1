"""The fitting benchmarks: `kabsch` against SciPy's `align_vectors`, `vmap(kabsch)`
against a SciPy loop, and `fit_rotation` (L2 and Cauchy)."""

from __future__ import annotations

import time

import numpy as np
from _cases import np_matrix, np_quats, to_device
from _report import fmt_t
from _timing import block, first_call, timeit


def _fit_problem(rng, batch, n, noise=0.01, outliers=0.0):
    q = np_quats(rng, int(np.prod(batch)) if batch else 1)
    R = np_matrix(q).reshape(tuple(batch) + (3, 3))
    src = rng.normal(size=tuple(batch) + (n, 3))
    dst = np.einsum("...ij,...nj->...ni", R, src) + noise * rng.normal(size=src.shape)
    if outliers:
        k = int(outliers * n)
        dst[..., :k, :] = 3.0 * rng.normal(size=dst[..., :k, :].shape)
    return src.astype(np.float32), dst.astype(np.float32), R


def _angle_error(A, B):
    """Largest geodesic angle between rotation matrices; atan2 of the skew and symmetric
    parts, which stays accurate for tiny angles (arccos of the trace does not)."""
    M = np.swapaxes(np.asarray(A, np.float64), -1, -2) @ np.asarray(B, np.float64)
    s = 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0],
                        M[..., 1, 0] - M[..., 0, 1]], -1)  # fmt: skip
    c = 0.5 * (np.trace(M, axis1=-2, axis2=-1) - 1)
    return float(np.max(np.arctan2(np.linalg.norm(s, axis=-1), c)))


def bench_fitting(repeats, min_time, quick=False):
    import jax

    import jaxrot

    out = {}
    try:
        from scipy.spatial.transform import Rotation
    except ImportError:
        Rotation = None
    kabsch, fit_rotation = jaxrot.kabsch, jaxrot.fit_rotation
    rng = np.random.default_rng(7)

    n_single = 100 if quick else 1000
    src, dst, R = _fit_problem(rng, (), n_single)
    args = to_device((src, dst))
    kj = jax.jit(lambda a, b: kabsch(a, b))
    compile_time = first_call(lambda: kj, args)
    rec = {"N": n_single, "jaxrot": timeit(kj, args, repeats, min_time), "compile": compile_time}
    rec["error"] = _angle_error(np.asarray(kj(*args)), R)
    if Rotation is not None:
        src64, dst64 = src.astype(np.float64), dst.astype(np.float64)
        rec["scipy"] = timeit(lambda: Rotation.align_vectors(dst64, src64), (), repeats, min_time)
    out["kabsch"] = rec
    print(f"  kabsch N={n_single}: {fmt_t(rec['jaxrot'])} vs scipy {fmt_t(rec.get('scipy'))}")

    batch, n_pts = ((16,), 20) if quick else ((1024,), 100)
    src, dst, R = _fit_problem(rng, batch, n_pts)
    args = to_device((src, dst))
    kv = jax.jit(jax.vmap(kabsch))
    rec = {"batch": batch[0], "N": n_pts, "jaxrot": timeit(kv, args, repeats, min_time)}
    rec["error"] = _angle_error(np.asarray(kv(*args)), R)
    if Rotation is not None:
        src64, dst64 = src.astype(np.float64), dst.astype(np.float64)

        def loop():
            return [Rotation.align_vectors(dst64[i], src64[i])[0] for i in range(batch[0])]

        rec["scipy_loop"] = timeit(loop, (), repeats, min_time)
    out["vmap_kabsch"] = rec
    print(
        f"  vmap(kabsch) {batch[0]}x{n_pts}: {fmt_t(rec['jaxrot'])} vs scipy loop "
        f"{fmt_t(rec.get('scipy_loop'))}"
    )

    for loss, outl in (("l2", 0.0),) if quick else (("l2", 0.0), ("cauchy", 0.2)):
        src, dst, R = _fit_problem(rng, (), n_single, outliers=outl)
        args = to_device((src, dst))
        fr = jax.jit(lambda a, b, loss=loss: fit_rotation(a, b, loss=loss))
        t0 = time.perf_counter()
        res = block(fr(*args))  # the first call compiles
        t_first = time.perf_counter() - t0
        rec = {
            "N": n_single,
            "outliers": outl,
            "time": timeit(fr, args, repeats, min_time),
            "compile": t_first,
            "steps": int(res.num_steps),
            "converged": bool(res.converged),
            "error": _angle_error(np.asarray(res.matrix), R),
        }
        rec["kabsch_error"] = _angle_error(np.asarray(kabsch(*args)), R)
        out[f"fit_rotation[{loss}]"] = rec
        print(
            f"  fit_rotation[{loss}] N={n_single}: {fmt_t(rec['time'])}, "
            f"{rec['steps']} steps, error {rec['error']:.2e} rad"
        )
    return out
