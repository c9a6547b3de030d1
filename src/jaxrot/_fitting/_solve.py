r"""`fit_rotation`: the closed form refined by an optimistix least-squares solve,
optionally under a robust loss (optimistix and lineax are imported on first use).

One problem is solved by `_fit_single` in six steps, each a function here: validity and
sanitising, unit magnitude, the warm start (closed form and IRLS), the chart about it,
the solve with its Newton refinement, and the result in the units of the input.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp

from .._numerics._checks import (
    Flag,
    RealArrayLike,
    Tolerance,
    _fmt_shape,
    as_float,
    check_flag,
    check_tolerance,
)
from .._numerics._safe import guarded, safe_reciprocal, safe_sqrt
from .._numerics._tolerances import default_atol
from .._representations._linalg import polar_rotation, skew
from .._representations._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
)
from ._degeneracy import degeneracy_tolerances, degenerate
from ._inputs import (
    check_points,
    in_compute_dtype,
    join_batch,
    sanitize,
    valid_problem,
)
from ._linear_solve import dense_qr
from ._losses import LOSSES, default_loss_scale, g_squared, irls_weight, rho
from ._moments import similarity_scale, weighted_moments, weighted_rms
from ._scaling import point_exponent, times_pow2, weight_exponent
from ._status import FitResult, FitStatus, status_from_optimistix

_IRLS_STEPS = 10

# --------------------------------------------------------------------------------------
# One problem, step by step
# --------------------------------------------------------------------------------------


def _validity(src, dst, w, init_q, loss_scale):
    """Whether one problem defines a fit: the rule of every fitter, and a finite start and
    a positive, finite loss scale where they are given."""
    valid = valid_problem(src, dst, w)
    if init_q is not None:
        valid = valid & jnp.all(jnp.isfinite(init_q))
    if loss_scale is not None:
        valid = valid & jnp.isfinite(loss_scale) & (loss_scale > 0)
    return valid


def _sanitized(valid, src, dst, w, init_q, loss_scale):
    """An invalid problem swapped for a trivial one (all-zero weights, residual 0), so that
    it cannot keep a batched while-loop spinning; its outputs are set to NaN at the end."""
    src, dst, w = sanitize(valid, src, dst, w)
    if init_q is not None:
        init_q = jnp.where(valid, init_q, jnp.asarray([1.0, 0.0, 0.0, 0.0], init_q.dtype))
    if loss_scale is not None:
        loss_scale = jnp.where(valid, loss_scale, 1.0)
    return src, dst, w, init_q, loss_scale


def _at_unit_magnitude(src, dst, w, loss_scale):
    """One exponent for both point sets (a rigid fit and the loss scale are not invariant
    to rescaling one set alone), one for the weights. Returns the rescaled problem and the
    two exponents."""
    e_pts = jnp.maximum(point_exponent(src, w), point_exponent(dst, w))
    e_w = weight_exponent(w)
    if loss_scale is not None:
        loss_scale = times_pow2(loss_scale, -e_pts)
    problem = (times_pow2(src, -e_pts), times_pow2(dst, -e_pts), times_pow2(w, -e_w))
    return problem, loss_scale, e_pts, e_w


def _residual_norms2(src, dst, r, t, s):
    """|s R src_i + t - dst_i|^2 for every point."""
    e = s * (src @ r.T) + t[None, :] - dst
    return jnp.sum(e * e, axis=-1)


def _closed_form_start(src, dst, w, init_q, *, with_translation, with_scale):
    """(R, t, s) of the weighted closed form (Umeyama; R = the given start if any). An
    undefined or zero scale (coincident `src` points) starts at 1."""
    wsafe, mu_src, mu_dst, src_c, _, h = weighted_moments(src, dst, w, with_translation)
    r = polar_rotation(h) if init_q is None else quat_to_matrix(init_q)
    if with_scale:
        s = similarity_scale(r, h, src_c, w / wsafe)
        s = jnp.where(jnp.isfinite(s) & (s > 0), s, 1.0)
    else:
        s = jnp.ones((), src.dtype)
    return r, mu_dst - s * (r @ mu_src), s


def _warm_start(src, dst, w, init_q, loss_scale, c_floor, *, loss, **flags):
    """(R0, t0, s0, c): the closed form and the loss scale; for the robust losses refined
    by a few closed-form IRLS steps (reweighted Umeyama) that re-estimate the default loss
    scale from the residuals each time."""
    start = functools.partial(_closed_form_start, src, dst, init_q=init_q, **flags)

    def scale_of(r2):
        return loss_scale if loss_scale is not None else default_loss_scale(loss, r2, w, c_floor)

    r0, t0, s0 = start(w)
    if loss == "l2":
        return r0, t0, s0, jnp.array(jnp.nan, src.dtype)
    if init_q is None:

        def irls(_, carry):
            r, t, s, _ = carry
            r2 = _residual_norms2(src, dst, r, t, s)
            c = scale_of(r2)
            return (*start(w * irls_weight(loss, r2 / (c * c))), c)

        r0, t0, s0, _ = jax.lax.fori_loop(0, _IRLS_STEPS, irls, (r0, t0, s0, c_floor))
    return r0, t0, s0, scale_of(_residual_norms2(src, dst, r0, t0, s0))


# ---- The chart: unknowns y = (delta, tau, sigma) with R = R0 C(delta) (C the Cayley map,
# NaN-free and without a redundant direction), t = mu_dst + L tau - s R mu_src (tau
# dimensionless) and s = s0 exp(sigma) (stays positive). `base` = (R0, s0, L, sum w).


def _cayley(delta):
    """The rotation matrix of Gibbs vector delta/2 (the Cayley map; Rodrigues 1840):
    (I - S)^-1 (I + S) = I + 2 (S + S^2) / (1 + |v|^2) with S = S_v, v = delta/2. It equals
    exp(S_delta) to second order at 0 and is rational, so its derivatives are cheap."""
    v = 0.5 * delta
    sv = skew(v)
    return jnp.eye(3, dtype=delta.dtype) + (2.0 / (1.0 + v @ v)) * (sv + sv @ sv)


def _start_unknowns(r0, t0, s0, mu_src, mu_dst, length, *, with_translation, with_scale):
    """The unknowns y of the warm start."""
    parts = [jnp.zeros(3, r0.dtype)]
    if with_translation:
        parts.append((t0 - mu_dst + s0 * (r0 @ mu_src)) / length)
    if with_scale:
        parts.append(jnp.zeros(1, r0.dtype))
    return jnp.concatenate(parts)


def _model(y, base, *, with_translation, with_scale):
    """(R, s, L tau) of the unknowns y."""
    r0, s0, length, _ = base
    r = r0 @ _cayley(y[:3])
    s = s0 * jnp.exp(y[-1]) if with_scale else s0
    tau = length * y[3:6] if with_translation else jnp.zeros(3, y.dtype)
    return r, s, tau


def _weighted_errors(y, args, *, loss, **flags):
    """(e_i / L, w_i / sum w, g_i^2): the cost is 1/2 sum_i of their product."""
    src_c, dst_c, w, c, base = args
    r, s, tau = _model(y, base, **flags)
    e = s * (src_c @ r.T) + tau[None, :] - dst_c
    if loss == "l2":
        g2 = jnp.ones_like(w)
    else:
        g2 = g_squared(loss, jnp.sum(e * e, axis=-1) / (c * c))
    _, _, length, wsum = base
    return e / length, w / wsum, g2


def _residuals(y, args, **options):
    e, wn, g2 = _weighted_errors(y, args, **options)
    # sqrt(wn) is constant in y and g2 > 0: the Jacobian is finite at zero weights
    return (jnp.sqrt(wn) * jnp.sqrt(g2))[:, None] * e


def _cost(y, args, **options):
    # not through `_residuals`: sqrt(wn) has no derivative at a zero weight
    e, wn, g2 = _weighted_errors(y, args, **options)
    return 0.5 * jnp.sum(wn * g2 * jnp.sum(e * e, axis=-1))


def _solve_dtype(dtype):
    """Workaround (optimistix 0.1.0): its trust-region searches start from a default-dtype
    step size, so a float32 problem breaks lineax's structure check once `jax_enable_x64`
    is on. Then (and only then) float64 is available: solve in it and cast back."""
    x64 = jnp.result_type(float) == jnp.float64
    return jnp.float64 if dtype == jnp.float32 and x64 else dtype


def _cast(tree, dtype):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x).astype(dtype), tree)


def _newton_refinement(cost, y_star, args_const, args, solver_ok, rtol, atol):
    """A full Newton step on the cost, then a chord step with the same Hessian H.

    The solver's own test (a small accepted step) is also met once its step acceptance,
    which compares cost values, can no longer resolve the minimum (about sqrt(eps)
    relative); the gradient resolves it to about eps. The chord step is the remaining
    error: `small` says it is within atol + rtol |y| (optimistix's Cauchy test). Its
    derivative is the implicit-function derivative dy = -H^+ d(grad_y cost), the only one
    the result carries (`args_const` are constants, `args` differentiable)."""
    grad = jax.grad(cost)
    g, hvp = jax.linearize(lambda y: grad(y, args_const), y_star)
    hess = jax.vmap(hvp)(jnp.eye(y_star.shape[0], dtype=y_star.dtype))
    lam, vec = jnp.linalg.eigh(0.5 * (hess + hess.T))
    scale = jnp.max(jnp.abs(lam))
    h_pinv = vec @ (safe_reciprocal(lam, scale)[:, None] * vec.T)  # pseudo-inverse
    # Steps are taken only at a minimum the solver reported: H positive semi-definite (the
    # singular directions of a degenerate problem get no step).
    take = solver_ok & (lam[0] >= -64 * jnp.finfo(lam.dtype).eps * scale)
    step = -(h_pinv @ g)
    y = jnp.where(take & jnp.all(jnp.isfinite(step)), y_star + step, y_star)
    chord = -(h_pinv @ grad(y, args))
    chord_value = jax.lax.stop_gradient(chord)
    small = jnp.all(jnp.abs(chord_value) <= atol + rtol * jnp.abs(y))
    take = take & jnp.all(jnp.isfinite(chord_value))
    # the value of y + chord where taken, and the derivative of the chord step always
    return y + jnp.where(take, chord, chord - chord_value), small


def _solve(y0, args, *, solver, max_steps, rtol, atol, **options):
    """The optimistix solve and its Newton refinement. The solver only ever sees constants:
    the derivative is attached by `_newton_refinement` (implicit function theorem), so no
    tangent or cotangent goes through optimistix's loops. Returns (y, num_steps, status)."""
    import optimistix as optx

    dtype = y0.dtype
    solve_dtype = _solve_dtype(dtype)
    args_const = _cast(jax.lax.stop_gradient(args), solve_dtype)
    residuals = functools.partial(_residuals, **options)
    sol = optx.least_squares(
        residuals, solver, _cast(y0, solve_dtype), args_const, max_steps=max_steps, throw=False
    )
    status = status_from_optimistix(sol.result)
    y, small = _newton_refinement(
        functools.partial(_cost, **options),
        sol.value,
        args_const,
        _cast(args, solve_dtype),
        status == FitStatus.successful,
        rtol,
        atol,
    )
    status = FitStatus.where(
        (status == FitStatus.successful) & ~small, FitStatus.tolerance_not_met, status
    )
    return _cast(y, dtype), jnp.asarray(sol.stats["num_steps"], jnp.int32), status


def _fitted_transform(y, base, q0, mu_src, mu_dst, *, with_translation, with_scale):
    """(quat, matrix, t, s) of the unknowns y."""
    _, s, tau = _model(y, base, with_translation=with_translation, with_scale=with_scale)
    # the quaternion of _cayley(delta) is (1, delta/2) normalised
    half = jnp.concatenate([jnp.ones(1, y.dtype), 0.5 * y[:3]])
    quat = quat_canonicalize(quat_normalize(quat_multiply(q0, half)))
    matrix = quat_to_matrix(quat)
    if with_translation:
        t = mu_dst + tau - s * (matrix @ mu_src)
    else:
        t = jnp.zeros(3, y.dtype)
    return quat, matrix, t, s


def _cost_and_rms(src, dst, w, matrix, t, s, c, loss):
    """The robust cost and the weighted RMS residual. The normaliser of rms is
    differentiated too: rms is invariant to scaling the weights."""
    r2 = _residual_norms2(src, dst, matrix, t, s)
    wsum = jnp.sum(w)
    mean_r2 = guarded(wsum > 0, lambda total: jnp.sum(w * r2) / total, wsum, 0.0)
    return jnp.sum(w * rho(loss, r2, c)), safe_sqrt(mean_r2)


def _fit_single(
    src,
    dst,
    w,
    init_q,
    loss_scale,
    degenerate_tol,
    *,
    loss,
    with_translation,
    with_scale,
    solver,
    max_steps,
    rtol,
    atol,
):
    """`fit_rotation` of one problem (broadcast, in the compute dtype)."""
    dtype = src.dtype
    flags = dict(with_translation=with_translation, with_scale=with_scale)
    valid = _validity(src, dst, w, init_q, loss_scale)
    is_degenerate = degenerate(src, dst, w, with_translation, *degenerate_tol)
    src, dst, w, init_q, loss_scale = _sanitized(valid, src, dst, w, init_q, loss_scale)
    (src, dst, w), loss_scale, e_pts, e_w = _at_unit_magnitude(src, dst, w, loss_scale)

    # The base point is a reparametrisation of the same minimum, so it is excluded from
    # differentiation: the implicit function theorem at a fixed base point gives the full
    # derivative of the fitted transform.
    wsum, mu_src, mu_dst, _, dst_c, _ = jax.lax.stop_gradient(
        weighted_moments(src, dst, w, with_translation)
    )
    length = weighted_rms(w / wsum, dst_c)
    length = jnp.where(length > 0, length, 1.0)
    c_floor = jnp.sqrt(jnp.finfo(dtype).eps) * length
    r0, t0, s0, c = _warm_start(src, dst, w, init_q, loss_scale, c_floor, loss=loss, **flags)
    r0, t0, s0 = jax.lax.stop_gradient((r0, t0, s0))
    # an explicit loss scale is differentiated, the default estimate is not
    c = c if loss_scale is not None else jax.lax.stop_gradient(c)

    base = (r0, s0 if with_scale else jnp.ones((), dtype), length, wsum)
    y0 = _start_unknowns(r0, t0, s0, mu_src, mu_dst, length, **flags)
    # centred with the stop-gradient centroids, from the differentiable points, so that
    # the gradient flows into src and dst
    args = (src - mu_src[None, :], dst - mu_dst[None, :], w, c, base)
    y, num_steps, status = _solve(
        y0, args, solver=solver, max_steps=max_steps, rtol=rtol, atol=atol, loss=loss, **flags
    )
    quat, matrix, t, s = _fitted_transform(y, base, matrix_to_quat(r0), mu_src, mu_dst, **flags)
    cost, rms = _cost_and_rms(src, dst, w, matrix, t, s, c, loss)
    status = FitStatus.where(valid, status, FitStatus.nonfinite_input)

    def out(x, *exponents):
        """Back to the units of the input; NaN for invalid input."""
        x = jnp.asarray(x, dtype)
        for e in exponents:
            x = times_pow2(x, e)
        return jnp.where(valid, x, jnp.nan)

    return FitResult(
        quat=out(quat),
        matrix=out(matrix),
        translation=out(t, e_pts),
        scale=out(s),
        cost=out(cost, e_pts, e_pts, e_w),
        rms=out(rms, e_pts),
        loss_scale=out(c, e_pts),
        num_steps=num_steps,
        converged=status == FitStatus.successful,
        status=status,
        degenerate=is_degenerate,
    )


# --------------------------------------------------------------------------------------
# Batches
# --------------------------------------------------------------------------------------


def _default_solver(solver, dtype, rtol, atol):
    """(solver, rtol, atol): Levenberg-Marquardt with the dense QR solve unless a solver is
    given; then its own tolerances (where it has them) are those of the convergence test."""
    tol = default_atol(dtype)
    if solver is not None:
        return solver, getattr(solver, "rtol", tol), getattr(solver, "atol", tol)
    import optimistix as optx

    rtol = tol if rtol is None else rtol
    atol = tol if atol is None else atol
    return optx.LevenbergMarquardt(rtol=rtol, atol=atol, linear_solver=dense_qr()), rtol, atol


def _problem_shapes(single, inputs, shared, batched):
    """The shapes of `single`'s result for one problem, and the batch axis (if any)."""
    lead = inputs[0].shape[:1] if batched else ()
    structs = [
        None if x is None else jax.ShapeDtypeStruct(x.shape[len(lead) :], x.dtype) for x in inputs
    ]
    return jax.eval_shape(single, *structs, *shared), lead


def _no_fit(single, inputs, shared, batched):
    """The result of problems without points (N = 0), which define no fit: NaN outputs,
    `FitStatus.nonfinite_input`, degenerate; nothing to solve (or compile)."""
    shapes, lead = _problem_shapes(single, inputs, shared, batched)

    def fill(s):
        value = jnp.nan if jnp.issubdtype(s.dtype, jnp.floating) else 0
        return jnp.full(lead + s.shape, value, s.dtype)

    res = jax.tree_util.tree_map(fill, shapes)
    code = FitStatus.nonfinite_input._value
    return eqx.tree_at(
        lambda r: (r.status._value, r.degenerate),
        res,
        (jnp.full(lead, code), jnp.ones(lead, bool)),
    )


def _map_over_problems(single, inputs, shared, batched: bool):
    """`single(*problem, *shared)` for one problem, or for each problem of a flat batch
    (the leading axis of the non-None `inputs`) as one vmap."""
    if inputs[0].shape[-2] == 0:
        return _no_fit(single, inputs, shared, batched)
    if not batched:
        return single(*inputs, *shared)
    if inputs[0].shape[0] == 0:
        # Nothing to solve (and optimistix's batched loops cannot run on empty batches):
        # empty outputs of the right shapes.
        shapes, _ = _problem_shapes(single, inputs, shared, batched)
        return jax.tree_util.tree_map(lambda s: jnp.zeros((0,) + s.shape, s.dtype), shapes)
    axes = tuple(None if x is None else 0 for x in inputs) + (None,) * len(shared)
    return jax.vmap(single, in_axes=axes)(*inputs, *shared)


def _flat_problems(batch, src, dst, w, init, loss_scale):
    """The inputs broadcast to `batch` and flattened to one batch axis (none for an
    unbatched problem), outside the compiled program: every batch shape of one size
    shares one compilation."""
    size = (math.prod(batch),) if batch else ()

    def flat(x, core):
        if x is None:
            return None
        core = x.shape[x.ndim - core :] if core else ()
        if x.shape == size + core:
            return x
        return jnp.reshape(jnp.broadcast_to(x, batch + core), size + core)

    init_core = 2 if init is not None and init.ndim >= 2 and init.shape[-2:] == (3, 3) else 1
    return (
        flat(src, 2),
        flat(dst, 2),
        flat(w, 1),
        flat(init, init_core),
        flat(loss_scale, 0),
    )


@eqx.filter_jit
def _fit_jit(
    src,
    dst,
    w,
    init,
    loss_scale,
    degenerate_tol,
    *,
    batched,
    loss,
    with_translation,
    with_scale,
    solver,
    rtol,
    atol,
    max_steps,
):
    """Everything of `fit_rotation` after validation and flattening, compiled once per
    configuration and shape: the options are static (hashed), the arrays (in the compute
    dtype) traced."""
    if w is None:
        w = jnp.ones(src.shape[:-1], src.dtype)
    init_q = None
    if init is not None:
        if init.ndim >= 2 and init.shape[-2:] == (3, 3):
            init_q = matrix_to_quat(init)
        else:
            init_q = quat_normalize(init)
    solver, rtol, atol = _default_solver(solver, src.dtype, rtol, atol)
    single = functools.partial(
        _fit_single,
        loss=loss,
        with_translation=with_translation,
        with_scale=with_scale,
        solver=solver,
        max_steps=max_steps,
        rtol=rtol,
        atol=atol,
    )
    inputs = (src, dst, w, init_q, loss_scale)
    return _map_over_problems(single, inputs, (degenerate_tol,), batched)


def fit_rotation(
    src: RealArrayLike,
    dst: RealArrayLike,
    *,
    weights: RealArrayLike | None = None,
    loss: str = "l2",
    loss_scale: RealArrayLike | None = None,
    with_translation: Flag = False,
    with_scale: Flag = False,
    init: RealArrayLike | None = None,
    solver: Any = None,
    rtol: Tolerance = None,
    atol: Tolerance = None,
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

    The solve starts from the closed form (`umeyama` with the same options; for the robust
    losses refined by 10 closed-form IRLS reweightings) and updates it in a chart about
    it, $R = R_0\, C(\delta)$ with $\delta \in \mathbb{R}^3$ and the Cayley map
    $C(\delta) = (I - S_{\delta/2})^{-1}(I + S_{\delta/2})$ ($= \exp(S_\delta)$ to second
    order), so there is no singularity at $\delta = 0$ and no redundant quaternion-norm
    direction. The robust cost is handed to the least-squares solver through the
    residuals $\sqrt{w_i}\, g_i\, e_i$ with $g_i^2 = 2\rho(r_i)/r_i^2$ (smooth, $=1$ at
    $r_i=0$). Where the solver succeeds and the Hessian $H$ of the cost is positive
    semi-definite, a full Newton step on the cost follows, then a second (chord) step with
    the same $H$: that last step is the remaining error, and `converged` means that it is
    within `atol + rtol * |y|` in every component of the (dimensionless) unknowns $y$,
    i.e. the tolerances asked for are met (otherwise `status` is
    `FitStatus.tolerance_not_met`: the tolerances are finer than rounding allows).

    Compiled once per configuration, number of points and number of problems (batches
    are flattened before the compiled program, so every batch shape of one size shares
    it): an eager call runs one cached program (the options are static, the arrays
    traced), so loops of eager calls (and of eager `jax.grad` through it) neither
    recompile nor grow in memory. Problems without points (N = 0) are not solved.

    Nothing raises at run time (the solve uses `throw=False`): failures show up in
    `converged` / `status`, so this is safe under `jax.vmap`, `jax.pmap` and `jax.jit`.
    It is differentiable with respect to `src`, `dst`, `weights` (and an explicit
    `loss_scale`) by the implicit function theorem at the returned solution; the
    derivative is exact at a converged, non-degenerate solution.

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
        `optimistix.LevenbergMarquardt(rtol, atol)` with a dense QR linear solver (lineax's
        own QR fails under `pmap`/`shard_map`, and so may a solver passed here).
    - `rtol`, `atol`: tolerances of the default solver and of the convergence test
        (ignored if `solver` is given: then the solver's own `rtol`, `atol` are used);
        default `1e-10` in float64 and `1e-5` in float32 and half precision. The unknowns
        are dimensionless (radians, translation in units of the spread of `dst`, log-scale).
    - `max_steps`: maximum number of solver steps.

    All options are keyword-only.

    **Returns:**

    A `FitResult` whose fields have the batch shape `(...)` and whose float fields have
    the dtype of the input (float16 and bfloat16 are computed in float32). Input that
    defines no fit (inf/NaN, a negative weight, no positive weight (all-zero weights,
    N = 0), a non-positive `loss_scale`) gives NaN outputs with `converged=False` and
    `status == FitStatus.nonfinite_input`. Degenerate input (one or two points with
    positive weight, or collinear/coincident points; see `fit_is_degenerate` with the same
    `with_translation`) is fitted anyway and flagged with `degenerate=True`. The results
    are equivariant under rescaling the points (and the cost under rescaling the weights)
    at any magnitude.
    """
    import optimistix as optx

    fn = "fit_rotation"
    if not isinstance(loss, str) or loss not in LOSSES:
        raise ValueError(f"{fn}: `loss` must be one of {LOSSES}, got {loss!r}")
    src, dst, w, batch = check_points(fn, src, dst, weights)
    dtype = src.dtype
    if init is not None:
        init = as_float(init, "init", fn=fn).astype(dtype)
        if init.ndim >= 2 and init.shape[-2:] == (3, 3):
            init_batch = init.shape[:-2]
        elif init.ndim >= 1 and init.shape[-1] == 4:
            init_batch = init.shape[:-1]
        else:
            raise ValueError(
                f"{fn}: argument `init` must have shape (..., 4) or (..., 3, 3), "
                f"got {_fmt_shape(init.shape)}"
            )
        batch = join_batch(
            batch,
            init_batch,
            f"{fn}: batch shape of `init` {_fmt_shape(init.shape)} does not broadcast with "
            f"src {_fmt_shape(src.shape)}",
        )
    if loss_scale is not None and loss != "l2":
        if isinstance(loss_scale, (int, float)) and not loss_scale > 0:
            raise ValueError(f"{fn}: `loss_scale` must be positive, got {loss_scale}")
        loss_scale = as_float(loss_scale, "loss_scale", fn=fn).astype(dtype)
        batch = join_batch(
            batch,
            loss_scale.shape,
            f"{fn}: shape of `loss_scale` {_fmt_shape(loss_scale.shape)} does not "
            f"broadcast with the batch shape of src {_fmt_shape(src.shape)}",
        )
    else:
        loss_scale = None
    if solver is not None and not isinstance(
        solver, (optx.AbstractLeastSquaresSolver, optx.AbstractMinimiser)
    ):
        raise TypeError(
            f"{fn}: `solver` must be an optimistix least-squares solver or minimiser "
            f"instance, got {type(solver).__name__}"
        )
    res = _fit_jit(
        *_flat_problems(batch, *in_compute_dtype(src, dst, w, init, loss_scale)),
        degeneracy_tolerances(dtype),
        batched=bool(batch),
        loss=loss,
        with_translation=check_flag(fn, "with_translation", with_translation),
        with_scale=check_flag(fn, "with_scale", with_scale),
        solver=solver,
        rtol=check_tolerance(fn, "rtol", rtol),
        atol=check_tolerance(fn, "atol", atol),
        max_steps=int(max_steps),
    )

    def restore(x):
        # No op where nothing changes: under an eager `jax.grad` every op here is traced
        # on each call (11 casts cost more than the compiled fit's own dispatch).
        if batch and x.shape != batch + x.shape[1:]:
            x = jnp.reshape(x, batch + x.shape[1:])
        if jnp.issubdtype(x.dtype, jnp.floating) and x.dtype != dtype:
            x = x.astype(dtype)
        return x

    return jax.tree_util.tree_map(restore, res)
