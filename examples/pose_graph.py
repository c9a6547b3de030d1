"""Synchronise a pose graph with wrong loop closures: robust against least squares.

A synthetic SLAM trajectory: a robot drives four laps of a wobbly circle (240 poses).
Every pose is linked to the next two by odometry and to the poses at the same place on
the next laps by loop closures, each a noisy relative `RigidTransform`; 10% of all edges
are wrong loop closures (random rotations and translations). We estimate every pose

- by chaining the odometry (what the robot knows without the graph: it drifts),
- with `jaxrot.synchronize_poses` and the L2 loss (pulled off by the outliers),
- with `jaxrot.synchronize_poses` and the robust Cauchy loss,
- with the L2 loss on the inlier edges only (an oracle, for reference),

print a table of the rotation and position errors against the truth, count the edges that
`jaxrot.synchronization_residuals` flags, and save a figure of the trajectories. SciPy
(float64) builds the scene, chains the odometry and scores the results; jaxrot solves.

Conventions: `synchronize_poses` estimates absolute transforms with
`relative[e] = T_j * T_i.inv()` for edge (i, j), fixed by T_0 = I. Here T_i is the
world-to-body transform of pose i (it maps world points into the robot's frame), so the
relative transform of edge (i, j) maps points from frame i to frame j, and the robot's
position is `T_i.inv().translation`.

Run:  python examples/pose_graph.py [--out DIR] [--laps 4] [--per-lap 60]
The figure goes to DIR (default: $JAXROT_EXAMPLE_OUT, else ./out).
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from scipy.spatial.transform import RigidTransform as SciPyTransform  # noqa: E402
from scipy.spatial.transform import Rotation as SciPyRotation  # noqa: E402

import jaxrot  # noqa: E402
from jaxrot import RigidTransform, Rotation  # noqa: E402

RADIUS = 10.0  # metres
ROT_NOISE = np.deg2rad(1.0)  # per axis, on every edge
TRANS_NOISE = 0.05  # metres per axis, on every edge
OUTLIER_FRACTION = 0.1


def trajectory(laps, per_lap):
    """The true body-to-world poses (SciPy): a circle of `laps` laps, wobbling in height,
    roll and pitch; the first pose is the identity (the gauge)."""
    theta = 2 * np.pi * np.arange(laps * per_lap) / per_lap
    lap = np.arange(laps * per_lap) // per_lap
    position = np.stack(
        [
            RADIUS * np.sin(theta),
            RADIUS * (1 - np.cos(theta)) + 0.3 * lap,  # each lap a little to the side
            0.5 * np.sin(3 * theta),
        ],
        axis=-1,
    )
    # yaw along the circle, roll and pitch wobbling (zero at the start)
    angles = np.stack([theta, 0.1 * np.sin(2 * theta), 0.1 * np.sin(5 * theta)], axis=-1)
    return SciPyTransform.from_components(position, SciPyRotation.from_euler("ZYX", angles))


def make_graph(laps, per_lap, seed):
    """(edges, noisy relative transforms, outlier mask, true world-to-body transforms),
    all SciPy and NumPy: odometry edges (i, i + 1) and (i, i + 2) first, then loop
    closures to the poses at about the same place one and two laps later."""
    rng = np.random.default_rng(seed)
    n = laps * per_lap
    truth = trajectory(laps, per_lap).inv()  # world-to-body, T_0 = I
    odometry = [(i, i + k) for k in (1, 2) for i in range(n - k)]
    loops = [
        (i, j)
        for i in range(n)
        for j in (i + per_lap - 1, i + per_lap, i + per_lap + 1, i + 2 * per_lap)
        if j < n
    ]
    edges = np.array(odometry + loops)
    noise = np.concatenate(
        [
            ROT_NOISE * rng.normal(size=(len(edges), 3)),
            TRANS_NOISE * rng.normal(size=(len(edges), 3)),
        ],
        axis=-1,
    )
    rel = SciPyTransform.from_exp_coords(noise) * truth[edges[:, 1]] * truth[edges[:, 0]].inv()
    # Wrong loop closures: 10% of all edges, drawn among the loop closures.
    n_out = int(round(OUTLIER_FRACTION * len(edges)))
    bad = np.zeros(len(edges), bool)
    bad[len(odometry) + rng.choice(len(loops), n_out, replace=False)] = True
    translation, rotation = rel.as_components()
    quat = rotation.as_quat(scalar_first=True)
    translation[bad] = rng.uniform(-RADIUS, RADIUS, size=(n_out, 3))
    quat[bad] = SciPyRotation.random(n_out, rng=rng).as_quat(scalar_first=True)
    rel = SciPyTransform.from_components(
        translation, SciPyRotation.from_quat(quat, scalar_first=True)
    )
    return edges, rel, bad, truth


def chain_odometry(rel, n):
    """T_{i+1} = T_{i,i+1} T_i from T_0 = I, along the edges (i, i + 1): the first
    `n - 1` edges (SciPy)."""
    poses = [SciPyTransform.identity()]
    for k in range(n - 1):
        poses.append(rel[k] * poses[-1])
    return SciPyTransform.concatenate(poses)


@functools.partial(jax.jit, static_argnames="num_nodes")
def synchronize(edges, translation, quat, weights, *, num_nodes):
    """`synchronize_poses` with the L2 and the Cauchy loss, and the rotation residuals of
    the Cauchy solution, in one compiled program (on a CPU, compiling the two solves
    together costs little more than compiling one)."""
    rel = RigidTransform.from_components(translation, Rotation.from_quat(quat, scalar_first=True))
    l2 = jaxrot.synchronize_poses(edges, rel, num_nodes, weights=weights, loss="l2")
    robust = jaxrot.synchronize_poses(edges, rel, num_nodes, weights=weights, loss="cauchy")
    residual = jaxrot.synchronization_residuals(edges, rel.rotation, robust.rotation)
    return l2, robust, residual


def to_scipy(transform):
    """A jaxrot `RigidTransform` as SciPy's."""
    rotation = SciPyRotation.from_quat(np.asarray(transform.wxyz), scalar_first=True)
    return SciPyTransform.from_components(np.asarray(transform.translation), rotation)


