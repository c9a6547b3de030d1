"""Rotations built from directions: the shortest arc taking one direction to another."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import RealArrayLike, broadcast_batch, common_float, float_input
from .._numerics._safe import guarded, nan_without_direction, safe_sqrt, scale_for_squares
from .._numerics._tolerances import compute_dtype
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

    With $\hat u = u / |u|$, $\hat v = v / |v|$ and the angle
    $\theta = \angle(\hat u, \hat v) \in [0, \pi]$:

    $$q \propto \big(1 + \hat u \cdot \hat v,\ \hat u \times \hat v\big), \qquad
    q = \big(\cos\tfrac\theta2,\ \sin\tfrac\theta2\, \tfrac{\hat u \times \hat v}
    {|\hat u \times \hat v|}\big),$$

    so `quat_rotate(q, u) == |u| / |v| * v` and the angle of `q` is $\theta$. Computed
    stably through the bisector $s = \hat u + \hat v$ ($|s| = 2\cos\frac\theta2$):
    $q = (|s| / 2,\ \hat u \times s / |s|)$, with no cancellation in $1 + \hat u \cdot
    \hat v$, accurate up to the conditioning of the axis itself (which goes as
    $1 / \sin\theta$ near antiparallel directions); derivatives are finite near and at
    parallel directions ($u = v$ gives the identity). Antiparallel input ($\hat u + \hat v$
    exactly 0): the half-turn $(0, a)$ about
    $a = \hat u \times e_k / |\hat u \times e_k|$, $e_k$ the coordinate axis of the
    smallest $|\hat u_k|$ (the first on ties), canonicalised (first non-zero component
    of $a$ positive); e.g. $u = e_x$, $v = -e_x$ gives the half-turn about $e_z$. Any
    finite non-zero lengths work (scaled by powers of two before squaring); a zero,
    infinite or NaN `u` or `v` gives NaN. For a single pair this is SciPy's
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
    s = stack([a + b for a, b in zip(uh, vh, strict=True)], -1)
    # |s| ranges down to 0: the bisector's direction scaled by a power of two first.
    su, s2, _, p_inv = scale_for_squares(s)
    ok = s2 > 0
    n = safe_sqrt(s2)
    sh = tuple(guarded(ok, lambda m, c=c: c / m, n, 0.0) for c in su)
    w = 0.5 * n * p_inv
    arc = _cross(uh, sh)
    # Antiparallel (s exactly 0, and not NaN): a half-turn about a fixed perpendicular.
    perp = _perpendicular(uh)
    anti = s2 == 0
    vec = [jnp.where(anti, b, a) for a, b in zip(arc, perp, strict=True)]
    q = stack([w, *vec], -1)
    return _canonical(_normalize(q)).astype(dtype)
