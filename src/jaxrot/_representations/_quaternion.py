"""Quaternions `(w, x, y, z)`, scalar first, as rotations: algebra and the matrix form."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.typing import DTypeLike
from jaxtyping import Array, Float, PRNGKeyArray

from .._numerics._arrays import stack
from .._numerics._checks import (
    Flag,
    RealArrayLike,
    broadcast_batch,
    check_broadcast,
    check_flag,
    check_shape,
    common_float,
    float_input,
)
from .._numerics._safe import (
    atan_ratio,
    half_angle_terms,
    half_angle_terms_wide,
    nan_without_direction,
    safe_atan2,
    safe_norm,
    safe_sqrt,
    scale_for_squares,
)
from .._numerics._tolerances import compute_dtype, eps
from ._linalg import top_eigenvector, vee


def _quat(fn: str, name: str, q):
    return float_input(fn, name, q, (4,))


def _parts(q):
    return q[..., 0], q[..., 1], q[..., 2], q[..., 3]


def _hamilton(q, r):
    """The Hamilton product q·r, no checks (broadcasts like jnp arithmetic)."""
    q0, q1, q2, q3 = _parts(q)
    r0, r1, r2, r3 = _parts(r)
    # Summed as (q0 r + q3 k r) + (q1 i r + q2 j r), the order of _hamilton_flips: the two
    # forms give the same values, and the terms of q q* cancel exactly (up to the FMAs XLA
    # may form under jit).
    return stack(
        [
            (q0 * r0 - q3 * r3) + (-(q1 * r1) - q2 * r2),
            (q0 * r1 - q3 * r2) + (q1 * r0 + q2 * r3),
            (q0 * r2 + q3 * r1) + (q2 * r0 - q1 * r3),
            (q0 * r3 + q3 * r0) + (q1 * r2 - q2 * r1),
        ],
        -1,
    )


# The signs of i r, j r and k r, whose components are r permuted by flips (below).
_UNIT_PRODUCT_SIGNS = ((-1.0, 1.0, -1.0, 1.0), (-1.0, 1.0, 1.0, -1.0), (-1.0, -1.0, 1.0, 1.0))


def _hamilton_flips(q, r):
    """q·r = q0 r + q1 (i r) + q2 (j r) + q3 (k r), with i r = (-r1, r0, -r3, r2),
    j r = (-r2, r3, r0, -r1) and k r = (-r3, -r2, r1, r0) written as flips of r. Whole
    (..., 4) rows at a time: XLA:CPU vectorises this, while it writes the component form
    one strided output component at a time (2.5x slower)."""
    batch = r.shape[:-1]
    pairs = r.reshape(batch + (2, 2))
    i_r = jnp.flip(pairs, -1).reshape(batch + (4,))
    j_r = jnp.flip(pairs, -2).reshape(batch + (4,))
    k_r = jnp.flip(r, -1)
    si, sj, sk = (jnp.broadcast_to(jnp.asarray(s, r.dtype), r.shape) for s in _UNIT_PRODUCT_SIGNS)
    # Paired as (q0 r + q3 k r) + (q1 i r + q2 j r), so that the terms of q q* and q* q
    # cancel exactly, as in the component form (unless XLA fuses a pair into an FMA).
    return (q[..., :1] * r + q[..., 3:] * (sk * k_r)) + (
        q[..., 1:2] * (si * i_r) + q[..., 2:3] * (sj * j_r)
    )


@jax.custom_jvp
def _product(q, r):
    return _hamilton_flips(q, r)


@_product.defjvp
def _product_jvp(primals, tangents):
    # Derivatives through the component form: the transpose of the flips is a scatter,
    # 4x slower than that of the component form (whose jvp sums both tangents in one
    # expression per component). Its value is the forward's, but for the multiply-adds
    # that XLA contracts into FMAs differently in the two forms (at most eps, absolute);
    # taking the value from the flips instead makes the gradient 3x slower.
    return jax.jvp(_hamilton, primals, tangents)


def _conj(q):
    return q * jnp.broadcast_to(jnp.array([1.0, -1.0, -1.0, -1.0], q.dtype), q.shape)


def _normalize(q):
    """q / |q| in q's dtype, for every finite non-zero q: scaled by a power of two before
    squaring. Zero, inf and NaN have no direction and give NaN."""
    u, n2, _, _ = scale_for_squares(q)
    n = nan_without_direction(n2, jnp.sqrt(n2))
    return stack([c / n for c in u], -1).astype(q.dtype)


def _first_nonzero_sign(x, y, z):
    """+-1: the sign of the first non-zero of x, y, z (+1 if all are zero)."""
    s = jnp.where(x != 0, jnp.sign(x), jnp.where(y != 0, jnp.sign(y), jnp.sign(z)))
    return jnp.where(s == 0, 1.0, s)


def _canonical_sign(q):
    """+-1 of shape (..., 1): the sign that makes q canonical."""
    w, x, y, z = _parts(q)
    s = jnp.where(
        w != 0,
        jnp.sign(w),
        jnp.where(x != 0, jnp.sign(x), jnp.where(y != 0, jnp.sign(y), jnp.sign(z))),
    )
    return jnp.where(s == 0, 1.0, s)[..., None]


def _canonical(q):
    return q * _canonical_sign(q)


def quat_multiply(q: RealArrayLike, r: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The Hamilton product $q \cdot r$ of quaternions `(w, x, y, z)`.

    $$q \cdot r = \begin{bmatrix} q_0 r_0 - \mathbf q^T \mathbf r \\
    r_0 \mathbf q + q_0 \mathbf r + \mathbf q \times \mathbf r \end{bmatrix}
    = T_q\, r = \hat T_r\, q.$$

    As rotations, `quat_multiply(r, q)` is "first `q`, then `r`":
    `quat_to_matrix(quat_multiply(r, q)) == quat_to_matrix(r) @ quat_to_matrix(q)`.
    The table $ij = k$, $jk = i$, $ki = j$, $i^2 = j^2 = k^2 = -1$ holds.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `r`: quaternions `(w, x, y, z)`, shape `(..., 4)`, broadcasting against `q`.

    **Returns:**

    The product, shape `(..., 4)` (not normalised or canonicalised).
    """
    q = _quat("quat_multiply", "q", q)
    r = _quat("quat_multiply", "r", r)
    q, r = broadcast_batch("quat_multiply", ("q", "r"), (q, r), (1, 1))
    q, r = common_float(q, r)
    return _product(q, r)