def errors(est, truth):
    """Per-pose rotation error (degrees) and position error (metres), and the positions."""
    angle = np.degrees((est.rotation.inv() * truth.rotation).magnitude())
    position = est.inv().translation
    return angle, np.linalg.norm(position - truth.inv().translation, axis=-1), position


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out",
        default=os.environ.get("JAXROT_EXAMPLE_OUT", "out"),
        help="directory for the figure (default: $JAXROT_EXAMPLE_OUT or ./out)",
    )
    parser.add_argument("--laps", type=int, default=4)
    parser.add_argument("--per-lap", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    n = args.laps * args.per_lap
    edges, rel, bad, truth = make_graph(args.laps, args.per_lap, args.seed)
    print(
        f"pose graph: {n} poses, {len(edges)} edges ({int(np.sum(bad))} wrong loop closures, "
        f"{OUTLIER_FRACTION:.0%}), noise {np.degrees(ROT_NOISE):.1f} deg and "
        f"{TRANS_NOISE} m per axis per edge"
    )

    translation, rotation = rel.as_components()
    quat = rotation.as_quat(scalar_first=True)
    t0 = time.perf_counter()
    l2, robust, residual = jax.block_until_ready(
        synchronize(edges, translation, quat, np.ones(len(edges)), num_nodes=n)
    )
    first_s = time.perf_counter() - t0
    # The oracle: the same program on the inlier edges only (the outliers of weight 0).
    t0 = time.perf_counter()
    oracle, _, _ = jax.block_until_ready(
        synchronize(edges, translation, quat, (~bad).astype(float), num_nodes=n)
    )
    run_s = time.perf_counter() - t0

    header = (
        f"{'method':<28} {'rot. err mean [deg]':>19} {'max':>7} "
        f"{'pos. err mean [m]':>17} {'max':>7}"
    )
    print()
    print(header)
    print("-" * len(header))
    positions = {}
    rows = {
        "chained odometry": chain_odometry(rel, n),
        "synchronize_poses, L2": to_scipy(l2),
        "synchronize_poses, Cauchy": to_scipy(robust),
        "(oracle: L2, inliers only)": to_scipy(oracle),
    }
    for name, est in rows.items():
        angle, position, positions[name] = errors(est, truth)
        print(
            f"{name:<28} {angle.mean():>19.3f} {angle.max():>7.2f} "
            f"{position.mean():>17.3f} {position.max():>7.2f}"
        )
    print()
    print(f"L2 and Cauchy solves: {first_s:.2f} s with compilation, {run_s:.2f} s run")

    # The robust solution's residuals flag the wrong loop closures.
    flagged = np.degrees(np.asarray(residual)) > 10.0
    print(
        f"edges with a rotation residual above 10 deg after the Cauchy solve: {int(flagged.sum())}"
        f", of them wrong loop closures: {int(np.sum(flagged & bad))} of {int(bad.sum())}"
    )

    # ---- figure: the trajectory seen from above, before (odometry) and after
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_before, ax_after) = plt.subplots(1, 2, figsize=(11, 5), sharex=True, sharey=True)
    true_xy = truth.inv().translation[:, :2]
    for ax in (ax_before, ax_after):
        ax.plot(*true_xy.T, color="k", lw=2.5, alpha=0.25, label="truth")
    ax_before.plot(
        *positions["chained odometry"][:, :2].T, color="tab:blue", lw=1, label="odometry"
    )
    ax_before.set_title("before: chained odometry")
    ax_after.plot(
        *positions["synchronize_poses, L2"][:, :2].T, color="tab:orange", lw=1, label="L2"
    )
    ax_after.plot(
        *positions["synchronize_poses, Cauchy"][:, :2].T, color="tab:green", lw=1, label="Cauchy"
    )
    ax_after.set_title("after: synchronize_poses")
    for ax in (ax_before, ax_after):
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.legend(fontsize=8, loc="center")
    ax_before.set_ylabel("y [m]")
    fig.tight_layout()

    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "pose_graph.png")
    fig.savefig(path, dpi=110)
    print()
    print(f"figure saved to {os.path.abspath(path)}")
    return path


if __name__ == "__main__":
    main()
