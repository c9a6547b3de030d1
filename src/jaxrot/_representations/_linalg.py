"""Skew-symmetric and dyadic matrices, orthogonality tests and projection onto SO(n)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._numerics._checks import (
    RealArrayLike,
    Tolerance,
    _fmt_shape,
    broadcast_batch,
    check_shape,
    check_tolerance,
    float_input,
)
from .._numerics._safe import safe_reciprocal
from .._numerics._tolerances import default_atol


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
    return jnp.stack(
        [jnp.stack([z, -c, b], -1), jnp.stack([c, z, -a], -1), jnp.stack([-b, a, z], -1)], -2
    )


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
    return 0.5 * jnp.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        -1,
    )


def dyadic(x: RealArrayLike, u: RealArrayLike | None = None) -> Float[Array, "*batch n n"]:
    r"""The dyadic (outer) product $x u^T$; with `u=None`, the notes' $D_x = x x^T$.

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

    The notes' reflection $T_\alpha$ is orthogonal ($T_\alpha^T T_\alpha = I$) but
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
# factor, the top eigenvector) is smooth there, so we differentiate only that.


@jax.custom_jvp
def polar_rotation(M):
    """U diag(1, ..., 1, d) Vᵀ with M = U Σ Vᵀ and d = det(U Vᵀ) (no checks)."""
    U, _, Vt = jnp.linalg.svd(M, full_matrices=False)
    return U.at[..., :, -1].multiply(_reflection_sign(U, Vt)[..., None]) @ Vt


def _reflection_sign(U, Vt):
    d = jnp.sign(jnp.linalg.det(U @ Vt))
    return jnp.where(d == 0, 1.0, d)


@polar_rotation.defjvp
def _polar_rotation_jvp(primals, tangents):
    (M,), (dM,) = primals, tangents
    U, s, Vt = jnp.linalg.svd(M, full_matrices=False)
    d = _reflection_sign(U, Vt)[..., None]
    Uf = U.at[..., :, -1].multiply(d)
    sf = s.at[..., -1].multiply(d[..., 0])
    # With U' = U D and s' = D s, M = U' diag(s') Vᵀ = R P, P = V diag(s') Vᵀ symmetric,
    # R = U' Vᵀ. From dM = dR P + R dP with dR = R Ω (Ω antisymmetric):
    # Vᵀ(Ω P + P Ω)V = X - Xᵀ with X = U'ᵀ dM V, so Ω̂_ij = (X_ij - X_ji) / (s'_i + s'_j).
    X = jnp.swapaxes(Uf, -1, -2) @ dM @ jnp.swapaxes(Vt, -1, -2)
    denom = sf[..., :, None] + sf[..., None, :]
    omega = (X - jnp.swapaxes(X, -1, -2)) * safe_reciprocal(denom, s[..., :1, None])
    R = Uf @ Vt
    return R, Uf @ omega @ Vt


@jax.custom_jvp
def top_eigenvector(N):
    """The unit eigenvector of the largest eigenvalue of symmetric N (no checks)."""
    return jnp.linalg.eigh(N)[1][..., :, -1]


@top_eigenvector.defjvp
def _top_eigenvector_jvp(primals, tangents):
    (N,), (dN,) = primals, tangents
    vals, vecs = jnp.linalg.eigh(N)
    top = vecs[..., :, -1]
    # First-order perturbation of a simple eigenvector:
    # dv = sum_{j != top} v_j (v_jᵀ dN v) / (lambda_top - lambda_j).
    dN = 0.5 * (dN + jnp.swapaxes(dN, -1, -2))
    proj = jnp.einsum("...ij,...ik,...k->...j", vecs, dN, top)
    gap = vals[..., -1:] - vals
    scale = jnp.max(jnp.abs(vals), axis=-1, keepdims=True)
    coeff = proj * safe_reciprocal(gap, scale).at[..., -1].set(0.0)
    return top, jnp.einsum("...ij,...j->...i", vecs, coeff)


def project_to_rotation(M: RealArrayLike) -> Float[Array, "*batch n n"]:
    r"""The rotation nearest to `M` in the Frobenius norm.

    With the SVD $M = U \Sigma V^T$, the answer is $U \operatorname{diag}(1, \dots, 1, d) V^T$
    with $d = \det(U V^T)$: the sign fix flips the least significant direction so that the
    result never contains a reflection (Kabsch 1976; Higham 1986). For $M \in SO(n)$ the
    result is $M$.

    The derivative is that of the polar factor, $dR = R\,\Omega$ with
    $\hat\Omega_{ij} = (X_{ij} - X_{ji}) / (\sigma'_i + \sigma'_j)$ in the singular basis
    (Higham 1986), so it is finite at rotation matrices, where the singular values repeat;
    where $\sigma'_i + \sigma'_j = 0$ (not differentiable) that term is set to 0.

    **Arguments:**

    - `M`: square matrices, shape `(..., n, n)`.

    **Returns:**

    Rotation matrices, shape `(..., n, n)`.
    """
    M = float_input("project_to_rotation", "M", M)
    _check_square("project_to_rotation", "M", M)
    return polar_rotation(M)
