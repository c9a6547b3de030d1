"""Jacobians of rotation parameterisations and gimbal-lock analysis.

* **Parameterisation Jacobians**, built by autodiff of the library's own conversions:
  `euler_jacobian` (∂vec(R)/∂θ) and `euler_rate_matrix` (the matrix E with ω = E θ̇),
  and the same for quaternions (`quat_jacobian`, `quat_rate_matrix`) and rotation
  vectors (`rotvec_jacobian`, `rotvec_rate_matrix`). Their singular values
  (`singular_values`, `numerical_rank`, `gimbal_lock_margin`) show gimbal lock: the
  Euler rate matrix loses rank at the lock, the quaternion and rotation-vector ones
  do not (for |v| < 2π).

The SO(3) tangent Jacobians in closed form (`so3_left_jacobian`, ...) live in the Lie room,
`_lie/_so3.py`.

Conventions: `vec(R)` is the row-major flatten of R, `vec(R)[3 i + j] = R[i, j]`;
the space (fixed-frame) angular velocity is ω̂ = Ṙ Rᵀ, the body angular velocity is
ω̂ = Rᵀ Ṙ, with `skew(ω) = ω̂`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from .._numerics._checks import (
    Flag,
    RealArrayLike,
    Tolerance,
    check_flag,
    check_tolerance,
    float_input,
    radians_input,
)
from .._numerics._safe import (
    guarded,
)
from .._numerics._tolerances import compute_dtype
from .._representations._axis_angle import rotvec_to_matrix
from .._representations._euler import euler_to_matrix, parse_seq
from .._representations._linalg import vee
from .._representations._quaternion import quat_to_matrix

# --------------------------------------------------------------------------------------
# Shared machinery
# --------------------------------------------------------------------------------------

_FRAMES = ("space", "body")


def _check_seq(fn: str, seq) -> str:
    parse_seq(fn, seq)  # trace-time ValueError naming the 24 valid conventions
    return seq


def _check_frame(fn: str, frame) -> str:
    if frame not in _FRAMES:
        raise ValueError(f"{fn}: argument `frame` must be 'space' or 'body', got {frame!r}")
    return frame


# The derivative of an angle in radians with respect to the same angle in degrees.
_PER_DEGREE = math.pi / 180


def _radians(fn: str, name: str, x, trailing: tuple[int, ...], degrees):
    """The checked input in radians, and whether it was given in degrees."""
    degrees = check_flag(fn, "degrees", degrees)
    return radians_input(fn, name, x, trailing, degrees=degrees), degrees


def _partials(to_matrix: Callable, x):
    r"""R = to_matrix(x) and ∂R/∂x_j stacked last: shapes (..., 3, 3) and (..., 3, 3, n).

    `to_matrix` must act independently on each batch element (all conversions do), so
    one forward-mode pass per coordinate, shared over the whole batch, gives every
    partial derivative.
    """
    n = x.shape[-1]
    R, jvp = jax.linearize(to_matrix, x)
    eye = jnp.eye(n, dtype=x.dtype).reshape((n,) + (1,) * (x.ndim - 1) + (n,))
    basis = jnp.broadcast_to(eye, (n,) + x.shape)
    dR = jax.vmap(jvp)(basis)  # (n, ..., 3, 3)
    return R, jnp.moveaxis(dR, 0, -1)


def _flat_jacobian(to_matrix: Callable, x):
    _, dR = _partials(to_matrix, x)
    return dR.reshape(dR.shape[:-3] + (9, dR.shape[-1]))


def _rate_matrix(to_matrix: Callable, x, frame: str):
    r"""Columns vee(∂R/∂x_j Rᵀ) (space) or vee(Rᵀ ∂R/∂x_j) (body): shape (..., 3, n)."""
    R, dR = _partials(to_matrix, x)
    dR = jnp.moveaxis(dR, -1, -3)  # (..., n, 3, 3)
    Rb = R[..., None, :, :]
    if frame == "space":
        omega_hat = dR @ jnp.swapaxes(Rb, -1, -2)
    else:
        omega_hat = jnp.swapaxes(Rb, -1, -2) @ dR
    return jnp.swapaxes(vee(omega_hat), -1, -2)


# --------------------------------------------------------------------------------------
# Euler angles
# --------------------------------------------------------------------------------------


def euler_jacobian(
    angles: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 9 3"]:
    r"""Jacobian of the rotation matrix with respect to the Euler angles, by autodiff.

    $$J = \frac{\partial\, \mathrm{vec}(R)}{\partial \theta}, \qquad
    J_{3i + j,\, k} = \frac{\partial R_{ij}}{\partial \theta_k},$$

    with `R = euler_to_matrix(angles, seq)` and `vec` the row-major flatten
    (`R.reshape(..., 9)`). Since ∂R/∂θ_k = ω̂_k R with ω_k the k-th column of the rate
    matrix E, ‖J u‖ = √2 ‖E u‖: J has the singular values of E times √2 and the same
    rank (2 at gimbal lock, 3 elsewhere); see [`jaxrot.euler_rate_matrix`][].

    **Arguments:**

    - `angles`: Euler angles in radians, shape `(..., 3)`, in the order of the letters.
    - `seq`: one of the 24 conventions (lowercase extrinsic, uppercase intrinsic).
    - `degrees`: whether the angles are in degrees; then J is ∂vec(R)/∂θ per degree:
      `euler_jacobian(a, seq, degrees=True) == euler_jacobian(a * pi / 180, seq) * pi / 180`.

    **Returns:**

    `J` of shape `(..., 9, 3)`.
    """
    seq = _check_seq("euler_jacobian", seq)
    angles, degrees = _radians("euler_jacobian", "angles", angles, (3,), degrees)
    J = _flat_jacobian(lambda a: euler_to_matrix(a, seq), angles)
    return J * _PER_DEGREE if degrees else J


def euler_rate_matrix(
    angles: RealArrayLike, seq: str = "xyz", *, frame: str = "space", degrees: Flag = False
) -> Float[Array, "*batch 3 3"]:
    r"""The matrix E mapping Euler-angle rates to angular velocity, ω = E θ̇, by autodiff.

    With R = `euler_to_matrix(angles, seq)`, column k of E is

    $$E_{:,k} = \mathrm{vee}\Big(\frac{\partial R}{\partial \theta_k} R^\top\Big)
    \ \text{(space frame, } \hat\omega = \dot R R^\top),\qquad
    E_{:,k} = \mathrm{vee}\Big(R^\top \frac{\partial R}{\partial \theta_k}\Big)
    \ \text{(body frame, } \hat\omega = R^\top \dot R).$$

    E_body = Rᵀ E_space, so both frames have the same singular values. For example, for
    "xyz" (R = R_z(c) R_y(b) R_x(a)) the space-frame matrix is
    E = [R_z(c) R_y(b) e_x, R_z(c) e_y, e_z], with |det E| = |cos b|; for proper
    sequences |det E| = |sin b|. E is singular exactly at gimbal lock.

    **Arguments:**

    - `angles`: Euler angles in radians, shape `(..., 3)`.
    - `seq`: one of the 24 conventions.
    - `frame`: `"space"` (angular velocity in the fixed frame) or `"body"` (in the
      rotated frame). Anything else raises `ValueError`.
    - `degrees`: whether the angles are in degrees; the rates θ̇ and ω are then in
      degrees per unit time too, so E is unchanged:
      `euler_rate_matrix(a, seq, degrees=True) == euler_rate_matrix(a * pi / 180, seq)`.

    **Returns:**

    `E` of shape `(..., 3, 3)`.
    """
    seq = _check_seq("euler_rate_matrix", seq)
    frame = _check_frame("euler_rate_matrix", frame)
    angles, _ = _radians("euler_rate_matrix", "angles", angles, (3,), degrees)
    return _rate_matrix(lambda a: euler_to_matrix(a, seq), angles, frame)


def gimbal_lock_margin(
    angles: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch"]:
    r"""Distance from gimbal lock: the smallest singular value of the rate matrix E.

    In closed form (θ₂ the middle angle),

    $$\sigma_{\min}(E) = \sqrt{1 - |\sin\theta_2|}\ \text{(Tait–Bryan)},\qquad
    \sigma_{\min}(E) = \sqrt{1 - |\cos\theta_2|}\ \text{(proper Euler)},$$

    because the columns of E are unit vectors, the first and the third meet at an
    angle whose cosine is ±sin θ₂ (resp. ±cos θ₂), and both are orthogonal to the
    second. The margin is 0 exactly at gimbal lock and 1 farthest from it; the same in
    the space and the body frame. It is computed by SVD of [`jaxrot.euler_rate_matrix`][], not
    from the closed form, so it is a check on the conversion itself.

    Like the closed forms, the margin has kinks: at lock, and where $\sin\theta_2 = 0$
    (Tait–Bryan) or $\cos\theta_2 = 0$ (proper), where two singular values of E meet.
    The derivative returned there is finite: one-sided at lock, and 0 at the crossing.

    **Arguments:**

    - `angles`: Euler angles in radians, shape `(..., 3)`.
    - `seq`: one of the 24 conventions.
    - `degrees`: whether the angles are in degrees; E, and so the margin, is unchanged:
      `gimbal_lock_margin(a, seq, degrees=True) == gimbal_lock_margin(a * pi / 180, seq)`.

    **Returns:**

    The margin, shape `(...)`, in [0, 1].
    """
    seq = _check_seq("gimbal_lock_margin", seq)
    angles, _ = _radians("gimbal_lock_margin", "angles", angles, (3,), degrees)
    dtype = angles.dtype
    angles = angles.astype(compute_dtype(dtype))
    E = _rate_matrix(lambda a: euler_to_matrix(a, seq), angles, "space")
    return singular_values(E)[..., -1].astype(dtype)


# --------------------------------------------------------------------------------------
# Quaternions and rotation vectors
# --------------------------------------------------------------------------------------


def quat_jacobian(q: RealArrayLike) -> Float[Array, "*batch 9 4"]:
    r"""Jacobian of `quat_to_matrix` with respect to the quaternion, by autodiff.

    $$J_{3i + j,\, k} = \frac{\partial R_{ij}}{\partial q_k},\qquad
    R = \mathrm{quat\_to\_matrix}(q),\ q = [w, x, y, z].$$

    [`jaxrot.quat_to_matrix`][] is scale invariant, so J q = 0 and the rank is at most 3; it is
    exactly 3 for every non-zero q (no gimbal lock): J has singular values 2√2/|q|
    (three times) and 0.

    **Arguments:**

    - `q`: quaternion, shape `(..., 4)`, any non-zero norm.

    **Returns:**

    `J` of shape `(..., 9, 4)`.
    """
    q = float_input("quat_jacobian", "q", q, (4,))
    return _flat_jacobian(quat_to_matrix, q)


def quat_rate_matrix(
    q: RealArrayLike, *, frame: str = "space", degrees: Flag = False
) -> Float[Array, "*batch 3 4"]:
    r"""The quaternion's tangent Jacobian G with ω = G q̇, by autodiff of `quat_to_matrix`.

    Column k is vee(∂R/∂q_k Rᵀ) (space) or vee(Rᵀ ∂R/∂q_k) (body). For a unit
    quaternion q = [q₀, q_v] this is the classical

    $$G_{\text{space}}(q) = 2\,[-q_v,\ q_0 I + S_{q_v}],\qquad
    G_{\text{body}}(q) = 2\,[-q_v,\ q_0 I - S_{q_v}],$$

    i.e. ω = 2 vec(q̇ q*) and ω = 2 vec(q* q̇). For any non-zero q the result is
    G(q/|q|)/|q| (the radial direction does not change R), so G Gᵀ = 4/|q|² I: three
    equal singular values 2/|q|, rank 3 everywhere. Unlike Euler angles, quaternions have no
    singular configuration.

    **Arguments:**

    - `q`: quaternion, shape `(..., 4)`.
    - `frame`: `"space"` or `"body"`.
    - `degrees`: whether ω is in degrees per unit time (q̇ has no angle unit):
      `quat_rate_matrix(q, degrees=True) == quat_rate_matrix(q) * 180 / pi`.

    **Returns:**

    `G` of shape `(..., 3, 4)`.
    """
    frame = _check_frame("quat_rate_matrix", frame)
    degrees = check_flag("quat_rate_matrix", "degrees", degrees)
    q = float_input("quat_rate_matrix", "q", q, (4,))
    G = _rate_matrix(quat_to_matrix, q, frame)
    return G / _PER_DEGREE if degrees else G


def rotvec_jacobian(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 9 3"]:
    r"""Jacobian of `rotvec_to_matrix` (the exponential map) with respect to v, by autodiff.

    $$J_{3i + j,\, k} = \frac{\partial\, \exp(\hat v)_{ij}}{\partial v_k}.$$

    Its singular values are √2 times those of [`jaxrot.rotvec_rate_matrix`][]; rank 3 for
    |v| < 2π, rank 1 on the sphere |v| = 2π (where exp(v̂) = I for all directions).

    **Arguments:**

    - `v`: rotation vector (axis times angle in radians), shape `(..., 3)`.
    - `degrees`: whether |v| is in degrees; then J is per degree:
      `rotvec_jacobian(v, degrees=True) == rotvec_jacobian(v * pi / 180) * pi / 180`.

    **Returns:**

    `J` of shape `(..., 9, 3)`.
    """
    v, degrees = _radians("rotvec_jacobian", "v", v, (3,), degrees)
    J = _flat_jacobian(rotvec_to_matrix, v)
    return J * _PER_DEGREE if degrees else J


def rotvec_rate_matrix(
    v: RealArrayLike, *, frame: str = "space", degrees: Flag = False
) -> Float[Array, "*batch 3 3"]:
    r"""The rotation vector's rate matrix, ω = E v̇, by autodiff of `rotvec_to_matrix`.

    Mathematically E_space = J_l(v) = `so3_left_jacobian(v)` and
    E_body = J_r(v) = `so3_right_jacobian(v)`; this function computes it by autodiff,
    so it serves as an independent check of those closed forms. det E = 2(1 − cos θ)/θ²
    with θ = |v|: rank 3 for |v| < 2π.

    **Arguments:**

    - `v`: rotation vector, shape `(..., 3)`.
    - `frame`: `"space"` or `"body"`.
    - `degrees`: whether |v| is in degrees; v̇ and ω are then in degrees per unit time,
      so E is unchanged: `rotvec_rate_matrix(v, degrees=True) ==
      rotvec_rate_matrix(v * pi / 180)`.

    **Returns:**

    `E` of shape `(..., 3, 3)`.
    """
    frame = _check_frame("rotvec_rate_matrix", frame)
    v, _ = _radians("rotvec_rate_matrix", "v", v, (3,), degrees)
    return _rate_matrix(rotvec_to_matrix, v, frame)


# --------------------------------------------------------------------------------------
# Singular values and numerical rank
# --------------------------------------------------------------------------------------


def _check_matrix(fn: str, J):
    J = float_input(fn, "J", J)
    if J.ndim < 2:
        raise ValueError(f"{fn}: argument `J` must have shape (..., m, n), got {J.shape}")
    return J


def _clusters(s):
    """Groups of tied singular values (descending `s`): boolean (..., k, k), True where
    s_i and s_j are chained by consecutive gaps of at most 64 eps s_1."""
    tiny = 64 * jnp.finfo(s.dtype).eps * s[..., :1]
    breaks = (s[..., :-1] - s[..., 1:]) > tiny
    label = jnp.concatenate([jnp.zeros_like(breaks[..., :1]), breaks], -1).cumsum(-1)
    return label[..., :, None] == label[..., None, :]


def _inverse_where(x, zero):
    """1/x, and 0 (with a zero derivative) where `zero`."""
    return guarded(~zero, lambda t: 1.0 / t, x, 0.0)


@jax.custom_jvp
def _svd_frames(J):
    """Thin SVD (U, s, Vᵀ) of J with m >= n, whose derivative is finite at ties."""
    return jnp.linalg.svd(J, full_matrices=False)


@_svd_frames.defjvp
def _svd_frames_jvp(primals, tangents):
    (J,), (dJ,) = primals, tangents
    U, s, Vt = _svd_frames(J)
    V = jnp.swapaxes(Vt, -1, -2)
    X = jnp.swapaxes(U, -1, -2) @ dJ @ V
    Xt = jnp.swapaxes(X, -1, -2)
    # With dU = U Ω_U (+ the part off the range of U), dV = V Ω_V: X = Ω_U S + dS - S Ω_V,
    # so Ω_U - Ω_V = (X - Xᵀ)/(s_i + s_j) and Ω_U + Ω_V = (X + Xᵀ)/(s_j - s_i). Within a
    # tied group the second is a free rotation of the group's basis (set 0); the sums
    # of a group's singular values, all that `singular_values` differentiates, do not
    # depend on it.
    tiny = 64 * jnp.finfo(s.dtype).eps * s[..., :1, None]
    si, sj = s[..., :, None], s[..., None, :]
    diff = (X - Xt) * _inverse_where(si + sj, si + sj <= tiny)
    summ = (X + Xt) * _inverse_where(sj - si, _clusters(s))
    om_u, om_v = 0.5 * (summ + diff), 0.5 * (summ - diff)
    inv_s = _inverse_where(s, s <= tiny[..., 0])
    off = dJ @ V - U @ (jnp.swapaxes(U, -1, -2) @ dJ @ V)  # (I - U Uᵀ) dJ V
    dU = U @ om_u + off * inv_s[..., None, :]
    dVt = jnp.swapaxes(V @ om_v, -1, -2)
    return (U, s, Vt), (dU, jnp.diagonal(X, axis1=-2, axis2=-1), dVt)


@jax.custom_jvp
def _singular_values(J):
    return jnp.linalg.svd(J, compute_uv=False)


@_singular_values.defjvp
def _singular_values_jvp(primals, tangents):
    (J,), (dJ,) = primals, tangents
    U, s, Vt = _svd_frames(J)
    # ds_i = u_iᵀ dJ v_i for a simple value; a tied group gets the mean over the group,
    # the derivative of the group's mean (a smooth function of J near the tie).
    ds = jnp.einsum("...ji,...jk,...ik->...i", U, dJ, Vt)
    same = _clusters(s).astype(s.dtype)
    ds = jnp.einsum("...ij,...j->...i", same / jnp.sum(same, -1, keepdims=True), ds)
    return s, ds


def singular_values(J: RealArrayLike) -> Float[Array, "*batch k"]:
    r"""Singular values of a (batch of) matrices, in descending order.

    $$J = U \operatorname{diag}(\sigma_1, \dots, \sigma_k) V^T, \qquad
    \sigma_1 \ge \dots \ge \sigma_k \ge 0, \quad k = \min(m, n).$$

    **Derivative.** For a simple singular value, $d\sigma_i = u_i^T\, dJ\, v_i$. Where
    singular values tie (consecutive gaps of at most $64\varepsilon\sigma_1$, e.g. all
    three at a rotation) each value is not differentiable, and every member of the
    tied group gets the mean of the group's one-sided derivatives,
    $\frac{1}{|G|}\sum_{j \in G} u_j^T\, dJ\, v_j$: the derivative of the group's mean,
    which is smooth there. Second derivatives are those of the same group means, finite
    at ties; terms with $1/\sigma_i$ for $\sigma_i = 0$ (rectangular $J$ losing rank)
    are set to 0.

    **Arguments:**

    - `J`: shape `(..., m, n)`; float16 and bfloat16 are computed in float32 and
      returned in the input dtype.

    **Returns:**

    σ of shape `(..., min(m, n))`, σ₁ ≥ σ₂ ≥ ... ≥ 0.
    """
    J = _check_matrix("singular_values", J)
    return _singular_values_any(J.astype(compute_dtype(J.dtype))).astype(J.dtype)


def _singular_values_any(J):
    if min(J.shape[-2:]) == 0:
        return jnp.linalg.svd(J, compute_uv=False)
    if J.shape[-2] < J.shape[-1]:
        J = jnp.swapaxes(J, -1, -2)
    return _singular_values(J)


def numerical_rank(J: RealArrayLike, *, rtol: Tolerance = None) -> Int[Array, "*batch"]:
    r"""Numerical rank: the number of singular values above rtol · σ_max.

    $$\operatorname{rank}(J) = \#\{i : \sigma_i > \mathrm{rtol}\cdot\sigma_1\}.$$

    The default `rtol = max(m, n) · eps(dtype)` is NumPy's `matrix_rank` rule. A rate
    matrix evaluated at an exactly representable gimbal-lock angle has a smallest
    singular value of about eps (the rounding of cos(fl(π/2))), below this threshold,
    so the rank comes out 2 in float32 and float64.

    **Arguments:**

    - `J`: shape `(..., m, n)`; float16 and bfloat16 are computed in float32, with the
      default `rtol` from the input dtype's eps.
    - `rtol`: relative threshold (keyword-only); default as above.

    **Returns:**

    Integer array of shape `(...)`.
    """
    J = _check_matrix("numerical_rank", J)
    rtol = check_tolerance("numerical_rank", "rtol", rtol)
    m, n = J.shape[-2:]
    if rtol is None:
        rtol = max(m, n) * float(jnp.finfo(J.dtype).eps)
    s = jnp.linalg.svd(J.astype(compute_dtype(J.dtype)), compute_uv=False)
    if s.shape[-1] == 0:
        return jnp.zeros(s.shape[:-1], dtype=jnp.int32)
    tol = rtol * s[..., :1]
    return jnp.sum(s > tol, axis=-1).astype(jnp.int32)