def quat_conjugate(q: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The conjugate $q^* = (q_0, -\mathbf q)$ of quaternions `(w, x, y, z)`.

    $(r q)^* = q^* r^*$, and for unit $q$, $q^* = q^{-1}$ is the inverse rotation.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Shape `(..., 4)`.
    """
    return _conj(_quat("quat_conjugate", "q", q))


def quat_norm(q: RealArrayLike) -> Float[Array, "*batch"]:
    r"""The norm $|q| = \sqrt{q_0^2 + q_1^2 + q_2^2 + q_3^2}$ of quaternions `(w, x, y, z)`.

    Its gradient at $q = 0$ is 0 rather than NaN. `q` is scaled by a power of two before
    squaring, so the norm is right wherever it is representable (`quat_norm(s * q) ==
    |s| * quat_norm(q)`), even where $|q|^2$ would over- or underflow.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Norms, shape `(...)`.
    """
    q = _quat("quat_norm", "q", q)
    _, n2, _, p_inv = scale_for_squares(q)
    return (safe_sqrt(n2) * p_inv).astype(q.dtype)


def quat_normalize(q: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The unit quaternion $q / |q|$, the same rotation as $q$ ($q \cong s q$ for $s \ne 0$).

    `quat_normalize(s * q) == sign(s) * quat_normalize(q)` for every $s \ne 0$ with $s q$
    finite: `q` is scaled by a power of two before squaring, so no $|q|^2$ over- or
    underflows. The zero quaternion has no direction and gives NaN, and so does one with
    an infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Unit quaternions, shape `(..., 4)`; the sign is kept (see
    [`jaxrot.quat_canonicalize`][]).
    """
    return _normalize(_quat("quat_normalize", "q", q))


def quat_inverse(q: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The inverse $q^{-1} = q^* / |q|^2$, so that $q q^{-1} = q^{-1} q = 1$.

    $(r q)^{-1} = q^{-1} r^{-1}$. `q` is scaled by a power of two before squaring, so the
    result is $q^* / |q|^2$ to rounding wherever that is representable, however large or
    small $|q|^2$ itself is. Where a component of the true inverse is beyond the largest
    finite number it is $\pm\infty$; where it is below the smallest normal number it
    underflows (to a subnormal, or to 0 on backends that flush subnormal results, such as
    XLA:CPU). The zero quaternion has no inverse and gives NaN, and so does one with an
    infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Shape `(..., 4)`.
    """
    q = _quat("quat_inverse", "q", q)
    u, n2, p, _ = scale_for_squares(q)
    # q^-1 = conj(u) p / |u|^2; divided first, so that only the final product can round.
    n2 = nan_without_direction(n2, n2)
    inv = [(c / n2) * p for c in (u[0], -u[1], -u[2], -u[3])]
    return stack(inv, -1).astype(q.dtype)


def quat_identity(
    shape: int | tuple[int, ...] = (), *, dtype: DTypeLike | None = None
) -> Float[Array, "*shape 4"]:
    r"""The identity rotation $1 = (1, 0, 0, 0)$ in `(w, x, y, z)` order.

    **Arguments:**

    - `shape`: batch shape (an int `n` is `(n,)`).
    - `dtype`: float dtype (keyword-only); defaults to JAX's default float (float32, or
      float64 with x64).

    **Returns:**

    Shape `(*shape, 4)`.
    """
    if isinstance(shape, int):
        shape = (shape,)
    dtype = jnp.result_type(float) if dtype is None else dtype
    one = jnp.zeros(tuple(shape) + (4,), dtype)
    return one.at[..., 0].set(1)


def quat_left_matrix(q: RealArrayLike) -> Float[Array, "*batch 4 4"]:
    r"""The matrix $T_q$ of left multiplication by $q$: $q \cdot r = T_q\, r$.

    $$T_q = \begin{bmatrix} q_0 & -\mathbf q^T \\ \mathbf q & q_0 I + S_{\mathbf q} \end{bmatrix}
    = \begin{bmatrix} q_0 & -q_1 & -q_2 & -q_3 \\ q_1 & q_0 & -q_3 & q_2 \\
    q_2 & q_3 & q_0 & -q_1 \\ q_3 & -q_2 & q_1 & q_0 \end{bmatrix}.$$

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Matrices, shape `(..., 4, 4)`.
    """
    q0, q1, q2, q3 = _parts(_quat("quat_left_matrix", "q", q))
    return stack(
        [
            stack([q0, -q1, -q2, -q3], -1),
            stack([q1, q0, -q3, q2], -1),
            stack([q2, q3, q0, -q1], -1),
            stack([q3, -q2, q1, q0], -1),
        ],
        -2,
    )


def quat_right_matrix(r: RealArrayLike) -> Float[Array, "*batch 4 4"]:
    r"""The matrix $\hat T_r$ of right multiplication by $r$: $q \cdot r = \hat T_r\, q$.

    $$\hat T_r = \begin{bmatrix} r_0 & -\mathbf r^T \\ \mathbf r & r_0 I - S_{\mathbf r}
    \end{bmatrix} = \begin{bmatrix} r_0 & -r_1 & -r_2 & -r_3 \\ r_1 & r_0 & r_3 & -r_2 \\
    r_2 & -r_3 & r_0 & r_1 \\ r_3 & r_2 & -r_1 & r_0 \end{bmatrix}.$$

    **Arguments:**

    - `r`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Matrices, shape `(..., 4, 4)`.
    """
    r0, r1, r2, r3 = _parts(_quat("quat_right_matrix", "r", r))
    return stack(
        [
            stack([r0, -r1, -r2, -r3], -1),
            stack([r1, r0, r3, -r2], -1),
            stack([r2, -r3, r0, r1], -1),
            stack([r3, r2, -r1, r0], -1),
        ],
        -2,
    )


def quat_rotate(q: RealArrayLike, v: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""Rotate vectors by quaternions: the vector part of $q\, p\, q^{-1}$ with $p = (0, v)$.

    $$q\, p\, q^{-1} = (0,\ R(q)\, v), \qquad
    R(q)\, v = v + \frac{2}{|q|^2}\big(q_0\, \mathbf q \times v
    + \mathbf q \times (\mathbf q \times v)\big),$$

    so `quat_rotate(q, v) == quat_to_matrix(q) @ v`; non-unit `q` is allowed (its norm
    cancels: `quat_rotate(s * q, v) == quat_rotate(q, v)` for every $s \ne 0$ with $s q$
    finite, as `q` is scaled by a power of two before squaring). The terms of the formula
    have the size $|u|^2 |v|$, where $u$ is `q` scaled into $[2^{-50}, 2^{50}]$
    ($[2^{-498}, 2^{498}]$ in float64; a `q` already inside is not scaled): any `v` up to
    $2^{27}$ works for every `q`, and any finite `v` (up to a quarter of the largest
    finite number) for `q` near unit norm. The zero quaternion gives NaN, and so does one
    with an infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `v`: vectors, shape `(..., 3)`, broadcasting against `q`.

    **Returns:**

    Rotated vectors, shape `(..., 3)`.
    """
    q = _quat("quat_rotate", "q", q)
    v = float_input("quat_rotate", "v", v, (3,))
    q, v = broadcast_batch("quat_rotate", ("q", "v"), (q, v), (1, 1))
    q, v = common_float(q, v)
    dtype = q.dtype
    v = v.astype(compute_dtype(dtype))
    # Component-wise: XLA:CPU turns a sum over a length-4 axis into a separate, slow
    # reduction kernel, and fuses explicit arithmetic into one loop.
    (w, x, y, z), n2, _, _ = scale_for_squares(q)
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    # s applied last, once per component: applied to u first (which keeps the terms of the
    # size of v whatever |u|) this was 5-40% slower on XLA:CPU, measured.
    s = nan_without_direction(n2, 2.0 / n2)
    c0, c1, c2 = y * v2 - z * v1, z * v0 - x * v2, x * v1 - y * v0  # u x v
    d0 = w * c0 + (y * c2 - z * c1)  # w (u x v) + u x (u x v)
    d1 = w * c1 + (z * c0 - x * c2)
    d2 = w * c2 + (x * c1 - y * c0)
    return stack([v0 + s * d0, v1 + s * d1, v2 + s * d2], -1).astype(dtype)


def matrix_from_quat_parts(w, x, y, z, s):
    """The rotation matrix of q (Euler–Rodrigues form), s = 2/|q|² given (2 for unit q)."""
    # s factored out of each entry: two multiplies fewer per entry, and XLA:CPU computes
    # each entry (of a stacked output) with its own copy of the arithmetic.
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return stack(
        [
            stack([1.0 - s * (yy + zz), s * (xy - wz), s * (xz + wy)], -1),
            stack([s * (xy + wz), 1.0 - s * (xx + zz), s * (yz - wx)], -1),
            stack([s * (xz - wy), s * (yz + wx), 1.0 - s * (xx + yy)], -1),
        ],
        -2,
    )


def quat_to_matrix(q: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The rotation matrix of quaternions `(w, x, y, z)` (the Euler–Rodrigues form).

    $$R(q) = \frac{1}{|q|^2}\left\{\mathbf q \mathbf q^T + (q_0 I + S_{\mathbf q})^2\right\}
    = \frac{1}{|q|^2}\begin{bmatrix}
    q_0^2 + q_1^2 - q_2^2 - q_3^2 & 2(q_1 q_2 - q_0 q_3) & 2(q_1 q_3 + q_0 q_2) \\
    2(q_2 q_1 + q_0 q_3) & q_0^2 - q_1^2 + q_2^2 - q_3^2 & 2(q_2 q_3 - q_0 q_1) \\
    2(q_3 q_1 - q_0 q_2) & 2(q_3 q_2 + q_0 q_1) & q_0^2 - q_1^2 - q_2^2 + q_3^2
    \end{bmatrix}.$$

    Active: `quat_to_matrix(q) @ v` is the vector part of $q (0, v) q^{-1}$. Because of
    the $1/|q|^2$, `q` and `s * q` give the same matrix for any $s \ne 0$ (so `q` and `-q`
    do: the double cover), also where $|s q|^2$ would over- or underflow: `q` is scaled by
    a power of two before squaring. The zero quaternion gives NaN, and so does one with an
    infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Rotation matrices, shape `(..., 3, 3)`.
    """
    q = _quat("quat_to_matrix", "q", q)
    (w, x, y, z), n2, _, _ = scale_for_squares(q)
    s = nan_without_direction(n2, 2.0 / n2)
    return matrix_from_quat_parts(w, x, y, z, s).astype(q.dtype)


def matrix_to_quat(R: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The canonical unit quaternion `(w, x, y, z)` of rotation matrices.

    `quat_to_matrix(matrix_to_quat(R)) == R` for $R \in SO(3)$, and the result is
    canonical: $w \ge 0$, and when $w = 0$ the first non-zero component is positive.

    Shepperd's method (Shepperd 1978): each of the four vectors
    $4 q_i\, q$ can be read off $R$ without square roots, e.g.
    $4 q_0 q = (1 + \operatorname{tr} R,\ R_{32} - R_{23},\ R_{13} - R_{31},\ R_{21} - R_{12})$;
    the one with the largest $4 q_i^2$ (at least 1) is normalised. This is branch-free
    (a select, no boolean indexing), never takes the square root of a negative number, and
    is accurate on every branch, including half-turns. A matrix that is not exactly
    orthogonal gives a nearby rotation; use [`jaxrot.project_to_rotation`][] first if it is
    far from one. A matrix with $\det R \le 0$ (a reflection, a singular matrix such as 0)
    is no rotation at all and gives NaN.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    return _matrix_to_quat(float_input("matrix_to_quat", "R", R, (3, 3)))


def _entries(R):
    """The nine entries of (..., 3, 3) matrices, row by row."""
    return tuple(tuple(R[..., i, j] for j in range(3)) for i in range(3))


def _shepperd_candidates(R, one):
    """Shepperd's four vectors 4 q_i q of R (`one` = 1), or their tangents for a tangent
    dR of R (`one` = 0: they are affine in R), and the diagonal terms that choose one."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _entries(R)
    tr = r00 + r11 + r22
    c0 = stack([one + tr, r21 - r12, r02 - r20, r10 - r01], -1)
    c1 = stack([r21 - r12, one + r00 - r11 - r22, r01 + r10, r02 + r20], -1)
    c2 = stack([r02 - r20, r01 + r10, one - r00 + r11 - r22, r12 + r21], -1)
    c3 = stack([r10 - r01, r02 + r20, r12 + r21, one - r00 - r11 + r22], -1)
    return (c0, c1, c2, c3), stack([tr, r00, r11, r22], -1)


def _pick(k, c):
    return jnp.where(k == 0, c[0], jnp.where(k == 1, c[1], jnp.where(k == 2, c[2], c[3])))


def _shepperd_vector(R):
    """(v, k): the Shepperd vector with the largest 4 q_k^2 (NaN where det R <= 0: a
    reflection or a singular matrix is no rotation) and its branch k, shape (..., 1)."""
    c, diag = _shepperd_candidates(R, 1.0)
    k = jnp.argmax(diag, axis=-1)[..., None]
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _entries(R)
    det = (
        r00 * (r11 * r22 - r12 * r21)
        - r01 * (r10 * r22 - r12 * r20)
        + r02 * (r10 * r21 - r11 * r20)
    )
    return jnp.where((det > 0)[..., None], _pick(k, c), jnp.nan), k


@jax.custom_jvp
def _matrix_to_quat(R):
    v, _ = _shepperd_vector(R)
    # |v| = 4|q_k| >= 2 here, so the plain norm is safe, and (unlike the guarded one) XLA
    # keeps it out of the four output loops: 2-5x faster on the CPU.
    return _canonical(v / jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True)))


