"""Fit a rotation, translation and scale to point correspondences with outliers.

A synthetic scene: a point cloud `src`, a known similarity transform
`dst = s * R @ src + t`, Gaussian noise on every point and 20% gross outliers. We fit it

- in closed form (`jaxrot.umeyama`, the weighted Kabsch-Umeyama SVD fit),
- with `jaxrot.fit_rotation` and the plain L2 loss (an optimistix Levenberg-Marquardt solve),
- with `jaxrot.fit_rotation` and the robust Cauchy loss,

print a table of the errors against the ground truth, then fit 1,000 such problems at once
under `jax.vmap`, and save a figure of the residuals before and after the robust fit.

Run:  python examples/fit_rotation.py [--out DIR] [--batch 1000]
The figure goes to DIR (default: $JAXROT_EXAMPLE_OUT, else ./out).
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxrot  # noqa: E402

NOISE = 0.01  # per-axis noise, in the units of the cloud (about 1)
OUTLIER_FRACTION = 0.2


@functools.partial(jax.jit, static_argnames="n_points")
def make_scene(key, n_points=200):
    """A noisy, outlier-ridden similarity transform of a random point cloud."""
    k_pts, k_rot, k_t, k_s, k_noise, k_out, k_mask = jax.random.split(key, 7)
    # An anisotropic cloud (a flattened blob), so the rotation is well determined.
    src = jax.random.normal(k_pts, (n_points, 3)) * jnp.array([1.0, 0.6, 0.3])
    quat = jaxrot.quat_random(k_rot)
    translation = jax.random.uniform(k_t, (3,), minval=-2.0, maxval=2.0)
    scale = jax.random.uniform(k_s, (), minval=0.5, maxval=2.0)
    clean = scale * src @ jaxrot.quat_to_matrix(quat).T + translation
    dst = clean + NOISE * scale * jax.random.normal(k_noise, clean.shape)
    # Gross outliers: replaced by points anywhere in the bounding box of the clean cloud.
    n_out = int(round(OUTLIER_FRACTION * n_points))
    outlier = jnp.zeros(n_points, bool).at[:n_out].set(True)
    outlier = jax.random.permutation(k_mask, outlier)
    lo, hi = clean.min(axis=0), clean.max(axis=0)
    junk = jax.random.uniform(k_out, clean.shape, minval=lo, maxval=hi)
    dst = jnp.where(outlier[:, None], junk, dst)
    return src, dst, (quat, translation, scale), outlier


def closed_form(src, dst):
    matrix, translation, scale = jaxrot.umeyama(src, dst, with_translation=True, with_scale=True)
    return matrix, translation, scale, jnp.array(0)


def fit_l2(src, dst):
    r = jaxrot.fit_rotation(src, dst, with_translation=True, with_scale=True)
    return r.matrix, r.translation, r.scale, r.num_steps


def fit_cauchy(src, dst):
    r = jaxrot.fit_rotation(src, dst, loss="cauchy", with_translation=True, with_scale=True)
    return r.matrix, r.translation, r.scale, r.num_steps


def timed(fn, *args, repeats=5):
    """Compile time (first call) and the best of `repeats` warm run times, in seconds."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
    return out, compile_s, min(runs)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        default=os.environ.get("JAXROT_EXAMPLE_OUT", "out"),
        help="directory for the figure (default: $JAXROT_EXAMPLE_OUT or ./out)",
    )
    parser.add_argument("--batch", type=int, default=1000, help="problems in the vmap demo")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    key_scene, key_batch = jax.random.split(jax.random.PRNGKey(args.seed))
    src, dst, (quat, translation, scale), outlier = make_scene(key_scene)
    truth = jaxrot.quat_to_matrix(quat)
    print(
        f"scene: {src.shape[0]} points, {int(outlier.sum())} outliers "
        f"({OUTLIER_FRACTION:.0%}), noise {NOISE} x scale; true rotation "
        f"{np.degrees(float(jaxrot.quat_distance(quat, jaxrot.quat_identity()))):.1f} deg, "
        f"scale {float(scale):.3f}, translation {np.round(np.asarray(translation), 3)}"
    )

    methods = {
        "umeyama (closed form)": closed_form,
        "fit_rotation, L2": fit_l2,
        "fit_rotation, Cauchy": fit_cauchy,
    }
    inliers = ~np.asarray(outlier)
    header = (
        f"{'method':<24} {'angle err [deg]':>15} {'transl. err':>12} {'scale err':>10} "
        f"{'steps':>6} {'time [ms]':>10} {'compile [s]':>12}"
    )
    print()
    print(header)
    print("-" * len(header))
    results = {}
    for name, fn in methods.items():
        (m, t, s, steps), compile_s, run_s = timed(jax.jit(fn), src, dst)
        results[name] = (m, t, s)
        angle = np.degrees(float(jaxrot.matrix_distance(m, truth)))
        print(
            f"{name:<24} {angle:>15.4f} {float(jnp.linalg.norm(t - translation)):>12.2e} "
            f"{abs(float(s - scale)):>10.2e} {int(steps):>6d} {1e3 * run_s:>10.2f} "
            f"{compile_s:>12.2f}"
        )
    m_in, t_in, s_in = jaxrot.umeyama(
        src[inliers], dst[inliers], with_translation=True, with_scale=True
    )
    angle = np.degrees(float(jaxrot.matrix_distance(m_in, truth)))
    print(
        f"{'(oracle: inliers only)':<24} {angle:>15.4f} "
        f"{float(jnp.linalg.norm(t_in - translation)):>12.2e} {abs(float(s_in - scale)):>10.2e}"
    )

    # ---- many problems at once: one compiled, vmapped robust fit
    keys = jax.random.split(key_batch, args.batch)
    b_src, b_dst, (b_quat, _, _), _ = jax.vmap(functools.partial(make_scene, n_points=100))(keys)

    @jax.jit
    def batched(s, d):
        r = jaxrot.fit_rotation(s, d, loss="cauchy", with_translation=True, with_scale=True)
        return r.matrix, r.converged, r.num_steps

    (b_m, b_conv, b_steps), compile_s, run_s = timed(batched, b_src, b_dst, repeats=1)
    b_err = np.degrees(np.asarray(jaxrot.matrix_distance(b_m, jaxrot.quat_to_matrix(b_quat))))
    print()
    print(
        f"vmap: {args.batch} problems of 100 points (Cauchy, with translation and scale): "
        f"compile {compile_s:.2f} s, run {run_s:.3f} s = {1e6 * run_s / args.batch:.1f} us "
        f"per problem; {int(np.sum(b_conv))}/{args.batch} converged, median "
        f"{np.median(np.asarray(b_steps)):.0f} steps, median angle error "
        f"{np.median(b_err):.4f} deg, max {b_err.max():.4f} deg"
    )

    # ---- figure: residuals before (closed form) and after (Cauchy), and the aligned cloud
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def residuals(m, t, s):
        return np.linalg.norm(np.asarray(s * src @ m.T + t - dst), axis=-1)

    fig, (ax_res, ax_xy) = plt.subplots(1, 2, figsize=(11, 4.2))
    idx = np.arange(src.shape[0])
    for name, marker in (("umeyama (closed form)", "o"), ("fit_rotation, Cauchy", "x")):
        res = residuals(*results[name])
        ax_res.scatter(idx[inliers], res[inliers], s=12, marker=marker, label=f"{name}: inliers")
        ax_res.scatter(idx[~inliers], res[~inliers], s=12, marker=marker, label=f"{name}: outliers")
    ax_res.axhline(NOISE * float(scale) * np.sqrt(3), color="k", lw=0.8, ls="--")
    ax_res.set_yscale("log")
    ax_res.set_xlabel("point")
    ax_res.set_ylabel("|s R src + t - dst|")
    ax_res.set_title("residuals: closed form vs robust fit (dashed: noise level)")
    ax_res.legend(fontsize=7)

    m, t, s = results["fit_rotation, Cauchy"]
    aligned = np.asarray(s * src @ m.T + t)
    d = np.asarray(dst)
    ax_xy.scatter(d[inliers, 0], d[inliers, 1], s=10, label="dst (inliers)")
    ax_xy.scatter(d[~inliers, 0], d[~inliers, 1], s=10, label="dst (outliers)")
    ax_xy.scatter(
        aligned[:, 0],
        aligned[:, 1],
        s=30,
        facecolors="none",
        edgecolors="k",
        lw=0.6,
        label="s R src + t (Cauchy fit)",
    )
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x")
    ax_xy.set_ylabel("y")
    ax_xy.set_title("aligned cloud (x-y projection)")
    ax_xy.legend(fontsize=7)
    fig.tight_layout()

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "fit_rotation.png")
    fig.savefig(path, dpi=120)
    print()
    print(f"figure saved to {os.path.abspath(path)}")
    return path


if __name__ == "__main__":
    main()
