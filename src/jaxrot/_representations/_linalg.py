"""Skew-symmetric and dyadic matrices, orthogonality tests and projection onto SO(n)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._numerics._arrays import stack
from .._numerics._checks import (
    RealArrayLike,
    Tolerance,
    _fmt_shape,
    broadcast_batch,
    check_shape,
    check_tolerance,
    float_input,
)
from .._numerics._tolerances import compute_dtype, default_atol


def _cross(a, b):
    """a x b over the last axis (length 3), written out: one fused loop, where
    `jnp.cross` slices and concatenates."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], -1)


def _inv3(M):
    """The inverse of 3x3 matrices `(..., 3, 3)` by the adjugate: its rows are c1 x c2,
    c2 x c0, c0 x c1 (c_i the columns of M), over det M = c0 . (c1 x c2). Elementwise, no
    LAPACK call: cheap to compile and to transpose; for well-conditioned matrices (the
    Jacobian blocks and the small Hessians of the callers)."""
    c0, c1, c2 = M[..., :, 0], M[..., :, 1], M[..., :, 2]
    rows = (_cross(c1, c2), _cross(c2, c0), _cross(c0, c1))
    det = jnp.sum(c0 * rows[0], axis=-1)[..., None, None]
    return stack(rows, -2) / det


def skew(x: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The skew-symmetric matrix $S_x$ of a 3-vector, the cross product as a matrix.

    $$S_x = \begin{bmatrix} 0 & -z & y \\ z & 0 & -x \\ -y & x & 0 \end{bmatrix},
    \qquad S_x u = x \times u = -S_u x = S_u^T x, \qquad S_x^T = -S_x.$$

    **Arguments:**

    - `x`: vectors `(x, y, z)`, shape `(..., 3)`.

    **Returns:**

    $S_x$, shape `(..., 3, 3)`.
    """
    x = float_input("skew", "x", x, (3,))
    a, b, c = x[..., 0], x[..., 1], x[..., 2]
    z = jnp.zeros_like(a)
    return stack([stack([z, -c, b], -1), stack([c, z, -a], -1), stack([-b, a, z], -1)], -2)


def vee(S: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""The inverse of [`jaxrot.skew`][]: the vector of the antisymmetric part of a matrix.

    $$\operatorname{vee}(S) = \tfrac12 (S_{32} - S_{23},\ S_{13} - S_{31},\ S_{21} - S_{12}),
    \qquad \operatorname{vee}(S_x) = x.$$

    A matrix that is not exactly skew-symmetric is first projected onto its
    antisymmetric part $(S - S^T)/2$.

    **Arguments:**

    - `S`: matrices, shape `(..., 3, 3)`.

    **Returns:**

    Vectors, shape `(..., 3)`.
    """
    S = float_input("vee", "S", S, (3, 3))
    return 0.5 * stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        -1,
    )


def dyadic(x: RealArrayLike, u: RealArrayLike | None = None) -> Float[Array, "*batch n n"]:
    r"""The dyadic (outer) product $x u^T$; with `u=None`, $D_x = x x^T$.

    $$(x u^T)_{ij} = x_i u_j, \qquad D_x^T = D_x, \qquad D_x^2 = D_x \text{ for } \|x\| = 1.$$

    **Arguments:**

    - `x`: vectors, shape `(..., n)`.
    - `u`: vectors, shape `(..., n)`, broadcasting against `x`; defaults to `x`.

    **Returns:**

    Matrices, shape `(..., n, n)`.
    """
    x = float_input("dyadic", "x", x)
    if x.ndim < 1:
        raise ValueError("dyadic: argument `x` must have shape (..., n), got ()")
    if u is None:
        u = x
    else:
        u = float_input("dyadic", "u", u)
        check_shape("dyadic", "u", u, (x.shape[-1],))
        x, u = broadcast_batch("dyadic", ("x", "u"), (x, u), (1, 1))
    return x[..., :, None] * u[..., None, :]


def _check_square(fn: str, name: str, M):
    if M.ndim < 2 or M.shape[-1] != M.shape[-2]:
        raise ValueError(
            f"{fn}: argument `{name}` must have shape (..., n, n), got {_fmt_shape(M.shape)}"
        )


def is_orthogonal(M: RealArrayLike, *, atol: Tolerance = None) -> Bool[Array, "*batch"]:
    r"""Whether $M^T M = I$, entrywise within `atol`.

    The plane reflection $T_\alpha$ of [`jaxrot.so2_reflection`][] is orthogonal ($T_\alpha^T
    T_\alpha = I$) but
    not a rotation ($\det T_\alpha = -1$); see [`jaxrot.is_rotation`][].

    **Arguments:**

    - `M`: square matrices, shape `(..., n, n)`.
    - `atol`: absolute tolerance; defaults to `1e-5` for float32 and `1e-10` for float64.

    **Returns:**

    Booleans, shape `(...)`. NaN entries give `False`.
    """
    M = float_input("is_orthogonal", "M", M)
    _check_square("is_orthogonal", "M", M)
    atol = check_tolerance("is_orthogonal", "atol", atol)
    atol = default_atol(M.dtype) if atol is None else atol
    MtM = jnp.swapaxes(M, -1, -2) @ M
    err = MtM - jnp.broadcast_to(jnp.eye(M.shape[-1], dtype=M.dtype), MtM.shape)
    return jnp.all(jnp.abs(err) <= atol, axis=(-2, -1))