@_matrix_to_quat.defjvp
def _matrix_to_quat_jvp(primals, tangents):
    # A closed form in the primal values: with u = v/|v| and q = s u (s the canonical
    # sign), dq = s (I - u u^T) dv / |v|, where dv is the same Shepperd branch of dR. It is
    # linear in dR, so JAX transposes it for reverse mode (one small kernel instead of the
    # stored intermediates of the differentiated selects), and it differentiates again
    # (its primal values are plain expressions of R).
    (R,), (dR,) = primals, tangents
    v, k = _shepperd_vector(R)
    n = jnp.sqrt(jnp.sum(v * v, axis=-1, keepdims=True))
    u = v / n
    s = _canonical_sign(u)
    dv = _pick(k, _shepperd_candidates(dR, 0.0)[0])
    return s * u, (s / n) * (dv - u * jnp.sum(u * dv, axis=-1, keepdims=True))


def quat_canonicalize(q: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""Pick the canonical sign of quaternions `(w, x, y, z)`: $w > 0$, or, when $w = 0$,
    the first non-zero component positive.

    $q$ and $-q$ are the same rotation (the double cover); this picks one of them. The
    norm is kept: `quat_canonicalize(q) == s * q` with $s = \pm 1$.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Shape `(..., 4)`.
    """
    return _canonical(_quat("quat_canonicalize", "q", q))


def quat_to_xyzw(q: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""Reorder scalar-first `(w, x, y, z)` into scalar-last `(x, y, z, w)` (SciPy, ROS).

    `quat_from_xyzw(quat_to_xyzw(q)) == q`.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Quaternions `(x, y, z, w)`, shape `(..., 4)`.
    """
    q = _quat("quat_to_xyzw", "q", q)
    return jnp.concatenate([q[..., 1:], q[..., :1]], -1)


def quat_from_xyzw(q: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""Reorder scalar-last `(x, y, z, w)` (SciPy, ROS) into scalar-first `(w, x, y, z)`.

    `quat_from_xyzw([x, y, z, w]) == [w, x, y, z]`, so `quat_from_xyzw(Rotation.as_quat())`
    is jaxrot's quaternion of a SciPy rotation.

    **Arguments:**

    - `q`: quaternions `(x, y, z, w)`, shape `(..., 4)`.

    **Returns:**

    Quaternions `(w, x, y, z)`, shape `(..., 4)`.
    """
    q = _quat("quat_from_xyzw", "q", q)
    return jnp.concatenate([q[..., 3:], q[..., :3]], -1)


def _log_unit(q, dtype):
    """Rotation vector of a unit quaternion with w >= 0 (no checks), for a result in
    `dtype` (q may be in a wider compute dtype); returned in q's dtype.

    |v| <= π holds for the returned floats once rounded to `dtype` (computed exactly, with
    π rounded to `dtype`), and at a half-turn v has its first non-zero component positive.
    """
    w, x, y, z = _parts(q)
    s2 = x * x + y * y + z * z
    k = atan_ratio(s2, w)
    e = eps(dtype)
    # Within 2 ulp of a half-turn (w <= 2 eps |v|, which holds wherever the angle rounds to
    # π) the sign is the canonical one, as for the axis in quat_to_axis_angle.
    half = w <= (2.0 * e) * jnp.sqrt(s2)
    # Near it, the products round |v| up to 2.75 eps above the angle 2 atan2(|v|, w) <= π,
    # which matters within 4.3 eps of π (w <= 4.3 eps |v|): there a shrink by 4 eps keeps
    # |v| <= π. A half dtype is computed in float32, whose angle is at most 0.32 of its
    # eps above its π; rounding adds half an eps: 1.5 eps within 1.3 eps of π suffice.
    native = jnp.dtype(dtype) == q.dtype
    shrink, band = (1.0 - 4.0 * e, 8.0 * e) if native else (1.0 - 1.5 * e, 2.0 * e)
    near = w * w <= (band * band) * s2
    k = k * jnp.where(near, shrink, 1.0) * jnp.where(half, _first_nonzero_sign(x, y, z), 1.0)
    return q[..., 1:] * k[..., None]


def _exp_unit(v):
    """Unit quaternion of a rotation vector (no checks), in v's compute dtype; any finite
    |v| works (scaled before squaring), a huge angle included."""
    w, k, u = half_angle_terms_wide(v)
    return stack([w] + [c * k for c in u], -1)


def quat_slerp(
    q0: RealArrayLike,
    q1: RealArrayLike,
    t: RealArrayLike,
) -> Float[Array, "*batch 4"]:
    r"""Spherical linear interpolation between rotations, along the shortest arc.

    $$\operatorname{slerp}(q_0, q_1, t) = q_0 \cdot \exp\!\big(t \log(q_0^{-1} q_1)\big),$$

    with the sign of $q_1$ chosen so that $q_0 \cdot q_1 \ge 0$ (the short way round).
    The rotation angle from $q_0$ grows linearly in $t$. Inputs are normalised first;
    `t` may lie outside $[0, 1]$ (extrapolation). `slerp(q0, q1, 0) == q0 / |q0|`; the
    result is not canonicalised, so that it is continuous in `t`. Gradients are finite
    for $q_0 = q_1$. `q0` and `q1` are scaled by powers of two before squaring, so
    `quat_slerp(s0 * q0, s1 * q1, t) == quat_slerp(q0, q1, t)` for all finite
    $s_0, s_1 > 0$, however large or small; zero, infinite or NaN quaternions give NaN.

    **Arguments:**

    - `q0`: start quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `q1`: end quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `t`: interpolation parameters, shape `(...)`.

    **Returns:**

    Unit quaternions, shape `(..., 4)`; all three arguments broadcast.
    """
    q0 = _quat("quat_slerp", "q0", q0)
    q1 = _quat("quat_slerp", "q1", q1)
    t = float_input("quat_slerp", "t", t)
    q0, q1, t = broadcast_batch("quat_slerp", ("q0", "q1", "t"), (q0, q1, t), (1, 1, 0))
    q0, q1, t = common_float(q0, q1, t)
    return _slerp(q0, q1, t.astype(compute_dtype(q0.dtype)))


def _slerp_setup(q0, q1):
    """The scaled components of q0 and q1 (qa, qb), their powers of two (pa, pb), the
    reciprocal norms (na, nb), the short-way sign and d = a* b of the unit quaternions
    a = qa na, b = sign qb nb, as (d0 >= 0, |dv|^2)."""
    # Scaled by powers of two (the result is normalised), so that no |q|^2 over- or
    # underflows.
    (a0, a1, a2, a3), n2a, pa, _ = scale_for_squares(q0)
    (b0, b1, b2, b3), n2b, pb, _ = scale_for_squares(q1)
    na = nan_without_direction(n2a, 1.0 / jnp.sqrt(n2a))
    nb = nan_without_direction(n2b, 1.0 / jnp.sqrt(n2b))
    nab = na * nb
    d0 = (a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3) * nab
    d1 = (a0 * b1 - b0 * a1 - (a2 * b3 - a3 * b2)) * nab
    d2 = (a0 * b2 - b0 * a2 - (a3 * b1 - a1 * b3)) * nab
    d3 = (a0 * b3 - b0 * a3 - (a1 * b2 - a2 * b1)) * nab
    sign = jnp.where(d0 < 0, -1.0, 1.0)  # the short way round
    s2 = d1 * d1 + d2 * d2 + d3 * d3
    qa, qb = (a0, a1, a2, a3), (b0, b1, b2, b3)
    return qa, qb, pa, pb, na, nb, sign, d0 * sign, s2


def _slerp_weights(s2, d0, t):
    """(alpha, beta) with slerp(a, b, t) = alpha a + beta b for unit a, b with a.b = d0 >= 0
    and |a* b - d0|^2 = s2 = 1 - d0^2: sin((1 - t) phi)/sin(phi), sin(t phi)/sin(phi)."""
    k = t * atan_ratio(s2, d0)  # t log d = k dv
    cos_h, sinc_h = half_angle_terms(k * k * s2)
    m = k * sinc_h
    return cos_h - m * d0, m


@jax.custom_jvp
def _slerp(q0, q1, t):
    # With unit a = q0/|q0|, b = ±q1/|q1| and d = a* b = (d0, dv): a exp(t log d) = a (c, m dv)
    # = c a + m (b - d0 a), since a (0, dv) = a (a* b - d0) = b - d0 a. So the result is
    # alpha q0 + beta q1 (here the scaled a, b) with two scalars per rotation: one pass over
    # q0 and q1, no quaternion products or intermediate arrays of quaternions.
    qa, qb, _, _, na, nb, sign, d0, s2 = _slerp_setup(q0, q1)
    alpha, beta = _slerp_weights(s2, d0, t)
    return _slerp_combine(qa, qb, alpha * na, beta * (sign * nb)).astype(q0.dtype)


def _slerp_combine(qa, qb, alpha, beta):
    return alpha[..., None] * stack(qa, -1) + beta[..., None] * stack(qb, -1)


@_slerp.defjvp
def _slerp_jvp(primals, tangents):
    # A closed form in the primal values, linear in the tangents, so that JAX transposes it
    # for reverse mode (a few stored scalars per rotation instead of every intermediate of
    # the differentiated forward), and differentiable again. On the unit sphere
    # r = alpha(c, t) a + beta(c, t) b with c = a.b, so dr = alpha da + beta db
    # + (alpha_c a + beta_c b) dc + (alpha_t a + beta_t b) dt, where da = (I - a a^T) dq0/|q0|,
    # db = ±(I - b b^T) dq1/|q1| and dc = b.da + a.db. The partial derivatives of the weights
    # are those of the same smooth helpers (jvp of `_slerp_weights`, along s2 = 1 - c^2),
    # which are safe at c = 1 (q0 = ±q1) and at c = 0 (half a turn apart).
    (q0, q1, t), (dq0, dq1, dt) = primals, tangents
    dtype = q0.dtype
    qa, qb, pa, pb, na, nb, sign, d0, s2 = _slerp_setup(q0, q1)

    # The derivative in c of beta = sin(t phi)/sin(phi) (c = cos(phi)) by jvp of the same
    # smooth helpers, along s2 = 1 - c^2; that of alpha = cos(t phi) - c beta follows
    # from it, and those in t are closed forms (phi/sin(phi) = lam, cos(t phi) = cos_t).
    def weights(s2, d0):
        return _slerp_weights(s2, d0, t)

    (alpha, beta), (_, beta_c) = jax.jvp(weights, (s2, d0), (-2.0 * d0, jnp.ones_like(d0)))
    lam = 0.5 * atan_ratio(s2, d0)
    cos_t = alpha + beta * d0
    alpha_c = (t - 1.0) * beta - d0 * beta_c
    beta_t = lam * cos_t
    alpha_t = -lam * (d0 * cos_t + s2 * beta)
    nb = sign * nb
    ra, rb = na * pa, nb * pb  # 1/|q0|, ±1/|q1| (pa, pb: the powers of two of the scaling)
    a, b = tuple(x * na for x in qa), tuple(x * nb for x in qb)  # the unit quaternions
    ct = compute_dtype(dtype)
    dq0, dq1 = (tuple(x[..., i].astype(ct) for i in range(4)) for x in (dq0, dq1))

    def dot(u, v):  # written out: XLA:CPU runs a sum over a length-4 axis as its own kernel
        return (u[0] * v[0] + u[1] * v[1]) + (u[2] * v[2] + u[3] * v[3])

    a_dq0, b_dq0, a_dq1, b_dq1 = dot(a, dq0), dot(b, dq0), dot(a, dq1), dot(b, dq1)
    dc = ra * (b_dq0 - d0 * a_dq0) + rb * (a_dq1 - d0 * b_dq1)
    # dr = (alpha ra) dq0 + (beta rb) dq1 + ca a + cb b.
    ca = alpha_c * dc + alpha_t * dt.astype(ct) - (alpha * ra) * a_dq0
    cb = beta_c * dc + beta_t * dt.astype(ct) - (beta * rb) * b_dq1
    u, v = alpha * ra, beta * rb
    terms = zip(dq0, dq1, a, b, strict=True)
    tangent = stack([u * x + v * y + ca * e + cb * f for x, y, e, f in terms], -1)
    out = _slerp_combine(qa, qb, alpha * na, beta * nb)
    return out.astype(dtype), tangent.astype(dtype)


def quat_random(
    key: PRNGKeyArray, shape: int | tuple[int, ...] = (), *, dtype: DTypeLike | None = None
) -> Float[Array, "*shape 4"]:
    r"""Random rotations, uniform on SO(3) (Haar measure), as canonical quaternions.

    A standard normal 4-vector, normalised, is uniform on $S^3$ (Muller 1959;
    Marsaglia 1972); $S^3 \to SO(3)$ carries that to the Haar measure. The output is
    canonical: `quat_random(key) == quat_canonicalize(quat_random(key))`, so $w \ge 0$.

    **Arguments:**

    - `key`: a JAX PRNG key.
    - `shape`: batch shape (an int `n` is `(n,)`).
    - `dtype`: float dtype (keyword-only); defaults to JAX's default float.

    **Returns:**

    Canonical unit quaternions `(w, x, y, z)`, shape `(*shape, 4)`.
    """
    if isinstance(shape, int):
        shape = (shape,)
    dtype = jnp.result_type(float) if dtype is None else dtype
    g = jax.random.normal(key, tuple(shape) + (4,), dtype)
    return _canonical(_normalize(g))


def quat_distance(
    q: RealArrayLike, r: RealArrayLike, *, degrees: Flag = False
) -> Float[Array, "*batch"]:
    r"""The geodesic angle between two rotations, in $[0, \pi]$.

    $$d(q, r) = 2 \operatorname{atan2}\big(|\operatorname{vec}(q^{-1} r)|,
    |\operatorname{scalar}(q^{-1} r)|\big),$$

    the angle of the rotation that takes $q$ to $r$. Insensitive to the sign of either
    quaternion; accurate for tiny angles (no arccos); the gradient at $q = r$ is 0.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `r`: quaternions `(w, x, y, z)`, shape `(..., 4)`, broadcasting against `q`.
    - `degrees`: whether to return degrees, in $[0, 180]$:
      `quat_distance(q, r, degrees=True) == quat_distance(q, r) * 180 / pi`.

    **Returns:**

    Angles in radians (degrees if `degrees`), shape `(...)`.
    """
    degrees = check_flag("quat_distance", "degrees", degrees)
    q = _quat("quat_distance", "q", q)
    r = _quat("quat_distance", "r", r)
    q, r = broadcast_batch("quat_distance", ("q", "r"), (q, r), (1, 1))
    q, r = common_float(q, r)
    d = _hamilton(_conj(_normalize(q)), _normalize(r))
    theta = 2.0 * safe_atan2(safe_norm(d[..., 1:]), jnp.abs(d[..., 0]))
    return jnp.rad2deg(theta) if degrees else theta


def matrix_distance(
    R1: RealArrayLike, R2: RealArrayLike, *, degrees: Flag = False
) -> Float[Array, "*batch"]:
    r"""The geodesic angle between two rotation matrices, in $[0, \pi]$.

    With $R = R_1^T R_2$: $\sin\theta = |\operatorname{vee}(R)|$ and
    $\cos\theta = (\operatorname{tr} R - 1)/2$, so
    $\theta = \operatorname{atan2}(\sin\theta, \cos\theta)$. Unlike
    $\arccos((\operatorname{tr} R - 1)/2)$ this is accurate for small angles and
    near $\pi$, and its gradient at $R_1 = R_2$ is 0 instead of NaN.

    **Arguments:**

    - `R1`: rotation matrices, shape `(..., 3, 3)`.
    - `R2`: rotation matrices, shape `(..., 3, 3)`, broadcasting against `R1`.
    - `degrees`: whether to return degrees, in $[0, 180]$:
      `matrix_distance(R1, R2, degrees=True) == matrix_distance(R1, R2) * 180 / pi`.

    **Returns:**

    Angles in radians (degrees if `degrees`), shape `(...)`.
    """
    degrees = check_flag("matrix_distance", "degrees", degrees)
    R1 = float_input("matrix_distance", "R1", R1, (3, 3))
    R2 = float_input("matrix_distance", "R2", R2, (3, 3))
    R1, R2 = broadcast_batch("matrix_distance", ("R1", "R2"), (R1, R2), (2, 2))
    R1, R2 = common_float(R1, R2)
    R = jnp.swapaxes(R1, -1, -2) @ R2
    s = vee(R)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    theta = safe_atan2(safe_norm(s), c)
    return jnp.rad2deg(theta) if degrees else theta


def quat_mean(
    q: RealArrayLike, *, weights: RealArrayLike | None = None
) -> Float[Array, "*batch 4"]:
    r"""The chordal L2 mean of rotations over axis `-2` (Markley et al. 2007).

    $$\bar q = \arg\max_{|q| = 1} q^T M q, \qquad M = \sum_i w_i\, \hat q_i \hat q_i^T,$$

    the eigenvector of the largest eigenvalue of $M$, where $\hat q_i = q_i/|q_i|$.
    It minimises $\sum_i w_i \|R(q) - R(q_i)\|_F^2$ and is blind to the signs of the
    $q_i$ (double cover). With two equally weighted opposite rotations the mean is not
    unique and an arbitrary maximiser is returned.

    The derivative is that of the top eigenvector $v$ (eigenvalue $\lambda$),
    $dv = (\lambda I - M)^{+} dM\, v$, computed as a solve with
    $\lambda I - M + v v^T$ (no eigenvectors differentiated), so first and second
    derivatives are finite also where the rest of the spectrum repeats (duplicated
    inputs, `jnp.stack([q, q])`). Where the top eigenvalue itself repeats (no unique
    mean) the derivative is 0.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., N, 4)`; float16 and bfloat16 are
      computed in float32 and returned in the input dtype.
    - `weights`: non-negative weights, shape `(..., N)`; defaults to equal weights.
      Negative weights, or weights that are all zero, give NaN.

    **Returns:**

    The canonical unit mean quaternion, shape `(..., 4)`.
    """
    q = _quat("quat_mean", "q", q)
    if q.ndim < 2:
        raise ValueError(
            f"quat_mean: argument `q` must have shape (..., N, 4), got {tuple(q.shape)}"
        )
    if weights is None:
        weights = jnp.ones(q.shape[:-1], q.dtype)
    else:
        weights = float_input("quat_mean", "weights", weights)
        if weights.ndim < 1:
            raise ValueError("quat_mean: argument `weights` must have shape (..., N), got ()")
        check_shape("quat_mean", "weights", weights, (q.shape[-2],))
        check_broadcast("quat_mean", ("q", "weights"), q.shape[:-2], weights.shape[:-1])
        q, weights = common_float(q, weights)
    dtype = q.dtype
    # eigh has no half-precision kernel: float32 inside, the input dtype out.
    q, weights = q.astype(compute_dtype(dtype)), weights.astype(compute_dtype(dtype))
    q = _normalize(q)
    M = jnp.einsum("...n,...ni,...nj->...ij", weights, q, q)
    mean = _canonical(top_eigenvector(M))
    # Negative or all-zero weights define no mean: NaN rather than an arbitrary rotation.
    ok = jnp.all(weights >= 0, axis=-1) & (jnp.sum(weights, axis=-1) > 0)
    return jnp.where(ok[..., None], mean, jnp.nan).astype(dtype)
