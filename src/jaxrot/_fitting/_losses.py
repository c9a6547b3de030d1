"""Robust losses, their IRLS weights and the default loss scale.

For a point residual e_i = s R src_i + t - dst_i with norm r_i = |e_i|, the cost is
sum_i w_i rho(r_i). To hand this to a least-squares solver we use the residual
f_i = sqrt(w_i) g(r_i^2 / c^2) e_i with g(x)^2 = 2 rho(r) / r^2, so that
1/2 sum |f_i|^2 = sum_i w_i rho(r_i) exactly (same minimiser as IRLS, which reweights
with rho'(r)/r). For both losses rho(r) ~ r^2/2 near 0, so g(0) = 1 and g is smooth in
x = r^2/c^2: the residual, its Jacobian and the implicit gradients stay finite at r = 0.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._numerics._safe import guarded, safe_sqrt, series_or_exact

LOSSES = ("l2", "huber", "cauchy")
# The 1-D 95%-efficiency constants (Huber 1981; Holland & Welsch 1977), in units of the
# per-axis noise sigma.
_LOSS_SCALE_FACTOR = {"huber": 1.345, "cauchy": 2.3849}
# Median of a chi distribution with 3 degrees of freedom: |e| of an isotropic 3-D Gaussian
# with per-axis sigma has median 1.5382 sigma.
_CHI3_MEDIAN = 1.5382


def log1p_over_x(x):
    """log(1 + x)/x for x >= 0, smooth at 0 (the Cauchy loss's weight)."""
    return series_or_exact(
        x, lambda t: 1.0 - t / 2.0 + t * t / 3.0 - t * t * t / 4.0, lambda t: jnp.log1p(t) / t
    )


def g_squared(loss: str, x):
    """g(x)^2 = 2 rho(r)/r^2 as a function of x = r^2/c^2 (c = loss_scale)."""
    if loss == "l2":
        return jnp.ones_like(x)
    if loss == "cauchy":
        # rho = c^2/2 log(1 + r^2/c^2)  =>  g^2 = log1p(x)/x, series at 0.
        return log1p_over_x(x)
    # huber: rho = r^2/2 for r <= c, c (r - c/2) beyond  =>  g^2 = (2 sqrt(x) - 1)/x there.
    # C^1 at x = 1 (value 1, slope 0).
    return guarded(x > 1.0, lambda t: (2.0 * jnp.sqrt(t) - 1.0) / t, x, 1.0)


def irls_weight(loss: str, x):
    """rho'(r)/r as a function of x = r^2/c^2 (the IRLS reweighting)."""
    if loss == "cauchy":
        return 1.0 / (1.0 + x)
    if loss == "huber":
        return guarded(x > 1.0, jax.lax.rsqrt, x, 1.0)
    return jnp.ones_like(x)


def rho(loss: str, r2, c):
    """The loss rho(r) as a function of r^2, for loss scale c."""
    if loss == "l2":
        return 0.5 * r2
    return 0.5 * r2 * g_squared(loss, r2 / (c * c))


def _masked_median(x, mask):
    """Median of the entries of the 1-D `x` where `mask`; NaN if there are none."""
    n = x.shape[-1]
    if n == 0:
        return jnp.array(jnp.nan, x.dtype)
    k = jnp.sum(mask)
    xs = jnp.sort(jnp.where(mask, x, jnp.inf))
    lo = xs[jnp.clip((k - 1) // 2, 0, n - 1)]
    hi = xs[jnp.clip(k // 2, 0, n - 1)]
    return jnp.where(k > 0, 0.5 * (lo + hi), jnp.nan)


def default_loss_scale(loss: str, r2, w, floor):
    """k sigma with sigma = median_i |e_i| / 1.5382 over the points of positive weight (the
    per-axis noise for isotropic Gaussian residuals), at least `floor`."""
    # safe_sqrt: all residuals 0 (average_rotations of coincident samples) gives a zero,
    # not NaN, gradient; the same value.
    med = _masked_median(safe_sqrt(r2), w > 0)
    c = _LOSS_SCALE_FACTOR[loss] * med / _CHI3_MEDIAN
    return jnp.where(jnp.isfinite(c) & (c > floor), c, floor)
