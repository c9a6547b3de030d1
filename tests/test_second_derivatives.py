"""Second derivatives: `jax.hessian` (forward over reverse) is finite at the special
points of every function that docs/gradients.md lists under "Second derivatives", and
agrees with central differences of the gradient at generic points.

One compiled program (float64) for all of them, to keep compilation small.
"""

import jax
import jax.numpy as jnp
import numpy as np

import jaxrot

from .helpers import fast_jit, random_quats

jnp_rx = np.asarray(jaxrot.rx(0.3))
HALF_TURNS = [np.diag(d) for d in ([1.0, -1, -1], [-1.0, 1, -1], [-1.0, -1, 1])]
HALF_TURNS.append(np.asarray(jaxrot.rotvec_to_matrix(np.pi * np.array([1.0, 1, 0]) / 2**0.5)))
ROTATIONS = np.stack([np.eye(3), jnp_rx, *HALF_TURNS])
CLOUD = np.concatenate([np.eye(3), -np.eye(3)])  # the six points +-e_i: H = 2 I-like
Q = np.asarray(random_quats(3, 150))


def _m(x):
    return x.reshape(x.shape[:-1] + (3, 3))


def _euler_points(seq):
    lock = np.pi / 2 if seq[0] != seq[2] else 0.0
    tie = 0.0 if seq[0] != seq[2] else np.pi / 2  # where two singular values of E meet
    mids = [lock, lock - 1e-9, tie, tie + 1e-9, 0.4]
    return np.array([[0.3, b, -0.7] for b in mids])


# name -> (f of one flat vector, special points, generic points, how many of the special
# points (the first ones) f is smooth at: the differences are checked there too; the
# others are kinks or jumps, such as the sign flip of a canonical quaternion at w = 0).
# rotvec_to_matrix,
# rotvec_to_quat and quat_to_matrix are checked at 0 in tests/test_gradients.py.
FUNCTIONS = {
    "project_to_rotation": (
        lambda x: jaxrot.project_to_rotation(_m(x)),
        np.concatenate(
            [ROTATIONS, [np.diag([1.0, 2, 3]), np.diag([3.0, 2, -1]), np.diag([1.0, 1, 0])]]
        ).reshape(-1, 9),
        np.random.default_rng(151).normal(size=(2, 9)),
        None,
    ),
    "kabsch": (
        lambda x: jaxrot.kabsch(x[:18].reshape(6, 3), x[18:].reshape(6, 3)),
        np.stack([np.concatenate([CLOUD.ravel(), (CLOUD @ R.T).ravel()]) for R in ROTATIONS[:3]]),
        np.random.default_rng(152).normal(size=(2, 36)),
        None,
    ),
    "quat_mean": (
        lambda x: jaxrot.quat_mean(x.reshape(3, 4)),
        np.stack(
            [
                np.stack([Q[0], Q[0], Q[0]]).ravel(),
                np.stack([Q[1], -Q[1], Q[1]]).ravel(),
                np.tile([1.0, 0, 0, 0], 3),
                np.tile([0.0, 0.6, 0, 0.8], 3),
            ]
        ),
        np.stack([Q[:3].ravel(), (Q[:3] + 0.1).ravel()]),
        3,
    ),
    "singular_values": (
        lambda x: jaxrot.singular_values(_m(x)),
        np.concatenate([ROTATIONS, [np.diag([2.0, 1, 1]), np.diag([3.0, 3, 1])]]).reshape(-1, 9),
        np.random.default_rng(153).normal(size=(2, 9)),
        0,
    ),
    "gimbal_lock_margin.xyz": (
        lambda x: jaxrot.gimbal_lock_margin(x, "xyz"),
        _euler_points("xyz")[:4],
        np.array([[0.3, 0.4, -0.7], [1.0, -0.8, 2.0]]),
        0,
    ),
    "so2_angle": (
        lambda x: jaxrot.so2_angle(jaxrot.so2_matrix(x[0])),
        np.array([[np.pi], [-np.pi], [0.0], [np.nextafter(-np.pi, 0)]]),
        np.array([[0.5], [-2.0]]),
        None,
    ),
}

H = 1e-5  # central-difference step for the gradient


def _check(f, x, E):
    """Hessians at x and central differences of the gradient along E, from one trace of
    forward-over-reverse (the gradient rides along as aux)."""
    g = jax.jacrev(f)
    hess_and_grad = jax.vmap(jax.jacfwd(lambda x: (g(x), g(x)), has_aux=True))
    hess, grad = hess_and_grad(jnp.concatenate([x, x + H * E, x - H * E]))
    n = len(x)
    return hess[:n], (grad[n : 2 * n] - grad[2 * n :]) / (2 * H)


def test_hessians_finite_at_special_points_and_match_differences():
    rng = np.random.default_rng(154)
    args = {}
    for name, (_, special, generic, _) in FUNCTIONS.items():
        x = np.concatenate([special, generic])
        args[name] = (jnp.asarray(x), jnp.asarray(rng.normal(size=x.shape)))
    run = fast_jit(lambda args: {n: _check(FUNCTIONS[n][0], *a) for n, a in args.items()})
    out = jax.device_get(run(args))
    failures = []
    for name, (hess, fd) in out.items():
        _, special, _, smooth = FUNCTIONS[name]
        bad = ~np.all(np.isfinite(hess.reshape(len(hess), -1)), -1)
        if bad.any():
            failures.append(f"{name}: non-finite Hessian at {np.asarray(args[name][0])[bad]}")
            continue
        got = np.einsum("b...ij,bj->b...i", hess, np.asarray(args[name][1]))
        smooth = len(special) if smooth is None else smooth
        rows = np.r_[:smooth, len(special) : len(hess)]
        err = np.max(np.abs(got - fd)[rows])
        if not err < 1e-6 * (1 + np.max(np.abs(hess[rows]))):
            failures.append(f"{name}: Hessian vs differences of the gradient: {err:.3g}")
    assert not failures, "\n".join(failures)
