"""SE(3), the rigid motions: the exponential map and its inverse, hat and vee, the adjoints
and the tangent Jacobians in closed form (Barfoot 2017, "State Estimation for Robotics",
sec. 7.1.3 and eq. 7.86; Barfoot and Furgale 2014, "Associating uncertainty with
three-dimensional poses"; Sola, Deray and Atchuthan 2018, "A micro Lie theory", app. D),
with the series of `_numerics._safe` near the identity.

Conventions: a tangent vector is `(rho, phi)`, the translation part first and the rotation
vector last (Sophus, jaxlie, Barfoot); a transform is the 4x4 matrix `[[R, t], [0, 1]]`
acting as `x -> R x + t`. The translation of `exp(rho, phi)` is `t = J_l(phi) rho`, with
`J_l` the left Jacobian of SO(3) (`so3_left_jacobian`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._checks import RealArrayLike, float_input
from .._numerics._safe import (
    cos_fourth_term,
    half_cot_term,
    one_minus_cos_over_sq,
    sin_fifth_term,
    theta_minus_sin_over_cube,
)
from .._numerics._tolerances import compute_dtype
from .._representations._axis_angle import matrix_to_rotvec, rotvec_to_matrix
from .._representations._linalg import _cross, skew, vee
from ._so3 import so3_left_jacobian, so3_left_jacobian_inv


def _theta2(phi):
    return jnp.sum(phi * phi, axis=-1, keepdims=True)


def _se3_exp_translation(phi, rho):
    """`J_l(phi) rho`, the translation of `exp(rho, phi)`, without forming `J_l`:
    `rho + a phi x rho + b phi x (phi x rho)` (a, b the series-safe coefficients of
    `so3_left_jacobian`). For the objects: arrays already checked, batches equal."""
    t2 = _theta2(phi)
    c = _cross(phi, rho)
    return rho + one_minus_cos_over_sq(t2) * c + theta_minus_sin_over_cube(t2) * _cross(phi, c)


def _se3_log_translation(phi, t):
    """`J_l(phi)^-1 t`, the `rho` of `log(R, t)` for `phi = log R`:
    `t - phi x t / 2 + c phi x (phi x t)` (c of `so3_left_jacobian_inv`, finite for
    |phi| < 2 pi). For the objects: arrays already checked, batches equal."""
    c = _cross(phi, t)
    return t - 0.5 * c + half_cot_term(_theta2(phi)) * _cross(phi, c)


def _homogeneous(R, t):
    """`[[R, t], [0, 0, 0, 1]]`, shape `(..., 4, 4)`."""
    top = jnp.concatenate([R, t[..., None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], R.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def se3_exp(tangent: RealArrayLike) -> Float[Array, "*batch 4 4"]:
    r"""The exponential map of SE(3): the rigid transform of a tangent vector
    $\xi = (\rho, \phi)$, translation part first, as a 4x4 matrix.

    $$\exp(\xi) = \begin{bmatrix} \exp(S_\phi) & J_l(\phi)\,\rho \\ 0 & 1 \end{bmatrix},
    \qquad J_l(\phi) = I + \frac{1 - \cos\theta}{\theta^2} S_\phi
    + \frac{\theta - \sin\theta}{\theta^3} S_\phi^2,\quad \theta = |\phi|$$

    (Barfoot 2017; the order of Sophus and jaxlie). So
    `se3_exp(xi)[..., :3, :3] == rotvec_to_matrix(xi[..., 3:])` and
    `se3_exp(xi)[..., :3, 3] == so3_left_jacobian(xi[..., 3:]) @ xi[..., :3]` (the
    V-matrix relation $t = J_l(\phi)\rho$); `se3_exp(0) == I`, and a pure translation
    $(\rho, 0)$ gives $t = \rho$. The coefficients are Taylor series near $\theta = 0$:
    values and gradients are finite at the identity and at every angle (at $\pi$ too).

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`.

    **Returns:**

    Homogeneous transforms `[[R, t], [0, 0, 0, 1]]`, shape `(..., 4, 4)`.
    """
    rho, phi, dtype = _tangent("se3_exp", tangent)
    T = _homogeneous(rotvec_to_matrix(phi), _se3_exp_translation(phi, rho))
    return T.astype(dtype)


def se3_log(T: RealArrayLike) -> Float[Array, "*batch 6"]:
    r"""The logarithm of SE(3): the tangent vector $(\rho, \phi)$, translation part first,
    of a rigid transform given as a 4x4 matrix, with $|\phi| \in [0, \pi]$.

    $$\log\begin{bmatrix} R & t \\ 0 & 1 \end{bmatrix} = (J_l(\phi)^{-1} t,\ \phi),
    \qquad \phi = \log R,\quad J_l^{-1}(\phi) = I - \tfrac12 S_\phi
    + \Big(\frac{1}{\theta^2} - \frac{1 + \cos\theta}{2\theta\sin\theta}\Big) S_\phi^2$$

    (Barfoot 2017). So `se3_log(T)[..., 3:] == matrix_to_rotvec(T[..., :3, :3])`,
    `se3_exp(se3_log(T)) == T`, and `se3_log(se3_exp(xi)) == xi` for $|\phi| < \pi$ (at
    $|\phi| = \pi$, $\phi$ may come out as $-\phi$, the same rotation). Only the top three
    rows are read (`T[..., :3, :3]` taken to be a rotation; the last row is not checked).
    Values and gradients are finite at the identity and at the half-turn.

    **Arguments:**

    - `T`: homogeneous transforms, shape `(..., 4, 4)`.

    **Returns:**

    Tangent vectors $(\rho, \phi)$, shape `(..., 6)`.
    """
    T = float_input("se3_log", "T", T, (4, 4))
    dtype = T.dtype
    T = T.astype(compute_dtype(dtype))
    phi = matrix_to_rotvec(T[..., :3, :3])
    rho = _se3_log_translation(phi, T[..., :3, 3])
    return jnp.concatenate([rho, phi], axis=-1).astype(dtype)


def _blocks(a, b, c, d):
    """The block matrix `[[a, b], [c, d]]` over the last two axes."""
    return jnp.concatenate(
        [jnp.concatenate([a, b], axis=-1), jnp.concatenate([c, d], axis=-1)], axis=-2
    )


def _tangent(fn, tangent):
    """(rho, phi, dtype) of a checked tangent, in the compute dtype."""
    xi = float_input(fn, "tangent", tangent, (6,))
    dtype = xi.dtype
    xi = xi.astype(compute_dtype(dtype))
    return xi[..., :3], xi[..., 3:], dtype


def se3_hat(tangent: RealArrayLike) -> Float[Array, "*batch 4 4"]:
    r"""The hat map of SE(3): the 4x4 twist matrix of a tangent vector $(\rho, \phi)$.

    $$\hat\xi = \begin{bmatrix} S_\phi & \rho \\ 0 & 0 \end{bmatrix},
    \qquad \exp(\hat\xi) = \texttt{se3\_exp}(\xi),\qquad
    \texttt{se3\_vee}(\hat\xi) = \xi.$$

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`.

    **Returns:**

    Twist matrices, shape `(..., 4, 4)`.
    """
    xi = float_input("se3_hat", "tangent", tangent, (6,))
    top = jnp.concatenate([skew(xi[..., 3:]), xi[..., :3, None]], axis=-1)
    return jnp.concatenate([top, jnp.zeros_like(top[..., :1, :])], axis=-2)


def se3_vee(X: RealArrayLike) -> Float[Array, "*batch 6"]:
    r"""The vee map of SE(3), the inverse of [`jaxrot.se3_hat`][]: `se3_vee(se3_hat(xi)) == xi`.

    $$\operatorname{vee}\begin{bmatrix} S & \rho \\ \cdot & \cdot \end{bmatrix}
    = (\rho,\ \operatorname{vee}(S)),$$

    with [`jaxrot.vee`][] of the top-left block (its antisymmetric part); the last row
    is not read.

    **Arguments:**

    - `X`: twist matrices, shape `(..., 4, 4)`.

    **Returns:**

    Tangent vectors $(\rho, \phi)$, shape `(..., 6)`.
    """
    X = float_input("se3_vee", "X", X, (4, 4))
    return jnp.concatenate([X[..., :3, 3], vee(X[..., :3, :3])], axis=-1)


def se3_adjoint(T: RealArrayLike) -> Float[Array, "*batch 6 6"]:
    r"""The adjoint matrix of a rigid transform, for tangents ordered $(\rho, \phi)$.

    $$\mathrm{Ad}_T = \begin{bmatrix} R & S_t R \\ 0 & R \end{bmatrix},
    \qquad T \hat\xi T^{-1} = \widehat{\mathrm{Ad}_T\, \xi},
    \qquad T \exp(\xi) = \exp(\mathrm{Ad}_T\, \xi)\, T,$$

    and `se3_adjoint(se3_exp(xi)) == expm(se3_ad(xi))`. Only the top three rows of `T`
    are read.

    **Arguments:**

    - `T`: homogeneous transforms `[[R, t], [0, 1]]`, shape `(..., 4, 4)`.

    **Returns:**

    Adjoint matrices, shape `(..., 6, 6)`.
    """
    T = float_input("se3_adjoint", "T", T, (4, 4))
    dtype = T.dtype
    T = T.astype(compute_dtype(dtype))
    R = T[..., :3, :3]
    return _blocks(R, skew(T[..., :3, 3]) @ R, jnp.zeros_like(R), R).astype(dtype)


def se3_ad(tangent: RealArrayLike) -> Float[Array, "*batch 6 6"]:
    r"""The small adjoint of SE(3), the matrix of the Lie bracket, for $(\rho, \phi)$.

    $$\mathrm{ad}_\xi = \begin{bmatrix} S_\phi & S_\rho \\ 0 & S_\phi \end{bmatrix},
    \qquad \mathrm{ad}_{\xi}\, \eta = \operatorname{vee}(\hat\xi\hat\eta - \hat\eta\hat\xi),$$

    the derivative of the adjoint: `se3_adjoint(se3_exp(xi)) == expm(se3_ad(xi))`.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`.

    **Returns:**

    Matrices, shape `(..., 6, 6)`.
    """
    rho, phi, dtype = _tangent("se3_ad", tangent)
    S_phi = skew(phi)
    return _blocks(S_phi, skew(rho), jnp.zeros_like(S_phi), S_phi).astype(dtype)


def _se3_q(rho, phi):
    """Barfoot's Q(rho, phi) (Barfoot 2017, eq. 7.86; Barfoot and Furgale 2014, eq. 102),
    the top-right block of the left Jacobian."""
    P, Rh = skew(phi), skew(rho)
    t2 = jnp.sum(phi * phi, axis=-1)[..., None, None]
    PR, RP = P @ Rh, Rh @ P
    PRP = P @ RP
    return (
        0.5 * Rh
        + theta_minus_sin_over_cube(t2) * (PR + RP + PRP)
        + cos_fourth_term(t2) * (P @ PR + RP @ P - 3.0 * PRP)
        + sin_fifth_term(t2) * (PRP @ P + P @ PRP)
    )


def _se3_jacobian(fn, tangent, sign, inverse):
    rho, phi, dtype = _tangent(fn, tangent)
    rho, phi = sign * rho, sign * phi
    Q = _se3_q(rho, phi)
    zero = jnp.zeros_like(Q)
    if inverse:
        J_inv = so3_left_jacobian_inv(phi)
        return _blocks(J_inv, -J_inv @ Q @ J_inv, zero, J_inv).astype(dtype)
    J = so3_left_jacobian(phi)
    return _blocks(J, Q, zero, J).astype(dtype)


def se3_left_jacobian(tangent: RealArrayLike) -> Float[Array, "*batch 6 6"]:
    r"""Left Jacobian of SE(3), in closed form, for tangents ordered $(\rho, \phi)$.

    $$J_l(\xi) = \sum_{k \ge 0} \frac{\mathrm{ad}_\xi^k}{(k+1)!}
    = \begin{bmatrix} J_l(\phi) & Q(\rho, \phi) \\ 0 & J_l(\phi) \end{bmatrix},$$

    $$Q = \tfrac12 S_\rho + a (S_\phi S_\rho + S_\rho S_\phi + S_\phi S_\rho S_\phi)
    + b (S_\phi^2 S_\rho + S_\rho S_\phi^2 - 3 S_\phi S_\rho S_\phi)
    + c (S_\phi S_\rho S_\phi^2 + S_\phi^2 S_\rho S_\phi),$$

    $a = (\theta - \sin\theta)/\theta^3$, $b = (\theta^2/2 + \cos\theta - 1)/\theta^4$,
    $c = (2\theta - 3\sin\theta + \theta\cos\theta)/(2\theta^5)$, $\theta = |\phi|$
    (Barfoot 2017, eq. 7.86; Barfoot and Furgale 2014), with Taylor series near
    $\theta = 0$; $J_l(\phi)$ is [`jaxrot.so3_left_jacobian`][]. The space-frame
    perturbation: `se3_exp(xi + d) ≈ se3_exp(J_l(xi) @ d) @ se3_exp(xi)` to first order
    in `d`. Finite values and derivatives at every $\xi$.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`.

    **Returns:**

    `J_l`, shape `(..., 6, 6)`.
    """
    return _se3_jacobian("se3_left_jacobian", tangent, 1.0, False)


def se3_right_jacobian(tangent: RealArrayLike) -> Float[Array, "*batch 6 6"]:
    r"""Right Jacobian of SE(3), $J_r(\xi) = J_l(-\xi)$, in closed form.

    $$J_r(\xi) = \sum_{k \ge 0} \frac{(-\mathrm{ad}_\xi)^k}{(k+1)!}
    = \begin{bmatrix} J_r(\phi) & Q(-\rho, -\phi) \\ 0 & J_r(\phi) \end{bmatrix}$$

    (Q of [`jaxrot.se3_left_jacobian`][]). The body-frame perturbation:
    `se3_exp(xi + d) ≈ se3_exp(xi) @ se3_exp(J_r(xi) @ d)` to first order in `d`.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`.

    **Returns:**

    `J_r`, shape `(..., 6, 6)`.
    """
    return _se3_jacobian("se3_right_jacobian", tangent, -1.0, False)


def se3_left_jacobian_inv(tangent: RealArrayLike) -> Float[Array, "*batch 6 6"]:
    r"""Inverse of the left Jacobian of SE(3), in closed form.

    $$J_l^{-1}(\xi) = \begin{bmatrix} J_l^{-1}(\phi) & -J_l^{-1}(\phi)\, Q\, J_l^{-1}(\phi)
    \\ 0 & J_l^{-1}(\phi) \end{bmatrix}$$

    (Barfoot 2017; Q of [`jaxrot.se3_left_jacobian`][], $J_l^{-1}(\phi)$ of
    [`jaxrot.so3_left_jacobian_inv`][]), so `se3_left_jacobian_inv(xi) @
    se3_left_jacobian(xi) == I`. The derivative of the logarithm:
    `se3_log(se3_exp(d) @ se3_exp(xi)) ≈ xi + J_l⁻¹(xi) @ d`. Finite for $|\phi| < 2\pi$.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`, $|\phi| < 2\pi$.

    **Returns:**

    `J_l⁻¹`, shape `(..., 6, 6)`.
    """
    return _se3_jacobian("se3_left_jacobian_inv", tangent, 1.0, True)


def se3_right_jacobian_inv(tangent: RealArrayLike) -> Float[Array, "*batch 6 6"]:
    r"""Inverse of the right Jacobian of SE(3), $J_r^{-1}(\xi) = J_l^{-1}(-\xi)$, in closed form.

    $$J_r^{-1}(\xi)\, J_r(\xi) = I,\qquad
    \texttt{se3\_log}(\exp(\xi) \exp(\delta)) \approx \xi + J_r^{-1}(\xi)\, \delta.$$

    Finite for $|\phi| < 2\pi$.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho, \phi)$, shape `(..., 6)`, $|\phi| < 2\pi$.

    **Returns:**

    `J_r⁻¹`, shape `(..., 6, 6)`.
    """
    return _se3_jacobian("se3_right_jacobian_inv", tangent, -1.0, True)
