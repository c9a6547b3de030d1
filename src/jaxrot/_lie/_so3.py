"""SO(3) as a Lie group on arrays: exp and log (thin names for `rotvec_to_matrix` and
`matrix_to_rotvec`), hat, vee, the adjoint, and the tangent Jacobians in closed form,
`so3_left_jacobian`, `so3_right_jacobian` and their inverses (Chirikjian 2011,
"Stochastic Models, Information Theory, and Lie Groups", vol. 2; Barfoot 2017, "State
Estimation for Robotics", ch. 7), with the small-angle series of `_numerics._safe`.

Conventions: a rotation vector `v` is the tangent vector of `exp(skew(v))`; left means
the perturbation acts in the space frame, `exp((v + d)^) ~ exp((J_l(v) d)^) exp(v^)`, right
in the body frame, `exp((v + d)^) ~ exp(v^) exp((J_r(v) d)^)`.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._checks import Flag, RealArrayLike, check_flag, float_input, radians_input
from .._numerics._safe import half_cot_term, one_minus_cos_over_sq, theta_minus_sin_over_cube
from .._representations._axis_angle import matrix_to_rotvec, rotvec_to_matrix
from .._representations._linalg import skew, vee


def so3_exp(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""The exponential map of SO(3): the rotation matrix of a rotation vector.

    $$\exp(\hat v) = I + \frac{\sin\theta}{\theta} S_v + \frac{1 - \cos\theta}{\theta^2} S_v^2,
    \qquad \theta = |v|,$$

    the matrix exponential of `so3_hat(v)`: `so3_exp(v) == expm(so3_hat(v))`, and the
    same function as [`jaxrot.rotvec_to_matrix`][] (`so3_exp(v) == rotvec_to_matrix(v)`),
    under the group's name. Finite values and derivatives at every `v`, 0 included.

    **Arguments:**

    - `v`: rotation vectors (tangent vectors), shape `(..., 3)`.
    - `degrees`: whether |v| is in degrees:
      `so3_exp(v, degrees=True) == so3_exp(v * pi / 180)`.

    **Returns:**

    Rotation matrices, shape `(..., 3, 3)`.
    """
    degrees = check_flag("so3_exp", "degrees", degrees)
    return rotvec_to_matrix(float_input("so3_exp", "v", v, (3,)), degrees=degrees)


