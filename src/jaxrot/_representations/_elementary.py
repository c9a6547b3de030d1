"""The elementary rotations R1, R2, R3 about the coordinate axes."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._numerics._arrays import stack
from .._numerics._checks import Flag, RealArrayLike, radians_input
from .._numerics._trig import sincos


def axis_rotation(axis: int, c, s):
    """The rotation about coordinate axis `axis` (0, 1, 2) with cosine `c` and sine `s`."""
    o, z = jnp.ones_like(c), jnp.zeros_like(c)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return stack([stack(r, -1) for r in rows], -2)


def axis_rotation_entries(axis: int, c, s) -> list:
    """The entries of `axis_rotation(axis, c, s)` as a nested 3x3 list, with the constant
    entries as the Python ints 0 and 1, so that products can skip them at trace time."""
    i, j = (axis + 1) % 3, (axis + 2) % 3
    rows = [[0, 0, 0], [0, 0, 0], [0, 0, 0]]
    rows[axis][axis] = 1
    rows[i][i], rows[i][j] = c, -s
    rows[j][i], rows[j][j] = s, c
    return rows


def _elementary(fn: str, axis: int, angle, degrees):
    angle = radians_input(fn, "angle", angle, degrees=degrees)
    s, c = sincos(angle)
    return axis_rotation(axis, c, s)


def rx(angle: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""The elementary rotation $R_1(\omega)$ about the x axis (active, counter-clockwise).

    $$R_1(\omega) = \begin{bmatrix} 1 & 0 & 0 \\ 0 & c_\omega & -s_\omega \\
    0 & s_\omega & c_\omega \end{bmatrix}, \qquad R_1(\omega)^T = R_1(-\omega),
    \qquad R_1(\omega) e_2 = (0, c_\omega, s_\omega).$$

    **Arguments:**

    - `angle`: $\omega$, shape `(...)`.
    - `degrees`: whether `angle` is in degrees.

    **Returns:**

    Matrices, shape `(..., 3, 3)`.
    """
    return _elementary("rx", 0, angle, degrees)


def ry(angle: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""The elementary rotation $R_2(\varphi)$ about the y axis (active, counter-clockwise).

    $$R_2(\varphi) = \begin{bmatrix} c_\varphi & 0 & s_\varphi \\ 0 & 1 & 0 \\
    -s_\varphi & 0 & c_\varphi \end{bmatrix}, \qquad R_2(\varphi)^T = R_2(-\varphi),
    \qquad R_2(\varphi) e_3 = (s_\varphi, 0, c_\varphi).$$

    Note the sign pattern: the $-\sin$ sits in the bottom row, so that z turns towards x.

    **Arguments:**

    - `angle`: $\varphi$, shape `(...)`.
    - `degrees`: whether `angle` is in degrees.

    **Returns:**

    Matrices, shape `(..., 3, 3)`.
    """
    return _elementary("ry", 1, angle, degrees)


def rz(angle: RealArrayLike, *, degrees: Flag = False) -> Float[Array, "*batch 3 3"]:
    r"""The elementary rotation $R_3(\kappa)$ about the z axis (active, counter-clockwise).

    $$R_3(\kappa) = \begin{bmatrix} c_\kappa & -s_\kappa & 0 \\ s_\kappa & c_\kappa & 0 \\
    0 & 0 & 1 \end{bmatrix}, \qquad R_3(\kappa)^T = R_3(-\kappa),
    \qquad R_3(\kappa) e_1 = (c_\kappa, s_\kappa, 0).$$

    **Arguments:**

    - `angle`: $\kappa$, shape `(...)`.
    - `degrees`: whether `angle` is in degrees.

    **Returns:**

    Matrices, shape `(..., 3, 3)`.
    """
    return _elementary("rz", 2, angle, degrees)
