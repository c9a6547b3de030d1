"""Rotations and reflections of the plane, SO(2) and O(2), and their link to complex numbers."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float

from .._numerics._arrays import stack
from .._numerics._checks import (
    ComplexArrayLike,
    Flag,
    RealArrayLike,
    check_flag,
    float_input,
    radians_input,
)
from .._numerics._tolerances import compute_dtype
from .._numerics._trig import atan2, sincos


def _mat2(a, b, c, d):
    return stack([stack([a, b], -1), stack([c, d], -1)], -2)


def so2_matrix(alpha: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 2 2"]:
    r"""The plane rotation $R_\alpha$ (counter-clockwise by `alpha`, active: $x' = R_\alpha x$).

    $$R_\alpha = \begin{bmatrix} \cos\alpha & -\sin\alpha \\ \sin\alpha & \cos\alpha \end{bmatrix},
    \qquad R_\alpha^{-1} = R_\alpha^T = R_{-\alpha}, \qquad R_{90^\circ} e_1 = e_2.$$

    **Arguments:**

    - `alpha`: angles in radians (in degrees if `degrees`), shape `(...)`.
    - `degrees`: whether `alpha` is in degrees.

    **Returns:**

    Matrices, shape `(..., 2, 2)`.
    """
    alpha = radians_input("so2_matrix", "alpha", alpha, degrees=degrees)
    s, c = sincos(alpha)
    return _mat2(c, -s, s, c)


def so2_angle(R: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch"]:
    r"""The angle of a plane rotation: `so2_angle(so2_matrix(a)) == a` for $a \in (-\pi, \pi]$.

    $$\alpha = \operatorname{atan2}(R_{21}, R_{11}).$$

    **Arguments:**

    - `R`: rotation matrices, shape `(..., 2, 2)`.
    - `degrees`: whether to return degrees, in $(-180, 180]$:
      `so2_angle(R, degrees=True) == so2_angle(R) * 180 / pi`.

    **Returns:**

    Angles in $(-\pi, \pi]$, shape `(...)`.
    """
    degrees = check_flag("so2_angle", "degrees", degrees)
    R = float_input("so2_angle", "R", R, (2, 2))
    a = atan2(R[..., 1, 0], R[..., 0, 0])
    # atan2(-0.0, -1) is -pi; the documented range is (-pi, pi]. Shift by 2 pi rather than
    # replace by the constant pi, so that the derivative (1 along so2_matrix) survives.
    a = a + jnp.where(a == -jnp.pi, 2 * jnp.pi, 0.0).astype(a.dtype)
    return jnp.rad2deg(a) if degrees else a


def so2_reflection(alpha: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 2 2"]:
    r"""The plane reflection $T_\alpha$: orthogonal, but $\det T_\alpha = -1$.

    $$T_\alpha = \begin{bmatrix} \cos\alpha & \sin\alpha \\ \sin\alpha & -\cos\alpha \end{bmatrix}
    = R_\alpha \operatorname{diag}(1, -1),$$

    the reflection across the line at angle $\alpha/2$; $T_\alpha^2 = I$.

    **Arguments:**

    - `alpha`: angles in radians (in degrees if `degrees`), shape `(...)`.
    - `degrees`: whether `alpha` is in degrees.

    **Returns:**

    Matrices, shape `(..., 2, 2)`.
    """
    alpha = radians_input("so2_reflection", "alpha", alpha, degrees=degrees)
    s, c = sincos(alpha)
    return _mat2(c, s, s, -c)


def so2_from_complex(z: ComplexArrayLike) -> Float[Array, "*batch 2 2"]:
    r"""The matrix of multiplication by $z = a + ib$: $aI + S_b$.

    $$z w \leftrightarrow (aI + S_b) \begin{bmatrix} c \\ d \end{bmatrix}
    = \begin{bmatrix} a & -b \\ b & a \end{bmatrix} \begin{bmatrix} c \\ d \end{bmatrix}
    \quad (w = c + id).$$

    For $|z| = 1$ this is the rotation $R_{\arg z}$; otherwise a rotation times $|z|$.

    **Arguments:**

    - `z`: complex numbers (real input is taken as `a + 0i`), shape `(...)`.

    **Returns:**

    Real matrices, shape `(..., 2, 2)`; complex64 gives float32, complex128 float64.
    """
    z = jnp.asarray(z)
    if not jnp.issubdtype(z.dtype, jnp.complexfloating):
        z = float_input("so2_from_complex", "z", z)
        a, b = z, jnp.zeros_like(z)
    else:
        a, b = jnp.real(z), jnp.imag(z)
    return _mat2(a, -b, b, a)


def so2_to_complex(R: RealArrayLike) -> Complex[Array, "*batch"]:
    r"""The complex number $a + ib$ of a matrix $aI + S_b$: $R_{11} + i R_{21}$.

    `so2_to_complex(so2_matrix(t)) == exp(i t)`; the inverse of [`jaxrot.so2_from_complex`][].

    **Arguments:**

    - `R`: matrices, shape `(..., 2, 2)`.

    **Returns:**

    Complex numbers, shape `(...)` (complex64 from float32, complex128 from float64;
    float16 and bfloat16 give complex64, as there is no half-precision complex type).
    """
    R = float_input("so2_to_complex", "R", R, (2, 2))
    R = R.astype(compute_dtype(R.dtype))
    return jax.lax.complex(R[..., 0, 0], R[..., 1, 0])
