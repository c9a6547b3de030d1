r"""Fit rotations (and optionally translation and scale) to point correspondences.

Everything here uses one convention, written as an identity on corresponding points:

$$\mathrm{dst}_i \approx s \, R \, \mathrm{src}_i + t,$$

with points in the last axis (`(..., N, 3)`) and optional non-negative `weights` of
shape `(..., N)`. The closed forms (`kabsch`, `horn`, `umeyama`) solve the weighted
least-squares problem exactly; `fit_rotation` refines that closed form with an
[optimistix](https://docs.kidger.site/optimistix/) least-squares solver, optionally under
a robust loss.

One rule for bad values, shared by every function here: a problem defines a fit only if
all its values are finite, no weight is negative and some weight is positive. Otherwise
the fitters return NaN (`fit_rotation` also result code 4) and `fit_is_degenerate` says
`True` (for a negative or all-zero weight) or `False` (for inf/NaN: use `jnp.isfinite`).
Half precision (float16, bfloat16) is computed in float32 and returned in the input
dtype. Each problem is rescaled by exact powers of two before it is solved, so the
results do not depend on the magnitude of the coordinates or the weights (from the
smallest normal number to the largest finite one).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._numerics._checks import _fmt_shape, as_float, check_flag, check_tolerance, common_float
from .._numerics._safe import guarded, log1p_over_x, safe_reciprocal, safe_sqrt
from .._numerics._tolerances import compute_dtype, default_atol
from .._representations._linalg import polar_rotation, skew, top_eigenvector
from .._representations._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_left_matrix,
    quat_multiply,
    quat_normalize,
    quat_right_matrix,
    quat_to_matrix,
)

# --------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------


def _check_points(fn: str, src, dst, weights):
    """Validate `(..., N, 3)` point sets and `(..., N)` weights and promote them to one
    float dtype. Returns `(src, dst, weights or None, batch)`; raises `ValueError` at
    trace time."""
    src = as_float(src, "src", fn=fn)
    dst = as_float(dst, "dst", fn=fn)
    for name, x in (("src", src), ("dst", dst)):
        if x.ndim < 2 or x.shape[-1] != 3:
            raise ValueError(
                f"{fn}: argument `{name}` must have shape (..., N, 3), got {_fmt_shape(x.shape)}"
            )
    mismatch = (
        f"{fn}: arguments `src` and `dst` must have matching shapes (..., N, 3), got "
        f"src {_fmt_shape(src.shape)} and dst {_fmt_shape(dst.shape)}"
    )
    if src.shape[-2] != dst.shape[-2]:
        raise ValueError(mismatch)
    try:
        batch = np.broadcast_shapes(src.shape[:-2], dst.shape[:-2])
    except ValueError:
        raise ValueError(mismatch) from None
    n = src.shape[-2]
    if weights is None:
        src, dst = common_float(src, dst)
        return src, dst, None, tuple(batch)
    w = as_float(weights, "weights", fn=fn)
    bad = w.ndim < 1 or w.shape[-1] != n
    if not bad:
        try:
            batch = np.broadcast_shapes(batch, w.shape[:-1])
        except ValueError:
            bad = True
    if bad:
        raise ValueError(
            f"{fn}: argument `weights` must have shape (..., N) = (..., {n}) matching "
            f"src {_fmt_shape(src.shape)} and dst {_fmt_shape(dst.shape)}, got "
            f"weights {_fmt_shape(w.shape)}"
        )
    src, dst, w = common_float(src, dst, w)
    return src, dst, w, tuple(batch)


def _broadcast(src, dst, w, batch):
    """Broadcast to `batch` and cast to the compute dtype (float32 for half precision)."""
    cdt = compute_dtype(src.dtype)
    n = src.shape[-2]
    src = jnp.broadcast_to(src, batch + (n, 3)).astype(cdt)
    dst = jnp.broadcast_to(dst, batch + (n, 3)).astype(cdt)
    if w is None:
        w = jnp.ones(batch + (n,), cdt)
    else:
        w = jnp.broadcast_to(w, batch + (n,)).astype(cdt)
    return src, dst, w


def _in_compute_dtype(*xs):
    """Cast to the compute dtype (float32 for half precision) before the compiled cores, so
    that float16, bfloat16 and float32 input share one compiled program."""
    cdt = compute_dtype(xs[0].dtype)
    return [None if x is None else x.astype(cdt) for x in xs]


def _valid(src, dst, w):
    """Whether a weighted problem defines a fit: every value finite, no negative weight,
    and a positive total weight (so not for N = 0 or all-zero weights)."""
    finite = (
        jnp.all(jnp.isfinite(src), axis=(-2, -1))
        & jnp.all(jnp.isfinite(dst), axis=(-2, -1))
        & jnp.all(jnp.isfinite(w), axis=-1)
    )
    return finite & jnp.all(w >= 0, axis=-1) & (jnp.sum(w, axis=-1) > 0)


def _sanitize(ok, src, dst, w):
    """Replace the problems that are not `ok` by zeros, so that they cannot produce inf/NaN
    (or NaN gradients) on the way; their outputs are set to NaN afterwards."""
    src = jnp.where(ok[..., None, None], src, 0.0)
    dst = jnp.where(ok[..., None, None], dst, 0.0)
    w = jnp.where(ok[..., None], w, 0.0)
    return src, dst, w


# --------------------------------------------------------------------------------------
# Scaling by powers of two
#
# Every fit is invariant (rotation) or equivariant (translation, scale, cost) under a
# rescaling of the coordinates and of the weights, so each problem is first brought to
# unit magnitude. Powers of two make the rescaling exact (no rounding), and the exponent
# is excluded from differentiation: the fits are homogeneous in the scale, so its
# derivative contributes nothing (Euler's theorem).
# --------------------------------------------------------------------------------------


def _pow2(e, dtype):
    """2**e exactly (built from its bits), for integer e in the normal exponent range."""
    info = jnp.finfo(dtype)
    itype = jnp.int64 if info.bits == 64 else jnp.int32
    bias = info.maxexp - 1
    e = jnp.clip(e, 1 - bias, bias).astype(itype)
    return jax.lax.bitcast_convert_type(jnp.left_shift(e + bias, itype(info.nmant)), dtype)


def _times_pow2(x, e):
    """x * 2**e exactly; two factors, so that neither factor over- or underflows."""
    e1 = e // 2
    return x * _pow2(e1, x.dtype) * _pow2(e - e1, x.dtype)


def _exponent(m):
    """The e with m * 2**-e in [0.5, 1) (frexp); 0 where m is 0 or not finite."""
    m = jax.lax.stop_gradient(m)
    e = jnp.frexp(m)[1]
    return jnp.where((m > 0) & jnp.isfinite(m), e, 0)


def _point_exponent(x, w):
    """Exponent of the largest |coordinate| among the points with positive weight."""
    big = jnp.where(w[..., None] > 0, jnp.abs(x), 0.0)
    return _exponent(jnp.max(big, axis=(-2, -1), initial=0.0))


def _weight_exponent(w):
    return _exponent(jnp.max(w, axis=-1, initial=0.0))


def _unit_weights(w):
    return _times_pow2(w, -_weight_exponent(w)[..., None])


# --------------------------------------------------------------------------------------
# Moments
# --------------------------------------------------------------------------------------


def _weighted_moments(src, dst, w, center: bool):
    """Weighted centroids (zero unless `center`), centred points and the normalised
    cross-covariance H = sum_i w_i dst_c,i src_c,i^T / sum_i w_i.

    Each weight multiplies one factor before the product is formed, so a point with zero
    weight contributes exactly zero however large its coordinates."""
    wsum = jnp.sum(w, axis=-1)
    wsafe = jnp.where(wsum > 0, wsum, 1.0)
    if center:
        # sum first, divide last: identical points have an exactly zero centred spread
        mu_src = jnp.einsum("...n,...ni->...i", w, src) / wsafe[..., None]
        mu_dst = jnp.einsum("...n,...ni->...i", w, dst) / wsafe[..., None]
    else:
        mu_src = jnp.zeros(src.shape[:-2] + (3,), src.dtype)
        mu_dst = mu_src
    src_c = src - mu_src[..., None, :]
    dst_c = dst - mu_dst[..., None, :]
    h = jnp.einsum("...ni,...nj->...ij", w[..., None] * dst_c, src_c) / wsafe[..., None, None]
    return wsum, wsafe, mu_src, mu_dst, src_c, dst_c, h


def _weighted_rms(wn, x):
    """sqrt(sum_i wn_i |x_i|^2) for normalised weights wn."""
    return jnp.sqrt(jnp.sum(jnp.sum(wn[..., None] * x * x, axis=-1), axis=-1))


# --------------------------------------------------------------------------------------
# Degeneracy
# --------------------------------------------------------------------------------------


def _degenerate(src, dst, w, center: bool, atol, eps):
    finite = (
        jnp.all(jnp.isfinite(src), axis=(-2, -1))
        & jnp.all(jnp.isfinite(dst), axis=(-2, -1))
        & jnp.all(jnp.isfinite(w), axis=-1)
    )
    negative = jnp.any(w < 0, axis=-1)
    n_pos = jnp.sum(w > 0, axis=-1)
    src, dst, w = _sanitize(finite & ~negative, src, dst, w)
    # The test is homogeneous in each point set and in the weights: rescale each.
    src = _times_pow2(src, -_point_exponent(src, w)[..., None, None])
    dst = _times_pow2(dst, -_point_exponent(dst, w)[..., None, None])
    w = _unit_weights(w)
    _, wsafe, _, _, src_c, dst_c, h = _weighted_moments(src, dst, w, center)
    sv = jnp.linalg.svd(h, compute_uv=False)
    wn = w / wsafe[..., None]
    # Rounding the coordinates to the input dtype (relative error eps/2) perturbs the
    # centred points by up to eps/2 |x|, and so H by up to about
    # eps/2 (|src| rho_dst + |dst| rho_src) (|x|: RMS magnitude, rho: centred RMS spread).
    # Coincident or collinear points far from the origin, whose centred spread is only
    # rounding noise, have sigma_2 below 4 times that; a well-spread cloud has
    # sigma_2 ~ rho^2, far above it, however far from the origin it lies.
    noise = _weighted_rms(wn, src) * _weighted_rms(wn, dst_c) + _weighted_rms(
        wn, dst
    ) * _weighted_rms(wn, src_c)
    rank_deficient = sv[..., 1] <= atol * sv[..., 0] + 2 * eps * noise
    return finite & (negative | (n_pos < 3) | rank_deficient)


@functools.partial(jax.jit, static_argnames=("batch", "center"))
def _degenerate_jit(src, dst, w, tol, batch, center):
    return _degenerate(*_broadcast(src, dst, w, batch), center, tol[0], tol[1])


def _degenerate_tol(dtype, atol=None):
    """(atol, eps) of the input dtype (its rounding is the noise), as a traced array."""
    atol = default_atol(dtype) if atol is None else atol
    return jnp.asarray([atol, float(jnp.finfo(dtype).eps)], compute_dtype(dtype))


def fit_is_degenerate(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    center: bool = True,
    atol: float | None = None,
) -> Bool[Array, " *batch"]:
    r"""Report whether a point-correspondence fit is degenerate (rotation not unique).

    A fit is flagged degenerate when fewer than 3 points have positive weight (so also for
    N = 0 and all-zero weights), when a weight is negative (no least-squares problem is
    defined), or when the weighted cross-covariance

    $$H = \frac{1}{\sum_i w_i} \sum_i w_i (\mathrm{dst}_i - \bar d)
    (\mathrm{src}_i - \bar s)^T$$

    has rank < 2 (all points collinear or coincident), judged from its singular values
    $\sigma_1 \ge \sigma_2 \ge \sigma_3$ as

    $$\sigma_2 \le \mathrm{atol}\,\sigma_1 + 2\varepsilon\,\big(m_\mathrm{src}\,\rho_\mathrm{dst}
    + m_\mathrm{dst}\,\rho_\mathrm{src}\big),$$

    where $m = (\sum_i w_i |x_i|^2 / \sum_i w_i)^{1/2}$ is the RMS magnitude of a point set,
    $\rho$ the same for the centred points (its spread) and $\varepsilon$ the machine
    epsilon of the input dtype. The first term is a relative rank test; the second is 4
    times the rounding noise that rounding the points to the input dtype puts into $H$:
    coincident or collinear points far from the origin, whose centred spread is only
    rounding noise, are flagged, while a well-spread cloud is not, however far from the
    origin it lies (while its spread is well above the rounding of its coordinates). The
    test is invariant to rescaling either point set or the weights (by any factor that
    keeps the values normal and finite).

    With `center=True` (the default) $\bar s, \bar d$ are the weighted centroids: this is
    the matrix that `umeyama` and `fit_rotation(..., with_translation=True)` use, and it is
    also what `fit_rotation` reports for rotation-only fits (conservatively: a line of
    points that misses the origin still fixes a rotation about the origin, but is flagged).
    With `center=False`, $\bar s = \bar d = 0$ (so $\rho = m$): the matrix that `kabsch`
    and `horn` use.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`.
    - `weights`: optional non-negative weights, shape `(..., N)`.
    - `center`: whether to subtract the weighted centroids first. Keyword-only.
    - `atol`: relative rank tolerance; defaults to `1e-10` in float64, `1e-5` in float32
        and 8 ulp in half precision (see `default_atol`). Keyword-only.

    **Returns:**

    A boolean array of shape `(...)`. A negative weight gives `True` (no rotation is
    determined); inf/NaN anywhere in a problem gives `False` (use `jnp.isfinite` for that).
    """
    src, dst, w, batch = _check_points("fit_is_degenerate", src, dst, weights)
    tol = _degenerate_tol(src.dtype, check_tolerance("fit_is_degenerate", "atol", atol))
    return _degenerate_jit(
        *_in_compute_dtype(src, dst, w),
        tol,
        batch,
        check_flag("fit_is_degenerate", "center", center),
    )


# --------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------


def _prepared(src, dst, w):
    """Sanitised problems at unit magnitude (each point set and the weights rescaled
    separately), their validity and the exponents of the two point sets."""
    ok = _valid(src, dst, w)
    src, dst, w = _sanitize(ok, src, dst, w)
    e_src = _point_exponent(src, w)
    e_dst = _point_exponent(dst, w)
    src = _times_pow2(src, -e_src[..., None, None])
    dst = _times_pow2(dst, -e_dst[..., None, None])
    return ok, src, dst, _unit_weights(w), e_src, e_dst


@functools.partial(jax.jit, static_argnames=("batch", "center"))
def _kabsch_jit(src, dst, w, batch, center):
    ok, src, dst, w, _, _ = _prepared(*_broadcast(src, dst, w, batch))
    h = _weighted_moments(src, dst, w, center)[-1]
    h = jnp.where(ok[..., None, None], h, jnp.eye(3, dtype=h.dtype))
    return jnp.where(ok[..., None, None], polar_rotation(h), jnp.nan)


def kabsch(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    center: bool = False,
) -> Float[Array, "*batch 3 3"]:
    r"""Best rotation between corresponding points: weighted, reflection-safe Kabsch.

    Solves

    $$R^\star = \arg\min_{R \in SO(3)} \sum_i w_i \,|\mathrm{dst}_i - R\,\mathrm{src}_i|^2
    = U \operatorname{diag}(1, 1, \det(U V^T))\, V^T,$$

    where $U S V^T = \sum_i w_i\, \mathrm{dst}_i \mathrm{src}_i^T$. The sign on the last
    singular vector makes the result a rotation ($\det R = +1$) even where the best
    orthogonal matrix would be a reflection. This is the rotation about the origin (the
    Wahba problem, as `scipy.spatial.transform.Rotation.align_vectors`); pass
    `center=True` for the rotation part of the best rigid fit (centroids subtracted first),
    or use `umeyama` to get the translation (and scale) as well.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `center`: subtract the weighted centroids before fitting. Keyword-only.

    **Returns:**

    Rotation matrices $R$ of shape `(..., 3, 3)` with `dst ≈ R @ src` (always a proper
    rotation), in the dtype of the input. For degenerate input (see `fit_is_degenerate`:
    one or two points with positive weight, or collinear/coincident points) the minimiser
    is not unique and one of them is returned (still a proper rotation). Input that defines
    no fit (inf/NaN, a negative weight, no positive weight, N = 0) gives NaN.
    Differentiable, also where singular values repeat; at degenerate input the derivative
    is a pseudo-inverse (finite).
    """
    src, dst, w, batch = _check_points("kabsch", src, dst, weights)
    # Kabsch 1976 / Arun et al. 1987 / Umeyama 1991: argmax_R tr(Rᵀ H) over SO(3) is
    # U diag(1, 1, d) Vᵀ with d = det(U Vᵀ). Without the last-axis flip the maximiser over
    # O(3) may be a reflection (det -1); diag(1, 1, -1) is the 3-D counterpart of the notes'
    # reflection T_alpha, composed in so that det R = +1 (see `project_to_rotation`).
    r = _kabsch_jit(*_in_compute_dtype(src, dst, w), batch, check_flag("kabsch", "center", center))
    return r.astype(src.dtype)


def _horn_matrix(src, dst, w):
    """The symmetric 4x4 matrix N with sum_i w_i dst_i . (R(q) src_i) = q^T N q.

    For pure quaternions p = (0, src_i) and d = (0, dst_i) and a unit q,
    dst . R src = <q p q*, d> = <q p, d q> = (T^_p q)^T (T_d q), because right
    multiplication by the unit q is orthogonal. Hence N = sum_i w_i T^_p^T T_d; it is
    symmetric since T^_p, T_d are antisymmetric (pure quaternions) and commute
    (associativity: (d q) p = d (q p)).
    """
    zeros = jnp.zeros(src.shape[:-1] + (1,), src.dtype)
    t_src = quat_right_matrix(jnp.concatenate([zeros, src], axis=-1))
    t_dst = quat_left_matrix(jnp.concatenate([zeros, dst], axis=-1))
    n = jnp.einsum("...kji,...kjl->...il", w[..., None, None] * t_src, t_dst)
    return 0.5 * (n + jnp.swapaxes(n, -1, -2))


@functools.partial(jax.jit, static_argnames=("batch", "center"))
def _horn_jit(src, dst, w, batch, center):
    ok, src, dst, w, _, _ = _prepared(*_broadcast(src, dst, w, batch))
    _, wsafe, _, _, src_c, dst_c, _ = _weighted_moments(src, dst, w, center)
    n = _horn_matrix(src_c, dst_c, w / wsafe[..., None])
    n = jnp.where(ok[..., None, None], n, jnp.eye(4, dtype=n.dtype))
    q = quat_canonicalize(top_eigenvector(n))
    return jnp.where(ok[..., None], q, jnp.nan)


def horn(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    center: bool = False,
) -> Float[Array, "*batch 4"]:
    r"""Best rotation between corresponding points as a quaternion (Horn's q-method).

    Horn 1987 (closed-form absolute orientation) and Davenport's q-method: with
    $\mathrm{src}_i, \mathrm{dst}_i$ written as pure quaternions $p_i, d_i$,

    $$\sum_i w_i\, \mathrm{dst}_i \cdot (R(q)\,\mathrm{src}_i) = q^T N q, \qquad
    N = \sum_i w_i\, \hat T_{p_i}^T\, T_{d_i},$$

    with $T_q$ / $\hat T_r$ the left / right multiplication matrices
    (`quat_left_matrix` / `quat_right_matrix`), so the best rotation is the eigenvector of
    $N$ with the largest eigenvalue. It solves the same problem as `kabsch` (rotation about
    the origin; `center=True` subtracts the weighted centroids first), and
    `quat_to_matrix(horn(src, dst)) == kabsch(src, dst)` up to rounding for non-degenerate
    input.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `center`: subtract the weighted centroids before fitting. Keyword-only.

    **Returns:**

    Canonical unit quaternions `[w, x, y, z]` of shape `(..., 4)` with
    `dst ≈ quat_rotate(q, src)`, in the dtype of the input. For degenerate input (see
    `fit_is_degenerate`) the top eigenvalue is repeated and some unit quaternion from its
    eigenspace is returned (a minimiser, not unique). Input that defines no fit (inf/NaN,
    a negative weight, no positive weight, N = 0) gives NaN. Differentiable; at a repeated
    top eigenvalue the derivative is a pseudo-inverse (finite).
    """
    src, dst, w, batch = _check_points("horn", src, dst, weights)
    q = _horn_jit(*_in_compute_dtype(src, dst, w), batch, check_flag("horn", "center", center))
    return q.astype(src.dtype)


def _umeyama_core(src, dst, w, center: bool, with_scale: bool):
    _, wsafe, mu_src, mu_dst, src_c, _, h = _weighted_moments(src, dst, w, center)
    r = polar_rotation(h)
    if with_scale:
        var_src = _weighted_rms(w / wsafe[..., None], src_c) ** 2
        # tr(R^T H) = s1 + s2 + d s3 >= 0; zero-variance src leaves the scale undefined.
        ok = var_src > 0
        s = jnp.where(
            ok, jnp.trace(jnp.swapaxes(r, -1, -2) @ h, axis1=-2, axis2=-1), jnp.nan
        ) / jnp.where(ok, var_src, 1.0)
    else:
        s = jnp.ones(r.shape[:-2], r.dtype)
    t = mu_dst - s[..., None] * jnp.einsum("...ij,...j->...i", r, mu_src)
    return r, t, s


@functools.partial(jax.jit, static_argnames=("batch", "with_scale"))
def _umeyama_jit(src, dst, w, batch, with_scale):
    ok, src, dst, w, e_src, e_dst = _prepared(*_broadcast(src, dst, w, batch))
    if not with_scale:
        # s = 1 is not invariant to rescaling one set alone: use one exponent for both.
        e = jnp.maximum(e_src, e_dst)
        src = _times_pow2(src, (e_src - e)[..., None, None])
        dst = _times_pow2(dst, (e_dst - e)[..., None, None])
        e_src = e_dst = e
    r, t, s = _umeyama_core(src, dst, w, True, with_scale)
    if with_scale:
        # dst = s R src + t  <=>  dst' = s 2^(e_src - e_dst) R src' + t 2^-e_dst
        s = _times_pow2(s, e_dst - e_src)
    t = _times_pow2(t, e_dst[..., None])
    return (
        jnp.where(ok[..., None, None], r, jnp.nan),
        jnp.where(ok[..., None], t, jnp.nan),
        jnp.where(ok, s, jnp.nan),
    )


def umeyama(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    with_scale: bool = True,
) -> tuple[Float[Array, "*batch 3 3"], Float[Array, "*batch 3"], Float[Array, " *batch"]]:
    r"""Best similarity (or rigid) transform between corresponding points (Umeyama).

    Solves, in closed form,

    $$\min_{R \in SO(3),\, t,\, s}
    \sum_i w_i\, |\mathrm{dst}_i - (s R\, \mathrm{src}_i + t)|^2:$$

    with weighted centroids $\bar s, \bar d$, $H = \sum_i w_i (\mathrm{dst}_i - \bar d)
    (\mathrm{src}_i - \bar s)^T / \sum_i w_i = U S V^T$ and $D = \operatorname{diag}(1, 1,
    \det U V^T)$: $R = U D V^T$, $s = \operatorname{tr}(S D)/\sigma^2_\mathrm{src}$ and
    $t = \bar d - s R \bar s$.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `with_scale`: estimate the scale $s$; if `False`, $s = 1$ (a rigid fit).
        Keyword-only.

    **Returns:**

    A tuple `(R, t, s)` of shapes `(..., 3, 3)`, `(..., 3)`, `(...)` with
    `dst ≈ s * R @ src + t`, in the dtype of the input. For degenerate input (see
    `fit_is_degenerate`) `R` is one of many minimisers (a proper rotation); if all `src`
    points coincide the scale is undefined and `s` (and so `t`) is NaN. Input that defines
    no fit (inf/NaN, a negative weight, no positive weight, N = 0) gives NaN in all three.
    """
    src, dst, w, batch = _check_points("umeyama", src, dst, weights)
    out = _umeyama_jit(
        *_in_compute_dtype(src, dst, w), batch, check_flag("umeyama", "with_scale", with_scale)
    )
    return tuple(x.astype(src.dtype) for x in out)


# --------------------------------------------------------------------------------------
# Robust losses
#
# For a point residual e_i = s R src_i + t - dst_i with norm r_i = |e_i|, the cost is
# sum_i w_i rho(r_i). To hand this to a least-squares solver we use the residual
# f_i = sqrt(w_i) g(r_i^2 / c^2) e_i with g(x)^2 = 2 rho(r) / r^2, so that
# 1/2 sum |f_i|^2 = sum_i w_i rho(r_i) exactly (same minimiser as IRLS, which reweights
# with rho'(r)/r). For both losses rho(r) ~ r^2/2 near 0, so g(0) = 1 and g is smooth in
# x = r^2/c^2: the residual, its Jacobian and the implicit gradients stay finite at r = 0.
# --------------------------------------------------------------------------------------

_LOSSES = ("l2", "huber", "cauchy")
# The 1-D 95%-efficiency constants (Huber 1981; Holland & Welsch 1977), in units of the
# per-axis noise sigma.
_LOSS_SCALE_FACTOR = {"huber": 1.345, "cauchy": 2.3849}
# Median of a chi distribution with 3 degrees of freedom: |e| of an isotropic 3-D Gaussian
# with per-axis sigma has median 1.5382 sigma.
_CHI3_MEDIAN = 1.5382


def _g_squared(loss: str, x):
    """g(x)^2 = 2 rho(r)/r^2 as a function of x = r^2/c^2 (c = loss_scale)."""
    if loss == "l2":
        return jnp.ones_like(x)
    if loss == "cauchy":
        # rho = c^2/2 log(1 + r^2/c^2)  =>  g^2 = log1p(x)/x, series at 0.
        return log1p_over_x(x)
    # huber: rho = r^2/2 for r <= c, c (r - c/2) beyond  =>  g^2 = (2 sqrt(x) - 1)/x there.
    # C^1 at x = 1 (value 1, slope 0).
    return guarded(x > 1.0, lambda t: (2.0 * jnp.sqrt(t) - 1.0) / t, x, 1.0)


def _irls_weight(loss: str, x):
    """rho'(r)/r as a function of x = r^2/c^2 (the IRLS reweighting)."""
    if loss == "cauchy":
        return 1.0 / (1.0 + x)
    if loss == "huber":
        return guarded(x > 1.0, jax.lax.rsqrt, x, 1.0)
    return jnp.ones_like(x)


def _rho(loss: str, r2, c):
    if loss == "l2":
        return 0.5 * r2
    return 0.5 * r2 * _g_squared(loss, r2 / (c * c))


# --------------------------------------------------------------------------------------
# The iterative fit
# --------------------------------------------------------------------------------------

#: Result codes of `FitResult.message` and their meaning.
FIT_MESSAGES: tuple[tuple[str, str], ...] = (
    ("successful", "successful"),
    ("max_steps_reached", "the solver reached `max_steps` without converging"),
    ("divergence", "the nonlinear solve diverged"),
    ("nonfinite", "non-finite (inf or NaN) values appeared during the solve"),
    (
        "nonfinite_input",
        "invalid input: a non-finite value (inf or NaN), a negative weight, no positive "
        "weight (all weights zero, or no points) or a non-positive loss_scale; no fit was "
        "attempted and the outputs are NaN",
    ),
    ("linear_solver_failure", "a linear solve inside the solver failed"),
    (
        "tolerance_not_met",
        "the solver stopped, but a Newton step from its solution is larger than "
        "atol + rtol * |y|: the tolerances are finer than rounding allows for this problem",
    ),
)
_CODE = {name: i for i, (name, _) in enumerate(FIT_MESSAGES)}


def _result_code(result) -> Int[Array, ""]:
    """Map an optimistix `RESULTS` item to our stable integer code."""
    table = (
        (optx.RESULTS.nonlinear_max_steps_reached, "max_steps_reached"),
        (optx.RESULTS.nonlinear_divergence, "divergence"),
        (optx.RESULTS.nonfinite, "nonfinite"),
    )
    code = jnp.where(result == optx.RESULTS.successful, 0, _CODE["linear_solver_failure"])
    for item, name in table:
        code = jnp.where(result == item, _CODE[name], code)
    return code.astype(jnp.int32)


class FitResult(eqx.Module):
    r"""The result of `fit_rotation`, a pytree (safe to return from `jit` and `vmap`).

    Under `jax.vmap` (or for batched input) every field gains the batch axes. The float
    fields have the dtype of the input points.

    The fitted model is `dst ≈ scale * matrix @ src + translation`.

    **Attributes:**

    - `quat`: canonical unit quaternion `[w, x, y, z]`, shape `(..., 4)`.
    - `matrix`: the same rotation as a matrix, shape `(..., 3, 3)`.
    - `translation`: shape `(..., 3)`; zeros unless `with_translation=True`.
    - `scale`: shape `(...)`; ones unless `with_scale=True`.
    - `cost`: the robust cost $\sum_i w_i \rho(|e_i|)$ at the solution, with
        $e_i = s R\,\mathrm{src}_i + t - \mathrm{dst}_i$ and $\rho(r) = r^2/2$ for
        `"l2"`; shape `(...)`.
    - `rms`: weighted RMS residual $\sqrt{\sum_i w_i |e_i|^2 / \sum_i w_i}$, shape `(...)`
        (invariant to scaling the weights, so its gradient with respect to them is
        orthogonal to them).
    - `loss_scale`: the loss scale $c$ used (the default estimate or the one passed in;
        `nan` for `"l2"`), shape `(...)`.
    - `num_steps`: number of steps of the solver (not counting the final Newton
        refinement, see `fit_rotation`), int, shape `(...)`.
    - `converged`: bool, shape `(...)`: `message == 0`, i.e. the solver succeeded *and*
        the tolerances asked for are met at the returned solution (see `fit_rotation`).
    - `message`: int32 result code, shape `(...)`; see `FitResult.message_text` and
        `FIT_MESSAGES`: 0 successful, 1 max_steps_reached, 2 divergence, 3 nonfinite
        (during the solve), 4 nonfinite_input (invalid input: inf/NaN, a negative weight,
        no positive weight or no points, or a non-positive `loss_scale`; the outputs are
        NaN), 5 linear_solver_failure, 6 tolerance_not_met (the solver stopped but the
        tolerances are not met: they are finer than rounding allows).
    - `degenerate`: bool, shape `(...)`: the rotation is not determined by the data;
        always equal to `fit_is_degenerate(src, dst, weights)`.
    """

    quat: Float[Array, "*batch 4"]
    matrix: Float[Array, "*batch 3 3"]
    translation: Float[Array, "*batch 3"]
    scale: Float[Array, " *batch"]
    cost: Float[Array, " *batch"]
    rms: Float[Array, " *batch"]
    loss_scale: Float[Array, " *batch"]
    num_steps: Int[Array, " *batch"]
    converged: Bool[Array, " *batch"]
    message: Int[Array, " *batch"]
    degenerate: Bool[Array, " *batch"]

    @property
    def message_text(self):
        """Human-readable `message`: a `str` for an unbatched result, else a NumPy array of
        `str` with the batch shape. Needs concrete values (call it outside `jax.jit`)."""
        codes = np.asarray(self.message)
        texts = np.array([text for _, text in FIT_MESSAGES], dtype=object)
        out = texts[codes]
        return str(out) if codes.ndim == 0 else out


def _x64_enabled() -> bool:
    return jnp.result_type(float) == jnp.float64


class _Structure(eqx.Module):
    """Shapes and dtypes of a pytree of arrays, without sharding annotations."""

    treedef: Any = eqx.field(static=True)
    shapes: tuple = eqx.field(static=True)
    dtypes: tuple = eqx.field(static=True)


def _structure(tree) -> _Structure:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return _Structure(
        treedef, tuple(tuple(x.shape) for x in leaves), tuple(jnp.dtype(x.dtype) for x in leaves)
    )


class _DenseQR(lx.AbstractLinearSolver):
    """Least squares by a dense QR factorisation, as `lineax.QR`, but comparing no pytree
    structures. Workaround (lineax 0.1.1, JAX 0.10): `lineax.QR` checks the vector against
    the operator's stored structure, and under `pmap`/`shard_map` that structure carries a
    sharding annotation the vector has lost, so every solve there raises."""

    def init(self, operator, options):
        del options
        return (
            operator.as_matrix(),
            _structure(operator.in_structure()),
            _structure(operator.out_structure()),
        )

    def compute(self, state, vector, options):
        del options
        a, in_structure, _ = state
        b = jnp.concatenate(
            [jnp.ravel(x).astype(a.dtype) for x in jax.tree_util.tree_leaves(vector)]
        )
        m, n = a.shape
        if m >= n:
            # least squares: A = QR, x = R^-1 Q^T b, with Q kept as Householder reflectors
            h, taus = jnp.linalg.qr(a, mode="raw")
            qtb = jax.lax.linalg.ormqr(h.T, taus, b[:, None], left=True, transpose=True)
            x = jax.scipy.linalg.solve_triangular(h.T[:n], qtb[:n, 0])
        else:  # minimum norm: A^T = QR, x = Q R^-T b
            q, r = jnp.linalg.qr(a.T)
            x = q @ jax.scipy.linalg.solve_triangular(r, b, trans="T")
        leaves, offset = [], 0
        for shape, dtype in zip(in_structure.shapes, in_structure.dtypes, strict=True):
            size = math.prod(shape)
            leaves.append(x[offset : offset + size].reshape(shape).astype(dtype))
            offset += size
        return jax.tree_util.tree_unflatten(in_structure.treedef, leaves), lx.RESULTS.successful, {}

    def transpose(self, state, options):
        a, in_structure, out_structure = state
        return (a.T, out_structure, in_structure), {}

    def conj(self, state, options):
        return state, {}

    def assume_full_rank(self):
        return True


def _cayley(delta):
    """The rotation matrix of Gibbs vector delta/2 (the Cayley map; Rodrigues 1840):
    (I - S)^-1 (I + S) = I + 2 (S + S^2) / (1 + |v|^2) with S = S_v, v = delta/2. It equals
    exp(S_delta) to second order at 0 and is rational, so its derivatives are cheap."""
    v = 0.5 * delta
    sv = skew(v)
    return jnp.eye(3, dtype=delta.dtype) + (2.0 / (1.0 + v @ v)) * (sv + sv @ sv)


def _masked_median(x, mask):
    """Median of the entries of the 1-D `x` where `mask`; NaN if there are none."""
    n = x.shape[-1]
    if n == 0:
        return jnp.array(jnp.nan, x.dtype)
    k = jnp.sum(mask)
    xs = jnp.sort(jnp.where(mask, x, jnp.inf))
    lo = xs[jnp.clip((k - 1) // 2, 0, n - 1)]
    hi = xs[jnp.clip(k // 2, 0, n - 1)]
    return jnp.where(k > 0, 0.5 * (lo + hi), jnp.nan)


def _fit_single(
    src,
    dst,
    w,
    init_q,
    loss_scale,
    degenerate_tol,
    *,
    loss,
    with_translation,
    with_scale,
    solver,
    max_steps,
    rtol,
    atol,
):
    dtype = src.dtype
    valid = _valid(src, dst, w)
    if init_q is not None:
        valid = valid & jnp.all(jnp.isfinite(init_q))
    if loss_scale is not None:
        valid = valid & jnp.isfinite(loss_scale) & (loss_scale > 0)
    degenerate = _degenerate(src, dst, w, True, degenerate_tol[0], degenerate_tol[1])
    # An invalid problem is swapped for a trivial one (all-zero weights, residual 0) so
    # that it cannot keep a batched while-loop spinning; its outputs are set to NaN below.
    src, dst, w = _sanitize(valid, src, dst, w)
    if init_q is not None:
        init_q = jnp.where(valid, init_q, jnp.array([1.0, 0.0, 0.0, 0.0], dtype))
    if loss_scale is not None:
        loss_scale = jnp.where(valid, loss_scale, 1.0)

    # ---- unit magnitude: one exponent for both point sets (a rigid fit and the loss scale
    # are not invariant to rescaling one set alone), one for the weights.
    e_pts = jnp.maximum(_point_exponent(src, w), _point_exponent(dst, w))
    e_w = _weight_exponent(w)
    src = _times_pow2(src, -e_pts)
    dst = _times_pow2(dst, -e_pts)
    w = _times_pow2(w, -e_w)
    if loss_scale is not None:
        loss_scale = _times_pow2(loss_scale, -e_pts)

    # ---- base point (warm start). Everything here is a reparametrisation of the same
    # minimum, so it is excluded from differentiation: the implicit function theorem at a
    # fixed base point gives the full derivative of the fitted transform.
    _, wsafe, mu_src, mu_dst, _, dst_c, _ = jax.lax.stop_gradient(
        _weighted_moments(src, dst, w, with_translation)
    )
    length = _weighted_rms(w / wsafe, dst_c)
    length = jnp.where(length > 0, length, 1.0)
    c_floor = jnp.sqrt(jnp.finfo(dtype).eps) * length

    def closed_form(weights):
        _, ws, ms, md, sc, _, hh = _weighted_moments(src, dst, weights, with_translation)
        r = polar_rotation(hh) if init_q is None else quat_to_matrix(init_q)
        if with_scale:
            var = _weighted_rms(weights / ws, sc) ** 2
            s = jnp.trace(r.T @ hh) / jnp.where(var > 0, var, 1.0)
            # an undefined scale (coincident src points) starts at 1
            s = jnp.where(jnp.isfinite(s) & (s > 0), s, 1.0)
        else:
            s = jnp.ones((), dtype)
        return r, md - s * (r @ ms), s

    def residual_norms2(r, t, s):
        e = s * (src @ r.T) + t - dst
        return jnp.sum(e * e, axis=-1)

    def estimate_scale(r2):
        if loss_scale is not None:
            return loss_scale
        med = _masked_median(jnp.sqrt(r2), w > 0)
        c = _LOSS_SCALE_FACTOR[loss] * med / _CHI3_MEDIAN
        return jnp.where(jnp.isfinite(c) & (c > c_floor), c, c_floor)

    r0, t0, s0 = closed_form(w)
    if loss == "l2":
        c = jnp.array(jnp.nan, dtype)
    elif init_q is not None:
        c = estimate_scale(residual_norms2(r0, t0, s0))
    else:
        # Robust warm start: a few closed-form IRLS steps (reweighted Umeyama), re-estimating
        # the default loss scale from the residuals each time.
        def irls(_, carry):
            r, t, s, _ = carry
            r2 = residual_norms2(r, t, s)
            c = estimate_scale(r2)
            r, t, s = closed_form(w * _irls_weight(loss, r2 / (c * c)))
            return r, t, s, c

        r0, t0, s0, _ = jax.lax.fori_loop(0, 10, irls, (r0, t0, s0, c_floor))
        c = estimate_scale(residual_norms2(r0, t0, s0))
    r0, t0, s0 = jax.lax.stop_gradient((r0, t0, s0))
    c_used = c if loss_scale is not None else jax.lax.stop_gradient(c)
    q0 = matrix_to_quat(r0)

    # ---- parameters y = (delta, tau, sigma): R = R0 C(delta) (a chart about R0, C the
    # Cayley map, NaN-free and without a redundant direction), t = mu_dst + L tau - s R mu_src
    # (tau dimensionless), s = s0 exp(sigma) (stays positive).
    parts = [jnp.zeros(3, dtype)]
    if with_translation:
        parts.append((t0 - mu_dst + s0 * (r0 @ mu_src)) / length)
    if with_scale:
        parts.append(jnp.zeros(1, dtype))
    y0 = jnp.concatenate(parts)

    def transform(y, base):
        r0_, s0_, length_, _ = base
        r = r0_ @ _cayley(y[:3])
        s = s0_ * jnp.exp(y[-1]) if with_scale else s0_
        tau = length_ * y[3:6] if with_translation else jnp.zeros(3, y.dtype)
        return r, s, tau

    def weighted_errors(y, args):
        """(e_i / L, w_i / sum w, g_i^2): the cost is 1/2 sum_i of their product."""
        src_c_, dst_c_, w_, c_, base = args
        r, s, tau = transform(y, base)
        e = s * (src_c_ @ r.T) + tau - dst_c_
        if loss == "l2":
            g2 = jnp.ones_like(w_)
        else:
            g2 = _g_squared(loss, jnp.sum(e * e, axis=-1) / (c_ * c_))
        length_, wsafe_ = base[2], base[3]
        return e / length_, w_ / wsafe_, g2

    def residuals(y, args):
        e, wn, g2 = weighted_errors(y, args)
        # sqrt(wn) is constant in y and g2 > 0: the Jacobian is finite at zero weights
        return (jnp.sqrt(wn) * jnp.sqrt(g2))[:, None] * e

    def cost_fn(y, args):
        # not through `residuals`: sqrt(wn) has no derivative at a zero weight
        e, wn, g2 = weighted_errors(y, args)
        return 0.5 * jnp.sum(wn * g2 * jnp.sum(e * e, axis=-1))

    base = (r0, s0 if with_scale else jnp.ones((), dtype), length, wsafe)
    # src_c/dst_c carry stop-gradient centroids: recompute them from the differentiable
    # points so that the gradient flows into src and dst.
    args = (src - mu_src, dst - mu_dst, w, c_used, base)
    # Workaround (optimistix 0.1.0): its trust-region searches start from a default-dtype
    # step size, so a float32 problem breaks lineax's structure check once
    # `jax_enable_x64` is on. Then (and only then) float64 is available: solve in it and
    # cast back.
    solve_dtype = jnp.float64 if dtype == jnp.float32 and _x64_enabled() else dtype

    def cast(tree, to):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x).astype(to), tree)

    # The solver only ever sees constants: the derivative is attached below (implicit
    # function theorem), so no tangent or cotangent goes through optimistix's loops.
    args_s = cast(jax.lax.stop_gradient(args), solve_dtype)
    sol = optx.least_squares(
        residuals, solver, cast(y0, solve_dtype), args_s, max_steps=max_steps, throw=False
    )
    solver_ok = sol.result == optx.RESULTS.successful

    # ---- Newton refinement, convergence test and derivative. The solver's own test (a
    # small accepted step) is also met once its step acceptance, which compares cost
    # values, can no longer resolve the minimum (about sqrt(eps) relative); the gradient
    # resolves it to about eps. So a full Newton step on the cost follows, then a second
    # (chord) step with the same Hessian H: that step is the remaining error, `converged`
    # requires it to be within atol + rtol |y| (optimistix's Cauchy test), and its
    # derivative is the implicit-function derivative dy = -H^+ d(grad_y cost).
    grad_fn = jax.grad(cost_fn)
    p = y0.shape[0]
    y_star = sol.value
    g, hvp = jax.linearize(lambda y_: grad_fn(y_, args_s), y_star)
    hess = jax.vmap(hvp)(jnp.eye(p, dtype=solve_dtype))
    lam, vec = jnp.linalg.eigh(0.5 * (hess + hess.T))
    scale = jnp.max(jnp.abs(lam))
    h_pinv = vec @ (safe_reciprocal(lam, scale)[:, None] * vec.T)  # pseudo-inverse
    # Steps are taken only at a minimum the solver reported: H positive semi-definite (the
    # singular directions of a degenerate problem get no step).
    take = solver_ok & (lam[0] >= -64 * jnp.finfo(lam.dtype).eps * scale)
    step = -(h_pinv @ g)
    y = jnp.where(take & jnp.all(jnp.isfinite(step)), y_star + step, y_star)
    chord = -(h_pinv @ grad_fn(y, cast(args, solve_dtype)))
    chord_value = jax.lax.stop_gradient(chord)
    small = jnp.all(jnp.abs(chord_value) <= atol + rtol * jnp.abs(y))
    take = take & jnp.all(jnp.isfinite(chord_value))
    y = cast(y + jnp.where(take, chord, chord - chord_value), dtype)

    _, s, tau = transform(y, base)
    # the quaternion of _cayley(delta) is (1, delta/2) normalised
    quat = quat_multiply(q0, jnp.concatenate([jnp.ones(1, dtype), 0.5 * y[:3]]))
    quat = quat_canonicalize(quat_normalize(quat))
    matrix = quat_to_matrix(quat)
    if with_translation:
        t = mu_dst + tau - s * (matrix @ mu_src)
    else:
        t = jnp.zeros(3, dtype)
    r2 = residual_norms2(matrix, t, s)
    cost = jnp.sum(w * _rho(loss, r2, c_used))
    # The normaliser is differentiated too: rms is invariant to scaling the weights.
    wsum = jnp.sum(w)
    rms = safe_sqrt(jnp.sum(w * r2) / jnp.where(wsum > 0, wsum, 1.0))

    code = _result_code(sol.result)
    code = jnp.where((code == 0) & ~small, _CODE["tolerance_not_met"], code)
    code = jnp.where(valid, code, _CODE["nonfinite_input"]).astype(jnp.int32)
    nan = jnp.array(jnp.nan, dtype)

    def out(x, *exponents):
        """Back to the units of the input; NaN for invalid input."""
        x = jnp.asarray(x, dtype)
        for e in exponents:
            x = _times_pow2(x, e)
        return jnp.where(valid, x, nan)

    return FitResult(
        quat=out(quat),
        matrix=out(matrix),
        translation=out(t, e_pts),
        scale=out(s),
        cost=out(cost, e_pts, e_pts, e_w),
        rms=out(rms, e_pts),
        loss_scale=out(c_used, e_pts),
        num_steps=jnp.asarray(sol.stats["num_steps"], jnp.int32),
        converged=code == 0,
        message=code,
        degenerate=degenerate,
    )


@eqx.filter_jit
def _fit_jit(
    src,
    dst,
    w,
    init,
    loss_scale,
    degenerate_tol,
    *,
    batch,
    loss,
    with_translation,
    with_scale,
    solver,
    rtol,
    atol,
    max_steps,
):
    """Everything of `fit_rotation` after validation, compiled once per configuration and
    shape: the options are static (hashed), the arrays (in the compute dtype) traced."""
    src, dst, w = _broadcast(src, dst, w, batch)
    dtype = src.dtype
    init_q = None
    if init is not None:
        if init.ndim >= 2 and init.shape[-2:] == (3, 3):
            init_q = matrix_to_quat(init)
        else:
            init_q = quat_normalize(init)
        init_q = jnp.broadcast_to(init_q, batch + (4,))
    if loss_scale is not None:
        loss_scale = jnp.broadcast_to(loss_scale, batch)
    tol = default_atol(dtype)
    if solver is None:
        rtol = tol if rtol is None else rtol
        atol = tol if atol is None else atol
        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol, linear_solver=_DenseQR())
    else:
        rtol = getattr(solver, "rtol", tol)
        atol = getattr(solver, "atol", tol)

    single = functools.partial(
        _fit_single,
        loss=loss,
        with_translation=with_translation,
        with_scale=with_scale,
        solver=solver,
        max_steps=max_steps,
        rtol=rtol,
        atol=atol,
    )
    inputs = (src, dst, w, init_q, loss_scale)
    if not batch:
        return single(*inputs, degenerate_tol)
    if math.prod(batch) == 0:
        # Nothing to solve (and optimistix's batched loops cannot run on empty batches):
        # empty outputs of the right shapes.
        structs = [
            None if x is None else jax.ShapeDtypeStruct(x.shape[len(batch) :], x.dtype)
            for x in inputs
        ]
        shapes = jax.eval_shape(single, *structs, degenerate_tol)
        return jax.tree_util.tree_map(lambda s: jnp.zeros(batch + s.shape, s.dtype), shapes)
    size = math.prod(batch)
    flat = [None if x is None else x.reshape((size,) + x.shape[len(batch) :]) for x in inputs]
    axes = tuple(None if x is None else 0 for x in flat) + (None,)
    res = jax.vmap(single, in_axes=axes)(*flat, degenerate_tol)
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), res)


def fit_rotation(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    *,
    weights: Float[ArrayLike, "*batch N"] | None = None,
    loss: str = "l2",
    loss_scale: Float[ArrayLike, " *batch"] | None = None,
    with_translation: bool = False,
    with_scale: bool = False,
    init: Float[ArrayLike, "*batch 4"] | Float[ArrayLike, "*batch 3 3"] | None = None,
    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 256,
) -> FitResult:
    r"""Fit a rotation (and optionally translation and scale) to corresponding points.

    An optimistix least-squares solve, optionally under a robust loss.

    Minimises, over $R \in SO(3)$ (and $t$, $s > 0$ if requested),

    $$\sum_i w_i\, \rho\big(|s R\, \mathrm{src}_i + t - \mathrm{dst}_i|\big), \qquad
    \rho(r) = \begin{cases} r^2/2 & \texttt{"l2"} \\
    r^2/2 \text{ if } r \le c, \text{ else } c\,(r - c/2) & \texttt{"huber"} \\
    \tfrac{c^2}{2}\log(1 + r^2/c^2) & \texttt{"cauchy"} \end{cases}$$

    with $c$ = `loss_scale`, so that `dst ≈ scale * matrix @ src + translation`.

    The solve starts from the closed form (`umeyama`, or `kabsch` without translation and
    scale; for the robust losses refined by 10 closed-form IRLS reweightings) and updates
    it in a chart about it, $R = R_0\, C(\delta)$ with $\delta \in \mathbb{R}^3$ and the
    Cayley map $C(\delta) = (I - S_{\delta/2})^{-1}(I + S_{\delta/2})$ ($= \exp(S_\delta)$
    to second order), so there is no singularity at $\delta = 0$ and no redundant
    quaternion-norm direction. The robust cost is handed to the least-squares solver
    through the residuals $\sqrt{w_i}\, g_i\, e_i$ with $g_i^2 = 2\rho(r_i)/r_i^2$
    (smooth, $=1$ at $r_i=0$). Where the solver succeeds and the Hessian $H$ of the cost is
    positive semi-definite, a full Newton step on the cost follows, then a second (chord)
    step with the same $H$: that last step is the remaining error, and `converged` means
    that it is within `atol + rtol * |y|` in every component of the (dimensionless)
    unknowns $y$, i.e. the tolerances asked for are met (otherwise `message` is 6,
    tolerance_not_met: the tolerances are finer than rounding allows).

    Compiled once per configuration and shape: an eager call runs one cached program (the
    options are static, the arrays traced), so loops of eager calls (and of eager
    `jax.grad` through it) neither recompile nor grow in memory.

    Nothing raises at run time (the solve uses `throw=False`): failures show up in
    `converged` / `message`, so this is safe under `jax.vmap`, `jax.pmap` and `jax.jit`.
    It is differentiable with respect to `src`, `dst`, `weights` (and an explicit
    `loss_scale`) by the implicit function theorem at the returned solution; the
    derivative is exact at a converged, non-degenerate solution.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `loss`: `"l2"`, `"huber"` or `"cauchy"`.
    - `loss_scale`: $c > 0$ in the units of the points, scalar or shape `(...)`. Default:
        estimated from the warm-start residuals as $k\,\hat\sigma$ with
        $\hat\sigma = \operatorname{median}_i |e_i| / 1.5382$ (the per-axis noise for
        isotropic Gaussian residuals) and the 95%-efficiency constants $k = 1.345$ (Huber),
        $2.3849$ (Cauchy); floored at $\sqrt{\varepsilon}$ times the spread of `dst`. The
        default is data-dependent but treated as a constant for differentiation. Ignored
        for `"l2"`.
    - `with_translation`: also fit $t$; otherwise $t = 0$ (rotation about the origin).
    - `with_scale`: also fit $s > 0$; otherwise $s = 1$.
    - `init`: optional initial rotation, a quaternion `(..., 4)` or a matrix `(..., 3, 3)`;
        default: the closed form.
    - `solver`: any optimistix least-squares solver (or minimiser) instance; default
        `optimistix.LevenbergMarquardt(rtol, atol)` with a dense QR linear solver (lineax's
        own QR fails under `pmap`/`shard_map`, and so may a solver passed here).
    - `rtol`, `atol`: tolerances of the default solver and of the convergence test
        (ignored if `solver` is given: then the solver's own `rtol`, `atol` are used);
        default `1e-10` in float64 and `1e-5` in float32 and half precision. The unknowns
        are dimensionless (radians, translation in units of the spread of `dst`, log-scale).
    - `max_steps`: maximum number of solver steps.

    All options are keyword-only.

    **Returns:**

    A `FitResult` whose fields have the batch shape `(...)` and whose float fields have
    the dtype of the input (float16 and bfloat16 are computed in float32). Input that
    defines no fit (inf/NaN, a negative weight, no positive weight (all-zero weights,
    N = 0), a non-positive `loss_scale`) gives NaN outputs with `converged=False` and
    `message == 4`. Degenerate input (one or two points with positive weight, or
    collinear/coincident points; see `fit_is_degenerate`) is fitted anyway and flagged
    with `degenerate=True`. The results are equivariant under rescaling the points (and
    the cost under rescaling the weights) at any magnitude.
    """
    fn = "fit_rotation"
    if not isinstance(loss, str) or loss not in _LOSSES:
        raise ValueError(f"{fn}: `loss` must be one of {_LOSSES}, got {loss!r}")
    src, dst, w, batch = _check_points(fn, src, dst, weights)
    dtype = src.dtype

    if init is not None:
        init = as_float(init, "init", fn=fn).astype(dtype)
        if init.ndim >= 2 and init.shape[-2:] == (3, 3):
            init_batch = init.shape[:-2]
        elif init.ndim >= 1 and init.shape[-1] == 4:
            init_batch = init.shape[:-1]
        else:
            raise ValueError(
                f"{fn}: argument `init` must have shape (..., 4) or (..., 3, 3), "
                f"got {_fmt_shape(init.shape)}"
            )
        try:
            batch = tuple(np.broadcast_shapes(batch, init_batch))
        except ValueError:
            raise ValueError(
                f"{fn}: batch shape of `init` {_fmt_shape(init.shape)} does not broadcast with "
                f"src {_fmt_shape(src.shape)}"
            ) from None
    if loss_scale is not None and loss != "l2":
        if isinstance(loss_scale, (int, float)) and not loss_scale > 0:
            raise ValueError(f"{fn}: `loss_scale` must be positive, got {loss_scale}")
        loss_scale = as_float(loss_scale, "loss_scale", fn=fn).astype(dtype)
        try:
            batch = tuple(np.broadcast_shapes(batch, loss_scale.shape))
        except ValueError:
            raise ValueError(
                f"{fn}: shape of `loss_scale` {_fmt_shape(loss_scale.shape)} does not "
                f"broadcast with the batch shape of src {_fmt_shape(src.shape)}"
            ) from None
    else:
        loss_scale = None
    if solver is not None and not isinstance(
        solver, (optx.AbstractLeastSquaresSolver, optx.AbstractMinimiser)
    ):
        raise TypeError(
            f"{fn}: `solver` must be an optimistix least-squares solver or minimiser "
            f"instance, got {type(solver).__name__}"
        )
    res = _fit_jit(
        *_in_compute_dtype(src, dst, w, init, loss_scale),
        _degenerate_tol(dtype),
        batch=batch,
        loss=loss,
        with_translation=check_flag(fn, "with_translation", with_translation),
        with_scale=check_flag(fn, "with_scale", with_scale),
        solver=solver,
        rtol=check_tolerance(fn, "rtol", rtol),
        atol=check_tolerance(fn, "atol", atol),
        max_steps=int(max_steps),
    )
    if res.quat.dtype == dtype:
        return res
    return jax.tree_util.tree_map(
        lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, res
    )
