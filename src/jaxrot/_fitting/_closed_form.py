"""The closed-form fits: Kabsch (SVD), Horn (quaternion eigenproblem), Umeyama (similarity).

Every function here solves the weighted least-squares problem
dst_i ≈ s R src_i + t exactly, for a rotation about the origin by default
(`with_translation=False`, t = 0) and without a scale (`with_scale=False`, s = 1).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._checks import Flag, RealArrayLike, check_flag
from .._numerics._safe import guarded
from .._representations._linalg import polar_rotation, top_eigenvector
from .._representations._quaternion import (
    quat_canonicalize,
    quat_left_matrix,
    quat_right_matrix,
    quat_to_matrix,
)
from ._align import _shortest_arc
from ._inputs import (
    broadcast_problems,
    check_points,
    in_compute_dtype,
    sanitize,
    valid_problem,
)
from ._moments import constrains_rotation, similarity_scale, weighted_moments
from ._scaling import times_pow2, unit_points, unit_weights


def _prepared(src, dst, w):
    """Sanitised problems at unit magnitude (each point set and the weights rescaled
    separately), their validity and the exponents of the two point sets."""
    ok = valid_problem(src, dst, w)
    src, dst, w = sanitize(ok, src, dst, w)
    src, e_src = unit_points(src, w)
    dst, e_dst = unit_points(dst, w)
    return ok, src, dst, unit_weights(w), e_src, e_dst


def _single_pair_arc(ok, src, dst):
    """The shortest arc taking the one `src` point onto the one `dst` point (N = 1), a
    unit quaternion; finite (for safe derivatives) where the problem is not `ok`."""
    e_z = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 1.0], src.dtype), src.shape[:-2] + (3,))
    return _shortest_arc(
        jnp.where(ok[..., None], src[..., 0, :], e_z), jnp.where(ok[..., None], dst[..., 0, :], e_z)
    )


def _call_fit(fn: str, jitted, src, dst, weights, **flags):
    """The common path of the closed-form fitters: check the points, run `jitted` in the
    compute dtype with the checked boolean options, and return in the input dtype."""
    src, dst, w, batch = check_points(fn, src, dst, weights)
    flags = [check_flag(fn, name, value) for name, value in flags.items()]
    out = jitted(*in_compute_dtype(src, dst, w), batch, *flags)
    return jax.tree_util.tree_map(lambda x: x.astype(src.dtype), out)


@functools.partial(jax.jit, static_argnames=("batch", "with_translation"))
def _kabsch_jit(src, dst, w, batch, with_translation):
    ok, src, dst, w, _, _ = _prepared(*broadcast_problems(src, dst, w, batch))
    h = weighted_moments(src, dst, w, with_translation)[-1]
    ok = ok & constrains_rotation(h)
    if src.shape[-2] == 1 and not with_translation:
        # one pair: of all the minimisers, the shortest rotation (as align_vectors)
        r = quat_to_matrix(_single_pair_arc(ok, src, dst))
        return jnp.where(ok[..., None, None], r, jnp.nan)
    # an invalid problem's (zero) H is swapped for I, so its derivative stays finite
    eye = jnp.broadcast_to(jnp.eye(3, dtype=h.dtype), h.shape)
    return guarded(ok[..., None, None], polar_rotation, h, jnp.nan, safe=eye)


def kabsch(
    src: RealArrayLike,
    dst: RealArrayLike,
    *,
    weights: RealArrayLike | None = None,
    with_translation: Flag = False,
) -> Float[Array, "*#batch 3 3"]:
    r"""Best rotation between corresponding points: weighted, reflection-safe Kabsch.

    Solves

    $$R^\star = \arg\min_{R \in SO(3)} \sum_i w_i \,|\mathrm{dst}_i - R\,\mathrm{src}_i|^2
    = U \operatorname{diag}(1, 1, \det(U V^T))\, V^T,$$

    where $U S V^T = \sum_i w_i\, \mathrm{dst}_i \mathrm{src}_i^T$. The sign on the last
    singular vector makes the result a rotation ($\det R = +1$) even where the best
    orthogonal matrix would be a reflection. This is the rotation about the origin (the
    Wahba problem, as `scipy.spatial.transform.Rotation.align_vectors`); pass
    `with_translation=True` for the rotation part of the best rigid fit (centroids
    subtracted first), or use `umeyama` to get the translation (and scale) as well.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `with_translation`: subtract the weighted centroids before fitting.

    All options are keyword-only.

    **Returns:**

    Rotation matrices $R$ of shape `(..., 3, 3)` with `dst ≈ R @ src` (always a proper
    rotation), in the dtype of the input. For degenerate input (see `fit_is_degenerate`:
    one or two points with positive weight, or collinear/coincident points) the minimiser
    is not unique and one of them is returned (still a proper rotation); for a single
    pair (N = 1, without translation) it is the shortest rotation taking the direction of
    `src` onto that of `dst`, as `align_vectors`. Input that defines no fit (inf/NaN, a
    negative weight, no positive weight, N = 0) gives NaN, and so do data that do not
    constrain the rotation at all, $H = 0$ (every `src` or every `dst` point of positive
    weight zero, e.g. `kabsch([[1, 2, 3]], [[0, 0, 0]])`; with `with_translation=True`
    also a single point, or all points at their centroid), where every rotation fits
    equally well. Differentiable, also where singular values repeat; at degenerate input
    the derivative is a pseudo-inverse (finite).
    """
    # Kabsch 1976 / Arun et al. 1987 / Umeyama 1991: argmax_R tr(Rᵀ H) over SO(3) is
    # U diag(1, 1, d) Vᵀ with d = det(U Vᵀ). Without the last-axis flip the maximiser over
    # O(3) may be a reflection (det -1); diag(1, 1, -1) is the 3-D counterpart of the plane
    # reflection T_alpha, composed in so that det R = +1 (see `project_to_rotation`).
    return _call_fit("kabsch", _kabsch_jit, src, dst, weights, with_translation=with_translation)


def horn_matrix(src, dst, w):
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


@functools.partial(jax.jit, static_argnames=("batch", "with_translation"))
def _horn_jit(src, dst, w, batch, with_translation):
    ok, src, dst, w, _, _ = _prepared(*broadcast_problems(src, dst, w, batch))
    wsafe, _, _, src_c, dst_c, h = weighted_moments(src, dst, w, with_translation)
    ok = ok & constrains_rotation(h)
    if src.shape[-2] == 1 and not with_translation:
        q = quat_canonicalize(_single_pair_arc(ok, src, dst))  # as kabsch
        return jnp.where(ok[..., None], q, jnp.nan)
    n = horn_matrix(src_c, dst_c, w / wsafe[..., None])

    def rotation(n):  # as a row, (..., 1, 4), to share the condition of n, (..., 4, 4)
        return quat_canonicalize(top_eigenvector(n))[..., None, :]

    # an invalid problem's N is swapped for I, so its derivative stays finite
    eye = jnp.broadcast_to(jnp.eye(4, dtype=n.dtype), n.shape)
    return guarded(ok[..., None, None], rotation, n, jnp.nan, safe=eye)[..., 0, :]


def horn(
    src: RealArrayLike,
    dst: RealArrayLike,
    *,
    weights: RealArrayLike | None = None,
    with_translation: Flag = False,
) -> Float[Array, "*#batch 4"]:
    r"""Best rotation between corresponding points as a quaternion (Horn's q-method).

    Horn 1987 (closed-form absolute orientation) and Davenport's q-method: with
    $\mathrm{src}_i, \mathrm{dst}_i$ written as pure quaternions $p_i, d_i$,

    $$\sum_i w_i\, \mathrm{dst}_i \cdot (R(q)\,\mathrm{src}_i) = q^T N q, \qquad
    N = \sum_i w_i\, \hat T_{p_i}^T\, T_{d_i},$$

    with $T_q$ / $\hat T_r$ the left / right multiplication matrices
    (`quat_left_matrix` / `quat_right_matrix`), so the best rotation is the eigenvector of
    $N$ with the largest eigenvalue. It solves the same problem as `kabsch` (rotation about
    the origin; `with_translation=True` subtracts the weighted centroids first), and
    `quat_to_matrix(horn(src, dst)) == kabsch(src, dst)` up to rounding for non-degenerate
    input.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `with_translation`: subtract the weighted centroids before fitting.

    All options are keyword-only.

    **Returns:**

    Canonical unit quaternions `[w, x, y, z]` of shape `(..., 4)` with
    `dst ≈ quat_rotate(q, src)`, in the dtype of the input. For degenerate input (see
    `fit_is_degenerate`) the top eigenvalue is repeated and some unit quaternion from its
    eigenspace is returned (a minimiser, not unique); for a single pair (N = 1, without
    translation) the shortest rotation, as `kabsch`. Input that defines no fit (inf/NaN,
    a negative weight, no positive weight, N = 0) gives NaN, and so do data that do not
    constrain the rotation at all ($H = 0$, as `kabsch`). Differentiable; at a repeated
    top eigenvalue the derivative is a pseudo-inverse (finite).
    """
    return _call_fit("horn", _horn_jit, src, dst, weights, with_translation=with_translation)


def umeyama_core(src, dst, w, with_translation: bool, with_scale: bool):
    """(R, t, s, H) of the closed-form fit of broadcast, sanitised problems (Umeyama 1991)."""
    wsafe, mu_src, mu_dst, src_c, _, h = weighted_moments(src, dst, w, with_translation)
    if src.shape[-2] == 1 and not with_translation:
        r = quat_to_matrix(_single_pair_arc(constrains_rotation(h), src, dst))  # as kabsch
    else:
        r = polar_rotation(h)
    if with_scale:
        s = similarity_scale(r, h, src_c, w / wsafe[..., None])
    else:
        s = jnp.ones(r.shape[:-2], r.dtype)
    t = mu_dst - s[..., None] * jnp.einsum("...ij,...j->...i", r, mu_src)
    return r, t, s, h


@functools.partial(jax.jit, static_argnames=("batch", "with_translation", "with_scale"))
def _umeyama_jit(src, dst, w, batch, with_translation, with_scale):
    ok, src, dst, w, e_src, e_dst = _prepared(*broadcast_problems(src, dst, w, batch))
    if not with_scale:
        # s = 1 is not invariant to rescaling one set alone: use one exponent for both.
        e = jnp.maximum(e_src, e_dst)
        src = times_pow2(src, (e_src - e)[..., None, None])
        dst = times_pow2(dst, (e_dst - e)[..., None, None])
        e_src = e_dst = e
    r, t, s, h = umeyama_core(src, dst, w, with_translation, with_scale)
    ok = ok & constrains_rotation(h)
    if with_scale:
        # dst = s R src + t  <=>  dst' = s 2^(e_src - e_dst) R src' + t 2^-e_dst
        s = times_pow2(s, e_dst - e_src)
    t = times_pow2(t, e_dst[..., None])
    return (
        jnp.where(ok[..., None, None], r, jnp.nan),
        jnp.where(ok[..., None], t, jnp.nan),
        jnp.where(ok, s, jnp.nan),
    )


def umeyama(
    src: RealArrayLike,
    dst: RealArrayLike,
    *,
    weights: RealArrayLike | None = None,
    with_translation: Flag = False,
    with_scale: Flag = False,
) -> tuple[Float[Array, "*#batch 3 3"], Float[Array, "*#batch 3"], Float[Array, " *#batch"]]:
    r"""Best similarity (or rigid) transform between corresponding points (Umeyama).

    Solves, in closed form,

    $$\min_{R \in SO(3),\, t,\, s}
    \sum_i w_i\, |\mathrm{dst}_i - (s R\, \mathrm{src}_i + t)|^2:$$

    with weighted centroids $\bar s, \bar d$, $H = \sum_i w_i (\mathrm{dst}_i - \bar d)
    (\mathrm{src}_i - \bar s)^T / \sum_i w_i = U S V^T$ and $D = \operatorname{diag}(1, 1,
    \det U V^T)$: $R = U D V^T$, $s = \operatorname{tr}(S D)/\sigma^2_\mathrm{src}$ and
    $t = \bar d - s R \bar s$. Without a translation $\bar s = \bar d = 0$ (and $t = 0$);
    without a scale $s = 1$.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `with_translation`: also fit $t$; if `False`, $t = 0$ (a rotation about the origin).
    - `with_scale`: also fit the scale $s$; if `False`, $s = 1$.

    All options are keyword-only.

    **Returns:**

    A tuple `(R, t, s)` of shapes `(..., 3, 3)`, `(..., 3)`, `(...)` with
    `dst ≈ s * R @ src + t`, in the dtype of the input (always all three, with `t = 0`
    and `s = 1` where the option is off). For degenerate input (see `fit_is_degenerate`)
    `R` is one of many minimisers (a proper rotation; for a single pair without
    translation the shortest rotation, as `kabsch`). Input that defines no fit (inf/NaN,
    a negative weight, no positive weight, N = 0) gives NaN in all three, and so do data
    that do not constrain the rotation at all ($H = 0$, as `kabsch`): among them all
    `src` points coinciding (with the centroid, or with the origin without translation),
    where the scale is undefined too.
    """
    return _call_fit(
        "umeyama",
        _umeyama_jit,
        src,
        dst,
        weights,
        with_translation=with_translation,
        with_scale=with_scale,
    )
