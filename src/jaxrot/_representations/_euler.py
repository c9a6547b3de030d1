"""Euler and Cardan (Tait–Bryan) angles, in all 24 conventions."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._numerics._arrays import stack
from .._numerics._checks import (
    Flag,
    RealArrayLike,
    Tolerance,
    check_flag,
    check_tolerance,
    float_input,
    radians_input,
)
from .._numerics._safe import masked_atan2, safe_atan2, safe_sqrt, wrap_angle
from .._numerics._tolerances import default_atol, eps
from .._numerics._trig import cos, sin, sincos
from ._elementary import axis_rotation_entries
from ._quaternion import _canonical, _hamilton, _normalize, matrix_to_quat

_AXIS_SEQUENCES = (
    "xyz", "xzy", "yxz", "yzx", "zxy", "zyx",  # Tait–Bryan (Cardan)
    "xyx", "xzx", "yxy", "yzy", "zxz", "zyz",  # proper Euler
)  # fmt: skip
#: All 24 conventions: lowercase extrinsic (fixed axes), uppercase intrinsic (rotating axes).
EULER_SEQUENCES = _AXIS_SEQUENCES + tuple(s.upper() for s in _AXIS_SEQUENCES)


def parse_seq(fn: str, seq) -> tuple[tuple[int, int, int], bool]:
    """`"xyz"` -> ((0, 1, 2), intrinsic=False); a trace-time ValueError for anything else."""
    if not isinstance(seq, str) or seq not in EULER_SEQUENCES:
        raise ValueError(
            f"{fn}: argument `seq` must be one of the 24 Euler conventions "
            f"{', '.join(_AXIS_SEQUENCES)} (lowercase: extrinsic, fixed axes) or the same "
            f"in uppercase (intrinsic, rotating axes), got {seq!r}"
        )
    return tuple("xyz".index(ch) for ch in seq.lower()), seq.isupper()


def _entries_product(A: list, B: list) -> list:
    """The product of two 3x3 matrices given as nested lists of arrays and the Python ints
    0 and 1 (see `axis_rotation_entries`); products with 0 and 1 are done at trace time."""

    def times(x, y):
        if isinstance(x, int) and x == 0 or isinstance(y, int) and y == 0:
            return 0
        if isinstance(x, int) and x == 1:
            return y
        if isinstance(y, int) and y == 1:
            return x
        return x * y

    def plus(x, y):
        if isinstance(x, int) and x == 0:
            return y
        if isinstance(y, int) and y == 0:
            return x
        return x + y

    out = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]
    for r in range(3):
        for col in range(3):
            for k in range(3):
                out[r][col] = plus(out[r][col], times(A[r][k], B[k][col]))
    return out


def euler_to_matrix(
    angles: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 3 3"]:
    r"""The rotation matrix of Euler angles, in any of the 24 conventions.

    Letters as in SciPy; the angles come in the order of the letters. Lowercase means
    fixed (extrinsic) axes, uppercase rotating (intrinsic) axes:

    $$\texttt{euler\_to\_matrix}([\omega, \varphi, \kappa], \texttt{"xyz"})
    = R_3(\kappa) R_2(\varphi) R_1(\omega) = R(\omega, \varphi, \kappa),$$
    $$\texttt{euler\_to\_matrix}([\omega, \varphi, \kappa], \texttt{"XYZ"})
    = R_1(\omega) R_2(\varphi) R_3(\kappa).$$

    In general `euler_to_matrix(a, "ijk") == R_k(a[2]) @ R_j(a[1]) @ R_i(a[0])` and
    `euler_to_matrix(a, "IJK") == R_i(a[0]) @ R_j(a[1]) @ R_k(a[2])`, with `R_x = rx` etc.
    Classical Euler angles about the 3rd and 1st axes, $R_3(\gamma) R_1(\beta) R_3(\alpha)$,
    are `euler_to_matrix([α, β, γ], "zxz")`.

    **Arguments:**

    - `angles`: three angles per rotation, shape `(..., 3)`.
    - `seq`: one of `"xyz"`, `"xzy"`, `"yxz"`, `"yzx"`, `"zxy"`, `"zyx"` (Tait–Bryan) or
      `"xyx"`, `"xzx"`, `"yxy"`, `"yzy"`, `"zxz"`, `"zyz"` (proper Euler), lowercase for
      extrinsic, uppercase for intrinsic.
    - `degrees`: whether `angles` are in degrees.

    **Returns:**

    Rotation matrices, shape `(..., 3, 3)`.
    """
    axes, intrinsic = parse_seq("euler_to_matrix", seq)
    angles = radians_input("euler_to_matrix", "angles", angles, (3,), degrees=degrees)
    s, c = sincos(angles)
    # The product of the three elementary rotations, entry by entry with the zeros and ones
    # dropped at trace time (12 multiplications, no batched 3x3 matmuls).
    Rs = [axis_rotation_entries(ax, c[..., n], s[..., n]) for n, ax in enumerate(axes)]
    if intrinsic:
        M = _entries_product(_entries_product(Rs[0], Rs[1]), Rs[2])
    else:
        M = _entries_product(_entries_product(Rs[2], Rs[1]), Rs[0])
    zero = jnp.zeros_like(c[..., 0])
    return stack([stack([zero + e if isinstance(e, int) else e for e in row], -1) for row in M], -2)


def _axis_quat(axis: int, half):
    s, c = sincos(half)
    z = jnp.zeros_like(c)
    parts = [c, z, z, z]
    parts[axis + 1] = s
    return stack(parts, -1)


def euler_to_quat(
    angles: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 4"]:
    r"""The canonical quaternion `(w, x, y, z)` of Euler angles, in any of the 24 conventions.

    With $q_i(\theta) = (\cos\frac\theta2, \sin\frac\theta2 e_i)$ the elementary quaternions:
    `euler_to_quat(a, "ijk") = q_k(a[2]) q_j(a[1]) q_i(a[0])` (extrinsic) and
    `euler_to_quat(a, "IJK") = q_i(a[0]) q_j(a[1]) q_k(a[2])` (intrinsic), canonicalised,
    so that `quat_to_matrix(euler_to_quat(a, seq)) == euler_to_matrix(a, seq)`.

    **Arguments:**

    - `angles`: three angles per rotation, shape `(..., 3)`.
    - `seq`: one of the 24 conventions (see [`jaxrot.euler_to_matrix`][]).
    - `degrees`: whether `angles` are in degrees.

    **Returns:**

    Canonical unit quaternions, shape `(..., 4)`.
    """
    axes, intrinsic = parse_seq("euler_to_quat", seq)
    angles = radians_input("euler_to_quat", "angles", angles, (3,), degrees=degrees)
    qs = [_axis_quat(ax, 0.5 * angles[..., n]) for n, ax in enumerate(axes)]
    if intrinsic:
        q = _hamilton(_hamilton(qs[0], qs[1]), qs[2])
    else:
        q = _hamilton(_hamilton(qs[2], qs[1]), qs[0])
    return _canonical(q)


def _lock_tolerance(dtype) -> float:
    # The lock branch drops the (meaningless) split between the outer angles, which costs
    # an error of the size of the distance to lock; 10 ulp keeps that at rounding level,
    # while the general branch is accurate (if ill-conditioned in the angles) above it.
    return 10.0 * eps(dtype)


def quat_to_euler(
    q: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 3"]:
    r"""Euler angles of quaternions `(w, x, y, z)`, in any of the 24 conventions.

    `euler_to_quat(quat_to_euler(q, seq), seq) == ±q / |q|`. Ranges: the first and third
    angles lie in $(-\pi, \pi]$, the middle one in $[-\pi/2, \pi/2]$ for Tait–Bryan
    sequences and in $[0, \pi]$ for proper Euler sequences.

    At gimbal lock (middle angle $\pm\pi/2$, or $0$ / $\pi$ for proper sequences, to within
    10 ulp) only the sum or difference of the outer angles is defined. Then, as in SciPy,
    **the third angle is set to 0** and the first carries the whole rotation about the
    locked axis, so the angles still reproduce the rotation to rounding error.

    Algorithm: Bernardes & Viollet 2022, "Quaternion to Euler angles conversion: a direct,
    general and computationally efficient method" (the one SciPy uses), with safe
    `atan2`/`hypot` so that gradients stay finite at lock.

    **Arguments:**

    - `q`: quaternions `(w, x, y, z)`, shape `(..., 4)`; need not be unit. The zero
      quaternion gives NaN.
    - `seq`: one of the 24 conventions (see [`jaxrot.euler_to_matrix`][]).
    - `degrees`: whether to return degrees.

    **Returns:**

    Angles in the order of the letters of `seq`, shape `(..., 3)`.
    """
    axes, intrinsic = parse_seq("quat_to_euler", seq)
    degrees = check_flag("quat_to_euler", "degrees", degrees)
    q = _normalize(float_input("quat_to_euler", "q", q, (4,)))
    return _euler_from_unit_quat(q, axes, intrinsic, degrees)


def _euler_from_unit_quat(q, axes, intrinsic: bool, degrees: Flag):
    """Bernardes & Viollet 2022 on a unit quaternion (no checks)."""
    i, j, k = axes
    if intrinsic:
        # An intrinsic sequence is the reversed extrinsic one.
        i, k = k, i
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # Levi-Civita symbol of (i, j, k)
    w, qi, qj, qk = q[..., 0], q[..., i + 1], q[..., j + 1], q[..., k + 1] * sign
    if proper:
        a, b, c, d = w, qi, qj, qk
    else:
        # Rotating the quaternion by 45 degrees about j turns Tait–Bryan into proper Euler.
        a, b, c, d = w - qj, qi + qk, qj + w, qk - qi
    first, mid, third = _proper_angles(a, b, c, d, intrinsic, q.dtype)
    if not proper:
        third = third * sign
        mid = mid - 0.5 * jnp.pi
    first, third = wrap_angle(first), wrap_angle(third)
    out = stack([third, mid, first] if intrinsic else [first, mid, third], -1)
    return jnp.rad2deg(out) if degrees else out


def _proper_angles(a, b, c, d, intrinsic: bool, dtype):
    """(first, middle, third), unwrapped, of the proper sequence whose (rotated) quaternion
    components are (a, b, c, d) (Bernardes & Viollet 2022): first and third in the order
    of the extrinsic sequence (the reversed one where `intrinsic`), middle in [0, pi]. At
    lock (middle within 10 ulp of 0 or pi) the angle that is third in the output order of
    the letters is 0. Shared with the Davenport angles."""
    # hypot with a zero gradient at 0 (safe_sqrt is safe_norm of the pair, without
    # stacking the pair into an array that XLA:CPU would reduce in a separate kernel).
    n_ab = safe_sqrt(a * a + b * b)
    n_cd = safe_sqrt(c * c + d * d)
    mid = 2.0 * safe_atan2(n_cd, n_ab)
    tol = _lock_tolerance(dtype)
    lock0 = mid <= tol
    lock_pi = mid >= jnp.pi - tol
    # At lock one of the pairs is (0, 0), where atan2 has no gradient; it is unused there.
    half_sum = masked_atan2(b, a, lock_pi)
    half_diff = masked_atan2(d, c, lock0)
    first = half_sum - half_diff
    third = half_sum + half_diff
    # At lock, keep the "third angle is 0" convention in the output order of the letters.
    if intrinsic:
        locked = jnp.where(lock0, 2.0 * half_sum, 2.0 * half_diff)
        first = jnp.where(lock0 | lock_pi, 0.0, first)
        third = jnp.where(lock0 | lock_pi, locked, third)
    else:
        locked = jnp.where(lock0, 2.0 * half_sum, -2.0 * half_diff)
        first = jnp.where(lock0 | lock_pi, locked, first)
        third = jnp.where(lock0 | lock_pi, 0.0, third)
    return first, mid, third


def matrix_to_euler(
    R: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 3"]:
    r"""Euler angles of rotation matrices, in any of the 24 conventions.

    `euler_to_matrix(matrix_to_euler(R, seq), seq) == R` for every $R \in SO(3)$, including
    at gimbal lock, where the third angle is set to 0 (see [`jaxrot.quat_to_euler`][]).
    Ranges: first and third angles in $(-\pi, \pi]$, middle in $[-\pi/2, \pi/2]$
    (Tait–Bryan) or $[0, \pi]$ (proper Euler).

    Computed as `quat_to_euler(matrix_to_quat(R), seq)`: Shepperd 1978, then
    Bernardes & Viollet 2022.

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 3, 3)`.
    - `seq`: one of the 24 conventions (see [`jaxrot.euler_to_matrix`][]).
    - `degrees`: whether to return degrees.

    **Returns:**

    Angles in the order of the letters of `seq`, shape `(..., 3)`.
    """
    axes, intrinsic = parse_seq("matrix_to_euler", seq)
    degrees = check_flag("matrix_to_euler", "degrees", degrees)
    R = float_input("matrix_to_euler", "R", R, (3, 3))
    # matrix_to_quat is already unit (or NaN): no second normalisation.
    return _euler_from_unit_quat(matrix_to_quat(R), axes, intrinsic, degrees)


def euler_variants(
    angles: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 4 3 3"]:
    r"""The four matrices for one set of angles: fixed or rotating axes, times
    rotating the object or the reference frame.

    For `seq = "xyz"` and angles $(\omega, \varphi, \kappa)$, in this order:

    - `[..., 0, :, :]` $= R(\omega, \varphi, \kappa) = R_3(\kappa) R_2(\varphi) R_1(\omega)$:
      fixed axes, object rotated; `euler_to_matrix(a, "xyz")`.
    - `[..., 1, :, :]` $= R(-\omega, -\varphi, -\kappa)
      = R_3^T(\kappa) R_2^T(\varphi) R_1^T(\omega)$:
      fixed axes, reference frame rotated; `euler_to_matrix(-a, "xyz")`.
    - `[..., 2, :, :]` $= R^T(\omega, \varphi, \kappa) = R_1(-\omega) R_2(-\varphi) R_3(-\kappa)$:
      rotating axes, reference frame rotated; `euler_to_matrix(-a, "XYZ")`.
    - `[..., 3, :, :]` $= R^T(-\omega, -\varphi, -\kappa) = R_1(\omega) R_2(\varphi) R_3(\kappa)$:
      rotating axes, object rotated; `euler_to_matrix(a, "XYZ")`.

    Other sequences likewise. Only the letters of `seq` matter; its case is ignored.

    **Arguments:**

    - `angles`: three angles per rotation, shape `(..., 3)`.
    - `seq`: one of the 12 axis sequences, either case.
    - `degrees`: whether `angles` are in degrees.

    **Returns:**

    Matrices, shape `(..., 4, 3, 3)`.
    """
    parse_seq("euler_variants", seq)
    angles = radians_input("euler_variants", "angles", angles, (3,), degrees=degrees)
    lower = seq.lower()
    R = euler_to_matrix(angles, lower)
    Rneg = euler_to_matrix(-angles, lower)
    return stack([R, Rneg, jnp.swapaxes(R, -1, -2), jnp.swapaxes(Rneg, -1, -2)], -3)


def small_angle_matrix(
    angles: RealArrayLike, seq: str = "xyz", *, degrees: Flag = False
) -> Float[Array, "*batch 3 3"]:
    r"""The first-order (small-angle) rotation matrix $I + S_{(\omega, \varphi, \kappa)}$.

    $$R(\omega, \varphi, \kappa) \approx \begin{bmatrix} 1 & -\kappa & \varphi \\
    \kappa & 1 & -\omega \\ -\varphi & \omega & 1 \end{bmatrix}
    = I + S_{(\omega, \varphi, \kappa)},$$

    from $\sin\alpha \approx \alpha$, $\cos\alpha \approx 1$, $\sin\alpha\sin\beta \approx 0$;
    the error against `euler_to_matrix(angles, seq)` is second order in the angles. For
    another `seq` the angle about each axis is summed (e.g. `"zxz"` gives
    $I + S_{(\beta, 0, \alpha + \gamma)}$). The result is not orthogonal.

    **Arguments:**

    - `angles`: three small angles, shape `(..., 3)`.
    - `seq`: one of the 24 conventions (to first order, extrinsic and intrinsic agree).
    - `degrees`: whether `angles` are in degrees.

    **Returns:**

    Matrices, shape `(..., 3, 3)`.
    """
    axes, _ = parse_seq("small_angle_matrix", seq)
    angles = radians_input("small_angle_matrix", "angles", angles, (3,), degrees=degrees)
    v = [jnp.zeros_like(angles[..., 0]) for _ in range(3)]
    for n, ax in enumerate(axes):
        v[ax] = v[ax] + angles[..., n]
    x, y, z = v
    o = jnp.ones_like(x)
    return stack([stack([o, -z, y], -1), stack([z, o, -x], -1), stack([-y, x, o], -1)], -2)


def euler_is_gimbal_locked(
    angles: RealArrayLike,
    seq: str = "xyz",
    *,
    atol: Tolerance = None,
    degrees: Flag = False,
) -> Bool[Array, "*batch"]:
    r"""Whether Euler angles sit at gimbal lock, where the first and third axes align.

    Tait–Bryan sequences lock at $\cos\theta_2 = 0$ (middle angle $\pm\pi/2$); proper Euler
    sequences at $\sin\theta_2 = 0$ (middle angle $0$ or $\pi$). The test is
    $|\cos\theta_2| \le$ `atol` or $|\sin\theta_2| \le$ `atol` respectively; there the
    rate matrix $E$ of [`jaxrot.euler_rate_matrix`][] has rank 2.

    **Arguments:**

    - `angles`: three angles per rotation, shape `(..., 3)`.
    - `seq`: one of the 24 conventions.
    - `atol`: tolerance; defaults to `1e-5` for float32 and `1e-10` for float64.
    - `degrees`: whether `angles` are in degrees.

    **Returns:**

    Booleans, shape `(...)`.
    """
    axes, _ = parse_seq("euler_is_gimbal_locked", seq)
    angles = radians_input("euler_is_gimbal_locked", "angles", angles, (3,), degrees=degrees)
    atol = check_tolerance("euler_is_gimbal_locked", "atol", atol)
    atol = default_atol(angles.dtype) if atol is None else atol
    mid = angles[..., 1]
    dist = jnp.abs(sin(mid)) if axes[0] == axes[2] else jnp.abs(cos(mid))
    return dist <= atol