def is_rotation(M: RealArrayLike, *, atol: Tolerance = None) -> Bool[Array, "*batch"]:
    r"""Whether $M \in SO(n)$: orthogonal ($M^T M = I$) with $\det M = +1$, within `atol`.

    **Arguments:**

    - `M`: square matrices, shape `(..., n, n)`.
    - `atol`: absolute tolerance; defaults to `1e-5` for float32 and `1e-10` for float64.

    **Returns:**

    Booleans, shape `(...)`.
    """
    M = float_input("is_rotation", "M", M)
    _check_square("is_rotation", "M", M)
    atol = check_tolerance("is_rotation", "atol", atol)
    atol = default_atol(M.dtype) if atol is None else atol
    det = jnp.linalg.det(M)
    return is_orthogonal(M, atol=atol) & (jnp.abs(det - 1.0) <= atol * M.shape[-1])


# `jnp.linalg.svd` / `eigh` differentiate *every* singular or eigen vector, with factors
# 1/(s_i^2 - s_j^2) that are infinite as soon as two singular values repeat: at every
# rotation matrix, for isotropic point clouds, at half-turns. What we return (the polar
# factor, the top eigenvector) is smooth there, so we differentiate only that, and the
# tangent rules are closed forms in the primal outputs (no decomposition inside), so
# that differentiating them again (`jax.hessian`) stays finite too.


def _polar_svd(M):
    """U' and Vᵀ of M = U' diag(s') Vᵀ with the sign fix d = det(U Vᵀ) folded into the
    last column of U' and the last singular value s'_n = d s_n."""
    U, s, Vt = jnp.linalg.svd(M, full_matrices=False)
    d = jnp.sign(jnp.linalg.det(U @ Vt))
    d = jnp.where(d == 0, 1.0, d)
    return U.at[..., :, -1].multiply(d[..., None]), s.at[..., -1].multiply(d), Vt


def _polar_gap(M):
    """(s'_{n-1} + s'_n, s_1): the smallest eigenvalue of the Sylvester operator
    Ω ↦ Ω P + P Ω on skew Ω (its eigenvalues are s'_i + s'_j, i < j), and the scale."""
    _, s, _ = _polar_svd(jax.lax.stop_gradient(M))
    return s[..., -2] + s[..., -1], s[..., 0]


def _polar_unique(M):
    """Whether the nearest rotation is unique: s'_{n-1} + s'_n > 8 n eps s_1."""
    n = M.shape[-1]
    if n < 2:
        return jnp.ones(M.shape[:-2], bool)  # SO(1) = {1}
    gap, scale = _polar_gap(M)
    return gap > 8 * n * jnp.finfo(M.dtype).eps * scale


def _skew_basis(n, dtype):
    """Orthonormal basis (e_i e_jᵀ - e_j e_iᵀ)/√2, i < j, of the skew n×n matrices."""
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    B = jnp.zeros((len(pairs), n, n), dtype)
    for a, (i, j) in enumerate(pairs):
        B = B.at[a, i, j].set(0.5**0.5).at[a, j, i].set(-(0.5**0.5))
    return B


@jax.custom_jvp
def polar_rotation(M):
    """U diag(1, ..., 1, d) Vᵀ with M = U Σ Vᵀ and d = det(U Vᵀ) (no checks)."""
    U, _, Vt = _polar_svd(M)
    return U @ Vt


@polar_rotation.defjvp
def _polar_rotation_jvp(primals, tangents):
    (M,), (dM,) = primals, tangents
    R = polar_rotation(M)
    n = M.shape[-1]
    if n == 1:
        return R, jnp.zeros_like(R)
    # M = R P with P = Rᵀ M symmetric; dM = R Ω P + R dP with Ω skew gives the Sylvester
    # equation Ω P + P Ω = Rᵀ dM - dMᵀ R (Higham 1986), solved on the skew basis. In 3×3
    # this is ω = (tr(P) I - P)⁻¹ vee(...). Everything here is a closed form of R and M,
    # so the rule differentiates again without a decomposition's 1/(s_i - s_j).
    Rt = jnp.swapaxes(R, -1, -2)
    P = Rt @ M
    P = 0.5 * (P + jnp.swapaxes(P, -1, -2))
    A = Rt @ dM
    A = A - jnp.swapaxes(A, -1, -2)
    B = _skew_basis(n, M.dtype)
    K = jnp.einsum("aij,...bij->...ab", B, B @ P[..., None, :, :] + P[..., None, :, :] @ B)
    # Where the nearest rotation is not unique (K singular) the derivative is undefined:
    # 0 there, without a NaN in the transpose (reverse mode) either.
    ok = _polar_unique(M)
    eye = jnp.eye(K.shape[-1], dtype=K.dtype)
    K = jnp.where(ok[..., None, None], K, eye)
    a = jnp.einsum("aij,...ij->...a", B, A)
    w = jnp.linalg.solve(K, a[..., None])[..., 0]
    w = jnp.where(ok[..., None], w, 0.0)
    return R, R @ jnp.einsum("...a,aij->...ij", w, B)


