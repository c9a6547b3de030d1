"""Rotational kinematics: quaternion rates, integration of angular velocity, Euler rates.

* `quat_kinematics_matrix` and `quat_derivative`: q̇ = ½ Ω(ω) q, in the space or the
  body frame.
* `integrate_angular_velocity`: the exponential-map integrator of a piecewise-constant
  angular velocity, exact for such an ω.
* `euler_rates`: the inverse Euler rate map θ̇ = E(θ)⁻¹ ω, NaN at gimbal lock, and
  `euler_near_gimbal_lock`: a threshold on `gimbal_lock_margin`.

Conventions as in `_jacobian.py`: the space (fixed-frame) angular velocity is ω̂ = Ṙ Rᵀ,
the body one ω̂ = Rᵀ Ṙ; quaternions are scalar-first and `quat_multiply(r, q)` is "first
q, then r" (the Hamilton product r q).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._numerics._checks import (
    Flag,
    RealArrayLike,
    Tolerance,
    broadcast_batch,
    check_broadcast,
    check_tolerance,
    common_float,
    float_input,
)
from .._numerics._safe import guarded
from .._representations._axis_angle import rotvec_to_quat
from .._representations._euler import euler_is_gimbal_locked, euler_to_matrix
from .._representations._quaternion import (
    quat_left_matrix,
    quat_multiply,
    quat_normalize,
    quat_right_matrix,
)
from ._jacobian import _check_frame, _check_seq, _radians, _rate_matrix, gimbal_lock_margin

# --------------------------------------------------------------------------------------
# Quaternion kinematics
# --------------------------------------------------------------------------------------


def _pure(w):
    """The pure quaternion [0, ω], shape `(..., 4)`."""
    return jnp.concatenate([jnp.zeros_like(w[..., :1]), w], -1)


def _omega_matrix(w, frame: str):
    """Ω(ω): the left-multiplication matrix T_p of p = [0, ω] (space) or the
    right-multiplication matrix T̂_p (body)."""
    p = _pure(w)
    return quat_left_matrix(p) if frame == "space" else quat_right_matrix(p)


def quat_kinematics_matrix(
    omega: RealArrayLike, *, frame: str = "space", degrees: Flag = False
) -> Float[Array, "*batch 4 4"]:
    r"""The 4×4 matrix Ω(ω) of quaternion kinematics, q̇ = ½ Ω(ω) q.

    With the pure quaternion $[0, \omega]$ and jaxrot's Hamilton product,

    $$\text{space: } \dot q = \tfrac12 [0, \omega] \otimes q,\quad
    \Omega = \begin{bmatrix} 0 & -\omega^T \\ \omega & S_\omega \end{bmatrix},\qquad
    \text{body: } \dot q = \tfrac12\, q \otimes [0, \omega],\quad
    \Omega = \begin{bmatrix} 0 & -\omega^T \\ \omega & -S_\omega \end{bmatrix},$$

    ($S_\omega$ = `skew(ω)`), i.e. `quat_multiply([0, ω], q) == Ω q` (space) and
    `quat_multiply(q, [0, ω]) == Ω q` (body). Then R = `quat_to_matrix(q)` obeys
    Ṙ = ω̂ R (space, ω in the fixed frame) or Ṙ = R ω̂ (body, ω in the rotated frame).
    Ω is skew-symmetric, so |q| is conserved, and Ω² = −|ω|² I.

    **Arguments:**

    - `omega`: angular velocity, shape `(..., 3)`, in radians per unit time.
    - `frame`: `"space"` or `"body"`; anything else raises `ValueError`.
    - `degrees`: whether ω is in degrees per unit time (q̇ has no angle unit):
      `quat_kinematics_matrix(w, degrees=True) == quat_kinematics_matrix(w * pi / 180)`.

    **Returns:**

    Ω of shape `(..., 4, 4)`.
    """
    fn = "quat_kinematics_matrix"
    frame = _check_frame(fn, frame)
    omega, _ = _radians(fn, "omega", omega, (3,), degrees)
    return _omega_matrix(omega, frame)


def quat_derivative(
    q: RealArrayLike, omega: RealArrayLike, *, frame: str = "space", degrees: Flag = False
) -> Float[Array, "*batch 4"]:
    r"""The time derivative q̇ = ½ Ω(ω) q of a quaternion turning at angular velocity ω.

    $$\text{space: } \dot q = \tfrac12 [0, \omega] \otimes q,\qquad
    \text{body: } \dot q = \tfrac12\, q \otimes [0, \omega],$$

    with Ω of [`jaxrot.quat_kinematics_matrix`][]: d/dt `quat_to_matrix(q)` = ω̂ R
    (space) or R ω̂ (body). It inverts [`jaxrot.quat_rate_matrix`][] on unit
    quaternions: `quat_rate_matrix(q, frame=f) @ quat_derivative(q, ω, frame=f) == ω`
    for |q| = 1. Linear in q (not normalised): any q(t) solving this ODE keeps its norm.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `omega`: angular velocity, shape `(..., 3)`, broadcasting against `q`.
    - `frame`: `"space"` or `"body"`.
    - `degrees`: whether ω is in degrees per unit time.

    **Returns:**

    q̇ of shape `(..., 4)`, per unit time.
    """
    fn = "quat_derivative"
    frame = _check_frame(fn, frame)
    q = float_input(fn, "q", q, (4,))
    omega, _ = _radians(fn, "omega", omega, (3,), degrees)
    q, omega = broadcast_batch(fn, ("q", "omega"), (q, omega), (1, 1))
    q, omega = common_float(q, omega)
    p = _pure(0.5 * omega)
    return quat_multiply(p, q) if frame == "space" else quat_multiply(q, p)


def integrate_angular_velocity(
    q0: RealArrayLike,
    omega: RealArrayLike,
    dt: RealArrayLike,
    *,
    frame: str = "space",
    degrees: Flag = False,
) -> Float[Array, "*batch T 4"]:
    r"""Integrate a piecewise-constant angular velocity by the exponential map.

    Over step k the angular velocity is the constant ω_k for a time dt_k, so

    $$q_{k+1} = \exp\!\big(\tfrac12 [0, \omega_k\, dt_k]\big) \otimes q_k\ \text{(space)},
    \qquad q_{k+1} = q_k \otimes \exp\!\big(\tfrac12 [0, \omega_k\, dt_k]\big)\
    \text{(body)},$$

    with the exponential `rotvec_to_quat(ω_k dt_k)`. This is the exact solution of
    q̇ = ½ Ω(ω) q ([`jaxrot.quat_derivative`][]) for such an ω, at any step size; for a
    smooth ω(t), pass ω at the steps' midpoints: the error is then O(dt²). The gradient
    is finite at ω = 0 (the exponential's Taylor series).

    The steps run sequentially in one `jax.lax.scan`, whose program does not grow with
    T. A `jax.lax.associative_scan` (the product is associative) has depth log₂ T
    instead of T, but measured on CPU (float64, `jax.jit`) it compiled in 3.5 s (T = 500)
    and 5.2 s (T = 4000) against 0.7 s for the scan, and ran slower (4.6 ms against
    1.2 ms at T = 4000); it was not measured on GPU.

    **Arguments:**

    - `q0`: initial quaternions, shape `(..., 4)`, normalised first (the zero quaternion
      gives NaN).
    - `omega`: angular velocities, shape `(..., T, 3)` (one per step), in radians per unit
      time; batches broadcast against `q0`.
    - `dt`: step durations, a scalar or shape `(..., T)` broadcasting against
      `omega.shape[:-1]`.
    - `frame`: `"space"` (ω in the fixed frame) or `"body"` (in the rotated frame).
    - `degrees`: whether ω is in degrees per unit time.

    **Returns:**

    The quaternions after each step, q_1 ... q_T, shape `(..., T, 4)` (not canonicalised:
    the path is continuous while each |ω_k dt_k| < π).
    """
    fn = "integrate_angular_velocity"
    frame = _check_frame(fn, frame)
    q0 = float_input(fn, "q0", q0, (4,))
    omega, _ = _radians(fn, "omega", omega, (3,), degrees)
    if omega.ndim < 2:
        raise ValueError(f"{fn}: argument `omega` must have shape (..., T, 3), got {omega.shape}")
    dt = float_input(fn, "dt", dt)
    q0, omega, dt = common_float(q0, omega, dt)
    steps = omega.shape[:-1]
    if dt.ndim:
        steps = check_broadcast(fn, ("omega", "dt"), steps, dt.shape)
        dt = jnp.broadcast_to(dt, steps)
    omega = jnp.broadcast_to(omega, tuple(steps) + (3,))
    batch = check_broadcast(fn, ("q0", "omega"), q0.shape[:-1], steps[:-1])
    omega = jnp.broadcast_to(omega, tuple(batch) + steps[-1:] + (3,))
    if dt.ndim:
        dt = jnp.broadcast_to(dt, tuple(batch) + steps[-1:])
    q0 = jnp.broadcast_to(quat_normalize(q0), tuple(batch) + (4,))
    T = omega.shape[-2]
    if T == 0:
        return jnp.zeros(omega.shape[:-1] + (4,), omega.dtype)
    step = rotvec_to_quat(omega * (dt[..., None] if dt.ndim else dt))

    def advance(q, d):
        q = quat_multiply(d, q) if frame == "space" else quat_multiply(q, d)
        return q, q

    _, qs = jax.lax.scan(advance, q0, jnp.moveaxis(step, -2, 0))
    return jnp.moveaxis(qs, 0, -2)


# --------------------------------------------------------------------------------------
# Euler-angle rates
# --------------------------------------------------------------------------------------


def euler_rates(
    angles: RealArrayLike,
    omega: RealArrayLike,
    seq: str = "xyz",
    *,
    frame: str = "space",
    degrees: Flag = False,
) -> Float[Array, "*batch 3"]:
    r"""The Euler-angle rates θ̇ of an angular velocity ω, θ̇ = E(θ)⁻¹ ω; NaN at gimbal lock.

    The inverse of [`jaxrot.euler_rate_matrix`][]:
    `euler_rate_matrix(angles, seq, frame=f) @ euler_rates(angles, ω, seq, frame=f) == ω`
    wherever E is invertible. At gimbal lock E has rank 2 and most ω have no rates at
    all: where `euler_is_gimbal_locked(angles, seq)` (its default tolerance) is True,
    the result is NaN (with a zero, not NaN, gradient), never a plausible value. Near
    the lock the rates are finite but large: |θ̇| ≤ |ω| / m, with equality for ω along
    E's weakest direction, where m = `gimbal_lock_margin(angles, seq)` = σ_min(E)
    (m ≈ |θ₂ − lock| / √2); see [`jaxrot.euler_near_gimbal_lock`][] to flag that region.

    **Arguments:**

    - `angles`: Euler angles, shape `(..., 3)`.
    - `omega`: angular velocity, shape `(..., 3)`, broadcasting against `angles`.
    - `seq`: one of the 24 conventions.
    - `frame`: `"space"` (ω in the fixed frame) or `"body"` (in the rotated frame).
    - `degrees`: whether the angles are in degrees; then ω and θ̇ are in degrees per
      unit time too (E has no unit): `euler_rates(a, w, degrees=True) ==
      euler_rates(a * pi / 180, w)`.

    **Returns:**

    θ̇ of shape `(..., 3)`, in the order of the letters of `seq`.
    """
    fn = "euler_rates"
    seq = _check_seq(fn, seq)
    frame = _check_frame(fn, frame)
    angles, _ = _radians(fn, "angles", angles, (3,), degrees)
    omega = float_input(fn, "omega", omega, (3,))
    angles, omega = broadcast_batch(fn, ("angles", "omega"), (angles, omega), (1, 1))
    angles, omega = common_float(angles, omega)
    E = _rate_matrix(lambda a: euler_to_matrix(a, seq), angles, frame)
    ok = ~euler_is_gimbal_locked(angles, seq)[..., None, None]
    eye = jnp.broadcast_to(jnp.eye(3, dtype=E.dtype), E.shape)
    rates = guarded(ok, lambda M: jnp.linalg.solve(M, omega[..., None]), E, jnp.nan, safe=eye)
    return rates[..., 0]


def euler_near_gimbal_lock(
    angles: RealArrayLike,
    seq: str = "xyz",
    *,
    margin: Tolerance = 1e-2,
    degrees: Flag = False,
) -> Bool[Array, "*batch"]:
    r"""Whether Euler angles are near gimbal lock: `gimbal_lock_margin(angles, seq) < margin`.

    The margin m = σ_min(E) of the rate matrix E; its largest singular value is
    σ_max = √(2 − m²) (the squared singular values sum to 3, the middle one is 1), so

    $$\operatorname{cond}(E) = \frac{\sigma_{\max}}{\sigma_{\min}} = \frac{\sqrt{2 - m^2}}{m}
    \approx \frac{\sqrt 2}{m},\qquad |\dot\theta| \le \frac{|\omega|}{m}.$$

    The default `margin=1e-2` flags cond(E) > 141, i.e. Euler rates more than 100 times
    the angular velocity, a middle angle within about 0.81° (√2 · 0.01 rad) of the lock.
    [`jaxrot.euler_is_gimbal_locked`][] flags only |cos θ₂| (or |sin θ₂|) ≤ 1e-10: at a
    pitch of 89.999° it says False while cond(E) = 1.15e5 already.

    **Arguments:**

    - `angles`: Euler angles, shape `(..., 3)`.
    - `seq`: one of the 24 conventions.
    - `margin`: threshold on the margin, a number in [0, 1] (1 flags every non-extreme
      middle angle, 0 nothing); NaN angles are never near lock.
    - `degrees`: whether the angles are in degrees (the margin has no unit).

    **Returns:**

    Booleans, shape `(...)`.
    """
    fn = "euler_near_gimbal_lock"
    seq = _check_seq(fn, seq)
    margin = check_tolerance(fn, "margin", margin, optional=False)
    angles, _ = _radians(fn, "angles", angles, (3,), degrees)
    return gimbal_lock_margin(angles, seq) < margin
