"""Conversions to and from other rotation libraries (SciPy, jaxlie).

Both libraries are optional: they are imported when a function here is first called,
and a missing one raises an `ImportError` that says what to install.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Shaped

from .._numerics._checks import float_input
from .._representations._quaternion import (
    quat_canonicalize,
    quat_from_xyzw,
    quat_normalize,
    quat_to_xyzw,
)

if TYPE_CHECKING:  # pragma: no cover
    import jaxlie
    from scipy.spatial.transform import Rotation


def _require(module: str, fn: str, pip_name: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(
            f"jaxrot.{fn} needs the optional package `{pip_name}`, which is not installed: "
            f"`pip install {pip_name}`"
        ) from err


# Array arguments are annotated by container only (lists and tuples too): the function
# checks dtype and shape itself, so that a wrong one gets a message naming the argument.
def to_scipy(q: Shaped[ArrayLike, "..."] | list | tuple) -> Rotation:  # noqa: UP037
    """Convert jaxrot quaternions to a SciPy `Rotation`.

    jaxrot is scalar-first, SciPy's `Rotation.from_quat` is scalar-last by default, so

    $$\\texttt{to\\_scipy}(q).\\texttt{as\\_matrix}() = \\texttt{quat\\_to\\_matrix}(q)$$

    with the same active, column-vector convention on both sides. SciPy is imported
    lazily (it is optional); the data is copied to a float64 NumPy array, so this is not
    traceable under `jit`.

    **Arguments:**

    - `q`: quaternions `[w, x, y, z]`, shape `(..., 4)`, any dtype, any batch shape
      including empty ones such as `(0, 4)`; any finite non-zero norm (SciPy normalises
      them).

    **Returns:**

    A `scipy.spatial.transform.Rotation` with batch shape `(...)` (a single rotation
    for shape `(4,)`).

    **Raises:**

    `ValueError` (naming the first offending index) if a quaternion is zero or not
    finite: a SciPy `Rotation` cannot hold an undefined rotation, unlike a jaxrot array,
    which would carry NaN. This is the one value check, possible because `to_scipy` is
    not traceable anyway.
    """
    transform = _require("scipy.spatial.transform", "to_scipy", "scipy")
    q = float_input("to_scipy", "q", q, (4,))
    # A writable copy: SciPy keeps the array it is given when it needs no normalising
    # (an empty batch), and its Cython code cannot take a read-only NumPy view of a
    # JAX buffer.
    xyzw = np.array(quat_to_xyzw(q), dtype=np.float64, copy=True)
    bad = ~(np.all(np.isfinite(xyzw), axis=-1) & np.any(xyzw != 0, axis=-1))
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(np.atleast_1d(bad))[0])
        where = f" at index {index}" if xyzw.ndim > 1 else ""
        raise ValueError(
            f"to_scipy: argument `q` holds a quaternion that is zero or not finite{where}, "
            f"got {np.atleast_2d(xyzw).reshape(-1, 4)[np.flatnonzero(bad)[0]].tolist()} "
            "(x, y, z, w); a SciPy Rotation cannot represent it"
        )
    return transform.Rotation.from_quat(xyzw)


def from_scipy(rotation: Rotation, *, dtype: Any = None) -> Float[Array, "*batch 4"]:
    """Convert a SciPy `Rotation` to jaxrot quaternions.

    The inverse of [`to_scipy`][jaxrot.to_scipy]:

    $$\\texttt{quat\\_to\\_matrix}(\\texttt{from\\_scipy}(r)) = r.\\texttt{as\\_matrix}().$$

    **Arguments:**

    - `rotation`: a `scipy.spatial.transform.Rotation`, single or batched.
    - `dtype`: the output dtype (keyword-only), a floating dtype (float16, bfloat16,
      float32, float64); default: JAX's default float (float64 under
      `jax_enable_x64`, else float32).

    **Returns:**

    Unit quaternions `[w, x, y, z]`, shape `(..., 4)` with `(...)` the rotation's batch
    shape, canonical (w ≥ 0), as a JAX array.
    """
    transform = _require("scipy.spatial.transform", "from_scipy", "scipy")
    if not isinstance(rotation, transform.Rotation):
        raise TypeError(
            f"from_scipy: argument `rotation` must be a scipy.spatial.transform.Rotation, "
            f"got {type(rotation).__name__}"
        )
    if dtype is None:
        dtype = jnp.result_type(float)
    else:
        try:
            dtype = jnp.dtype(dtype)
        except TypeError:
            raise TypeError(f"from_scipy: option `dtype` must be a dtype, got {dtype!r}") from None
        if not jnp.issubdtype(dtype, jnp.floating):
            raise TypeError(f"from_scipy: option `dtype` must be a floating dtype, got {dtype}")
    xyzw = np.array(rotation.as_quat(), dtype=np.float64, copy=True)
    return quat_canonicalize(quat_from_xyzw(jnp.asarray(xyzw, dtype=dtype)))


# Container only, as for to_scipy.
def to_jaxlie(q: Shaped[ArrayLike, "..."] | list | tuple) -> jaxlie.SO3:  # noqa: UP037
    """Convert jaxrot quaternions to a `jaxlie.SO3`.

    jaxlie also stores unit quaternions scalar-first (`SO3.wxyz`) and acts on column
    vectors, so no reordering is needed:

    $$\\texttt{to\\_jaxlie}(q).\\texttt{as\\_matrix}() = \\texttt{quat\\_to\\_matrix}(q).$$

    Traceable: it can be used under `jit` and `vmap` (jaxlie is imported when the
    function is first called; it is optional).

    **Arguments:**

    - `q`: quaternions `[w, x, y, z]`, shape `(..., 4)`; they are normalised, since
      jaxlie assumes unit norm.

    **Returns:**

    A `jaxlie.SO3` whose `wxyz` has shape `(..., 4)`.
    """
    jaxlie = _require("jaxlie", "to_jaxlie", "jaxlie")
    q = float_input("to_jaxlie", "q", q, (4,))
    return jaxlie.SO3(wxyz=quat_normalize(q))


def from_jaxlie(so3: jaxlie.SO3) -> Float[Array, "*batch 4"]:
    """Convert a `jaxlie.SO3` to jaxrot quaternions.

    The inverse of [`to_jaxlie`][jaxrot.to_jaxlie]:

    $$\\texttt{quat\\_to\\_matrix}(\\texttt{from\\_jaxlie}(s)) = s.\\texttt{as\\_matrix}().$$

    Traceable under `jit` and `vmap`.

    **Arguments:**

    - `so3`: a `jaxlie.SO3` (any batch shape).

    **Returns:**

    Quaternions `[w, x, y, z]`, shape `(..., 4)`, canonical (w ≥ 0).
    """
    jaxlie = _require("jaxlie", "from_jaxlie", "jaxlie")
    if not isinstance(so3, jaxlie.SO3):
        raise TypeError(
            f"from_jaxlie: argument `so3` must be a jaxlie.SO3, got {type(so3).__name__}"
        )
    return quat_canonicalize(float_input("from_jaxlie", "so3.wxyz", so3.wxyz, (4,)))
