"""Input checks: conversion to float arrays, shapes, broadcasting, flags and
tolerances, with errors that name the function and the argument.
"""

from __future__ import annotations

import numbers

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Real, Shaped

# --------------------------------------------------------------------------------------
# Annotations of what the public functions take
# --------------------------------------------------------------------------------------

#: An array-like of real numbers: a JAX or NumPy array, a NumPy scalar, a Python number,
#: or a (nested) list or tuple of numbers. The annotation checks only this container type
#: (under `jaxtyping.install_import_hook(..., "beartype.beartype")`); the dtype and the
#: shape, stated in each docstring, are checked by the function itself (`float_input`,
#: `check_shape`), whose `ValueError`/`TypeError` names the function, the argument, the
#: expected and the received shape. Floats keep their dtype; ints and bools promote.
RealArrayLike = Shaped[ArrayLike, "..."] | list | tuple

#: An array-like of complex or real numbers (real `a` is read as `a + 0i`); the same
#: container check as `RealArrayLike`.
ComplexArrayLike = Shaped[ArrayLike, "..."] | list | tuple

#: A boolean option: `True`/`False` or a NumPy bool (`check_flag` checks it again, with a
#: message naming the function, so the guarantee holds without the hook too).
Flag = bool | np.bool_

#: A tolerance option: a real scalar (Python, NumPy or JAX, traced too) or `None` for the
#: function's default; `check_tolerance` rejects negative, NaN and infinite values.
Tolerance = Real[ArrayLike, ""] | None

# --------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------


def _where(fn: str | None) -> str:
    return f"{fn}: " if fn else ""


def as_float(x, name: str = "x", *, fn: str | None = None):
    """Convert to a JAX float array: floats keep their dtype, ints and bools promote
    to the default float dtype (float32, or float64 under `jax_enable_x64`).

    Complex, string and object inputs raise a `TypeError` naming the argument and, when
    `fn` is given, the function."""
    try:
        if x is None:
            raise TypeError("None")
        if not isinstance(x, jax.Array):  # arrays and tracers as they are: no op to trace
            x = jnp.asarray(x)
    except (TypeError, ValueError) as err:
        # Strings, objects, None (TypeError), ragged nested lists (ValueError): say whose
        # argument it was and what it got.
        got = "None" if x is None else type(x).__name__
        if hasattr(x, "dtype"):
            got += f" of dtype {x.dtype}"
        elif isinstance(err, ValueError):
            got += f" ({str(err).splitlines()[0][:80]})"
        raise type(err)(f"{_where(fn)}argument `{name}` must be a real array, got {got}") from None
    if jnp.issubdtype(x.dtype, jnp.complexfloating):
        raise TypeError(f"{_where(fn)}argument `{name}` must be real, got dtype {x.dtype}")
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    return x


def common_float(*xs, names: tuple[str, ...] | None = None, fn: str | None = None):
    """Promote several arrays to one float dtype (as_float, then jnp.result_type)."""
    names = names or tuple(f"x{i}" for i in range(len(xs)))
    xs = [as_float(x, n, fn=fn) for x, n in zip(xs, names, strict=True)]
    dtype = jnp.result_type(*xs)
    return [x if _is_strong(x, dtype) else x.astype(dtype) for x in xs]


def _is_strong(x, dtype) -> bool:
    """Whether x already is a strongly typed array of `dtype`: then no cast (each one is an
    op that an eager `jax.grad` traces on every call)."""
    aval = getattr(x, "aval", None)
    return x.dtype == dtype and aval is not None and not aval.weak_type


def _fmt_shape(shape: tuple) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def check_shape(fn: str, name: str, x, trailing: tuple[int, ...]):
    """Raise a trace-time `ValueError` unless `x.shape` ends with `trailing`.

    The message names the function, the argument, the expected shape and the shape
    it got, e.g. ``quat_to_matrix: argument `q` must have shape (..., 4), got (3,)``.
    """
    shape = tuple(np.shape(x))
    n = len(trailing)
    if len(shape) < n or shape[len(shape) - n :] != tuple(trailing):
        expected = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        raise ValueError(
            f"{fn}: argument `{name}` must have shape {expected}, got {_fmt_shape(shape)}"
        )


def float_input(fn: str, name: str, x, trailing: tuple[int, ...] = ()):
    """`as_float` followed by `check_shape`: the usual first line of a public function."""
    x = as_float(x, name, fn=fn)
    if trailing:
        check_shape(fn, name, x, trailing)
    return x


