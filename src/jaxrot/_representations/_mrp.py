"""Modified Rodrigues parameters (MRPs): p = axis tan(angle / 4)."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import RealArrayLike, float_input
from .._numerics._safe import scale_for_squares
from .._numerics._tolerances import compute_dtype
from ._quaternion import _canonical, _normalize, matrix_from_quat_parts, matrix_to_quat


def _mrp_quat_parts(p):
    """(w, x, y, z) of the unit quaternion ((1 - |p|²), 2 p) / (1 + |p|²), not
    canonicalised, in p's compute dtype. Where |p|² would overflow, p is scaled by a power
    of two s first: ((s² - |s p|²), 2 s (s p)) / (s² + |s p|²), the same quaternion."""
    u, n2, s, _ = scale_for_squares(p.astype(compute_dtype(p.dtype)), small=False)
    s2 = s * s
    den = s2 + n2
    two_s = 2.0 * s
    return ((s2 - n2) / den, *(two_s * c / den for c in u))


def mrp_to_quat(p: RealArrayLike) -> Float[Array, "*batch 4"]:
    r"""The canonical quaternion `(w, x, y, z)` of modified Rodrigues parameters.

    For $p = \mathbf r \tan(\theta/4)$ (unit axis $\mathbf r$, angle $\theta$):

    $$q = \frac{\big(1 - |p|^2,\ 2p\big)}{1 + |p|^2}
    = \big(\cos\tfrac\theta2,\ \sin\tfrac\theta2\,\mathbf r\big),$$

    then canonicalised ($w \ge 0$, which flips the sign for $|p| > 1$, angles above
    $\pi$). The shadow set $-p / |p|^2$ is the same rotation:
    `mrp_to_quat(-p / |p|²) == mrp_to_quat(p)`; `mrp_to_quat(0)` is the identity and
    $|p| = 1$ a half-turn. The map is a rational function of `p`, so its derivatives are
    finite everywhere (at $|p| = 1$ the canonical sign changes: the derivative is the
    one of the side chosen). Every finite `p` works: where $|p|^2$ would overflow, `p` is
    scaled by a power of two first. Infinite or NaN components give NaN.

    **Arguments:**

    - `p`: modified Rodrigues parameters, shape `(..., 3)`.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    p = float_input("mrp_to_quat", "p", p, (3,))
    return _canonical(stack(_mrp_quat_parts(p), -1)).astype(p.dtype)


def mrp_to_matrix(p: RealArrayLike) -> Float[Array, "*batch 3 3"]:
    r"""The rotation matrix of modified Rodrigues parameters $p = \mathbf r \tan(\theta/4)$.

    `mrp_to_matrix(p) == quat_to_matrix(mrp_to_quat(p))`: the rotation by
    $\theta = 4 \arctan |p|$ about $p / |p|$, with `mrp_to_matrix(0) == I` and
    `mrp_to_matrix(-p / |p|²) == mrp_to_matrix(p)`. Finite derivatives everywhere, and
    every finite `p` works, as in [`jaxrot.mrp_to_quat`][].

    **Arguments:**

    - `p`: modified Rodrigues parameters, shape `(..., 3)`.

    **Returns:**

    Rotation matrices, shape `(..., 3, 3)`.
    """
    p = float_input("mrp_to_matrix", "p", p, (3,))
    w, x, y, z = _mrp_quat_parts(p)
    return matrix_from_quat_parts(w, x, y, z, 2.0).astype(p.dtype)


def _unit_quat_to_mrp(q, dtype):
    """The MRP of a unit quaternion with |p| <= 1 (SciPy's shadow switch), in `dtype`."""
    w = q[..., :1]
    # The shadow set -q_vec / (1 - w) for w < 0; the test is w < 0 as in SciPy, so w = 0
    # (and -0) keeps q_vec as it is. 1 + |w| >= 1: no division by a small number.
    sign = jnp.where(w < 0, -1.0, 1.0)
    return (sign * q[..., 1:] / (1.0 + jnp.abs(w))).astype(dtype)


def quat_to_mrp(q: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""Modified Rodrigues parameters of quaternions `(w, x, y, z)`, with $|p| \le 1$.

    With $q$ normalised:

    $$p = \frac{\mathbf q}{1 + q_0} \ (q_0 \ge 0), \qquad
    p = \frac{-\mathbf q}{1 - q_0} \ (q_0 < 0),$$

    so $p = \mathbf r \tan(\theta/4)$ with the rotation angle $\theta \in [0, \pi]$ and
    $|p| \le 1$ (SciPy's `as_mrp`: the shadow set $-p/|p|^2$ is taken for angles above
    $\pi$); `q` and `-q` give the same `p`, and
    `mrp_to_quat(quat_to_mrp(q)) == quat_canonicalize(q / |q|)` (up to the sign where
    $|q_0|$ is of rounding size: there the two may round a half-turn's $w$ to 0 or not,
    and canonicalise differently). At exactly $q_0 = 0$ (a half-turn) the test $q_0 < 0$
    fails, as in SciPy, and $p = \mathbf q / |q|$, the unit vector as given: `q` and `-q`
    then give $p$ and $-p$, the same half-turn. The denominator is $1 + |q_0| \ge 1$, so
    derivatives are finite everywhere (at $q_0 = 0$ the derivative is the one of the side
    chosen). Any finite non-zero scale of `q` works; the zero quaternion gives NaN, and so
    does one with an infinite (or NaN) component.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`.

    **Returns:**

    Modified Rodrigues parameters, shape `(..., 3)`.
    """
    q = float_input("quat_to_mrp", "q", q, (4,))
    return _unit_quat_to_mrp(_normalize(q.astype(compute_dtype(q.dtype))), q.dtype)


def matrix_to_mrp(R: RealArrayLike) -> Float[Array, "*batch 3"]:
    r"""Modified Rodrigues parameters of rotation matrices, with $|p| \le 1$.

    `matrix_to_mrp(R) == quat_to_mrp(matrix_to_quat(R))`, so
    `mrp_to_matrix(matrix_to_mrp(R)) == R`; the quaternion is canonical ($q_0 \ge 0$),
    so $p = \mathbf q / (1 + q_0)$, and at a half-turn ($q_0 = 0$) $p$ is the unit axis
    with the sign [`jaxrot.matrix_to_quat`][] gives it.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.

    **Returns:**

    Modified Rodrigues parameters, shape `(..., 3)`.
    """
    R = float_input("matrix_to_mrp", "R", R, (3, 3))
    return _unit_quat_to_mrp(matrix_to_quat(R.astype(compute_dtype(R.dtype))), R.dtype)
