"""Axis-angle pairs and rotation vectors (the exponential map of SO(3))."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import (
    Flag,
    RealArrayLike,
    broadcast_batch,
    check_flag,
    common_float,
    float_input,
)
from .._numerics._safe import (
    guarded,
    half_angle_terms_wide,
    nan_without_direction,
    safe_atan2,
    safe_sqrt,
    scale_for_squares,
)
from .._numerics._tolerances import compute_dtype, eps
from .._numerics._trig import sincos
from ._quaternion import (
    _canonical,
    _exp_unit,
    _first_nonzero_sign,
    _log_unit,
    _normalize,
    matrix_from_quat_parts,
    matrix_to_quat,
)

# The axis reported for the identity rotation, where every axis is equally right.
_IDENTITY_AXIS = (1.0, 0.0, 0.0)


def _unit_axis_and_angle(fn: str, axis, angle, degrees):
    """Checked, promoted inputs: the axis normalised (zero, inf and NaN give NaN), the angle
    in radians, both in the compute dtype; and the dtype of the result."""
    degrees = check_flag(fn, "degrees", degrees)
    axis = float_input(fn, "axis", axis, (3,))
    angle = float_input(fn, "angle", angle)
    axis, angle = broadcast_batch(fn, ("axis", "angle"), (axis, angle), (1, 0))
    axis, angle = common_float(axis, angle)
    dtype = axis.dtype
    angle = angle.astype(compute_dtype(dtype))
    if degrees:
        angle = jnp.deg2rad(angle)
    # Scaled by a power of two before squaring: any finite non-zero length works.
    u, n2, _, _ = scale_for_squares(axis)
    n = nan_without_direction(n2, jnp.sqrt(n2))
    return stack([c / n for c in u], -1), angle, dtype


def _rodrigues(c, s, one_minus_c, r):
    """c I + (1 - c) r rᵀ + s S_r, written out (no checks)."""
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    k = one_minus_c
    return stack(
        [
            stack([c + k * x * x, k * x * y - s * z, k * x * z + s * y], -1),
            stack([k * x * y + s * z, c + k * y * y, k * y * z - s * x], -1),
            stack([k * x * z - s * y, k * y * z + s * x, c + k * z * z], -1),
        ],
        -2,
    )


def axis_angle_to_matrix(
    axis: RealArrayLike,
    angle: RealArrayLike,
    *,
    degrees: Flag = False,
) -> Float[Array, "*batch 3 3"]:
    r"""The rotation by `angle` about `axis` (Rodrigues' formula).

    $$R(\mathbf r, \alpha) = \cos\alpha\, I + (1 - \cos\alpha)\, D_{\mathbf r}
    + \sin\alpha\, S_{\mathbf r}, \qquad R(\mathbf r, \alpha)\,\mathbf r = \mathbf r,
    \qquad R(\mathbf r, \alpha) = R(-\mathbf r, -\alpha).$$

    Counter-clockwise (right-handed) about $\mathbf r$, active. The axis is normalised
    first (scaled by a power of two before squaring), so any finite non-zero length works,
    `axis_angle_to_matrix(s * r, a) == axis_angle_to_matrix(r, a)` for $s > 0$; a zero
    axis gives NaN, and so does one with an infinite (or NaN) component.

    **Arguments:**

    - `axis`: rotation axes, shape `(..., 3)`.
    - `angle`: angles, shape `(...)`, broadcasting against the batch of `axis`.
    - `degrees`: whether `angle` is in degrees.

    **Returns:**

    Rotation matrices, shape `(..., 3, 3)`.
    """
    r, angle, dtype = _unit_axis_and_angle("axis_angle_to_matrix", axis, angle, degrees)
    r, angle = jnp.broadcast_arrays(r, angle[..., None])
    angle = angle[..., 0]
    # One sincos of the half angle: sin a = 2 s c, cos a = 1 - 2 s², 1 - cos a = 2 s².
    s, c = sincos(0.5 * angle)
    vers = 2.0 * s * s
    return _rodrigues(1.0 - vers, 2.0 * s * c, vers, r).astype(dtype)


def axis_angle_to_quat(
    axis: RealArrayLike,
    angle: RealArrayLike,
    *,
    degrees: Flag = False,
) -> Float[Array, "*batch 4"]:
    r"""The canonical quaternion `(w, x, y, z)` of a rotation by `angle` about `axis`.

    $$q = \big(\cos\tfrac\alpha2,\ \sin\tfrac\alpha2\, \mathbf r\big),
    \qquad \mathbf r = \text{axis} / |\text{axis}|,$$

    then canonicalised ($w \ge 0$). `quat_to_matrix(axis_angle_to_quat(r, a)) ==
    axis_angle_to_matrix(r, a)`. Any finite non-zero axis length works (as in
    [`jaxrot.axis_angle_to_matrix`][]); a zero, infinite or NaN axis gives NaN.

    **Arguments:**

    - `axis`: rotation axes, shape `(..., 3)`.
    - `angle`: angles, shape `(...)`.
    - `degrees`: whether `angle` is in degrees.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    r, angle, dtype = _unit_axis_and_angle("axis_angle_to_quat", axis, angle, degrees)
    half = 0.5 * angle[..., None]
    r, half = jnp.broadcast_arrays(r, half)
    # A zero (or NaN) axis has no direction: the whole quaternion is NaN, not just its vector.
    s, c = sincos(half)
    w = jnp.where(jnp.isnan(r[..., :1]), jnp.nan, c[..., :1])
    return _canonical(jnp.concatenate([w, s * r], -1)).astype(dtype)


def quat_to_axis_angle(
    q: RealArrayLike, *, degrees: Flag = False
) -> tuple[Float[Array, "*batch 3"], Float[Array, "*batch"]]:
    r"""The axis and angle of quaternions `(w, x, y, z)`, with the angle in $[0, \pi]$.

    With $q$ normalised and canonicalised ($w \ge 0$):
    $\alpha = 2\operatorname{atan2}(|\mathbf q|, q_0)$ and $\mathbf r = \mathbf q / |\mathbf q|$,
    so that `axis_angle_to_quat(*quat_to_axis_angle(q)) == quat_canonicalize(q / |q|)`.
    At the identity the axis is `(1, 0, 0)`. Half-turns: where $q_0 \le 2\varepsilon
    |\mathbf q|$ ($\varepsilon$ the dtype's epsilon; the angle is then within 2 ulp of
    $\pi$) the angle returned is exactly $\pi$ rounded to the dtype, and the axis has its
    first non-zero component positive; every other angle returned is below that $\pi$.
    `q` and `q / |q|` are scaled by powers of two before squaring, so any finite non-zero
    scale of `q`, and any size of its vector part (however near the identity), works. The
    zero quaternion gives NaN, and so does one with an infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `degrees`: whether to return the angle in degrees.

    **Returns:**

    A tuple `(axis, angle)`: unit axes, shape `(..., 3)`, and angles, shape `(...)`.
    """
    degrees = check_flag("quat_to_axis_angle", "degrees", degrees)
    q = float_input("quat_to_axis_angle", "q", q, (4,))
    return _quat_to_axis_angle(q.astype(compute_dtype(q.dtype)), q.dtype, degrees)


def _quat_to_axis_angle(q, dtype, degrees):
    """quat_to_axis_angle for q in its compute dtype, with the result in `dtype`."""
    q = _canonical(_normalize(q))
    w = q[..., 0]
    # |v| may be tiny next to w (near the identity): scaled before squaring, and scaled back.
    u, n2, _, p_inv = scale_for_squares(q[..., 1:])
    n = safe_sqrt(n2)
    s = n * p_inv
    angle = 2.0 * safe_atan2(s, w)
    pos = (n2 > 0)[..., None]
    e1 = jnp.asarray(_IDENTITY_AXIS, q.dtype)
    axis = guarded(pos, lambda n: stack(u, -1) / n, n[..., None], e1)
    # NaN input must stay NaN, not fall back to the identity axis.
    axis = jnp.where(jnp.isnan(w)[..., None], jnp.nan, axis)
    # Within 2 ulp of a half-turn, the angle is π (rounded to `dtype`; the gradient is kept)
    # and the axis canonical. Every angle outside rounds to below π.
    half = w <= (2.0 * eps(dtype)) * s
    pi = float(np.asarray(np.pi, dtype))
    angle = jnp.where(half, angle + jax.lax.stop_gradient(pi - angle), angle)
    sign = _first_nonzero_sign(axis[..., 0], axis[..., 1], axis[..., 2])
    axis = jnp.where(half[..., None], axis * sign[..., None], axis)
    if degrees:
        angle = jnp.rad2deg(angle)
    return axis.astype(dtype), angle.astype(dtype)


def matrix_to_axis_angle(
    R: RealArrayLike, *, degrees: Flag = False
) -> tuple[Float[Array, "*batch 3"], Float[Array, "*batch"]]:
    r"""The axis and angle of rotation matrices, with the angle in $[0, \pi]$.

    `axis_angle_to_matrix(*matrix_to_axis_angle(R)) == R`. At the identity the axis is
    `(1, 0, 0)`. At a half-turn, including a rounded one whose quaternion has $q_0$ within
    $2\varepsilon$ of 0, the angle is exactly $\pi$ rounded to the dtype and the axis has
    its first non-zero component positive (as in [`jaxrot.quat_to_axis_angle`][]).
    Computed through [`jaxrot.matrix_to_quat`][], which is accurate on every branch.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.
    - `degrees`: whether to return the angle in degrees.

    **Returns:**

    A tuple `(axis, angle)`: unit axes, shape `(..., 3)`, and angles, shape `(...)`.
    """
    degrees = check_flag("matrix_to_axis_angle", "degrees", degrees)
    R = float_input("matrix_to_axis_angle", "R", R, (3, 3))
    return _quat_to_axis_angle(matrix_to_quat(R.astype(compute_dtype(R.dtype))), R.dtype, degrees)


def _rotvec_input(fn: str, v, degrees):
    """The checked rotation vector in radians, and the dtype of the result; degrees are
    converted in the compute dtype (float32 for half precision)."""
    degrees = check_flag(fn, "degrees", degrees)
    v = float_input(fn, "v", v, (3,))
    dtype = v.dtype
    if degrees:
        v = jnp.deg2rad(v.astype(compute_dtype(dtype)))
    return v, dtype


def _rotvec_output(v, degrees: bool):
    return jnp.rad2deg(v.astype(compute_dtype(v.dtype))) if degrees else v


def rotvec_to_matrix(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""The exponential map: the rotation by $|v|$ about $v / |v|$.

    $$\exp(S_v) = I + \frac{\sin\theta}{\theta} S_v + \frac{1 - \cos\theta}{\theta^2} S_v^2,
    \qquad \theta = |v|,$$

    equal to `axis_angle_to_matrix(v / |v|, |v|)`, and `rotvec_to_matrix(0) == I`. The
    coefficients switch to Taylor series in $\theta^2$ near 0, so first and second
    derivatives are finite at $v = 0$ (where $\partial R/\partial v_i = S_{e_i}$). Every
    finite `v` gives a rotation: where $\theta^2$ would overflow, `v` is scaled by a power
    of two first and the angle is $\theta$ itself (up to the largest finite $|v|$);
    where $\theta^2$ underflows the series is exact. Infinite or NaN components give NaN.

    **Arguments:**

    - `v`: rotation vectors, shape `(..., 3)`.
    - `degrees`: whether $|v|$ is in degrees: `rotvec_to_matrix(v, degrees=True) ==
      rotvec_to_matrix(v * pi / 180)`.

    **Returns:**

    Rotation matrices, shape `(..., 3, 3)`.
    """
    v, dtype = _rotvec_input("rotvec_to_matrix", v, degrees)
    # Through the unit quaternion (cos(θ/2), sin(θ/2)/θ v): the same matrix from one sincos
    # of the half angle, instead of sin θ and sin(θ/2). R = I + 2 w S_u + 2 S_u².
    # v is scaled by a power of two where θ² would overflow (see half_angle_terms_wide).
    w, k, (x, y, z) = half_angle_terms_wide(v)
    return matrix_from_quat_parts(w, k * x, k * y, k * z, 2.0).astype(dtype)


def rotvec_to_quat(v: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 4"]:
    r"""The canonical quaternion `(w, x, y, z)` of rotation vectors (exp on $S^3$).

    $$q = \Big(\cos\tfrac\theta2,\ \frac{\sin(\theta/2)}{\theta}\, v\Big), \qquad \theta = |v|,$$

    canonicalised ($w \ge 0$, which matters for $|v| > \pi$). Taylor series near 0 keep
    first and second derivatives finite at $v = 0$. Every finite `v` works, as in
    [`jaxrot.rotvec_to_matrix`][]; infinite or NaN components give NaN.

    **Arguments:**

    - `v`: rotation vectors, shape `(..., 3)`.
    - `degrees`: whether $|v|$ is in degrees: `rotvec_to_quat(v, degrees=True) ==
      rotvec_to_quat(v * pi / 180)`.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    v, dtype = _rotvec_input("rotvec_to_quat", v, degrees)
    return _canonical(_exp_unit(v)).astype(dtype)


def quat_to_rotvec(q: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3"]:
    r"""The rotation vector (log map) of quaternions `(w, x, y, z)`, with $|v| \in [0, \pi]$.

    With $q$ normalised and canonicalised ($w \ge 0$):
    $v = 2\operatorname{atan2}(|\mathbf q|, q_0)\, \mathbf q / |\mathbf q|$, so
    `rotvec_to_quat(quat_to_rotvec(q)) == quat_canonicalize(q / |q|)`. Uses a series near
    the identity: the gradient there is finite ($\partial v / \partial \mathbf q = 2 I$ at
    $q = 1$). $|v| \le \pi$ holds for the returned floats: their exact Euclidean norm is at
    most $\pi$ rounded to the dtype (within $16\varepsilon$ of $\pi$, $4\varepsilon$ in half
    precision, the vector is shortened by up to $4\varepsilon$, relatively, to keep it so;
    $\varepsilon$ the dtype's epsilon). At a half-turn ($q_0 \le 2\varepsilon |\mathbf q|$, as in
    [`jaxrot.quat_to_axis_angle`][]) the vector has its first non-zero component positive.
    Any finite non-zero scale of `q` works (scaled by a power of two before squaring); the
    zero quaternion gives NaN, and so does one with an infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.
    - `degrees`: whether to return $|v|$ in degrees (in $[0, 180]$):
      `quat_to_rotvec(q, degrees=True) == quat_to_rotvec(q) * 180 / pi`.

    **Returns:**

    Rotation vectors, shape `(..., 3)`.
    """
    degrees = check_flag("quat_to_rotvec", "degrees", degrees)
    q = float_input("quat_to_rotvec", "q", q, (4,))
    dtype = q.dtype
    q = _canonical(_normalize(q.astype(compute_dtype(dtype))))
    return _rotvec_output(_log_unit(q, dtype), degrees).astype(dtype)


def matrix_to_rotvec(R: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3"]:
    r"""The rotation vector (log map) of rotation matrices, with $|v| \in [0, \pi]$.

    `rotvec_to_matrix(matrix_to_rotvec(R)) == R`; at a half-turn (a rounded one included,
    as in [`jaxrot.matrix_to_axis_angle`][]) the vector has its first non-zero component
    positive, and the exact norm of the returned floats is at most $\pi$ rounded to the
    dtype (see [`jaxrot.quat_to_rotvec`][]). Computed through [`jaxrot.matrix_to_quat`][]
    (accurate at every angle, including near $\pi$) and the series-safe log on $S^3$.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.
    - `degrees`: whether to return $|v|$ in degrees (in $[0, 180]$):
      `matrix_to_rotvec(R, degrees=True) == matrix_to_rotvec(R) * 180 / pi`.

    **Returns:**

    Rotation vectors, shape `(..., 3)`.
    """
    degrees = check_flag("matrix_to_rotvec", "degrees", degrees)
    R = float_input("matrix_to_rotvec", "R", R, (3, 3))
    dtype = R.dtype
    v = _log_unit(matrix_to_quat(R.astype(compute_dtype(dtype))), dtype)
    return _rotvec_output(v, degrees).astype(dtype)
