"""SO(2) and SE(2), the plane's rotations and rigid motions, as Lie groups on arrays: exp,
log, hat, vee, the adjoint and the tangent Jacobians in closed form (Sola, Deray and
Atchuthan 2018, "A micro Lie theory", app. A and C), with the series of `_numerics._safe`
near the identity.

Conventions: the tangent of SO(2) is the angle (shape `(...)`), `so2_exp` is
`so2_matrix`; the tangent of SE(2) is `(rho_x, rho_y, theta)`, translation first as in
SE(3); a transform is the 3x3 matrix `[[R, t], [0, 1]]` acting as `x -> R x + t`.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import Flag, RealArrayLike, check_flag, float_input, radians_input
from .._numerics._safe import (
    half_angle_terms,
    half_cot_term,
    one_minus_cos_over_sq,
    theta_minus_sin_over_cube,
)
from .._numerics._tolerances import compute_dtype
from .._representations._so2 import so2_angle, so2_matrix

# --------------------------------------------------------------------------------------
# SO(2)
# --------------------------------------------------------------------------------------


def so2_exp(theta: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 2 2"]:
    r"""The exponential map of SO(2): the rotation by the angle `theta`.

    $$\exp(\hat\theta) = \begin{bmatrix} \cos\theta & -\sin\theta \\ \sin\theta & \cos\theta
    \end{bmatrix} = \operatorname{expm}\begin{bmatrix} 0 & -\theta \\ \theta & 0 \end{bmatrix},$$

    the same function as [`jaxrot.so2_matrix`][]: `so2_exp(t) == so2_matrix(t)`.

    **Arguments:**

    - `theta`: angles (tangent vectors of SO(2)), shape `(...)`.
    - `degrees`: whether `theta` is in degrees:
      `so2_exp(t, degrees=True) == so2_exp(t * pi / 180)`.

    **Returns:**

    Rotation matrices, shape `(..., 2, 2)`.
    """
    return so2_matrix(radians_input("so2_exp", "theta", theta, degrees=degrees))


def so2_log(R: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch"]:
    r"""The logarithm of SO(2): the angle of a plane rotation, in $(-\pi, \pi]$.

    $$\log R = \operatorname{atan2}(R_{21}, R_{11}), \qquad \log(\exp\theta) = \theta
    \quad (\theta \in (-\pi, \pi]),$$

    the same function as [`jaxrot.so2_angle`][]: `so2_log(R) == so2_angle(R)`.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 2, 2)`.
    - `degrees`: whether to return degrees: `so2_log(R, degrees=True) == so2_log(R) * 180 / pi`.

    **Returns:**

    Angles, shape `(...)`.
    """
    degrees = check_flag("so2_log", "degrees", degrees)
    return so2_angle(float_input("so2_log", "R", R, (2, 2)), degrees=degrees)


def _mat2(a, b, c, d):
    return stack([stack([a, b], -1), stack([c, d], -1)], -2)


def so2_hat(theta: RealArrayLike) -> Float[Array, "*batch 2 2"]:
    r"""The hat map of SO(2): the skew-symmetric matrix of an angle.

    $$\hat\theta = \begin{bmatrix} 0 & -\theta \\ \theta & 0 \end{bmatrix},
    \qquad \texttt{so2\_vee}(\hat\theta) = \theta.$$

    **Arguments:**

    - `theta`: angles, shape `(...)`.

    **Returns:**

    Matrices, shape `(..., 2, 2)`.
    """
    theta = float_input("so2_hat", "theta", theta)
    zero = jnp.zeros_like(theta)
    return _mat2(zero, -theta, theta, zero)


def so2_vee(X: RealArrayLike) -> Float[Array, "*batch"]:
    r"""The vee map of SO(2), the inverse of [`jaxrot.so2_hat`][]: `so2_vee(so2_hat(t)) == t`.

    $$\operatorname{vee}(X) = \tfrac12 (X_{21} - X_{12}),$$

    the antisymmetric part of `X`.

    **Arguments:**

    - `X`: matrices, shape `(..., 2, 2)`.

    **Returns:**

    Angles, shape `(...)`.
    """
    X = float_input("so2_vee", "X", X, (2, 2))
    return 0.5 * (X[..., 1, 0] - X[..., 0, 1])


def so2_adjoint(R: RealArrayLike) -> Float[Array, "*batch"]:
    r"""The adjoint of SO(2), which is 1: the group is commutative.

    $$\mathrm{Ad}_R = 1, \qquad R \exp(\hat\theta) R^{-1} = \exp(\hat\theta).$$

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 2, 2)`.

    **Returns:**

    Ones, shape `(...)` (NaN where the input is not finite).
    """
    R = float_input("so2_adjoint", "R", R, (2, 2))
    # 1, but NaN where the input is not finite (the bad-value rule)
    return jnp.where(jnp.all(jnp.isfinite(R), axis=(-2, -1)), 1.0, jnp.nan).astype(R.dtype)


def _so2_one(fn: str, theta):
    theta = float_input(fn, "theta", theta)
    return jnp.where(jnp.isfinite(theta), 1.0, jnp.nan).astype(theta.dtype)


def so2_left_jacobian(theta: RealArrayLike) -> Float[Array, "*batch"]:
    r"""Left Jacobian of SO(2), which is 1: $\exp(\theta + \delta) = \exp(\delta)\exp(\theta)$.

    $$J_l(\theta) = J_r(\theta) = J_l^{-1}(\theta) = J_r^{-1}(\theta) = 1.$$

    **Arguments:**

    - `theta`: angles, shape `(...)`.

    **Returns:**

    Ones, shape `(...)` (NaN where the input is not finite).
    """
    return _so2_one("so2_left_jacobian", theta)


def so2_right_jacobian(theta: RealArrayLike) -> Float[Array, "*batch"]:
    r"""Right Jacobian of SO(2), which is 1: $\exp(\theta + \delta) = \exp(\theta)\exp(\delta)$.

    $$J_r(\theta) = 1.$$

    **Arguments:**

    - `theta`: angles, shape `(...)`.

    **Returns:**

    Ones, shape `(...)` (NaN where the input is not finite).
    """
    return _so2_one("so2_right_jacobian", theta)


def so2_left_jacobian_inv(theta: RealArrayLike) -> Float[Array, "*batch"]:
    r"""Inverse of the left Jacobian of SO(2), which is 1.

    $$J_l^{-1}(\theta) = 1.$$

    **Arguments:**

    - `theta`: angles, shape `(...)`.

    **Returns:**

    Ones, shape `(...)` (NaN where the input is not finite).
    """
    return _so2_one("so2_left_jacobian_inv", theta)


def so2_right_jacobian_inv(theta: RealArrayLike) -> Float[Array, "*batch"]:
    r"""Inverse of the right Jacobian of SO(2), which is 1.

    $$J_r^{-1}(\theta) = 1.$$

    **Arguments:**

    - `theta`: angles, shape `(...)`.

    **Returns:**

    Ones, shape `(...)` (NaN where the input is not finite).
    """
    return _so2_one("so2_right_jacobian_inv", theta)


# --------------------------------------------------------------------------------------
# SE(2)
# --------------------------------------------------------------------------------------


def _se2_tangent(fn: str, tangent):
    xi = float_input(fn, "tangent", tangent, (3,))
    dtype = xi.dtype
    xi = xi.astype(compute_dtype(dtype))
    return xi[..., 0], xi[..., 1], xi[..., 2], dtype


def _v_terms(theta):
    """(sin θ/θ, (1 - cos θ)/θ), smooth at 0: V(θ) = a I + b [1]x (Sola et al. 2018, eq. 158)."""
    t2 = theta * theta
    # half_angle_terms of (2θ)² gives sin(θ)/(2θ).
    _, sinc_half = half_angle_terms(4.0 * t2)
    return 2.0 * sinc_half, theta * one_minus_cos_over_sq(t2)


def _rows3(r0, r1):
    """`[[r0], [r1], [0, 0, 1]]` from two rows of three components."""
    one = jnp.ones_like(r0[0])
    zero = jnp.zeros_like(one)
    return stack([stack(r0, -1), stack(r1, -1), stack([zero, zero, one], -1)], -2)


def se2_exp(tangent: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The exponential map of SE(2): the rigid motion of the plane of a tangent vector
    $\xi = (\rho_x, \rho_y, \theta)$, as a 3x3 matrix.

    $$\exp(\xi) = \begin{bmatrix} R_\theta & V(\theta)\rho \\ 0 & 1 \end{bmatrix},\qquad
    V(\theta) = \frac{\sin\theta}{\theta} I + \frac{1 - \cos\theta}{\theta}
    \begin{bmatrix} 0 & -1 \\ 1 & 0 \end{bmatrix}$$

    (Sola et al. 2018, eq. 156), `se2_exp(xi) == expm(se2_hat(xi))`, `se2_exp(0) == I`;
    $V$ is the SE(2) analogue of the left Jacobian in `se3_exp`. Series-safe at
    $\theta = 0$.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.

    **Returns:**

    Homogeneous transforms `[[R, t], [0, 0, 1]]`, shape `(..., 3, 3)`.
    """
    x, y, theta, dtype = _se2_tangent("se2_exp", tangent)
    R = so2_matrix(theta)
    a, b = _v_terms(theta)
    tx, ty = a * x - b * y, b * x + a * y
    return _rows3((R[..., 0, 0], R[..., 0, 1], tx), (R[..., 1, 0], R[..., 1, 1], ty)).astype(dtype)


