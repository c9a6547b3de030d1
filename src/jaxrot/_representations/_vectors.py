"""Rotations built from directions: the shortest arc taking one direction to another."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import RealArrayLike, broadcast_batch, common_float, float_input
from .._numerics._safe import (
    guarded,
    nan_without_direction,
    safe_atan2,
    safe_sqrt,
    scale_for_squares,
)
from .._numerics._tolerances import compute_dtype
from .._numerics._trig import sincos
from ._quaternion import _canonical, _normalize


def _unit_rows(x):
    """x / |x| (last axis 3), scaled by a power of two before squaring; zero, infinite
    and NaN rows give NaN."""
    u, n2, _, _ = scale_for_squares(x)
    n = nan_without_direction(n2, jnp.sqrt(n2))
    return tuple(c / n for c in u)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _perpendicular(u):
    """A unit vector perpendicular to the unit vector u: u x e_k / |u x e_k|, e_k the
    coordinate axis of the smallest |u_k| (the first on ties), so |u x e_k|^2 =
    1 - u_k^2 >= 2/3."""
    x, y, z = u
    ax, ay, az = jnp.abs(x), jnp.abs(y), jnp.abs(z)
    zero = jnp.zeros_like(x)
    k0 = (ax <= ay) & (ax <= az)
    k1 = ~k0 & (ay <= az)
    # u x e_0 = (0, z, -y), u x e_1 = (-z, 0, x), u x e_2 = (y, -x, 0).
    p = (
        jnp.where(k0, zero, jnp.where(k1, -z, y)),
        jnp.where(k0, z, jnp.where(k1, zero, -x)),
        jnp.where(k0, -y, jnp.where(k1, x, zero)),
    )
    n = jnp.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    return tuple(c / n for c in p)


def quat_shortest_arc(u: RealArrayLike, v: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The canonical quaternion of the smallest rotation taking direction `u` to `v`.

    With $\hat u = u / |u|$, $\hat v = v / |v|$ and the angle between them
    $\theta = \operatorname{atan2}(|\hat u \times \hat v|, \hat u \cdot \hat v) \in [0, \pi]$:

    $$q \propto \big(1 + \hat u \cdot \hat v,\ \hat u \times \hat v\big), \qquad
    q = \Big(\cos\tfrac\theta2,\ \sin\tfrac\theta2\, \frac{\hat u \times \hat v}
    {|\hat u \times \hat v|}\Big),$$

    so `quat_rotate(q, u) == |u| / |v| * v` and the angle of `q` is $\theta$. Computed
    stably: the angle from `atan2` (accurate at every angle, with no cancellation in
    $1 + \hat u \cdot \hat v$); for $\hat u \cdot \hat v > 0$ the vector part is
    $\hat u \times \hat v / (2\cos\frac\theta2)$, smooth through parallel directions
    ($u \parallel v$ gives the identity, with finite derivatives there and near it), and
    otherwise $\sin\frac\theta2$ times the normalised cross product, whose direction is
    as accurate as the data allow (its condition number grows as $1 / \sin\theta$ near
    antiparallel directions). The cross product is taken as
    $\hat u \times (\hat u + \hat v)$, equal to $\hat u \times \hat v$ but
    perpendicular to $\hat u$ to rounding even where $\hat u + \hat v$ is of rounding
    size, so that $u$ goes to $v$ there too. Antiparallel input
    ($\hat u \times (\hat u + \hat v)$ exactly 0 and $\hat u \cdot \hat v \le 0$, e.g.
    $v = -2u$): the half-turn $(0, a)$ about
    $a = \hat u \times e_k / |\hat u \times e_k|$, $e_k$ the coordinate axis of the
    smallest $|\hat u_k|$ (the first on ties), canonicalised (first non-zero component of
    $a$ positive); e.g. $u = e_x$, $v = -e_x$ gives the half-turn about $e_z$. Any finite
    non-zero lengths work (scaled by powers of two before squaring); a zero, infinite or
    NaN `u` or `v` gives NaN. For a single pair this is SciPy's
    `Rotation.align_vectors(v, u)`, the shortest rotation.

    **Arguments:**

    - `u`: directions to rotate from, shape `(..., 3)`.
    - `v`: directions to rotate to, shape `(..., 3)`, broadcasting against `u`.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    fn = "quat_shortest_arc"
    u = float_input(fn, "u", u, (3,))
    v = float_input(fn, "v", v, (3,))
    u, v = broadcast_batch(fn, ("u", "v"), (u, v), (1, 1))
    u, v = common_float(u, v)
    dtype = u.dtype
    u, v = u.astype(compute_dtype(dtype)), v.astype(compute_dtype(dtype))
    uh, vh = _unit_rows(u), _unit_rows(v)
    # u x v as u x (u + v): the same vector, but perpendicular to u to rounding also where
    # u + v is of rounding size (there u x v rounds to a direction that is not).
    cr = _cross(uh, tuple(a + b for a, b in zip(uh, vh, strict=True)))
    c = uh[0] * vh[0] + uh[1] * vh[1] + uh[2] * vh[2]
    # |u x v| = sin(theta) ranges down to 0: scaled by a power of two before squaring.
    cu, cr2, _, p_inv = scale_for_squares(stack(cr, -1))
    n = safe_sqrt(cr2)
    sh, ch = sincos(0.5 * safe_atan2(n * p_inv, c))
    near = c > 0
    # cos(theta/2) > 0.7 where near; sin(theta/2) / |u x v| where not (and u x v != 0).
    k_near = guarded(near, lambda ch: 0.5 / ch, ch, 0.0)
    ok = cr2 > 0
    k_far = guarded(ok, lambda n: sh / n, n, 0.0)
    anti = ~near & (cr2 == 0)
    perp = _perpendicular(uh)
    vec = [
        jnp.where(near, k_near * a, jnp.where(anti, e, k_far * b))
        for a, b, e in zip(cr, cu, perp, strict=True)
    ]
    w = jnp.where(anti, 0.0, ch)
    return _canonical(_normalize(stack([w, *vec], -1))).astype(dtype)
