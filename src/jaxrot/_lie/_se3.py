"""SE(3), the rigid motions: the exponential map and its inverse in closed form (Barfoot
2017, "State Estimation for Robotics", sec. 7.1.3; Sola, Deray and Atchuthan 2018, "A
micro Lie theory", app. D), with the series of `_numerics._safe` near the identity.

Conventions: a tangent vector is `(rho, phi)`, the translation part first and the rotation
vector last (Sophus, jaxlie, Barfoot); a transform is the 4x4 matrix `[[R, t], [0, 1]]`
acting as `x -> R x + t`. The translation of `exp(rho, phi)` is `t = J_l(phi) rho`, with
`J_l` the left Jacobian of SO(3) (`so3_left_jacobian`).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._checks import RealArrayLike, float_input
from .._numerics._safe import half_cot_term, one_minus_cos_over_sq, theta_minus_sin_over_cube
from .._numerics._tolerances import compute_dtype
from .._representations._axis_angle import matrix_to_rotvec, rotvec_to_matrix
from .._representations._linalg import _cross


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
    xi = float_input("se3_exp", "tangent", tangent, (6,))
    dtype = xi.dtype
    xi = xi.astype(compute_dtype(dtype))
    rho, phi = xi[..., :3], xi[..., 3:]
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
