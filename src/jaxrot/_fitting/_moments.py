"""Weighted moments of a point-correspondence problem, and Umeyama's scale from them."""

from __future__ import annotations

import jax.numpy as jnp

from .._numerics._safe import guarded


def weighted_moments(src, dst, w, with_translation: bool):
    """Weighted centroids (zero unless `with_translation`), centred points and the
    normalised cross-covariance H = sum_i w_i dst_c,i src_c,i^T / sum_i w_i.

    Returns `(wsafe, mu_src, mu_dst, src_c, dst_c, h)`, `wsafe` the total weight (1 where
    it is 0: then every weight is 0, and so is every sum it divides). Each weight
    multiplies one factor before the product is formed, so a point with zero weight
    contributes exactly zero however large its coordinates."""
    wsum = jnp.sum(w, axis=-1)
    wsafe = jnp.where(wsum > 0, wsum, 1.0)
    if with_translation:
        # sum first, divide last: identical points have an exactly zero centred spread
        mu_src = jnp.einsum("...n,...ni->...i", w, src) / wsafe[..., None]
        mu_dst = jnp.einsum("...n,...ni->...i", w, dst) / wsafe[..., None]
    else:
        mu_src = jnp.zeros(src.shape[:-2] + (3,), src.dtype)
        mu_dst = mu_src
    src_c = src - mu_src[..., None, :]
    dst_c = dst - mu_dst[..., None, :]
    h = jnp.einsum("...ni,...nj->...ij", w[..., None] * dst_c, src_c) / wsafe[..., None, None]
    return wsafe, mu_src, mu_dst, src_c, dst_c, h


def constrains_rotation(h):
    """Whether the data say anything about the rotation: H != 0. Where H = 0 (every
    `src` or every `dst` point of positive weight is zero, or at its centroid with a
    translation, or the products cancel exactly) the cost is the same for every rotation,
    and the closed forms return NaN rather than an arbitrary one."""
    return jnp.any(h != 0, axis=(-2, -1))


def weighted_rms(wn, x):
    """sqrt(sum_i wn_i |x_i|^2) for normalised weights wn."""
    return jnp.sqrt(jnp.sum(jnp.sum(wn[..., None] * x * x, axis=-1), axis=-1))


def similarity_scale(r, h, src_c, wn):
    """Umeyama's scale s = tr(R^T H) / sigma^2_src, sigma^2_src = sum_i wn_i |src_c,i|^2.

    The one zero-variance rule of the library: where every `src` point (of positive
    weight) coincides with the centroid, sigma^2_src = 0 and the scale is undefined: NaN,
    with a zero (not NaN) derivative. tr(R^T H) = s1 + s2 + d s3 >= 0 for the polar
    rotation R of H, so s >= 0."""
    var = weighted_rms(wn, src_c) ** 2
    corr = jnp.trace(jnp.swapaxes(r, -1, -2) @ h, axis1=-2, axis2=-1)
    return guarded(var > 0, lambda v: corr / v, var, jnp.nan)
