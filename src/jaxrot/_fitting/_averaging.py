r"""Rotation averaging on unit quaternion arrays `(w, x, y, z)`: one problem of `N`
samples, `q` of shape `(N, 4)` and weights of shape `(N,)` (the public
`jaxrot.average_rotations` maps it over batches).

Every method starts from the chordal L2 mean (`quat_mean`, Markley et al. 2007) and the
iterative ones refine it on the right tangent, $x \leftarrow x \exp(\delta)$ with
$\delta$ a weighted combination of the residuals $v_i = \log(x^{-1} r_i)$. The iterations
are a fixed number of steps (a `fori_loop`), so derivatives are those of the unrolled
steps (reverse mode through the loop), not implicit derivatives at the fixed point.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._numerics._safe import guarded, safe_norm
from .._representations._quaternion import (
    _canonical,
    _conj,
    _exp_unit,
    _log_unit,
    _product,
    quat_mean,
)
from ._losses import default_loss_scale, irls_weight

METHODS = ("chordal", "geodesic", "median", "robust")
# Steps of each iteration (measured in tests/test_averaging.py: the geodesic mean meets
# its optimality condition to 1e-10 in float64 for clusters up to 1 rad of spread).
DEFAULT_ITERATIONS = {"chordal": 0, "geodesic": 20, "median": 60, "robust": 30}
# The smallest loss scale (radians) of the robust mean's data-driven default.
LOSS_SCALE_FLOOR = 1e-6


def residuals(x, q):
    """$v_i = \\log(x^{-1} q_i)$, shape `(N, 3)`: the samples in the tangent at `x`."""
    # The unchecked kernels of quat_multiply and quat_to_rotvec: the loop bodies are
    # traced and compiled once per method and derivative, so lean bodies compile faster.
    rel = _canonical(_product(jnp.broadcast_to(_conj(x), q.shape), q))
    return _log_unit(rel, q.dtype)


def _move(x, delta):
    return _canonical(_product(x, _exp_unit(delta)))


def _step(x, v, w):
    r"""One Karcher step (Hartley, Trumpf, Dai and Li 2013, "Rotation averaging", Alg. 1)
    with the residuals `v` at `x`: $x \exp(\sum_i w_i v_i / \sum_i w_i)$."""
    total = jnp.sum(w)
    delta = jnp.sum(w[:, None] * v, axis=0) / guarded(total > 0, lambda t: t, total, 1.0)
    return _move(x, delta)


def _geodesic_step(x, q, w):
    return _step(x, residuals(x, q), w)


def _weiszfeld_step(x, q, w):
    r"""A Weiszfeld step: weights $w_i / d_i$ with $d_i = |v_i|$; a sample that the
    estimate coincides with ($d_i = 0$) is left out of the step (Hartley, Aftab and
    Trumpf 2011, "L1 rotation averaging using the Weiszfeld algorithm", Alg. 1), with a
    zero, not NaN, gradient."""
    v = residuals(x, q)
    d = safe_norm(v)
    return _step(x, v, w * guarded(d > 0, lambda t: 1.0 / t, d, 0.0))


def _median(x, q, w, iterations):
    return jax.lax.fori_loop(0, iterations, lambda _, x: _weiszfeld_step(x, q, w), x)


def average_quats(q, w, method: str, iterations: int, loss: str = "cauchy", loss_scale=None):
    """The average of the `(N, 4)` unit quaternions `q` with weights `w` `(N,)`, shape
    `(4,)`, canonical ($w \\ge 0$). NaN where a weight is negative or NaN, where all
    weights are zero, or where a sample is not finite."""
    x = quat_mean(q, weights=w)
    if method == "geodesic":
        x = jax.lax.fori_loop(0, iterations, lambda _, x: _geodesic_step(x, q, w), x)
    elif method == "median":
        x = _median(x, q, w, iterations)
    elif method == "robust":
        # Start from the L1 median, which the outliers do not pull, then reweight by the
        # loss's rho'(r)/r (IRLS) with the scale read off the residuals there.
        x = _median(x, q, w, iterations)
        if loss_scale is None:
            r2 = jnp.sum(residuals(x, q) ** 2, axis=-1)
            c = default_loss_scale(loss, r2, w, LOSS_SCALE_FLOOR)
        else:
            c = jnp.asarray(loss_scale, q.dtype)

        def irls(_, x):
            v = residuals(x, q)
            r2 = jnp.sum(v * v, axis=-1)
            return _step(x, v, w * irls_weight(loss, r2 / (c * c)))

        x = jax.lax.fori_loop(0, iterations, irls, x)
    ok = (
        jnp.all(w >= 0)
        & (jnp.sum(w) > 0)
        & jnp.all(jnp.isfinite(q))
        & (jnp.isfinite(c) if method == "robust" else True)
    )
    return jnp.where(ok, x, jnp.nan)
