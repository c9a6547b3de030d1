"""SciPy's `Rotation.align_vectors` as a function: the Wahba problem with SciPy's two
special cases (a single pair: the shortest rotation; one infinite weight: that pair
aligned exactly), the rssd and the sensitivity matrix; and the shortest-arc rotation
that the closed forms also use for a single pair."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import Flag, RealArrayLike, _fmt_shape, as_float, check_flag
from .._numerics._safe import guarded, safe_atan2, safe_sqrt, scale_for_squares
from .._numerics._trig import sincos
from .._representations._linalg import _cross, polar_rotation
from .._representations._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_multiply,
    quat_to_matrix,
)
from ._inputs import all_finite, broadcast_problems, check_points, in_compute_dtype, sanitize
from ._moments import constrains_rotation, weighted_moments
from ._scaling import times_pow2, unit_points, weight_exponent


def _direction(x):
    """x / |x| for finite non-zero rows x (scaled by a power of two before squaring)."""
    u, n2, _, _ = scale_for_squares(x)
    n = jnp.sqrt(n2)
    return stack([c / n for c in u], -1)


def _dot(x, y):
    return jnp.sum(x * y, axis=-1)


def _shortest_arc(u, v):
    """The unit quaternion of the smallest rotation taking the direction of `u` onto
    that of `v`: R(q) u/|u| = v/|v| (no checks; `u`, `v` finite and non-zero, (..., 3)).

    q ∝ (1 + û·v̂, û × v̂) = (|h|²/2, û × h), h = û + v̂: next to antiparallel vectors
    both parts are computed with errors relative to |h| (1 + û·v̂ directly cancels, and
    û × v̂ directly is noise that need not be perpendicular to û), so R(q) û = v̂ to
    rounding; exactly antiparallel (h = 0), the half-turn about e_i × v̂ with i the first
    index of the smallest |v̂_i| (SciPy's axis). Smooth at parallel vectors."""
    uh, vh = _direction(u), _direction(v)
    h = uh + vh
    q = jnp.concatenate([0.5 * _dot(h, h)[..., None], _cross(uh, h)], axis=-1)
    n2 = _dot(q, q)[..., None]
    arc = guarded(n2 > 0, lambda q: q / jnp.sqrt(_dot(q, q)[..., None]), q, 0.0)
    i = jnp.argmin(jnp.abs(vh), axis=-1)
    e_i = (jnp.broadcast_to(jnp.arange(3), vh.shape) == i[..., None]).astype(vh.dtype)
    axis = _direction(_cross(e_i, vh))  # |e_i x v̂| >= sqrt(2/3)
    half_turn = jnp.concatenate([jnp.zeros_like(axis[..., :1]), axis], axis=-1)
    return jnp.where(n2 > 0, arc, half_turn)


def _pick_row(sel, x):
    """The row of x (..., N, 3) where the one-hot `sel` (..., N) is True."""
    return jnp.sum(jnp.where(sel[..., None], x, 0.0), axis=-2)


@functools.partial(jax.jit, static_argnames=("batch", "sensitivity"))
def _align_jit(a, b, w, batch, sensitivity):
    a, b, w = broadcast_problems(a, b, w, batch)
    n = a.shape[-2]
    dt = a.dtype
    inf_w = w == jnp.inf
    n_inf = jnp.sum(inf_w, axis=-1)
    w_fin = jnp.where(inf_w, 0.0, w)
    # SciPy's special cases: a single pair, or one infinite weight (its primary pair).
    fixed = jnp.ones(batch, bool) if n == 1 else n_inf == 1
    ok = (
        all_finite(a, b, w_fin)
        & jnp.all(w >= 0, axis=-1)
        & (n_inf <= 1)
        & ((jnp.sum(w_fin, axis=-1) > 0) | (n_inf == 1))
    )
    a, b, w_fin = sanitize(ok, a, b, w_fin)
    inf_w = inf_w & ok[..., None]
    # At unit magnitude: each vector set and the finite weights by a power of two (the
    # weights by an even one, so that rssd scales back by an exact power of two).
    positive = jnp.where(inf_w, 1.0, w_fin)
    a_u, e_a = unit_points(a, positive)
    b_u, e_b = unit_points(b, positive)
    e_w = weight_exponent(w_fin)
    e_w = e_w + e_w % 2
    w_u = times_pow2(w_fin, -e_w[..., None])

    # The Kabsch branch (Kabsch 1976): R = polar factor of H = sum_i w_i a_i b_i^T / W.
    _, _, _, _, _, h = weighted_moments(b_u, a_u, w_u, False)
    eye = jnp.broadcast_to(jnp.eye(3, dtype=dt), h.shape)
    if n > 1:
        k_ok = ok & ~fixed & constrains_rotation(h)
        r_k = polar_rotation(jnp.where(k_ok[..., None, None], h, eye))
        q_k = matrix_to_quat(r_k)
    else:
        k_ok = jnp.zeros(batch, bool)

    # The fixed branch: the primary pair aligned by the shortest arc, then the rotation
    # phi about a_pri that best aligns the rest (Magner 2018, "align-constrain"):
    # phi = atan2(sum_i w_i (c_i x a_i) . a_pri, sum_i w_i (c_i . a_i - (c_i . a_pri)
    # (a_i . a_pri))), c_i = R_pri b_i.
    if n > 1:
        sel = jnp.broadcast_to(jnp.arange(n), w.shape) == jnp.argmax(inf_w, axis=-1)[..., None]
    else:
        sel = jnp.ones(batch + (1,), bool)
    a_p, b_p = _pick_row(sel, a_u), _pick_row(sel, b_u)
    f_ok = ok & fixed & jnp.any(a_p != 0, axis=-1) & jnp.any(b_p != 0, axis=-1)
    e_z = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 1.0], dt), batch + (3,))
    a_p = jnp.where(f_ok[..., None], a_p, e_z)
    b_p = jnp.where(f_ok[..., None], b_p, e_z)
    q_f = _shortest_arc(b_p, a_p)
    if n > 1:
        ah = _direction(a_p)
        c = jnp.einsum("...ij,...nj->...ni", quat_to_matrix(q_f), b_u)
        ah_n = ah[..., None, :]
        sin_t = _dot(_cross(c, a_u), ah_n)
        cos_t = _dot(c, a_u) - _dot(c, ah_n) * _dot(a_u, ah_n)
        phi = safe_atan2(jnp.sum(w_u * sin_t, axis=-1), jnp.sum(w_u * cos_t, axis=-1))
        s, co = sincos(0.5 * phi)
        q_sec = jnp.concatenate([co[..., None], s[..., None] * ah], axis=-1)
        q_f = quat_multiply(q_sec, q_f)
        q = jnp.where(fixed[..., None], q_f, q_k)
    else:
        q = q_f
    q = quat_canonicalize(q)
    valid = k_ok | f_ok

    # rssd = sqrt(sum_i w_i |a_i - R b_i|^2), primary pair left out (SciPy), on a and b at
    # one common scale.
    e = jnp.maximum(e_a, e_b)
    d = times_pow2(a, -e[..., None, None]) - jnp.einsum(
        "...ij,...nj->...ni", quat_to_matrix(q), times_pow2(b, -e[..., None, None])
    )
    ssd = jnp.sum(jnp.sum(w_u[..., None] * d * d, axis=-1), axis=-1)
    rssd = times_pow2(safe_sqrt(ssd), e + e_w // 2)
    out = (jnp.where(valid[..., None], q, jnp.nan), jnp.where(valid, rssd, jnp.nan))
    if not sensitivity:
        return out
    # SciPy's sensitivity mean(w) (kappa I + B B^T) / zeta of B = W 2^(e_a + e_b) H, with
    # kappa = s1 s2 + s2 s3 + s3 s1 and zeta = (s1 + s2)(s2 + s3)(s3 + s1) of the signed
    # singular values; as invariants of H: e1 = tr(R^T H), kappa = (e1^2 - |H|_F^2) / 2,
    # zeta = e1 kappa - det H (no decomposition, smooth where singular values repeat).
    e1 = jnp.trace(jnp.swapaxes(r_k, -1, -2) @ h, axis1=-2, axis2=-1)
    kappa = 0.5 * (e1 * e1 - jnp.sum(h * h, axis=(-2, -1)))
    zeta = e1 * kappa - jnp.linalg.det(h)
    s_ok = k_ok & (zeta > 0)
    inv = guarded(s_ok, lambda z: 1.0 / (n * z), zeta, jnp.nan)
    sens = inv[..., None, None] * (kappa[..., None, None] * eye + h @ jnp.swapaxes(h, -1, -2))
    sens = times_pow2(sens, -(e_a + e_b)[..., None, None])
    return (*out, jnp.where(s_ok[..., None, None], sens, jnp.nan))


def _has_concrete_inf(weights) -> bool:
    """Whether concrete (not traced) weights hold +inf; False for traced ones."""
    if weights is None or isinstance(weights, jax.core.Tracer):
        return False
    try:
        return bool(np.any(np.isposinf(np.asarray(weights, dtype=np.float64))))
    except (TypeError, ValueError):
        return False  # not real numbers: as_float says so below


def align_vectors(
    a: RealArrayLike,
    b: RealArrayLike,
    weights: RealArrayLike | None = None,
    *,
    return_sensitivity: Flag = False,
) -> (
    tuple[Float[Array, "*#batch 4"], Float[Array, " *#batch"]]
    | tuple[Float[Array, "*#batch 4"], Float[Array, " *#batch"], Float[Array, "*#batch 3 3"]]
):
    r"""The rotation that best aligns vectors `b` onto vectors `a`: SciPy's
    `Rotation.align_vectors`, as a function of arrays.

    Minimises (Wahba's problem)

    $$L(q) = \tfrac12 \sum_i w_i\, |a_i - R(q)\, b_i|^2,$$

    with $R(q)$ = `quat_to_matrix(q)`, so that `quat_rotate(q, b[i]) ≈ a[i]` (SciPy's
    order: `b` is rotated onto `a`; `kabsch(b, a)` solves the same problem). As in SciPy
    (1.17):

    - **One pair** ($N = 1$): the shortest rotation taking the direction of $b$ onto that
      of $a$, $q \propto (1 + \hat b \cdot \hat a,\ \hat b \times \hat a)$; for exactly
      opposite vectors the half-turn about $e_i \times \hat a$, $i$ the first index of the
      smallest $|\hat a_i|$ (SciPy's axis).
    - **One infinite weight**: that (primary) pair is aligned exactly by the shortest
      rotation $q_p$, and the others are fitted by the rotation about $\hat a_p$,
      $q = (\cos\tfrac\varphi2, \sin\tfrac\varphi2\, \hat a_p)\, q_p$ with
      $\varphi = \operatorname{atan2}(\sum_i w_i (c_i \times a_i) \cdot \hat a_p,
      \sum_i w_i (c_i \cdot a_i - (c_i \cdot \hat a_p)(a_i \cdot \hat a_p)))$,
      $c_i = R(q_p)\, b_i$ (Magner 2018); where the others carry no information (both
      sums 0), $\varphi = 0$.
    - **Otherwise** Kabsch: $R$ is the polar rotation of $B = \sum_i w_i a_i b_i^T$ (see
      `kabsch`).

    The lengths of the vectors act as weights (normalise them for equal weights).

    **rssd** $= \sqrt{\sum_i w_i |a_i - R\, b_i|^2} = \sqrt{2 L}$ at the result, the
    primary pair of an infinite weight left out (it is aligned exactly, so it adds 0).

    **Sensitivity** (SciPy's, after Markley 1993): with the singular values
    $s_1 \ge s_2 \ge s_3$ of $B$ (the last one signed by $\det(U V^T)$),
    $\kappa = s_1 s_2 + s_2 s_3 + s_3 s_1$ and $\zeta = (s_1 + s_2)(s_2 + s_3)(s_3 + s_1)$,

    $$S = \frac{\operatorname{mean}(w)}{\zeta}\,(\kappa I + B B^T),$$

    the covariance of the error rotation vector (in frame A) per unit variance of the
    measurements; NaN where $\zeta = 0$ (the rotation is not determined).

    **Arguments:**

    - `a`: vectors in frame A, shape `(..., N, 3)` (or `(3,)`, one vector, as in SciPy).
    - `b`: the same vectors observed in frame B, shape `(..., N, 3)` (or `(3,)`); batch
      shapes broadcast.
    - `weights`: non-negative weights, shape `(..., N)`; default all ones. At most one may
      be `inf` per problem.
    - `return_sensitivity`: also return the sensitivity matrix (keyword-only). As in
      SciPy it is undefined for a single pair and for an infinite weight: `ValueError`
      at trace time for $N = 1$ and for concrete weights holding `inf`; NaN where traced
      weights hold `inf`.

    **Returns:**

    `(q, rssd)`, or `(q, rssd, S)` with `return_sensitivity=True`: the canonical unit
    quaternion `[w, x, y, z]` of shape `(..., 4)` with `quat_rotate(q, b[i]) ≈ a[i]`,
    the rssd of shape `(...)` and $S$ of shape `(..., 3, 3)`, in the dtype of the input.

    Bad values give NaN in every output (where SciPy raises, or returns an arbitrary
    rotation): inf/NaN in `a` or `b`, a NaN or negative weight, more than one infinite
    weight, no positive weight (also for a single pair, whose rotation SciPy returns
    whatever its weight), a zero-length vector in a single pair or in the primary pair,
    and data that do not constrain the rotation at all ($B = 0$, e.g. every `a` or every
    `b` of positive weight of zero length). A zero-length vector among others only adds
    its $w_i |a_i|^2$ to the rssd, as in SciPy. Differentiable, with finite derivatives
    also for a single pair of parallel or exactly opposite vectors.
    """
    fn = "align_vectors"
    flag = check_flag(fn, "return_sensitivity", return_sensitivity)
    a = as_float(a, "a", fn=fn)
    b = as_float(b, "b", fn=fn)
    a = a[None] if a.ndim == 1 else a
    b = b[None] if b.ndim == 1 else b
    a, b, w, batch = check_points(fn, a, b, weights, names=("a", "b"))
    if flag and a.shape[-2] == 1:
        raise ValueError(
            f"{fn}: argument `return_sensitivity`: the sensitivity matrix is undefined for "
            f"a single pair of vectors (N = 1), got a {_fmt_shape(a.shape)} and "
            f"b {_fmt_shape(b.shape)}"
        )
    if flag and _has_concrete_inf(weights):
        raise ValueError(
            f"{fn}: argument `return_sensitivity`: the sensitivity matrix is undefined with "
            "an infinite weight, got `weights` holding inf"
        )
    out = _align_jit(*in_compute_dtype(a, b, w), batch, flag)
    return tuple(x.astype(a.dtype) for x in out)