def so3_log(R: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3"]:
    r"""The logarithm of SO(3): the rotation vector of a rotation matrix, $|v| \le \pi$.

    $$\exp(\widehat{\log R}) = R, \qquad \log(\exp(\hat v)) = v \quad (|v| < \pi),$$

    the same function as [`jaxrot.matrix_to_rotvec`][] (`so3_log(R) ==
    matrix_to_rotvec(R)`): accurate at every angle, π included, where the vector has its
    first non-zero component positive; finite derivatives at the identity.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.
    - `degrees`: whether to return |v| in degrees:
      `so3_log(R, degrees=True) == so3_log(R) * 180 / pi`.

    **Returns:**

    Rotation vectors, shape `(..., 3)`.
    """
    degrees = check_flag("so3_log", "degrees", degrees)
    return matrix_to_rotvec(float_input("so3_log", "R", R, (3, 3)), degrees=degrees)


def so3_hat(v: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The hat map of SO(3): the skew-symmetric matrix of a tangent vector.

    $$\hat v = S_v = \begin{bmatrix} 0 & -v_3 & v_2 \\ v_3 & 0 & -v_1 \\
    -v_2 & v_1 & 0 \end{bmatrix}, \qquad \hat v\, u = v \times u,$$

    the same as [`jaxrot.skew`][]: `so3_hat(v) == skew(v)`, `so3_vee(so3_hat(v)) == v`.

    **Arguments:**

    - `v`: tangent vectors, shape `(..., 3)`.

    **Returns:**

    Skew-symmetric matrices, shape `(..., 3, 3)`.
    """
    return skew(float_input("so3_hat", "v", v, (3,)))


def so3_vee(S: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""The vee map of SO(3), the inverse of [`jaxrot.so3_hat`][]: `so3_vee(so3_hat(v)) == v`.

    $$\operatorname{vee}(S) = \tfrac12 (S_{32} - S_{23},\ S_{13} - S_{31},\ S_{21} - S_{12}),$$

    the same as [`jaxrot.vee`][] (the antisymmetric part is read: `so3_vee(S) ==
    so3_vee((S - S.T) / 2)`).

    **Arguments:**

    - `S`: matrices, shape `(..., 3, 3)`.

    **Returns:**

    Tangent vectors, shape `(..., 3)`.
    """
    return vee(float_input("so3_vee", "S", S, (3, 3)))


def so3_adjoint(R: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The adjoint matrix of SO(3), which is the rotation itself: $\mathrm{Ad}_R = R$.

    $$R\, \hat v\, R^T = \widehat{(\mathrm{Ad}_R\, v)} = \widehat{R v},
    \qquad R \exp(\hat v) = \exp(\widehat{R v})\, R.$$

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.

    **Returns:**

    `Ad_R = R`, shape `(..., 3, 3)`.
    """
    return float_input("so3_adjoint", "R", R, (3, 3))


def _so3_parts(fn: str, v, degrees):
    # J maps tangent vectors to tangent vectors: in degrees on both sides, J is unchanged.
    v = radians_input(fn, "v", v, (3,), degrees=degrees)
    S = skew(v)
    theta2 = jnp.sum(v * v, axis=-1)[..., None, None]
    eye = jnp.broadcast_to(jnp.eye(3, dtype=v.dtype), S.shape)
    return S, S @ S, theta2, eye


def so3_left_jacobian(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""Left Jacobian of SO(3), J_l(v), in closed form.

    $$J_l(v) = I + \frac{1 - \cos\theta}{\theta^2} S_v
    + \frac{\theta - \sin\theta}{\theta^3} S_v^2,\qquad \theta = |v|,$$

    (Chirikjian 2011; Barfoot 2017), with Taylor series near θ = 0. It is the
    space-frame rate matrix of the exponential map:
    (d/dt exp(v̂)) exp(v̂)ᵀ = (J_l(v) v̇)^, equivalently
    exp((v + δ)^) ≈ exp((J_l(v) δ)^) exp(v̂). Smooth for all v (finite values and
    gradients at 0 and at π); det J_l = 2(1 − cos θ)/θ², singular at θ = 2π k.

    **Arguments:**

    - `v`: rotation vector, shape `(..., 3)`.
    - `degrees`: whether |v| is in degrees; J maps tangent vectors to tangent vectors,
      both then in degrees, so it is unchanged:
      `so3_left_jacobian(v, degrees=True) == so3_left_jacobian(v * pi / 180)`.

    **Returns:**

    `J_l` of shape `(..., 3, 3)`.
    """
    S, S2, theta2, eye = _so3_parts("so3_left_jacobian", v, degrees)
    return eye + one_minus_cos_over_sq(theta2) * S + theta_minus_sin_over_cube(theta2) * S2


def so3_right_jacobian(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""Right Jacobian of SO(3), J_r(v) = J_l(−v) = J_l(v)ᵀ, in closed form.

    $$J_r(v) = I - \frac{1 - \cos\theta}{\theta^2} S_v
    + \frac{\theta - \sin\theta}{\theta^3} S_v^2.$$

    The body-frame rate matrix of the exponential map: exp(v̂)ᵀ (d/dt exp(v̂)) =
    (J_r(v) v̇)^, equivalently exp((v + δ)^) ≈ exp(v̂) exp((J_r(v) δ)^).

    **Arguments:**

    - `v`: rotation vector, shape `(..., 3)`.
    - `degrees`: whether |v| is in degrees; J maps tangent vectors to tangent vectors,
      both then in degrees, so it is unchanged:
      `so3_right_jacobian(v, degrees=True) == so3_right_jacobian(v * pi / 180)`.

    **Returns:**

    `J_r` of shape `(..., 3, 3)`.
    """
    S, S2, theta2, eye = _so3_parts("so3_right_jacobian", v, degrees)
    return eye - one_minus_cos_over_sq(theta2) * S + theta_minus_sin_over_cube(theta2) * S2


def so3_left_jacobian_inv(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""Inverse of the left Jacobian of SO(3), in closed form.

    $$J_l^{-1}(v) = I - \tfrac12 S_v
    + \Big(\frac{1}{\theta^2} - \frac{1 + \cos\theta}{2\theta\sin\theta}\Big) S_v^2$$

    (Barfoot 2017), with the series 1/12 + θ²/720 + θ⁴/30240 near 0. It is the
    derivative of the logarithm: log(exp(δ̂) exp(v̂)) ≈ v + J_l⁻¹(v) δ. Finite, with
    finite gradients, for |v| < 2π (so on the whole principal range |v| ≤ π that
    `matrix_to_rotvec` returns); the coefficient has a pole at θ = 2π, where J_l is
    singular, and grows like 1/(θ (2π − θ)) as θ → 2π.

    **Arguments:**

    - `v`: rotation vector, shape `(..., 3)`, |v| < 2π.
    - `degrees`: whether |v| is in degrees; J maps tangent vectors to tangent vectors,
      both then in degrees, so it is unchanged:
      `so3_left_jacobian_inv(v, degrees=True) == so3_left_jacobian_inv(v * pi / 180)`.

    **Returns:**

    `J_l⁻¹` of shape `(..., 3, 3)`.
    """
    S, S2, theta2, eye = _so3_parts("so3_left_jacobian_inv", v, degrees)
    return eye - 0.5 * S + half_cot_term(theta2) * S2


def so3_right_jacobian_inv(
    v: RealArrayLike, *, degrees: Flag = False
) -> Float[Array, "*batch 3 3"]:
    r"""Inverse of the right Jacobian of SO(3), J_r⁻¹(v) = J_l⁻¹(−v), in closed form.

    $$J_r^{-1}(v) = I + \tfrac12 S_v
    + \Big(\frac{1}{\theta^2} - \frac{1 + \cos\theta}{2\theta\sin\theta}\Big) S_v^2.$$

    The derivative of the logarithm on the right: log(exp(v̂) exp(δ̂)) ≈ v + J_r⁻¹(v) δ.
    Same domain as [`jaxrot.so3_left_jacobian_inv`][] (finite for |v| < 2π, pole at 2π).

    **Arguments:**

    - `v`: rotation vector, shape `(..., 3)`, |v| < 2π.
    - `degrees`: whether |v| is in degrees; J maps tangent vectors to tangent vectors,
      both then in degrees, so it is unchanged:
      `so3_right_jacobian_inv(v, degrees=True) == so3_right_jacobian_inv(v * pi / 180)`.

    **Returns:**

    `J_r⁻¹` of shape `(..., 3, 3)`.
    """
    S, S2, theta2, eye = _so3_parts("so3_right_jacobian_inv", v, degrees)
    return eye + 0.5 * S + half_cot_term(theta2) * S2
