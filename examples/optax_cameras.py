"""Recover camera orientations with optax on the rotation manifold.

Eight cameras at known centres around a scene of 40 known 3-D points observe each point
as a unit direction in their own frame (a calibrated camera's bearing vectors), with
0.2 degrees of noise. Their orientations are unknown: `R_k` maps camera k's frame to the
world's, so camera k sees point p at the direction `R_k^T (p - c_k) / |p - c_k|`.

We recover all eight `Rotation`s, started at the identity (up to 180 degrees off),

- with `optax.adam` (a cosine-decayed learning rate), fed the tangent gradients of
  `jaxrot.manifold.value_and_grad` and stepping with `jaxrot.manifold.apply_updates`, so
  every iterate is a `Rotation` (no hand-written retraction, no re-normalisation),
- with `jaxrot.manifold.least_squares` on the same residuals (optimistix's Gauss-Newton,
  re-centred on the group between solves),

and print each camera's error against the truth; the two agree to a thousandth of a degree.

Run:  python examples/optax_cameras.py [--steps 300] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402
import optimistix as optx  # noqa: E402

import jaxrot  # noqa: E402
from jaxrot import Rotation, manifold  # noqa: E402

N_CAMERAS = 8
N_POINTS = 40
NOISE = np.deg2rad(0.2)  # per axis, on every observed direction


def look_at(centre, target, roll):
    """A camera-to-world rotation matrix whose z axis points from `centre` to `target`,
    turned by `roll` about it (NumPy)."""
    z = (target - centre) / np.linalg.norm(target - centre)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    return np.stack([c * x + s * y, -s * x + c * y, z], axis=-1)


def make_scene(seed):
    """(camera centres (K, 3), points (P, 3), observed directions (K, P, 3), true
    camera-to-world matrices (K, 3, 3)), in NumPy."""
    rng = np.random.default_rng(seed)
    azimuth = 2 * np.pi * np.arange(N_CAMERAS) / N_CAMERAS
    centres = np.stack(
        [6 * np.cos(azimuth), 6 * np.sin(azimuth), rng.uniform(-1.0, 2.0, N_CAMERAS)], axis=-1
    )
    points = rng.normal(size=(N_POINTS, 3)) * [1.5, 1.5, 1.0]
    roll = rng.uniform(-np.pi, np.pi, N_CAMERAS)
    truth = np.stack([look_at(c, np.zeros(3), r) for c, r in zip(centres, roll, strict=True)])
    world = points[None] - centres[:, None]  # (K, P, 3)
    seen = np.einsum("kji,kpj->kpi", truth, world)  # R_k^T (p - c_k)
    seen += NOISE * np.linalg.norm(seen, axis=-1, keepdims=True) * rng.normal(size=seen.shape)
    return centres, points, seen / np.linalg.norm(seen, axis=-1, keepdims=True), truth


def residuals(x, data):
    """Observed minus predicted unit directions, (K, P, 3)."""
    centres, points, observed = data
    world = points[None] - centres[:, None]
    world = world / jnp.linalg.norm(world, axis=-1, keepdims=True)
    # x["R"] has shape (K,); the points broadcast as (P, K, 3) against it.
    predicted = x["R"].apply(jnp.swapaxes(world, 0, 1), inverse=True)
    return observed - jnp.swapaxes(predicted, 0, 1)


def loss(x, data):
    return 0.5 * jnp.sum(residuals(x, data) ** 2)


def make_fit_adam(steps):
    optimiser = optax.adam(optax.cosine_decay_schedule(0.1, steps))

    @jax.jit
    def fit(x, data):
        def step(carry, _):
            x, state = carry
            value, grads = manifold.value_and_grad(loss)(x, data)  # tangent gradients
            updates, state = optimiser.update(grads, state)
            return (manifold.apply_updates(x, updates), state), value  # stays on SO(3)

        state = optimiser.init(manifold.zero_tangents(x))
        (x, _), history = jax.lax.scan(step, (x, state), None, length=steps)
        return x, history

    return fit


@jax.jit
def fit_least_squares(x, data):
    # Gauss-Newton: the residuals are nearly linear near the solution, and least_squares
    # re-centres its chart from a far start; it compiles faster than the default
    # Levenberg-Marquardt, which gives the same answer here.
    solver = optx.GaussNewton(rtol=1e-10, atol=1e-10)
    return manifold.least_squares(residuals, x, data, solver=solver)


def angle_errors(estimate, truth):
    """Per camera, the angle (degrees) between the estimated and the true rotation."""
    cos = (np.einsum("kij,kij->k", estimate, truth) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="Adam steps")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    centres, points, observed, truth = make_scene(args.seed)
    data = (centres, points, observed)
    x0 = {"R": Rotation.identity(N_CAMERAS)}
    print(
        f"scene: {N_CAMERAS} cameras, {N_POINTS} points, noise {np.degrees(NOISE):.1f} deg "
        f"per axis on the observed directions; start: the identity"
    )

    t0 = time.perf_counter()
    x_adam, history = jax.block_until_ready(make_fit_adam(args.steps)(x0, data))
    adam_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ls = jax.block_until_ready(fit_least_squares(x0, data))
    ls_s = time.perf_counter() - t0

    as_matrix = jax.jit(lambda r: r.as_matrix())
    m_adam, m_ls = np.asarray(as_matrix(x_adam["R"])), np.asarray(as_matrix(ls.value["R"]))
    start = angle_errors(np.broadcast_to(np.eye(3), truth.shape), truth)
    err_adam, err_ls = angle_errors(m_adam, truth), angle_errors(m_ls, truth)
    header = (
        f"{'camera':>6} {'start err [deg]':>16} {'adam err [deg]':>15} "
        f"{'least_squares err [deg]':>24}"
    )
    print()
    print(header)
    print("-" * len(header))
    for k in range(N_CAMERAS):
        print(f"{k:>6d} {start[k]:>16.2f} {err_adam[k]:>15.4f} {err_ls[k]:>24.4f}")
    print()
    print(
        f"adam: {args.steps} steps, loss {float(history[0]):.3g} -> {float(history[-1]):.6g}, "
        f"{adam_s:.2f} s with compilation"
    )
    print(
        f"least_squares: {jaxrot.FitStatus[ls.status]}, "
        f"{int(ls.num_steps)} steps in {int(ls.num_charts)} charts, loss "
        f"{float(ls.cost):.6g}, {ls_s:.2f} s with compilation"
    )
    print(f"adam vs least_squares: largest difference {angle_errors(m_adam, m_ls).max():.2e} deg")
    on_group = np.abs(np.linalg.norm(np.asarray(x_adam["R"].wxyz), axis=-1) - 1).max()
    print(f"adam's result: unit quaternions to {on_group:.1e}")


if __name__ == "__main__":
    main()