def radians_input(fn: str, name: str, x, trailing: tuple[int, ...] = (), *, degrees):
    """`float_input` of angles given in degrees where `degrees` (checked with `check_flag`),
    returned in radians: the first line of every function with a `degrees=` option."""
    degrees = check_flag(fn, "degrees", degrees)
    x = float_input(fn, name, x, trailing)
    return jnp.deg2rad(x) if degrees else x


def check_broadcast(fn: str, names: tuple[str, ...], *batch_shapes):
    """Raise a `ValueError` naming the arguments when batch shapes do not broadcast."""
    try:
        return np.broadcast_shapes(*batch_shapes)
    except ValueError:
        got = ", ".join(
            f"`{n}` batch {_fmt_shape(tuple(s))}" for n, s in zip(names, batch_shapes, strict=True)
        )
        raise ValueError(f"{fn}: batch shapes do not broadcast: {got}") from None


def broadcast_to_shape(fn: str, name: str, x, shape: tuple[int, ...], expected: str):
    """`x` broadcast to exactly `shape` (it may have fewer or size-1 axes, never more or
    other ones), else a trace-time `ValueError`: "{fn}: argument `{name}` must
    {expected}, got (shape of x)"."""
    try:
        full = np.broadcast_shapes(tuple(x.shape), tuple(shape))
    except ValueError:
        full = None
    if full != tuple(shape):
        raise ValueError(f"{fn}: argument `{name}` must {expected}, got {_fmt_shape(x.shape)}")
    return jnp.broadcast_to(x, shape)


def broadcast_batch(fn: str, names: tuple[str, ...], xs, core_ndims: tuple[int, ...]):
    """Broadcast arrays to their common batch shape, explicitly (jaxrot relies on no
    implicit rank promotion): `xs[i]` keeps its last `core_ndims[i]` axes (4 for a
    quaternion is 1, a matrix 2, a scalar 0). Batch shapes that do not broadcast raise
    `check_broadcast`'s `ValueError` naming the arguments."""
    batches = [x.shape[: x.ndim - k] for x, k in zip(xs, core_ndims, strict=True)]
    batch = tuple(check_broadcast(fn, names, *batches))
    return [
        x if b == batch else jnp.broadcast_to(x, batch + x.shape[x.ndim - k :])
        for x, b, k in zip(xs, batches, core_ndims, strict=True)
    ]


def _short_repr(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_flag(fn: str, name: str, value) -> bool:
    """A boolean option (`degrees`, `center`, `with_scale`, ...) as a Python `bool`.

    Only `True`/`False` and NumPy booleans are accepted: a string such as `"no"` is
    truthy and `1`/`0` are easily a misplaced positional argument, so anything else raises
    a `TypeError` naming the function and the option. Options steer the trace, so a
    traced value is rejected too.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(
        f"{fn}: option `{name}` must be True or False, got {_short_repr(value)} "
        f"(type {type(value).__name__})"
    )


def check_tolerance(fn: str, name: str, value, *, optional: bool = True):
    """A scalar tolerance (`atol`, `rtol`, ...): a finite number >= 0, as a Python `float`.

    `None` passes through when `optional` (the caller picks its default). A traced value
    passes through unchanged (it cannot be inspected at trace time). A bool, a string or
    a non-scalar array raises a `TypeError`; a negative, NaN or infinite value raises a
    `ValueError`, both naming the function and the argument.
    """
    if value is None and optional:
        return None
    if isinstance(value, jax.core.Tracer):
        return value
    ok_type = not isinstance(value, (bool, np.bool_)) and (
        isinstance(value, (numbers.Real, np.integer, np.floating))
        or (
            hasattr(value, "dtype")
            and np.ndim(value) == 0
            and (
                jnp.issubdtype(value.dtype, jnp.floating)
                or jnp.issubdtype(value.dtype, jnp.integer)
            )
        )
    )
    if not ok_type:
        raise TypeError(
            f"{fn}: argument `{name}` must be a real number, got {_short_repr(value)} "
            f"(type {type(value).__name__})"
        )
    out = float(value)
    if not (np.isfinite(out) and out >= 0):
        raise ValueError(f"{fn}: argument `{name}` must be a finite number >= 0, got {out!r}")
    return out