@jax.custom_jvp
def top_eigenvector(N):
    """The unit eigenvector of the largest eigenvalue of symmetric N (no checks)."""
    return jnp.linalg.eigh(N)[1][..., :, -1]


@top_eigenvector.defjvp
def _top_eigenvector_jvp(primals, tangents):
    (N,), (dN,) = primals, tangents
    v = top_eigenvector(N)
    n = N.shape[-1]
    # dv = (λ I - N)⁺ (I - v vᵀ) dN v; on the complement of v the pseudo-inverse is the
    # inverse of K = λ I - N + v vᵀ (K v = v), so a solve replaces the eigenvectors whose
    # derivative is NaN where the rest of the spectrum repeats (duplicated quaternions).
    dN = 0.5 * (dN + jnp.swapaxes(dN, -1, -2))
    Nv = jnp.einsum("...ij,...j->...i", N, v)
    lam = jnp.sum(v * Nv, axis=-1)
    vvt = v[..., :, None] * v[..., None, :]
    eye = jnp.eye(n, dtype=N.dtype)
    K = lam[..., None, None] * eye - N + vvt
    rhs = jnp.einsum("...ij,...j->...i", dN, v)
    rhs = rhs - v * jnp.sum(v * rhs, axis=-1, keepdims=True)
    # A repeated top eigenvalue has no unique eigenvector: derivative 0 there.
    vals = jnp.linalg.eigvalsh(jax.lax.stop_gradient(N))
    scale = jnp.max(jnp.abs(vals), axis=-1)
    ok = (vals[..., -1] - vals[..., -2]) > 64 * jnp.finfo(N.dtype).eps * scale
    K = jnp.where(ok[..., None, None], K, eye)
    dv = jnp.linalg.solve(K, rhs[..., None])[..., 0]
    return v, jnp.where(ok[..., None], dv, 0.0)


def project_to_rotation(M: RealArrayLike) -> Float[Array, "*batch n n"]:
    r"""The rotation nearest to `M` in the Frobenius norm, or NaN where it is not unique.

    With the SVD $M = U \Sigma V^T$, the answer is $U \operatorname{diag}(1, \dots, 1, d) V^T$
    with $d = \det(U V^T)$: the sign fix flips the least significant direction so that the
    result never contains a reflection (Kabsch 1976; Higham 1986). For $M \in SO(n)$ the
    result is $M$.

    **Uniqueness.** With the signed singular values $\sigma'_i = \sigma_i$ ($i < n$),
    $\sigma'_n = d\,\sigma_n$, the nearest rotation is unique exactly when
    $\sigma'_{n-1} + \sigma'_n > 0$: always for $\det M > 0$; for $\det M = 0$ when the
    rank is $n - 1$; for $\det M < 0$ when the smallest singular value is simple. Where
    $\sigma_{n-1} + d\,\sigma_n \le 8 n \varepsilon\, \sigma_1$ ($\varepsilon$ of the dtype
    the computation runs in) the result is all NaN: the zero matrix, rank $\le n - 2$,
    and reflections such as $\operatorname{diag}(1, 1, -1)$. For $n = 1$ the answer is
    always $[[1]]$.

    **Derivative.** That of the polar factor $M = R P$: $dR = R\,\Omega$ with $\Omega$ skew
    solving $\Omega P + P \Omega = R^T dM - dM^T R$, $P = R^T M$ (Higham 1986); in 3×3,
    $\omega = (\operatorname{tr}(P) I - P)^{-1} \operatorname{vee}(R^T dM - dM^T R)$. The
    operator has eigenvalues $\sigma'_i + \sigma'_j > 0$ wherever the result is unique,
    so the derivative is finite there, rotation matrices (repeated singular values)
    included; the rule is a closed form in $R$ and $M$, so second derivatives are finite
    too.

    **Arguments:**

    - `M`: square matrices, shape `(..., n, n)`; float16 and bfloat16 are computed in
      float32 and returned in the input dtype.

    **Returns:**

    Rotation matrices, shape `(..., n, n)`, or NaN where the nearest rotation is not unique.
    """
    M = float_input("project_to_rotation", "M", M)
    _check_square("project_to_rotation", "M", M)
    return _project_jit(M.astype(compute_dtype(M.dtype))).astype(M.dtype)


@jax.jit
def _project_jit(M):
    return jnp.where(_polar_unique(M)[..., None, None], polar_rotation(M), jnp.nan)