def _v_inverse_terms(theta):
    """(α, β) of V(θ)⁻¹ = α I - β [1]x: α = (θ/2) cot(θ/2) = 1 - θ² half_cot, β = θ/2;
    finite for |θ| < 2π."""
    return 1.0 - theta * theta * half_cot_term(theta * theta), 0.5 * theta


def se2_log(T: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""The logarithm of SE(2): the tangent vector $(\rho_x, \rho_y, \theta)$ of a rigid
    motion of the plane, with $\theta \in (-\pi, \pi]$.

    $$\log\begin{bmatrix} R & t \\ 0 & 1 \end{bmatrix} = (V(\theta)^{-1} t,\ \theta),\qquad
    \theta = \texttt{so2\_log}(R),\quad V(\theta)^{-1} = \frac\theta2\cot\frac\theta2\, I
    - \frac\theta2 \begin{bmatrix} 0 & -1 \\ 1 & 0 \end{bmatrix}$$

    (Sola et al. 2018, eq. 157), so `se2_exp(se2_log(T)) == T` and `se2_log(se2_exp(xi))
    == xi` for $\theta \in (-\pi, \pi)$. Only the top two rows are read.

    **Arguments:**

    - `T`: homogeneous transforms, shape `(..., 3, 3)`.

    **Returns:**

    Tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.
    """
    T = float_input("se2_log", "T", T, (3, 3))
    dtype = T.dtype
    T = T.astype(compute_dtype(dtype))
    theta = so2_angle(T[..., :2, :2])
    tx, ty = T[..., 0, 2], T[..., 1, 2]
    alpha, beta = _v_inverse_terms(theta)
    return stack([alpha * tx + beta * ty, alpha * ty - beta * tx, theta], -1).astype(dtype)


def se2_hat(tangent: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The hat map of SE(2): the 3x3 matrix of a tangent vector $(\rho_x, \rho_y, \theta)$.

    $$\hat\xi = \begin{bmatrix} 0 & -\theta & \rho_x \\ \theta & 0 & \rho_y \\ 0 & 0 & 0
    \end{bmatrix},\qquad \texttt{se2\_vee}(\hat\xi) = \xi.$$

    **Arguments:**

    - `tangent`: tangent vectors, shape `(..., 3)`.

    **Returns:**

    Matrices, shape `(..., 3, 3)`.
    """
    xi = float_input("se2_hat", "tangent", tangent, (3,))
    x, y, t = xi[..., 0], xi[..., 1], xi[..., 2]
    zero = jnp.zeros_like(t)
    return stack([stack([zero, -t, x], -1), stack([t, zero, y], -1), stack([zero] * 3, -1)], -2)


def se2_vee(X: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""The vee map of SE(2), the inverse of [`jaxrot.se2_hat`][]: `se2_vee(se2_hat(xi)) == xi`.

    $$\operatorname{vee}(X) = (X_{13},\ X_{23},\ \tfrac12 (X_{21} - X_{12})).$$

    **Arguments:**

    - `X`: matrices, shape `(..., 3, 3)`.

    **Returns:**

    Tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.
    """
    X = float_input("se2_vee", "X", X, (3, 3))
    return stack([X[..., 0, 2], X[..., 1, 2], 0.5 * (X[..., 1, 0] - X[..., 0, 1])], -1)


def se2_adjoint(T: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The adjoint matrix of a rigid motion of the plane, for tangents $(\rho_x, \rho_y, \theta)$.

    $$\mathrm{Ad}_T = \begin{bmatrix} R & (t_y, -t_x)^T \\ 0 & 1 \end{bmatrix},
    \qquad T \hat\xi T^{-1} = \widehat{\mathrm{Ad}_T\, \xi}$$

    (Sola et al. 2018, eq. 159). Only the top two rows of `T` are read.

    **Arguments:**

    - `T`: homogeneous transforms, shape `(..., 3, 3)`.

    **Returns:**

    Adjoint matrices, shape `(..., 3, 3)`.
    """
    T = float_input("se2_adjoint", "T", T, (3, 3))
    dtype = T.dtype
    T = T.astype(compute_dtype(dtype))
    r0 = (T[..., 0, 0], T[..., 0, 1], T[..., 1, 2])
    r1 = (T[..., 1, 0], T[..., 1, 1], -T[..., 0, 2])
    return _rows3(r0, r1).astype(dtype)


def _se2_jacobian(fn: str, tangent, sign: float, inverse: bool):
    x, y, theta, dtype = _se2_tangent(fn, tangent)
    x, y, theta = sign * x, sign * y, sign * theta
    t2 = theta * theta
    a, b = _v_terms(theta)
    # The last column (Sola et al. 2018, eq. 164): (c x + d y, -d x + c y) with
    # c = (θ - sin θ)/θ², d = (1 - cos θ)/θ².
    c, d = theta * theta_minus_sin_over_cube(t2), one_minus_cos_over_sq(t2)
    px, py = c * x + d * y, c * y - d * x
    if not inverse:
        return _rows3((a, -b, px), (b, a, py)).astype(dtype)
    alpha, beta = _v_inverse_terms(theta)
    qx, qy = alpha * px + beta * py, alpha * py - beta * px
    return _rows3((alpha, beta, -qx), (-beta, alpha, -qy)).astype(dtype)


def se2_left_jacobian(tangent: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""Left Jacobian of SE(2), in closed form, for tangents $\xi = (\rho_x, \rho_y, \theta)$.

    $$J_l(\xi) = \sum_{k\ge0} \frac{\mathrm{ad}_\xi^k}{(k+1)!} =
    \begin{bmatrix} V(\theta) & c\,\rho + d\, (\rho_y, -\rho_x)^T \\ 0 & 1 \end{bmatrix},
    \quad c = \frac{\theta - \sin\theta}{\theta^2},\ d = \frac{1 - \cos\theta}{\theta^2}$$

    (Sola et al. 2018, eq. 164; $V$ of [`jaxrot.se2_exp`][]), series-safe at
    $\theta = 0$. The space-frame perturbation: `se2_exp(xi + d) ≈ se2_exp(J_l(xi) @ d)
    @ se2_exp(xi)` to first order in `d`.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.

    **Returns:**

    `J_l`, shape `(..., 3, 3)`.
    """
    return _se2_jacobian("se2_left_jacobian", tangent, 1.0, False)


def se2_right_jacobian(tangent: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""Right Jacobian of SE(2), $J_r(\xi) = J_l(-\xi)$, in closed form.

    $$J_r(\xi) = \sum_{k\ge0} \frac{(-\mathrm{ad}_\xi)^k}{(k+1)!},\qquad
    \texttt{se2\_exp}(\xi + \delta) \approx \texttt{se2\_exp}(\xi)\,
    \texttt{se2\_exp}(J_r(\xi)\,\delta)$$

    (Sola et al. 2018, eq. 163).

    **Arguments:**

    - `tangent`: tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.

    **Returns:**

    `J_r`, shape `(..., 3, 3)`.
    """
    return _se2_jacobian("se2_right_jacobian", tangent, -1.0, False)


def se2_left_jacobian_inv(tangent: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""Inverse of the left Jacobian of SE(2), in closed form.

    $$J_l^{-1}(\xi) = \begin{bmatrix} V(\theta)^{-1} & -V(\theta)^{-1} p \\ 0 & 1
    \end{bmatrix},\qquad J_l^{-1}(\xi)\, J_l(\xi) = I,$$

    $p$ the last column of [`jaxrot.se2_left_jacobian`][], $V^{-1}$ of
    [`jaxrot.se2_log`][]. Finite for $|\theta| < 2\pi$.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.

    **Returns:**

    `J_l⁻¹`, shape `(..., 3, 3)`.
    """
    return _se2_jacobian("se2_left_jacobian_inv", tangent, 1.0, True)


def se2_right_jacobian_inv(tangent: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""Inverse of the right Jacobian of SE(2), $J_r^{-1}(\xi) = J_l^{-1}(-\xi)$, in closed form.

    $$J_r^{-1}(\xi)\, J_r(\xi) = I.$$

    Finite for $|\theta| < 2\pi$.

    **Arguments:**

    - `tangent`: tangent vectors $(\rho_x, \rho_y, \theta)$, shape `(..., 3)`.

    **Returns:**

    `J_r⁻¹`, shape `(..., 3, 3)`.
    """
    return _se2_jacobian("se2_right_jacobian_inv", tangent, -1.0, True)
