"""Scaling by powers of two.

Every fit is invariant (rotation) or equivariant (translation, scale, cost) under a
rescaling of the coordinates and of the weights, so each problem is first brought to unit
magnitude. Powers of two make the rescaling exact (no rounding), and the exponent is
excluded from differentiation: the fits are homogeneous in the scale, so its derivative
contributes nothing (Euler's theorem).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _pow2(e, dtype):
    """2**e exactly (built from its bits), for integer e in the normal exponent range."""
    info = jnp.finfo(dtype)
    itype = jnp.int64 if info.bits == 64 else jnp.int32
    bias = info.maxexp - 1
    e = jnp.clip(e, 1 - bias, bias).astype(itype)
    return jax.lax.bitcast_convert_type(jnp.left_shift(e + bias, itype(info.nmant)), dtype)


def times_pow2(x, e):
    """x * 2**e exactly; two factors, so that neither factor over- or underflows."""
    e1 = e // 2
    return x * _pow2(e1, x.dtype) * _pow2(e - e1, x.dtype)


def _exponent(m):
    """The e with m * 2**-e in [0.5, 1) (frexp); 0 where m is 0 or not finite."""
    m = jax.lax.stop_gradient(m)
    e = jnp.frexp(m)[1]
    return jnp.where((m > 0) & jnp.isfinite(m), e, 0)


def point_exponent(x, w):
    """Exponent of the largest |coordinate| among the points with positive weight."""
    big = jnp.where(w[..., None] > 0, jnp.abs(x), 0.0)
    return _exponent(jnp.max(big, axis=(-2, -1), initial=0.0))


def weight_exponent(w):
    """Exponent of the largest weight."""
    return _exponent(jnp.max(w, axis=-1, initial=0.0))


def unit_weights(w):
    """The weights times a power of two, largest in [0.5, 1)."""
    return times_pow2(w, -weight_exponent(w)[..., None])


def unit_points(x, w):
    """A point set times a power of two, its largest |coordinate| in [0.5, 1); and the
    exponent."""
    e = point_exponent(x, w)
    return times_pow2(x, -e[..., None, None]), e
