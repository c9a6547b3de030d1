"""Sim(3), the similarity transforms (rotation, translation and uniform scale), on arrays:
exp, log, hat, vee, the adjoint and the tangent Jacobians (Eade 2013, "Lie groups for
computer vision"; Strasdat 2012, "Local accuracy and global consistency for efficient
visual SLAM", ch. 5).

Conventions: a tangent vector is `(rho, phi, sigma)`, shape `(..., 7)`: translation part,
rotation vector, log-scale, in the order of Sophus; a transform is the 4x4 matrix
`[[s R, t], [0, 1]]` acting as `x -> s R x + t`, with `s = exp(sigma)`.

The rotation and the scale of exp and log are closed forms. The translation's `W` (the
integral of `exp(u A)` over u in [0, 1], A = S_phi + sigma I) and the Jacobians are the
series `phi_1(M) = sum_k M^k / (k + 1)!` of a matrix, by scaling and squaring
(`_numerics._safe.phi1_and_exp`: no division by the angle or the scale, so no special case
at 0); the inverses are block inverses with the 3x3 adjugate.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._checks import RealArrayLike, float_input
from .._numerics._safe import phi1_and_exp
from .._numerics._tolerances import compute_dtype
from .._representations._axis_angle import matrix_to_rotvec, rotvec_to_matrix
from .._representations._linalg import _inv3, skew, vee
from ._se3 import _blocks, _homogeneous
from ._so3 import so3_left_jacobian_inv


def _phi_sigma_matrix(phi, sigma):
    """A = S_phi + sigma I, the top-left block of the hat matrix."""
    S = skew(phi)
    return S + sigma[..., None, None] * jnp.broadcast_to(jnp.eye(3, dtype=phi.dtype), S.shape)


def _size(phi, sigma):
    """|phi| + |sigma|, which bounds A and the diagonal blocks of ad (see phi1_and_exp)."""
    return jnp.sqrt(jnp.sum(phi * phi, axis=-1)) + jnp.abs(sigma)


def _W(phi, sigma):
    """W = sum_k A^k / (k + 1)! = int_0^1 exp(u A) du (Eade 2013)."""
    return phi1_and_exp(_phi_sigma_matrix(phi, sigma), _size(phi, sigma))[0]


def _sim3_tangent(fn: str, tangent):
    xi = float_input(fn, "tangent", tangent, (7,))
    dtype = xi.dtype
    xi = xi.astype(compute_dtype(dtype))
    return xi[..., :3], xi[..., 3:6], xi[..., 6], dtype


def sim3_hat(tangent: RealArrayLike) -> Float[Array, "*batch 4 4"]:
    r"""The hat map of Sim(3): the 4x4 matrix of a tangent vector $(\rho, \phi, \sigma)$.

    $$\hat\xi = \begin{bmatrix} S_\phi + \sigma I & \rho \\ 0 & 0 \end{bmatrix},
    \qquad \texttt{sim3\_exp}(\xi) = \operatorname{expm}(\hat\xi),\qquad
    \texttt{sim3\_vee}(\hat\xi) = \xi.$$

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.

    **Returns:**

    Matrices, shape `(..., 4, 4)`.
    """
    xi = float_input("sim3_hat", "tangent", tangent, (7,))
    top = jnp.concatenate([_phi_sigma_matrix(xi[..., 3:6], xi[..., 6]), xi[..., :3, None]], -1)
    return jnp.concatenate([top, jnp.zeros_like(top[..., :1, :])], axis=-2)


def sim3_vee(X: RealArrayLike) -> Float[Array, "*batch 7"]:
    r"""The vee map of Sim(3), the inverse of [`jaxrot.sim3_hat`][]: `sim3_vee(sim3_hat(xi)) == xi`.

    $$\operatorname{vee}\begin{bmatrix} A & \rho \\ \cdot & \cdot \end{bmatrix}
    = \big(\rho,\ \operatorname{vee}(A),\ \operatorname{tr}(A)/3\big),$$

    ([`jaxrot.vee`][] reads the antisymmetric part of $A$); the last row is not read.

    **Arguments:**

    - `X`: matrices, shape `(..., 4, 4)`.

    **Returns:**

    Tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.
    """
    X = float_input("sim3_vee", "X", X, (4, 4))
    A = X[..., :3, :3]
    sigma = (A[..., 0, 0] + A[..., 1, 1] + A[..., 2, 2]) / 3.0
    return jnp.concatenate([X[..., :3, 3], vee(A), sigma[..., None]], axis=-1)


def sim3_exp(tangent: RealArrayLike) -> Float[Array, "*batch 4 4"]:
    r"""The exponential map of Sim(3): the similarity of a tangent vector
    $(\rho, \phi, \sigma)$, as a 4x4 matrix.

    $$\exp(\xi) = \begin{bmatrix} e^\sigma \exp(S_\phi) & W \rho \\ 0 & 1 \end{bmatrix}
    = \operatorname{expm}(\hat\xi),\qquad
    W = \sum_{k\ge0} \frac{(S_\phi + \sigma I)^k}{(k+1)!} = \int_0^1 e^{u\sigma}
    \exp(u S_\phi)\, du$$

    (Eade 2013; Strasdat 2012). The rotation is [`jaxrot.rotvec_to_matrix`][]
    (`sim3_exp(xi)[..., :3, :3] == exp(sigma) * rotvec_to_matrix(phi)`); $W$ is its
    series, summed by scaling and squaring (exact to rounding, and smooth at $\phi = 0$,
    $\sigma = 0$: no division by either). With $\sigma = 0$ it is `se3_exp((rho, phi))`.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.

    **Returns:**

    Transforms `[[s R, t], [0, 0, 0, 1]]`, shape `(..., 4, 4)`.
    """
    rho, phi, sigma, dtype = _sim3_tangent("sim3_exp", tangent)
    W = _W(phi, sigma)
    sR = jnp.exp(sigma)[..., None, None] * rotvec_to_matrix(phi)
    return _homogeneous(sR, (W @ rho[..., None])[..., 0]).astype(dtype)


def sim3_log(T: RealArrayLike) -> Float[Array, "*batch 7"]:
    r"""The logarithm of Sim(3): the tangent vector $(\rho, \phi, \sigma)$ of a similarity,
    with $|\phi| \in [0, \pi]$.

    $$\log\begin{bmatrix} sR & t \\ 0 & 1 \end{bmatrix} = (W^{-1} t,\ \log R,\ \log s),
    \qquad s = \sqrt{\operatorname{tr}\big((sR)^T sR\big)/3},$$

    ($\log R$ of [`jaxrot.matrix_to_rotvec`][], $W$ of [`jaxrot.sim3_exp`][], $W^{-1}$ by
    the adjugate), so `sim3_exp(sim3_log(T)) == T` and `sim3_log(sim3_exp(xi)) == xi`
    for $|\phi| < \pi$. Only the top three rows are read.

    **Arguments:**

    - `T`: transforms `[[s R, t], [0, 1]]`, shape `(..., 4, 4)`.

    **Returns:**

    Tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.
    """
    T = float_input("sim3_log", "T", T, (4, 4))
    dtype = T.dtype
    T = T.astype(compute_dtype(dtype))
    sR = T[..., :3, :3]
    s2 = jnp.sum(sR * sR, axis=(-2, -1)) / 3.0
    sigma = 0.5 * jnp.log(s2)
    phi = matrix_to_rotvec(sR * jnp.exp(-sigma)[..., None, None])
    rho = (_inv3(_W(phi, sigma)) @ T[..., :3, 3:])[..., 0]
    return jnp.concatenate([rho, phi, sigma[..., None]], axis=-1).astype(dtype)


def sim3_adjoint(T: RealArrayLike) -> Float[Array, "*batch 7 7"]:
    r"""The adjoint matrix of a similarity, for tangents ordered $(\rho, \phi, \sigma)$.

    $$\mathrm{Ad}_T = \begin{bmatrix} sR & S_t R & -t \\ 0 & R & 0 \\ 0 & 0 & 1
    \end{bmatrix},\qquad T\hat\xi T^{-1} = \widehat{\mathrm{Ad}_T\,\xi}$$

    (Strasdat 2012), with $R = sR/s$, $s$ as in [`jaxrot.sim3_log`][]. Only the top
    three rows of `T` are read.

    **Arguments:**

    - `T`: transforms `[[s R, t], [0, 1]]`, shape `(..., 4, 4)`.

    **Returns:**

    Adjoint matrices, shape `(..., 7, 7)`.
    """
    T = float_input("sim3_adjoint", "T", T, (4, 4))
    dtype = T.dtype
    T = T.astype(compute_dtype(dtype))
    sR, t = T[..., :3, :3], T[..., :3, 3]
    R = sR / jnp.sqrt(jnp.sum(sR * sR, axis=(-2, -1)) / 3.0)[..., None, None]
    z3, z1 = jnp.zeros_like(R), jnp.zeros_like(t[..., None])
    left = _blocks(sR, skew(t) @ R, z3, R)
    right = jnp.concatenate([-t[..., None], z1], axis=-2)
    bottom = jnp.concatenate([jnp.zeros_like(t), jnp.zeros_like(t), jnp.ones_like(t[..., :1])], -1)
    top = jnp.concatenate([left, right], axis=-1)
    return jnp.concatenate([top, bottom[..., None, :]], axis=-2).astype(dtype)


def _sim3_ad(rho, phi, sigma):
    """ad_xi = [[S_phi + sigma I, S_rho, -rho], [0, S_phi, 0], [0, 0, 0]] (7x7)."""
    S_phi = skew(phi)
    square = _blocks(_phi_sigma_matrix(phi, sigma), skew(rho), jnp.zeros_like(S_phi), S_phi)
    column = jnp.concatenate([-rho, jnp.zeros_like(rho)], axis=-1)[..., None]
    top = jnp.concatenate([square, column], axis=-1)
    return jnp.concatenate([top, jnp.zeros_like(top[..., :1, :])], axis=-2)


def _sim3_jacobian(fn: str, tangent, sign: float, inverse: bool):
    rho, phi, sigma, dtype = _sim3_tangent(fn, tangent)
    rho, phi, sigma = sign * rho, sign * phi, sign * sigma
    J = phi1_and_exp(_sim3_ad(rho, phi, sigma), _size(phi, sigma))[0]
    if not inverse:
        return J.astype(dtype)
    # J is block upper triangular, [[W, B, c], [0, J_so3, 0], [0, 0, 1]].
    W_inv, J3_inv = _inv3(J[..., :3, :3]), so3_left_jacobian_inv(phi)
    B, c = J[..., :3, 3:6], J[..., :3, 6:]
    z31, z3 = jnp.zeros_like(c), jnp.zeros_like(B)
    top = jnp.concatenate([W_inv, -W_inv @ B @ J3_inv, -W_inv @ c], axis=-1)
    middle = jnp.concatenate([z3, J3_inv, z31], axis=-1)
    last = jnp.asarray([0.0] * 6 + [1.0], J.dtype)
    bottom = jnp.broadcast_to(last, top.shape[:-2] + (1, 7))
    return jnp.concatenate([top, middle, bottom], axis=-2).astype(dtype)


def sim3_left_jacobian(tangent: RealArrayLike) -> Float[Array, "*batch 7 7"]:
    r"""Left Jacobian of Sim(3), for tangents ordered $(\rho, \phi, \sigma)$.

    $$J_l(\xi) = \sum_{k \ge 0} \frac{\mathrm{ad}_\xi^k}{(k+1)!},\qquad
    \mathrm{ad}_\xi = \begin{bmatrix} S_\phi + \sigma I & S_\rho & -\rho \\ 0 & S_\phi & 0
    \\ 0 & 0 & 0 \end{bmatrix},$$

    summed as a matrix series (not in closed form): Taylor terms of $\mathrm{ad}_\xi /
    2^s$, exact to rounding, doubled back $s$ times by $J(2X) = J(X)(e^X + I)/2$ (Higham
    2008, sec. 10.7); equal to the top-right block of `expm([[ad, I], [0, 0]])`.
    The space-frame perturbation: `sim3_exp(xi + d) ≈ sim3_exp(J_l(xi) @ d) @
    sim3_exp(xi)` to first order in `d`.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.

    **Returns:**

    `J_l`, shape `(..., 7, 7)`.
    """
    return _sim3_jacobian("sim3_left_jacobian", tangent, 1.0, False)


def sim3_right_jacobian(tangent: RealArrayLike) -> Float[Array, "*batch 7 7"]:
    r"""Right Jacobian of Sim(3), $J_r(\xi) = J_l(-\xi)$.

    $$J_r(\xi) = \sum_{k \ge 0} \frac{(-\mathrm{ad}_\xi)^k}{(k+1)!},\qquad
    \texttt{sim3\_exp}(\xi + \delta) \approx \texttt{sim3\_exp}(\xi)\,
    \texttt{sim3\_exp}(J_r(\xi)\,\delta),$$

    by the matrix exponential, as [`jaxrot.sim3_left_jacobian`][].

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.

    **Returns:**

    `J_r`, shape `(..., 7, 7)`.
    """
    return _sim3_jacobian("sim3_right_jacobian", tangent, -1.0, False)


def sim3_left_jacobian_inv(tangent: RealArrayLike) -> Float[Array, "*batch 7 7"]:
    r"""Inverse of the left Jacobian of Sim(3), by blocks.

    $$J_l^{-1}(\xi)\, J_l(\xi) = I,$$

    `J_l` of [`jaxrot.sim3_left_jacobian`][] is block upper triangular,
    `[[W, B, c], [0, J, 0], [0, 0, 1]]`; its inverse is
    `[[W⁻¹, -W⁻¹ B J⁻¹, -W⁻¹ c], [0, J⁻¹, 0], [0, 0, 1]]`, with $W^{-1}$ by the adjugate
    and $J^{-1}$ of [`jaxrot.so3_left_jacobian_inv`][].
    $J_l$ is singular where an eigenvalue $\lambda$ of $\mathrm{ad}_\xi$ has
    $e^\lambda = 1$, $\lambda \ne 0$ ($|\phi| = 2\pi k$, and $\sigma = 0$ for the
    translation block); there the result is not finite.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.

    **Returns:**

    `J_l⁻¹`, shape `(..., 7, 7)`.
    """
    return _sim3_jacobian("sim3_left_jacobian_inv", tangent, 1.0, True)


def sim3_right_jacobian_inv(tangent: RealArrayLike) -> Float[Array, "*batch 7 7"]:
    r"""Inverse of the right Jacobian of Sim(3), $J_r^{-1}(\xi) = J_l^{-1}(-\xi)$, by blocks.

    $$J_r^{-1}(\xi)\, J_r(\xi) = I,$$

    as [`jaxrot.sim3_left_jacobian_inv`][].

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi, \sigma)$, shape `(..., 7)`.

    **Returns:**

    `J_r⁻¹`, shape `(..., 7, 7)`.
    """
    return _sim3_jacobian("sim3_right_jacobian_inv", tangent, -1.0, True)
