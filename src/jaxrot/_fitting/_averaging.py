r"""Rotation averaging on unit quaternion arrays `(w, x, y, z)`: one problem of `N`
samples, `q` of shape `(N, 4)` and weights of shape `(N,)` (the public
`jaxrot.average_rotations` maps it over batches).

Every method starts from the chordal L2 mean (`quat_mean`, Markley et al. 2007) and the
iterative ones refine it on the right tangent, $x \leftarrow x \exp(\delta(x))$ with
$\delta(x) = \sum_i a_i v_i / \sum_i a_i$ a weighted combination of the residuals
$v_i = \log(x^{-1} r_i)$. The iterations are a fixed number of steps (a `fori_loop`,
not differentiated); derivatives are implicit, at the fixed point $\delta(x^*) = 0$
(`_refine_jvp`).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .._numerics._safe import guarded, half_cot_term
from .._numerics._tolerances import eps
from .._representations._linalg import _cross, _inv3, skew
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


def _sample_weights(kind, loss, r2, w, c):
    r"""The weights $a_i$ of a step as functions of $r_i^2 = |v_i|^2$: $w_i$ (Karcher;
    Hartley, Trumpf, Dai and Li 2013, "Rotation averaging", Alg. 1), $w_i / r_i$
    (Weiszfeld; Hartley, Aftab and Trumpf 2011, "L1 rotation averaging using the
    Weiszfeld algorithm", Alg. 1) or $w_i \rho'(r_i)/r_i$ (IRLS). The Weiszfeld step
    leaves out a sample that the estimate coincides with ($r_i = 0$), with a zero, not
    NaN, gradient."""
    if kind == "geodesic":
        return w
    if kind == "median":
        return w * guarded(r2 > 0, jax.lax.rsqrt, r2, 0.0)
    return w * irls_weight(loss, r2 / (c * c))


def _direction(kind, loss, v, w, c):
    r"""The step's tangent $\delta(x) = \sum_i a_i v_i / \sum_i a_i$ from the residuals
    `v` at `x`, zero at the fixed point."""
    a = _sample_weights(kind, loss, jnp.sum(v * v, axis=-1), w, c)
    total = jnp.sum(a)
    return jnp.sum(a[:, None] * v, axis=0) / guarded(total > 0, lambda t: t, total, 1.0)


def _iterate(kind, iterations, loss, x0, q, w, c):
    r"""`iterations` steps $x \leftarrow x \exp(\delta(x))$ from `x0`, and the residuals at
    the result: one more trip through the loop, which computes them and does not move
    (the derivative needs them; one copy of the body compiles faster than two)."""

    def body(i, carry):
        x, _ = carry
        v = residuals(x, q)
        moved = _move(x, _direction(kind, loss, v, w, c))
        return jnp.where(i < iterations, moved, x), v

    v0 = jnp.zeros(q.shape[:-1] + (3,), q.dtype)
    return jax.lax.fori_loop(0, iterations + 1, body, (x0, v0))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2))
def _refine(kind, iterations, loss, x0, q, w, c):
    """`_iterate`'s estimate; the loss scale `c` is read by the IRLS steps only."""
    return _iterate(kind, iterations, loss, x0, q, w, c)[0]


def _tangent_of_samples(q, dq):
    r"""$\tau_i = 2\,\mathrm{vec}(q_i^{-1} dq_i)$: the perturbation $dq_i$ of a sample as
    the right tangent $q_i \exp(\tau_i)$ (its radial part, a change of $|q_i|$, does not
    move the rotation). Written out, not `_product`, so that it stays linear in `dq`
    for `jacrev`'s transpose."""
    qw, qv = q[:, :1], q[:, 1:]
    dw, dv = dq[:, :1], dq[:, 1:]
    vec = qw * dv - dw * qv - _cross(qv, dv)
    return 2.0 * vec / jnp.sum(q * q, axis=-1, keepdims=True)


@_refine.defjvp
def _refine_jvp(kind, iterations, loss, primals, tangents):
    r"""Implicit derivatives at the fixed point $x^*$ (implicit function theorem, as for
    fixed-point solvers in Blondel et al. 2022, "Efficient and modular implicit
    differentiation"), in closed form. With $A = \sum_i a_i$, $\delta = \sum_i a_i v_i /
    A$ is 0 at $x^*$:
    $A\, d\delta = \sum_i \tilde M_i\, dv_i + \sum_i (v_i - \delta)\, \partial a_i = 0$
    with $\tilde M_i = a_i I + 2 a_i' (v_i - \delta) v_i^T$ ($a_i' = \partial a_i /
    \partial r_i^2$; $\partial a_i$ the change of $a_i$ with $w$ and $c$). Moving the
    samples by $q_i \exp(\tau_i)$ and the estimate by $x^* \exp(\epsilon)$ changes the
    residuals by $dv_i = J_r^{-1}(v_i)\, \tau_i - J_l^{-1}(v_i)\, \epsilon$ (Barfoot
    2017, ch. 7), so $\epsilon = (\sum_i \tilde M_i J_l^{-1}(v_i))^{-1} (\sum_i \tilde M_i
    J_r^{-1}(v_i)\, \tau_i + \sum_i (v_i - \delta)\, \partial a_i)$ and $dx^* = x^* [0,
    \epsilon/2]$. $\delta$ (0 at convergence) is kept: it makes the Weiszfeld derivative
    tend to that of the sample the median converges onto. The start `x0` does not move
    the fixed point: its tangent is dropped. Linear in the tangents, so `jacrev`
    transposes it."""
    x0, q, w, c = primals
    _, dq, dw, dc = tangents
    x, v = _iterate(kind, iterations, loss, x0, q, w, c)
    r2 = jnp.sum(v * v, axis=-1)
    a, a_r2 = jax.jvp(lambda r2: _sample_weights(kind, loss, r2, w, c), (r2,), (jnp.ones_like(r2),))
    _, da = jax.jvp(lambda w, c: _sample_weights(kind, loss, r2, w, c), (w, c), (dw, dc))
    s = skew(v)
    s2 = s @ s
    h = half_cot_term(r2)[:, None, None]
    eye = jnp.broadcast_to(jnp.eye(3, dtype=x.dtype), s.shape)
    off = v - _direction(kind, loss, v, w, c)[None]
    m = a[:, None, None] * eye + 2.0 * a_r2[:, None, None] * (off[:, :, None] * v[:, None, :])
    hess = jnp.sum(m @ (eye - 0.5 * s + h * s2), axis=0)
    tau = _tangent_of_samples(q, dq)
    dv = tau + jnp.sum((0.5 * s + h * s2) * tau[:, None, :], axis=-1)
    force = jnp.sum(jnp.sum(m * dv[:, None, :], axis=-1) + off * da[:, None], axis=0)
    if kind != "median":
        d_eps = _inv3(hess) @ force
    else:
        # The L1 median at a sample: delta(x) is not differentiable there (its Weiszfeld
        # weight w_j/r_j is unbounded) and the median stays on the sample while
        # w_j > |sum_{i != j} w_i v_i/r_i|: x* moves with the samples it sits on (their
        # weighted mean tangent where several coincide), not with the others or the
        # weights. The implicit derivative tends to that as r_j -> 0.
        on = (r2 <= eps(x.dtype)) & (w > 0)
        w_on = jnp.where(on, w, 0.0)
        total = jnp.sum(w_on)
        pinned = total > 0
        follow = jnp.sum(w_on[:, None] * dv, axis=0) / guarded(pinned, lambda t: t, total, 1.0)
        free = guarded(~pinned, lambda m: _inv3(m) @ force, hess, 0.0, safe=eye[0])
        d_eps = jnp.where(pinned, follow, free)
    dx = _product(x, jnp.concatenate([jnp.zeros(1, x.dtype), 0.5 * d_eps]))
    return x, dx


def average_quats(
    q, w, method: str, iterations: int, loss: str = "cauchy", loss_scale=None, *, implicit=True
):
    """The average of the `(N, 4)` unit quaternions `q` with weights `w` `(N,)`, shape
    `(4,)`, canonical ($w \\ge 0$). NaN where a weight is negative or NaN, where all
    weights are zero, or where a sample is not finite. `implicit=False` differentiates
    the unrolled steps instead (the tests' reference)."""
    refine = _refine if implicit else (lambda *args: _iterate(*args)[0])
    iterative = method != "chordal" and iterations > 0
    # The start does not move a fixed point: no derivative through the chordal mean then.
    start = jax.lax.stop_gradient if iterative and implicit else (lambda t: t)
    x = quat_mean(start(q), weights=start(w))
    c = jnp.ones((), q.dtype)
    if iterative:
        kind = "geodesic" if method == "geodesic" else "median"
        x = refine(kind, iterations, loss, x, q, w, c)
    if method == "robust":
        # Start from the L1 median, which the outliers do not pull, then reweight by the
        # loss's rho'(r)/r (IRLS) with the scale read off the residuals there.
        if loss_scale is None:
            r2 = jnp.sum(residuals(x, q) ** 2, axis=-1)
            c = default_loss_scale(loss, r2, w, LOSS_SCALE_FLOOR)
        else:
            c = jnp.asarray(loss_scale, q.dtype)
        if iterations > 0:
            x = refine("irls", iterations, loss, start(x), q, w, c)
    ok = (
        jnp.all(w >= 0)
        & (jnp.sum(w) > 0)
        & jnp.all(jnp.isfinite(q))
        & (jnp.isfinite(c) if method == "robust" else True)
    )
    return jnp.where(ok, x, jnp.nan)
