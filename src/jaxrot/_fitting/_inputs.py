"""Input handling shared by every fitter: shape checks, broadcasting, the one validity
rule for bad values, and sanitising the problems that break it."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._numerics._checks import _fmt_shape, as_float, common_float
from .._numerics._tolerances import compute_dtype


def join_batch(batch: tuple, other: tuple, message: str) -> tuple:
    """The broadcast of two batch shapes; `ValueError(message)` where they do not
    broadcast."""
    try:
        return tuple(np.broadcast_shapes(tuple(batch), tuple(other)))
    except ValueError:
        raise ValueError(message) from None


def check_points(fn: str, src, dst, weights, *, names: tuple[str, str] = ("src", "dst")):
    """Validate `(..., N, 3)` point sets and `(..., N)` weights and promote them to one
    float dtype. Returns `(src, dst, weights or None, batch)`; raises `ValueError` at
    trace time, naming the point sets by `names`."""
    ns, nd = names
    src = as_float(src, ns, fn=fn)
    dst = as_float(dst, nd, fn=fn)
    for name, x in ((ns, src), (nd, dst)):
        if x.ndim < 2 or x.shape[-1] != 3:
            raise ValueError(
                f"{fn}: argument `{name}` must have shape (..., N, 3), got {_fmt_shape(x.shape)}"
            )
    mismatch = (
        f"{fn}: arguments `{ns}` and `{nd}` must have matching shapes (..., N, 3), got "
        f"{ns} {_fmt_shape(src.shape)} and {nd} {_fmt_shape(dst.shape)}"
    )
    if src.shape[-2] != dst.shape[-2]:
        raise ValueError(mismatch)
    batch = join_batch(src.shape[:-2], dst.shape[:-2], mismatch)
    if weights is None:
        src, dst = common_float(src, dst)
        return src, dst, None, batch
    n = src.shape[-2]
    w = as_float(weights, "weights", fn=fn)
    bad_weights = (
        f"{fn}: argument `weights` must have shape (..., N) = (..., {n}) matching "
        f"{ns} {_fmt_shape(src.shape)} and {nd} {_fmt_shape(dst.shape)}, got "
        f"weights {_fmt_shape(w.shape)}"
    )
    if w.ndim < 1 or w.shape[-1] != n:
        raise ValueError(bad_weights)
    batch = join_batch(batch, w.shape[:-1], bad_weights)
    src, dst, w = common_float(src, dst, w)
    return src, dst, w, batch


def broadcast_problems(src, dst, w, batch):
    """Broadcast to `batch` and cast to the compute dtype (float32 for half precision)."""
    cdt = compute_dtype(src.dtype)
    n = src.shape[-2]
    src = jnp.broadcast_to(src, batch + (n, 3)).astype(cdt)
    dst = jnp.broadcast_to(dst, batch + (n, 3)).astype(cdt)
    if w is None:
        w = jnp.ones(batch + (n,), cdt)
    else:
        w = jnp.broadcast_to(w, batch + (n,)).astype(cdt)
    return src, dst, w


def in_compute_dtype(*xs):
    """Cast to the compute dtype (float32 for half precision) before the compiled cores, so
    that float16, bfloat16 and float32 input share one compiled program."""
    cdt = compute_dtype(xs[0].dtype)
    return [x if x is None or x.dtype == cdt else x.astype(cdt) for x in xs]


def all_finite(src, dst, w):
    """Whether every value of a problem is finite."""
    return (
        jnp.all(jnp.isfinite(src), axis=(-2, -1))
        & jnp.all(jnp.isfinite(dst), axis=(-2, -1))
        & jnp.all(jnp.isfinite(w), axis=-1)
    )


def valid_problem(src, dst, w):
    """Whether a weighted problem defines a fit: every value finite, no negative weight,
    and a positive total weight (so not for N = 0 or all-zero weights)."""
    return all_finite(src, dst, w) & jnp.all(w >= 0, axis=-1) & (jnp.sum(w, axis=-1) > 0)


def sanitize(ok, src, dst, w):
    """Replace the problems that are not `ok` by zeros, so that they cannot produce inf/NaN
    (or NaN gradients) on the way; their outputs are set to NaN afterwards."""
    src = jnp.where(ok[..., None, None], src, 0.0)
    dst = jnp.where(ok[..., None, None], dst, 0.0)
    w = jnp.where(ok[..., None], w, 0.0)
    return src, dst, w
