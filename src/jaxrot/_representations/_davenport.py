"""Davenport angles: three rotations about given axes, consecutive axes orthogonal (the
Euler angles of any such axes; Shuster & Markley 2003)."""

from __future__ import annotations

import jax.numpy as jnp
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
from .._numerics._safe import nan_without_direction, safe_atan2, scale_for_squares, wrap_angle
from .._numerics._tolerances import compute_dtype, default_atol, eps
from .._numerics._trig import sincos
from ._euler import _proper_angles
from ._linalg import _cross
from ._quaternion import _canonical, _hamilton, _normalize

_ORDERS = {"extrinsic": False, "e": False, "intrinsic": True, "i": True}


def _parse_order(fn: str, order) -> bool:
    """`order` as `intrinsic` (a bool); a trace-time ValueError for anything else."""
    if not isinstance(order, str) or order not in _ORDERS:
        raise ValueError(
            f"{fn}: option `order` must be 'extrinsic' (or 'e', fixed axes) or 'intrinsic' "
            f"(or 'i', rotating axes), got {order!r}"
        )
    return _ORDERS[order]


def _orthogonality_tolerance(dtype) -> float:
    # SciPy's 1e-7 in float64; default_atol where the dtype's rounding needs more.
    return max(1e-7, default_atol(dtype))


def _unit_axes(fn: str, axes, dtype):
    """The rows of `axes` normalised (zero, inf, NaN rows give NaN) in the compute dtype,
    all three NaN where consecutive axes are not orthogonal."""
    axes = axes.astype(compute_dtype(dtype))
    u, n2, _, _ = scale_for_squares(axes)
    n = nan_without_direction(n2, jnp.sqrt(n2))
    r = stack([c / n for c in u], -1)
    n1, n2_, n3 = r[..., 0, :], r[..., 1, :], r[..., 2, :]
    tol = _orthogonality_tolerance(dtype)
    bad = (jnp.abs(_dot(n1, n2_)) > tol) | (jnp.abs(_dot(n2_, n3)) > tol)
    return jnp.where(bad[..., None, None], jnp.nan, r)


