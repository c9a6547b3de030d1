"""Whether a point-correspondence fit is degenerate: the rotation is not determined."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool

from .._numerics._checks import Flag, RealArrayLike, Tolerance, check_flag, check_tolerance
from .._numerics._tolerances import compute_dtype, default_atol
from ._inputs import all_finite, broadcast_problems, check_points, in_compute_dtype, sanitize
from ._moments import weighted_moments, weighted_rms
from ._scaling import unit_points, unit_weights


def degenerate(src, dst, w, with_translation: bool, rtol, eps):
    """The rule of `fit_is_degenerate` on broadcast problems in the compute dtype."""
    finite = all_finite(src, dst, w)
    negative = jnp.any(w < 0, axis=-1)
    n_pos = jnp.sum(w > 0, axis=-1)
    src, dst, w = sanitize(finite & ~negative, src, dst, w)
    # The test is homogeneous in each point set and in the weights: rescale each.
    src, _ = unit_points(src, w)
    dst, _ = unit_points(dst, w)
    w = unit_weights(w)
    wsafe, _, _, src_c, dst_c, h = weighted_moments(src, dst, w, with_translation)
    sv = jnp.linalg.svd(h, compute_uv=False)
    wn = w / wsafe[..., None]
    # Rounding the coordinates to the input dtype (relative error eps/2) perturbs the
    # centred points by up to eps/2 |x|, and so H by up to about
    # eps/2 (|src| rho_dst + |dst| rho_src) (|x|: RMS magnitude, rho: centred RMS spread).
    # Coincident or collinear points far from the origin, whose centred spread is only
    # rounding noise, have sigma_2 below 4 times that; a well-spread cloud has
    # sigma_2 ~ rho^2, far above it, however far from the origin it lies.
    noise = weighted_rms(wn, src) * weighted_rms(wn, dst_c) + weighted_rms(wn, dst) * weighted_rms(
        wn, src_c
    )
    rank_deficient = sv[..., 1] <= rtol * sv[..., 0] + 2 * eps * noise
    return finite & (negative | (n_pos < 3) | rank_deficient)


@functools.partial(jax.jit, static_argnames=("batch", "with_translation"))
def _degenerate_jit(src, dst, w, tol, batch, with_translation):
    return degenerate(*broadcast_problems(src, dst, w, batch), with_translation, tol[0], tol[1])


def degeneracy_tolerances(dtype, rtol=None):
    """(rtol, eps) of the input dtype (its rounding is the noise), as a traced array."""
    rtol = default_atol(dtype) if rtol is None else rtol
    return jnp.asarray([rtol, float(jnp.finfo(dtype).eps)], compute_dtype(dtype))


def fit_is_degenerate(
    src: RealArrayLike,
    dst: RealArrayLike,
    *,
    weights: RealArrayLike | None = None,
    with_translation: Flag = False,
    rtol: Tolerance = None,
) -> Bool[Array, " *#batch"]:
    r"""Report whether a point-correspondence fit is degenerate (rotation not unique).

    A fit is flagged degenerate when fewer than 3 points have positive weight (so also for
    N = 0 and all-zero weights), when a weight is negative (no least-squares problem is
    defined), or when the weighted cross-covariance

    $$H = \frac{1}{\sum_i w_i} \sum_i w_i (\mathrm{dst}_i - \bar d)
    (\mathrm{src}_i - \bar s)^T$$

    has rank < 2 (all points collinear or coincident), judged from its singular values
    $\sigma_1 \ge \sigma_2 \ge \sigma_3$ as

    $$\sigma_2 \le \mathrm{rtol}\,\sigma_1 + 2\varepsilon\,\big(m_\mathrm{src}\,\rho_\mathrm{dst}
    + m_\mathrm{dst}\,\rho_\mathrm{src}\big),$$

    where $m = (\sum_i w_i |x_i|^2 / \sum_i w_i)^{1/2}$ is the RMS magnitude of a point set,
    $\rho$ the same for the centred points (its spread) and $\varepsilon$ the machine
    epsilon of the input dtype. The first term is a relative rank test; the second is 4
    times the rounding noise that rounding the points to the input dtype puts into $H$:
    coincident or collinear points far from the origin, whose centred spread is only
    rounding noise, are flagged, while a well-spread cloud is not, however far from the
    origin it lies (while its spread is well above the rounding of its coordinates). The
    test is invariant to rescaling either point set or the weights (by any factor that
    keeps the values normal and finite).

    With `with_translation=False` (the default) $\bar s = \bar d = 0$ (so $\rho = m$): the
    matrix of a rotation about the origin, as `kabsch`, `horn` and `fit_rotation` fit it
    by default. With `with_translation=True`, $\bar s, \bar d$ are the weighted centroids:
    the matrix of the fits with a translation (a line of points that misses the origin
    fixes a rotation about the origin, but not a rigid motion).

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`.
    - `with_translation`: judge the fit with a translation (centroids subtracted first).
    - `rtol`: relative rank tolerance; defaults to `1e-10` in float64, `1e-5` in float32
        and 8 ulp in half precision (see `default_atol`).

    All options are keyword-only.

    **Returns:**

    A boolean array of shape `(...)`. A negative weight gives `True` (no rotation is
    determined); inf/NaN anywhere in a problem gives `False` (use `jnp.isfinite` for that).
    """
    fn = "fit_is_degenerate"
    src, dst, w, batch = check_points(fn, src, dst, weights)
    tol = degeneracy_tolerances(src.dtype, check_tolerance(fn, "rtol", rtol))
    return _degenerate_jit(
        *in_compute_dtype(src, dst, w),
        tol,
        batch,
        check_flag(fn, "with_translation", with_translation),
    )
