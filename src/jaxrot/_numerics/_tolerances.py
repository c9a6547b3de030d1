"""Per-dtype tolerances and the compute dtype of half-precision inputs."""

from __future__ import annotations

import jax.numpy as jnp

# --------------------------------------------------------------------------------------
# Per-dtype tolerances
# --------------------------------------------------------------------------------------


def eps(dtype) -> float:
    return float(jnp.finfo(dtype).eps)


def is_half(dtype) -> bool:
    """float16 or bfloat16: accepted everywhere, but computed in float32 where a routine
    (SVD, eigh, an optimistix solve) has no half-precision kernel."""
    return jnp.dtype(dtype).itemsize < 4


def compute_dtype(dtype):
    """The dtype a computation runs in: float32 for half-precision inputs, else `dtype`."""
    return jnp.dtype(jnp.float32) if is_half(dtype) else jnp.dtype(dtype)


def default_atol(dtype) -> float:
    """Tolerance for structural checks (orthogonality, gimbal lock, ...).

    About 100 ulp in float32 and 1e6 ulp in float64 (`1e-5`, `1e-10`): loose enough for
    matrices that went through a few products, tight enough to reject anything that is
    visibly not a rotation. Half precision has too few bits for that margin: 8 ulp
    (float16 7.8e-3, bfloat16 6.3e-2).
    """
    dt = jnp.dtype(dtype)
    if dt == jnp.float64:
        return 1e-10
    if is_half(dt):
        return 8.0 * eps(dt)
    return 1e-5


def taylor_threshold(dtype) -> float:
    """The default switch of `series_or_exact`: below this squared angle, a series.

    eps^(1/3) suits a series truncated after its u^3 term whose exact form does not
    cancel (such as `log1p_over_x`): the series' error is O(u^4) < eps there. The
    trigonometric helpers further down cancel, and switch at u of order one instead.
    """
    return float(jnp.finfo(dtype).eps) ** (1.0 / 3.0)