def _dot(a, b):
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def davenport_to_quat(
    axes: RealArrayLike,
    angles: RealArrayLike,
    *,
    order: str = "extrinsic",
    degrees: Flag = False,
) -> Float[Array, "*batch 4"]:
    r"""The canonical quaternion `(w, x, y, z)` of Davenport angles about three axes.

    With $n_1, n_2, n_3$ the rows of `axes` (normalised) and
    $q_n(\theta) = (\cos\frac\theta2, \sin\frac\theta2\, n)$:

    $$q = q_{n_3}(\theta_3)\, q_{n_2}(\theta_2)\, q_{n_1}(\theta_1) \ \text{(extrinsic)},
    \qquad q = q_{n_1}(\theta_1)\, q_{n_2}(\theta_2)\, q_{n_3}(\theta_3) \ \text{(intrinsic)},$$

    canonicalised ($w \ge 0$); as SciPy's `Rotation.from_davenport(axes, order, angles)`.
    With coordinate axes this is [`jaxrot.euler_to_quat`][]: `davenport_to_quat(eye(3)[[i,
    j, k]], a) == euler_to_quat(a, "ijk")` (extrinsic; intrinsic gives `"IJK"`). The axes
    need not be unit (any finite non-zero length works), but consecutive ones must be
    orthogonal ($n_2 \perp n_1$, $n_2 \perp n_3$; $n_1$ and $n_3$ may be anything else):
    where $|n_1 \cdot n_2|$ or $|n_2 \cdot n_3|$ exceeds `1e-7` (float64; `1e-5` in
    float32, as `default_atol`), and where an axis is zero, infinite or NaN, the result is
    NaN (SciPy raises there).

    **Arguments:**

    - `axes`: three rotation axes per rotation, as rows, shape `(..., 3, 3)`.
    - `angles`: three angles, in the order of the axes, shape `(..., 3)`; its batch
      broadcasts against that of `axes`.
    - `order`: `"extrinsic"` (or `"e"`: fixed axes) or `"intrinsic"` (or `"i"`: rotating
      axes).
    - `degrees`: whether `angles` are in degrees.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    fn = "davenport_to_quat"
    intrinsic = _parse_order(fn, order)
    degrees = check_flag(fn, "degrees", degrees)
    axes = float_input(fn, "axes", axes, (3, 3))
    angles = float_input(fn, "angles", angles, (3,))
    axes, angles = broadcast_batch(fn, ("axes", "angles"), (axes, angles), (2, 1))
    axes, angles = common_float(axes, angles)
    dtype = axes.dtype
    angles = angles.astype(compute_dtype(dtype))
    if degrees:
        angles = jnp.deg2rad(angles)
    r = _unit_axes(fn, axes, dtype)
    s, c = sincos(0.5 * angles)
    qs = [jnp.concatenate([c[..., n, None], s[..., n, None] * r[..., n, :]], -1) for n in range(3)]
    if intrinsic:
        q = _hamilton(_hamilton(qs[0], qs[1]), qs[2])
    else:
        q = _hamilton(_hamilton(qs[2], qs[1]), qs[0])
    return _canonical(q).astype(dtype)


def quat_to_davenport(
    q: RealArrayLike,
    axes: RealArrayLike,
    *,
    order: str = "extrinsic",
    degrees: Flag = False,
) -> Float[Array, "*batch 3"]:
    r"""Davenport angles of quaternions `(w, x, y, z)` about three given axes.

    The inverse of [`jaxrot.davenport_to_quat`][]:
    `davenport_to_quat(axes, quat_to_davenport(q, axes)) == quat_canonicalize(q / |q|)`,
    and with coordinate axes it is [`jaxrot.quat_to_euler`][] (`quat_to_davenport(q,
    eye(3)[[i, j, k]]) == quat_to_euler(q, "ijk")`, intrinsic `"IJK"`). As SciPy's
    `Rotation.as_davenport(axes, order)`: with $n_1, n_3$ the first and third axes
    (swapped for the intrinsic order) and
    $\lambda = \operatorname{atan2}(n_3 \cdot (n_1 \times n_2),\ n_3 \cdot n_1)$,
    the first and third angles lie in $(-\pi, \pi]$ and the middle one in
    $[-\lambda, \pi - \lambda]$ for $\lambda \ge 0$, in $[-\pi - \lambda, -\lambda]$
    for $\lambda < 0$ (Tait–Bryan axes: $|\lambda| = \pi/2$, $[-\pi/2, \pi/2]$; proper
    Euler axes: $\lambda = 0$, $[0, \pi]$). Where $n_3 = \pm n_1$ the triple product
    $n_3 \cdot (n_1 \times n_2)$, 0 in exact arithmetic, is taken as 0 within
    $4\varepsilon$, so the range is $[0, \pi]$ ($n_3 = n_1$) or $[-\pi, 0]$
    ($n_3 = -n_1$) and not one chosen by the sign of a rounding error (SciPy's).

    At gimbal lock (the middle angle within 10 ulp of the ends of its range, where the
    first and third axes align), as [`jaxrot.quat_to_euler`][] and SciPy, **the third
    angle is set to 0** and the first carries the rotation about the locked axis, so the
    angles still reproduce the rotation; no warning (`jaxrot.euler_is_gimbal_locked` on
    Euler angles, or the middle angle, tells where).

    Algorithm: Bernardes & Viollet 2022, "Quaternion to Euler angles conversion: a direct,
    general and computationally efficient method", in its general form for any axes: `q`
    is first rotated by $\lambda$ about $n_2$, which turns the axes into a proper Euler
    sequence (as SciPy, whose sign flip of $n_2$ for $\lambda < 0$ this follows); then the
    same safe `atan2`/`hypot` steps as `quat_to_euler`, so gradients stay finite at lock.
    Axes as in `davenport_to_quat`: any finite non-zero length; consecutive axes not
    orthogonal, or a zero, infinite or NaN axis, give NaN, as does the zero quaternion.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`; need not be unit.
    - `axes`: three axes per rotation, as rows, shape `(..., 3, 3)`; its batch broadcasts
      against that of `q`.
    - `order`: `"extrinsic"` (or `"e"`) or `"intrinsic"` (or `"i"`).
    - `degrees`: whether to return degrees.

    **Returns:**

    Angles in the order of the axes, shape `(..., 3)`.
    """
    fn = "quat_to_davenport"
    intrinsic = _parse_order(fn, order)
    degrees = check_flag(fn, "degrees", degrees)
    q = float_input(fn, "q", q, (4,))
    axes = float_input(fn, "axes", axes, (3, 3))
    q, axes = broadcast_batch(fn, ("q", "axes"), (q, axes), (1, 2))
    q, axes = common_float(q, axes)
    dtype = q.dtype
    q = _normalize(q.astype(compute_dtype(dtype)))
    r = _unit_axes(fn, axes, dtype)
    n1, n2, n3 = r[..., 0, :], r[..., 1, :], r[..., 2, :]
    if intrinsic:
        # An intrinsic sequence is the reversed extrinsic one.
        n1, n3 = n3, n1
    n12 = _cross(n1, n2)
    # n3 . (n1 x n2) is 0 for n3 = +-n1, but rounds to +-eps: taken as 0 within 4 eps, so
    # that such axes get the proper-Euler range ([0, pi], or [-pi, 0] for n3 = -n1) rather
    # than one picked by the sign of a rounding error.
    sin_lam = _dot(n3, n12)
    sin_lam = jnp.where(jnp.abs(sin_lam) <= 4.0 * eps(dtype), 0.0, sin_lam)
    lam = safe_atan2(sin_lam, _dot(n3, n1))
    # For lambda < 0 the same angles about -n2 (the middle angle changes sign below).
    flip = lam < 0
    sgn = jnp.where(flip, -1.0, 1.0)
    n2, n12, lam = n2 * sgn[..., None], n12 * sgn[..., None], lam * sgn
    # q's vector part in the frame (n1, n2, n1 x n2), then q turned by lambda about n2,
    # (cos(lambda/2), sin(lambda/2) n2) q, written out in that frame: with c, s the cosine
    # and sine of lambda/2, and (n1 x n2) x n2 = -n1,
    # (a, b, c, d) = (c w - s p2, c p1 + s p3, c p2 + s w, c p3 - s p1). For Tait-Bryan
    # axes (lambda = pi/2) this is quat_to_euler's 45-degree turn.
    w, v = q[..., 0], q[..., 1:]
    p1, p2, p3 = _dot(v, n1), _dot(v, n2), _dot(v, n12)
    sl, cl = sincos(0.5 * lam)
    a, b = cl * w - sl * p2, cl * p1 + sl * p3
    c, d = cl * p2 + sl * w, cl * p3 - sl * p1
    first, mid, third = _proper_angles(a, b, c, d, intrinsic, dtype)
    mid = (mid - lam) * sgn
    first, third = wrap_angle(first), wrap_angle(third)
    out = stack([third, mid, first] if intrinsic else [first, mid, third], -1)
    return (jnp.rad2deg(out) if degrees else out).astype(dtype)
