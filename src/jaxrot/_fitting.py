r"""Fit rotations (and optionally translation and scale) to point correspondences.

Everything here uses one convention, written as an identity on corresponding points:

$$\mathrm{dst}_i \approx s \, R \, \mathrm{src}_i + t,$$

with points in the last axis (`(..., N, 3)`) and optional non-negative `weights` of
shape `(..., N)`. The closed forms (`kabsch`, `horn`, `umeyama`) solve the weighted
least-squares problem exactly; `fit_rotation` refines that closed form with an
[optimistix](https://docs.kidger.site/optimistix/) least-squares solver, optionally under
a robust loss.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._axis_angle import rotvec_to_matrix, rotvec_to_quat
from ._linalg import polar_rotation, top_eigenvector
from ._numerics import _fmt_shape, as_float, common_float, default_atol, guarded, log1p_over_x
from ._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_left_matrix,
    quat_multiply,
    quat_normalize,
    quat_right_matrix,
    quat_to_matrix,
)

# --------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------


def _points_input(fn: str, src, dst, weights):
    """Validate `(..., N, 3)` point sets and `(..., N)` weights, promote to one float
    dtype and broadcast the batch shapes. Raises `ValueError` at trace time."""
    src = as_float(src, "src")
    dst = as_float(dst, "dst")
    for name, x in (("src", src), ("dst", dst)):
        if x.ndim < 2 or x.shape[-1] != 3:
            raise ValueError(
                f"{fn}: argument `{name}` must have shape (..., N, 3), got {_fmt_shape(x.shape)}"
            )
    mismatch = (
        f"{fn}: arguments `src` and `dst` must have matching shapes (..., N, 3), got "
        f"src {_fmt_shape(src.shape)} and dst {_fmt_shape(dst.shape)}"
    )
    if src.shape[-2] != dst.shape[-2]:
        raise ValueError(mismatch)
    try:
        batch = np.broadcast_shapes(src.shape[:-2], dst.shape[:-2])
    except ValueError:
        raise ValueError(mismatch) from None
    n = src.shape[-2]
    if weights is None:
        (src, dst) = common_float(src, dst)
        w = jnp.ones(batch + (n,), src.dtype)
    else:
        w = as_float(weights, "weights")
        bad = w.ndim < 1 or w.shape[-1] != n
        if not bad:
            try:
                batch = np.broadcast_shapes(batch, w.shape[:-1])
            except ValueError:
                bad = True
        if bad:
            raise ValueError(
                f"{fn}: argument `weights` must have shape (..., N) = (..., {n}) matching "
                f"src {_fmt_shape(src.shape)} and dst {_fmt_shape(dst.shape)}, got "
                f"weights {_fmt_shape(w.shape)}"
            )
        src, dst, w = common_float(src, dst, w)
    src = jnp.broadcast_to(src, batch + (n, 3))
    dst = jnp.broadcast_to(dst, batch + (n, 3))
    w = jnp.broadcast_to(w, batch + (n,))
    return src, dst, w


def _weighted_moments(src, dst, w, center: bool):
    """Weighted centroids (zero unless `center`), centred points and the normalised
    cross-covariance H = sum_i w_i dst_c,i src_c,i^T / sum_i w_i."""
    wsum = jnp.sum(w, axis=-1)
    wsafe = jnp.where(wsum > 0, wsum, 1.0)
    if center:
        mu_src = jnp.einsum("...n,...ni->...i", w, src) / wsafe[..., None]
        mu_dst = jnp.einsum("...n,...ni->...i", w, dst) / wsafe[..., None]
    else:
        mu_src = jnp.zeros(src.shape[:-2] + (3,), src.dtype)
        mu_dst = mu_src
    src_c = src - mu_src[..., None, :]
    dst_c = dst - mu_dst[..., None, :]
    h = jnp.einsum("...n,...ni,...nj->...ij", w, dst_c, src_c) / wsafe[..., None, None]
    return wsum, wsafe, mu_src, mu_dst, src_c, dst_c, h


# --------------------------------------------------------------------------------------
# Degeneracy
# --------------------------------------------------------------------------------------


def _degenerate_from_points(src, dst, w, center: bool, atol):
    wsum, wsafe, _, _, src_c, dst_c, h = _weighted_moments(src, dst, w, center)
    sv = jnp.linalg.svd(h, compute_uv=False)
    # The singular values are compared with the *uncentred* second moments: coincident
    # points far from the origin still have rounding-level centred spread, and only a
    # comparison with |points|^2 reveals that this spread is noise.
    m_src = jnp.einsum("...n,...ni,...ni->...", w, src, src) / wsafe
    m_dst = jnp.einsum("...n,...ni,...ni->...", w, dst, dst) / wsafe
    scale = jnp.sqrt(m_src * m_dst)
    rank_deficient = sv[..., 1] <= atol * (sv[..., 0] + scale)
    n_pos = jnp.sum(w > 0, axis=-1)
    return (n_pos < 3) | rank_deficient


def fit_is_degenerate(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    center: bool = True,
    atol: float | None = None,
) -> Bool[Array, " *batch"]:
    r"""Report whether a point-correspondence fit is degenerate (rotation not unique).

    A fit is flagged degenerate when fewer than 3 points have positive weight, or the
    weighted cross-covariance

    $$H = \frac{1}{\sum_i w_i} \sum_i w_i (\mathrm{dst}_i - \bar d)
    (\mathrm{src}_i - \bar s)^T$$

    has rank < 2 (all points collinear or coincident), judged from its singular values
    $\sigma_1 \ge \sigma_2 \ge \sigma_3$ as
    $\sigma_2 \le \mathrm{atol}\,(\sigma_1 + \sqrt{m_\mathrm{src} m_\mathrm{dst}})$,
    where $m$ are the uncentred weighted second moments $\sum_i w_i |x_i|^2 / \sum_i w_i$.

    With `center=True` (the default) $\bar s, \bar d$ are the weighted centroids: this is
    the matrix that `umeyama` and `fit_rotation(..., with_translation=True)` use, and it is
    also what `fit_rotation` reports for rotation-only fits (conservatively: a line of
    points that misses the origin still fixes a rotation about the origin, but is flagged).
    With `center=False`, $\bar s = \bar d = 0$: the matrix that `kabsch` and `horn` use.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`.
    - `weights`: optional non-negative weights, shape `(..., N)`.
    - `center`: whether to subtract the weighted centroids first. Keyword-only.
    - `atol`: relative rank tolerance; defaults to `1e-10` in float64 and `1e-5` in float32.
        Keyword-only.

    **Returns:**

    A boolean array of shape `(...)`. NaN input gives `False` (use `jnp.isfinite` for that).
    """
    src, dst, w = _points_input("fit_is_degenerate", src, dst, weights)
    if atol is None:
        atol = default_atol(src.dtype)
    return _degenerate_from_points(src, dst, w, center, atol)


# --------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------


def kabsch(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    center: bool = False,
) -> Float[Array, "*batch 3 3"]:
    r"""Best rotation between corresponding points: weighted, reflection-safe Kabsch.

    Solves

    $$R^\star = \arg\min_{R \in SO(3)} \sum_i w_i \,|\mathrm{dst}_i - R\,\mathrm{src}_i|^2
    = U \operatorname{diag}(1, 1, \det(U V^T))\, V^T,$$

    where $U S V^T = \sum_i w_i\, \mathrm{dst}_i \mathrm{src}_i^T$. The sign on the last
    singular vector makes the result a rotation ($\det R = +1$) even where the best
    orthogonal matrix would be a reflection. This is the rotation about the origin (the
    Wahba problem, as `scipy.spatial.transform.Rotation.align_vectors`); pass
    `center=True` for the rotation part of the best rigid fit (centroids subtracted first),
    or use `umeyama` to get the translation (and scale) as well.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `center`: subtract the weighted centroids before fitting. Keyword-only.

    **Returns:**

    Rotation matrices $R$ of shape `(..., 3, 3)` with `dst ≈ R @ src` (always a proper
    rotation). For degenerate input (see `fit_is_degenerate`: fewer than 3 points, or
    collinear/coincident points) the minimiser is not unique and one of them is returned
    (still a proper rotation); NaN input gives NaN. Differentiable, also where singular
    values repeat; at degenerate input the derivative is a pseudo-inverse (finite).
    """
    src, dst, w = _points_input("kabsch", src, dst, weights)
    h = _weighted_moments(src, dst, w, center)[-1]
    # Kabsch 1976 / Arun et al. 1987 / Umeyama 1991: argmax_R tr(Rᵀ H) over SO(3) is
    # U diag(1, 1, d) Vᵀ with d = det(U Vᵀ). Without the last-axis flip the maximiser over
    # O(3) may be a reflection (det -1); diag(1, 1, -1) is the 3-D counterpart of the notes'
    # reflection T_alpha, composed in so that det R = +1 (see `project_to_rotation`).
    return polar_rotation(h)


def _horn_matrix(src, dst, w):
    """The symmetric 4x4 matrix N with sum_i w_i dst_i . (R(q) src_i) = q^T N q.

    For pure quaternions p = (0, src_i) and d = (0, dst_i) and a unit q,
    dst . R src = <q p q*, d> = <q p, d q> = (T^_p q)^T (T_d q), because right
    multiplication by the unit q is orthogonal. Hence N = sum_i w_i T^_p^T T_d; it is
    symmetric since T^_p, T_d are antisymmetric (pure quaternions) and commute
    (associativity: (d q) p = d (q p)).
    """
    zeros = jnp.zeros(src.shape[:-1] + (1,), src.dtype)
    t_src = quat_right_matrix(jnp.concatenate([zeros, src], axis=-1))
    t_dst = quat_left_matrix(jnp.concatenate([zeros, dst], axis=-1))
    n = jnp.einsum("...k,...kji,...kjl->...il", w, t_src, t_dst)
    return 0.5 * (n + jnp.swapaxes(n, -1, -2))


def horn(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    center: bool = False,
) -> Float[Array, "*batch 4"]:
    r"""Best rotation between corresponding points as a quaternion (Horn's q-method).

    Horn 1987 (closed-form absolute orientation) and Davenport's q-method: with
    $\mathrm{src}_i, \mathrm{dst}_i$ written as pure quaternions $p_i, d_i$,

    $$\sum_i w_i\, \mathrm{dst}_i \cdot (R(q)\,\mathrm{src}_i) = q^T N q, \qquad
    N = \sum_i w_i\, \hat T_{p_i}^T\, T_{d_i},$$

    with $T_q$ / $\hat T_r$ the left / right multiplication matrices
    (`quat_left_matrix` / `quat_right_matrix`), so the best rotation is the eigenvector of
    $N$ with the largest eigenvalue. It solves the same problem as `kabsch` (rotation about
    the origin; `center=True` subtracts the weighted centroids first), and
    `quat_to_matrix(horn(src, dst)) == kabsch(src, dst)` up to rounding for non-degenerate
    input.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `center`: subtract the weighted centroids before fitting. Keyword-only.

    **Returns:**

    Canonical unit quaternions `[w, x, y, z]` of shape `(..., 4)` with
    `dst ≈ quat_rotate(q, src)`. For degenerate input (see `fit_is_degenerate`) the top
    eigenvalue is repeated and some unit quaternion from its eigenspace is returned (a
    minimiser, not unique); NaN input gives NaN. Differentiable; at a repeated top
    eigenvalue the derivative is a pseudo-inverse (finite).
    """
    src, dst, w = _points_input("horn", src, dst, weights)
    _, wsafe, _, _, src_c, dst_c, _ = _weighted_moments(src, dst, w, center)
    n = _horn_matrix(src_c, dst_c, w / wsafe[..., None])
    return quat_canonicalize(top_eigenvector(n))


def _umeyama_core(src, dst, w, center: bool, with_scale: bool):
    _, wsafe, mu_src, mu_dst, src_c, _, h = _weighted_moments(src, dst, w, center)
    r = polar_rotation(h)
    if with_scale:
        var_src = jnp.einsum("...n,...ni,...ni->...", w, src_c, src_c) / wsafe
        # tr(R^T H) = s1 + s2 + d s3 >= 0; zero-variance src leaves the scale undefined.
        ok = var_src > 0
        s = jnp.where(
            ok, jnp.trace(jnp.swapaxes(r, -1, -2) @ h, axis1=-2, axis2=-1), jnp.nan
        ) / jnp.where(ok, var_src, 1.0)
    else:
        s = jnp.ones(r.shape[:-2], r.dtype)
    t = mu_dst - s[..., None] * jnp.einsum("...ij,...j->...i", r, mu_src)
    return r, t, s


def umeyama(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    weights: Float[ArrayLike, "*batch N"] | None = None,
    *,
    with_scale: bool = True,
) -> tuple[Float[Array, "*batch 3 3"], Float[Array, "*batch 3"], Float[Array, " *batch"]]:
    r"""Best similarity (or rigid) transform between corresponding points (Umeyama).

    Solves, in closed form,

    $$\min_{R \in SO(3),\, t,\, s}
    \sum_i w_i\, |\mathrm{dst}_i - (s R\, \mathrm{src}_i + t)|^2:$$

    with weighted centroids $\bar s, \bar d$, $H = \sum_i w_i (\mathrm{dst}_i - \bar d)
    (\mathrm{src}_i - \bar s)^T / \sum_i w_i = U S V^T$ and $D = \operatorname{diag}(1, 1,
    \det U V^T)$: $R = U D V^T$, $s = \operatorname{tr}(S D)/\sigma^2_\mathrm{src}$ and
    $t = \bar d - s R \bar s$.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `with_scale`: estimate the scale $s$; if `False`, $s = 1$ (a rigid fit).
        Keyword-only.

    **Returns:**

    A tuple `(R, t, s)` of shapes `(..., 3, 3)`, `(..., 3)`, `(...)` with
    `dst ≈ s * R @ src + t`. For degenerate input (see `fit_is_degenerate`) `R` is one of
    many minimisers (a proper rotation); if all `src` points coincide the scale is
    undefined and `s` (and so `t`) is NaN. NaN input gives NaN.
    """
    src, dst, w = _points_input("umeyama", src, dst, weights)
    return _umeyama_core(src, dst, w, True, with_scale)


# --------------------------------------------------------------------------------------
# Robust losses
#
# For a point residual e_i = s R src_i + t - dst_i with norm r_i = |e_i|, the cost is
# sum_i w_i rho(r_i). To hand this to a least-squares solver we use the residual
# f_i = sqrt(w_i) g(r_i^2 / c^2) e_i with g(x)^2 = 2 rho(r) / r^2, so that
# 1/2 sum |f_i|^2 = sum_i w_i rho(r_i) exactly (same minimiser as IRLS, which reweights
# with rho'(r)/r). For both losses rho(r) ~ r^2/2 near 0, so g(0) = 1 and g is smooth in
# x = r^2/c^2: the residual, its Jacobian and the implicit gradients stay finite at r = 0.
# --------------------------------------------------------------------------------------

_LOSSES = ("l2", "huber", "cauchy")
# The 1-D 95%-efficiency constants (Huber 1981; Holland & Welsch 1977), in units of the
# per-axis noise sigma.
_LOSS_SCALE_FACTOR = {"huber": 1.345, "cauchy": 2.3849}
# Median of a chi distribution with 3 degrees of freedom: |e| of an isotropic 3-D Gaussian
# with per-axis sigma has median 1.5382 sigma.
_CHI3_MEDIAN = 1.5382


def _g_squared(loss: str, x):
    """g(x)^2 = 2 rho(r)/r^2 as a function of x = r^2/c^2 (c = loss_scale)."""
    if loss == "l2":
        return jnp.ones_like(x)
    if loss == "cauchy":
        # rho = c^2/2 log(1 + r^2/c^2)  =>  g^2 = log1p(x)/x, series at 0.
        return log1p_over_x(x)
    # huber: rho = r^2/2 for r <= c, c (r - c/2) beyond  =>  g^2 = (2 sqrt(x) - 1)/x there.
    # C^1 at x = 1 (value 1, slope 0).
    return guarded(x > 1.0, lambda t: (2.0 * jnp.sqrt(t) - 1.0) / t, x, 1.0)


def _irls_weight(loss: str, x):
    """rho'(r)/r as a function of x = r^2/c^2 (the IRLS reweighting)."""
    if loss == "cauchy":
        return 1.0 / (1.0 + x)
    if loss == "huber":
        return guarded(x > 1.0, jax.lax.rsqrt, x, 1.0)
    return jnp.ones_like(x)


def _rho(loss: str, r2, c):
    if loss == "l2":
        return 0.5 * r2
    return 0.5 * r2 * _g_squared(loss, r2 / (c * c))


# --------------------------------------------------------------------------------------
# The iterative fit
# --------------------------------------------------------------------------------------

#: Result codes of `FitResult.message` and their meaning.
FIT_MESSAGES: tuple[tuple[str, str], ...] = (
    ("successful", "successful"),
    ("max_steps_reached", "the solver reached `max_steps` without converging"),
    ("divergence", "the nonlinear solve diverged"),
    ("nonfinite", "non-finite (inf or NaN) values appeared during the solve"),
    (
        "nonfinite_input",
        "the input contains inf or NaN (or a non-positive loss_scale); no fit was attempted",
    ),
    ("linear_solver_failure", "a linear solve inside the solver failed"),
)
_CODE = {name: i for i, (name, _) in enumerate(FIT_MESSAGES)}


def _result_code(result) -> Int[Array, ""]:
    """Map an optimistix `RESULTS` item to our stable integer code."""
    table = (
        (optx.RESULTS.nonlinear_max_steps_reached, "max_steps_reached"),
        (optx.RESULTS.nonlinear_divergence, "divergence"),
        (optx.RESULTS.nonfinite, "nonfinite"),
    )
    code = jnp.where(result == optx.RESULTS.successful, 0, _CODE["linear_solver_failure"])
    for item, name in table:
        code = jnp.where(result == item, _CODE[name], code)
    return code.astype(jnp.int32)


class FitResult(eqx.Module):
    r"""The result of `fit_rotation`, a pytree (safe to return from `jit` and `vmap`).

    Under `jax.vmap` (or for batched input) every field gains the batch axes.

    The fitted model is `dst ≈ scale * matrix @ src + translation`.

    **Attributes:**

    - `quat`: canonical unit quaternion `[w, x, y, z]`, shape `(..., 4)`.
    - `matrix`: the same rotation as a matrix, shape `(..., 3, 3)`.
    - `translation`: shape `(..., 3)`; zeros unless `with_translation=True`.
    - `scale`: shape `(...)`; ones unless `with_scale=True`.
    - `cost`: the robust cost $\sum_i w_i \rho(|e_i|)$ at the solution, with
        $e_i = s R\,\mathrm{src}_i + t - \mathrm{dst}_i$ and $\rho(r) = r^2/2$ for
        `"l2"`; shape `(...)`.
    - `rms`: weighted RMS residual $\sqrt{\sum_i w_i |e_i|^2 / \sum_i w_i}$, shape `(...)`.
    - `loss_scale`: the loss scale $c$ used (the default estimate or the one passed in;
        `nan` for `"l2"`), shape `(...)`.
    - `num_steps`: number of solver steps, int, shape `(...)`.
    - `converged`: bool, shape `(...)`: the solver succeeded (`message == 0`).
    - `message`: int32 result code, shape `(...)`; see `FitResult.message_text` and
        `FIT_MESSAGES`: 0 successful, 1 max_steps_reached, 2 divergence, 3 nonfinite
        (during the solve), 4 nonfinite_input (inf/NaN in the input, or a non-positive
        `loss_scale`: the outputs are NaN), 5 linear_solver_failure.
    - `degenerate`: bool, shape `(...)`: the rotation is not determined by the data
        (see `fit_is_degenerate`).
    """

    quat: Float[Array, "*batch 4"]
    matrix: Float[Array, "*batch 3 3"]
    translation: Float[Array, "*batch 3"]
    scale: Float[Array, " *batch"]
    cost: Float[Array, " *batch"]
    rms: Float[Array, " *batch"]
    loss_scale: Float[Array, " *batch"]
    num_steps: Int[Array, " *batch"]
    converged: Bool[Array, " *batch"]
    message: Int[Array, " *batch"]
    degenerate: Bool[Array, " *batch"]

    @property
    def message_text(self):
        """Human-readable `message`: a `str` for an unbatched result, else a NumPy array of
        `str` with the batch shape. Needs concrete values (call it outside `jax.jit`)."""
        codes = np.asarray(self.message)
        texts = np.array([text for _, text in FIT_MESSAGES], dtype=object)
        out = texts[codes]
        return str(out) if codes.ndim == 0 else out


def _x64_enabled() -> bool:
    return jnp.result_type(float) == jnp.float64


def _fit_single(
    src, dst, w, init_q, loss_scale, *, loss, with_translation, with_scale, solver, max_steps
):
    dtype = src.dtype
    finite = jnp.all(jnp.isfinite(src)) & jnp.all(jnp.isfinite(dst)) & jnp.all(jnp.isfinite(w))
    if init_q is not None:
        finite = finite & jnp.all(jnp.isfinite(init_q))
    if loss_scale is not None:
        finite = finite & jnp.isfinite(loss_scale) & (loss_scale > 0)
    # A non-finite problem is swapped for a trivial one (all-zero weights, residual 0) so
    # that it cannot keep a batched while-loop spinning; its outputs are set to NaN below.
    src = jnp.where(finite, src, 0.0)
    dst = jnp.where(finite, dst, 0.0)
    w = jnp.where(finite, w, 0.0)
    if init_q is not None:
        init_q = jnp.where(finite, init_q, jnp.array([1.0, 0.0, 0.0, 0.0], dtype))
    if loss_scale is not None:
        loss_scale = jnp.where(finite, loss_scale, 1.0)

    degenerate = _degenerate_from_points(src, dst, w, True, default_atol(dtype)) & finite

    # ---- base point (warm start). Everything here is a reparametrisation of the same
    # minimum, so it is excluded from differentiation: the implicit function theorem at a
    # fixed base point gives the full derivative of the fitted transform.
    _, wsafe, mu_src, mu_dst, _, dst_c, _ = jax.lax.stop_gradient(
        _weighted_moments(src, dst, w, with_translation)
    )
    length = jnp.sqrt(jnp.sum(w * jnp.sum(dst_c * dst_c, axis=-1)) / wsafe)
    length = jnp.where(length > 0, length, 1.0)
    c_floor = jnp.sqrt(jnp.finfo(dtype).eps) * length

    def closed_form(weights):
        if init_q is None:
            r, t, s = _umeyama_core(src, dst, weights, with_translation, with_scale)
        else:
            r = quat_to_matrix(init_q)
            _, ws, ms, md, sc, _, hh = _weighted_moments(src, dst, weights, with_translation)
            if with_scale:
                var = jnp.sum(weights * jnp.sum(sc * sc, axis=-1)) / ws
                s = jnp.trace(r.T @ hh) / jnp.where(var > 0, var, 1.0)
            else:
                s = jnp.ones((), dtype)
            t = md - s * (r @ ms)
        s = jnp.where(jnp.isfinite(s) & (s > 0), s, 1.0)
        return r, t, s

    def residual_norms2(r, t, s):
        e = s * (src @ r.T) + t - dst
        return jnp.sum(e * e, axis=-1)

    def estimate_scale(r2):
        if loss_scale is not None:
            return loss_scale
        med = jnp.nanmedian(jnp.where(w > 0, jnp.sqrt(r2), jnp.nan))
        c = _LOSS_SCALE_FACTOR[loss] * med / _CHI3_MEDIAN
        return jnp.where(jnp.isfinite(c) & (c > c_floor), c, c_floor)

    r0, t0, s0 = closed_form(w)
    if loss == "l2":
        c = jnp.array(jnp.nan, dtype)
    elif init_q is not None:
        c = estimate_scale(residual_norms2(r0, t0, s0))
    else:
        # Robust warm start: a few closed-form IRLS steps (reweighted Umeyama), re-estimating
        # the default loss scale from the residuals each time.
        def irls(_, carry):
            r, t, s, _ = carry
            r2 = residual_norms2(r, t, s)
            c = estimate_scale(r2)
            r, t, s = closed_form(w * _irls_weight(loss, r2 / (c * c)))
            return r, t, s, c

        r0, t0, s0, _ = jax.lax.fori_loop(0, 10, irls, (r0, t0, s0, c_floor))
        c = estimate_scale(residual_norms2(r0, t0, s0))
    r0, t0, s0 = jax.lax.stop_gradient((r0, t0, s0))
    c_used = c if loss_scale is not None else jax.lax.stop_gradient(c)
    q0 = matrix_to_quat(r0)

    # ---- parameters: R = R0 exp(delta) (tangent space about R0, NaN-free at delta = 0),
    # s = s0 exp(sigma) (stays positive), t = mu_dst + L tau - s R mu_src (tau dimensionless).
    y0 = {"rot": jnp.zeros(3, dtype)}
    if with_translation:
        y0["trans"] = (t0 - mu_dst + s0 * (r0 @ mu_src)) / length
    if with_scale:
        y0["log_scale"] = jnp.zeros((), dtype)

    def transform(y, base):
        r0_, s0_, length_, _ = base
        r = r0_ @ rotvec_to_matrix(y["rot"])
        s = s0_ * jnp.exp(y["log_scale"]) if with_scale else s0_
        tau = length_ * y["trans"] if with_translation else jnp.zeros_like(y["rot"])
        return r, s, tau

    def residuals(y, args):
        src_c_, dst_c_, w_, c_, base = args
        r, s, tau = transform(y, base)
        e = s * (src_c_ @ r.T) + tau - dst_c_
        if loss == "l2":
            g = jnp.ones_like(w_)
        else:
            g = jnp.sqrt(_g_squared(loss, jnp.sum(e * e, axis=-1) / (c_ * c_)))
        length_, wsafe_ = base[2], base[3]
        return (jnp.sqrt(w_ / wsafe_) * g)[:, None] * e / length_

    base = (r0, s0 if with_scale else jnp.ones((), dtype), length, wsafe)
    # src_c/dst_c carry stop-gradient centroids: recompute them from the differentiable
    # points so that the gradient flows into src and dst.
    args = (src - mu_src, dst - mu_dst, w, c_used, base)
    # Workaround (optimistix 0.1.0): its trust-region searches start from a default-dtype
    # step size, so a float32 problem breaks lineax's structure check once
    # `jax_enable_x64` is on. Then (and only then) float64 is available: solve in it and
    # cast back.
    solve_dtype = jnp.float64 if dtype == jnp.float32 and _x64_enabled() else dtype

    def cast(tree, to):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x).astype(to), tree)

    args_s = cast(args, solve_dtype)
    sol = optx.least_squares(
        residuals, solver, cast(y0, solve_dtype), args_s, max_steps=max_steps, throw=False
    )
    y = cast(sol.value, dtype)

    _, s, tau = transform(y, base)
    quat = quat_multiply(q0, rotvec_to_quat(y["rot"]))
    quat = quat_canonicalize(quat_normalize(quat))
    matrix = quat_to_matrix(quat)
    if with_translation:
        t = mu_dst + tau - s * (matrix @ mu_src)
    else:
        t = jnp.zeros(3, dtype)
    r2 = residual_norms2(matrix, t, s)
    cost = jnp.sum(w * _rho(loss, r2, c_used))
    rms = jnp.sqrt(jnp.sum(w * r2) / wsafe)

    code = jnp.where(finite, _result_code(sol.result), _CODE["nonfinite_input"])
    nan = jnp.array(jnp.nan, dtype)

    def bad_to_nan(x):
        return jnp.where(finite, x, nan)

    return FitResult(
        quat=bad_to_nan(quat),
        matrix=bad_to_nan(matrix),
        translation=bad_to_nan(t),
        scale=bad_to_nan(jnp.asarray(s, dtype)),
        cost=bad_to_nan(cost),
        rms=bad_to_nan(rms),
        loss_scale=bad_to_nan(jnp.asarray(c_used, dtype)),
        num_steps=jnp.asarray(sol.stats["num_steps"], jnp.int32),
        converged=code == 0,
        message=code,
        degenerate=degenerate,
    )


def fit_rotation(
    src: Float[ArrayLike, "*batch N 3"],
    dst: Float[ArrayLike, "*batch N 3"],
    *,
    weights: Float[ArrayLike, "*batch N"] | None = None,
    loss: str = "l2",
    loss_scale: Float[ArrayLike, " *batch"] | None = None,
    with_translation: bool = False,
    with_scale: bool = False,
    init: Float[ArrayLike, "*batch 4"] | Float[ArrayLike, "*batch 3 3"] | None = None,
    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 256,
) -> FitResult:
    r"""Fit a rotation (and optionally translation and scale) to corresponding points.

    An optimistix least-squares solve, optionally under a robust loss.

    Minimises, over $R \in SO(3)$ (and $t$, $s > 0$ if requested),

    $$\sum_i w_i\, \rho\big(|s R\, \mathrm{src}_i + t - \mathrm{dst}_i|\big), \qquad
    \rho(r) = \begin{cases} r^2/2 & \texttt{"l2"} \\
    r^2/2 \text{ if } r \le c, \text{ else } c\,(r - c/2) & \texttt{"huber"} \\
    \tfrac{c^2}{2}\log(1 + r^2/c^2) & \texttt{"cauchy"} \end{cases}$$

    with $c$ = `loss_scale`, so that `dst ≈ scale * matrix @ src + translation`.

    The solve starts from the closed form (`umeyama`, or `kabsch` without translation and
    scale; for the robust losses refined by 10 closed-form IRLS reweightings) and updates
    it in the tangent space, $R = R_0 \exp(\delta)$ with $\delta \in \mathbb{R}^3$, so
    there is no singularity at $\delta = 0$ and no redundant quaternion-norm direction.
    The robust cost is handed to the least-squares solver through the residuals
    $\sqrt{w_i}\, g_i\, e_i$ with $g_i^2 = 2\rho(r_i)/r_i^2$ (smooth, $=1$ at $r_i=0$).

    Nothing raises at run time (the solve uses `throw=False`): failures show up in
    `converged` / `message`, so this is safe under `jax.vmap`. It is differentiable with
    respect to `src`, `dst`, `weights` (and an explicit `loss_scale`) by implicit
    differentiation (optimistix's default `ImplicitAdjoint`); the derivative is exact at a
    converged, non-degenerate solution.

    **Arguments:**

    - `src`: source points, shape `(..., N, 3)`.
    - `dst`: destination points, shape `(..., N, 3)`; batch shapes broadcast.
    - `weights`: optional non-negative weights, shape `(..., N)`; default all ones.
    - `loss`: `"l2"`, `"huber"` or `"cauchy"`.
    - `loss_scale`: $c > 0$ in the units of the points, scalar or shape `(...)`. Default:
        estimated from the warm-start residuals as $k\,\hat\sigma$ with
        $\hat\sigma = \operatorname{median}_i |e_i| / 1.5382$ (the per-axis noise for
        isotropic Gaussian residuals) and the 95%-efficiency constants $k = 1.345$ (Huber),
        $2.3849$ (Cauchy); floored at $\sqrt{\varepsilon}$ times the spread of `dst`. The
        default is data-dependent but treated as a constant for differentiation. Ignored
        for `"l2"`.
    - `with_translation`: also fit $t$; otherwise $t = 0$ (rotation about the origin).
    - `with_scale`: also fit $s > 0$; otherwise $s = 1$.
    - `init`: optional initial rotation, a quaternion `(..., 4)` or a matrix `(..., 3, 3)`;
        default: the closed form.
    - `solver`: any optimistix least-squares solver (or minimiser) instance; default
        `optimistix.LevenbergMarquardt(rtol, atol)`.
    - `rtol`, `atol`: tolerances of the default solver (ignored if `solver` is given);
        default `1e-10` in float64 and `1e-5` in float32. The unknowns are dimensionless
        (radians, translation in units of the spread of `dst`, log-scale).
    - `max_steps`: maximum number of solver steps.

    All options are keyword-only.

    **Returns:**

    A `FitResult` whose fields have the batch shape `(...)`. NaN/inf input gives NaN
    outputs with `converged=False` and `message == 4` (nonfinite_input). Degenerate input
    (fewer than 3 points with positive weight, or collinear/coincident points; see
    `fit_is_degenerate`) is fitted anyway and flagged with `degenerate=True`.
    """
    fn = "fit_rotation"
    if loss not in _LOSSES:
        raise ValueError(f"{fn}: `loss` must be one of {_LOSSES}, got {loss!r}")
    src, dst, w = _points_input(fn, src, dst, weights)
    dtype = src.dtype
    batch = src.shape[:-2]
    n = src.shape[-2]

    init_q = None
    if init is not None:
        init = as_float(init, "init").astype(dtype)
        if init.ndim >= 2 and init.shape[-2:] == (3, 3):
            init_q = matrix_to_quat(init)
        elif init.ndim >= 1 and init.shape[-1] == 4:
            init_q = quat_normalize(init)
        else:
            raise ValueError(
                f"{fn}: argument `init` must have shape (..., 4) or (..., 3, 3), "
                f"got {_fmt_shape(init.shape)}"
            )
        try:
            batch = np.broadcast_shapes(batch, init_q.shape[:-1])
        except ValueError:
            raise ValueError(
                f"{fn}: batch shape of `init` {_fmt_shape(init.shape)} does not broadcast with "
                f"src {_fmt_shape(src.shape)}"
            ) from None
        init_q = jnp.broadcast_to(init_q, batch + (4,))
    if loss_scale is not None and loss != "l2":
        if isinstance(loss_scale, (int, float)) and not loss_scale > 0:
            raise ValueError(f"{fn}: `loss_scale` must be positive, got {loss_scale}")
        loss_scale = as_float(loss_scale, "loss_scale").astype(dtype)
        try:
            batch = np.broadcast_shapes(batch, loss_scale.shape)
        except ValueError:
            raise ValueError(
                f"{fn}: shape of `loss_scale` {_fmt_shape(loss_scale.shape)} does not "
                f"broadcast with the batch shape of src {_fmt_shape(src.shape)}"
            ) from None
        loss_scale = jnp.broadcast_to(loss_scale, batch)
    else:
        loss_scale = None
    src = jnp.broadcast_to(src, batch + (n, 3))
    dst = jnp.broadcast_to(dst, batch + (n, 3))
    w = jnp.broadcast_to(w, batch + (n,))

    if solver is None:
        tol = default_atol(dtype)
        solver = optx.LevenbergMarquardt(
            rtol=tol if rtol is None else rtol, atol=tol if atol is None else atol
        )
    elif not isinstance(solver, (optx.AbstractLeastSquaresSolver, optx.AbstractMinimiser)):
        raise TypeError(
            f"{fn}: `solver` must be an optimistix least-squares solver or minimiser "
            f"instance, got {type(solver).__name__}"
        )

    single = functools.partial(
        _fit_single,
        loss=loss,
        with_translation=with_translation,
        with_scale=with_scale,
        solver=solver,
        max_steps=max_steps,
    )
    if not batch:
        return single(src, dst, w, init_q, loss_scale)
    size = int(np.prod(batch))
    flat = [
        None if x is None else x.reshape((size,) + x.shape[len(batch) :])
        for x in (src, dst, w, init_q, loss_scale)
    ]
    axes = tuple(None if x is None else 0 for x in flat)
    out = jax.vmap(single, in_axes=axes)(*flat)
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)
