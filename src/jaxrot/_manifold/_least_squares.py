r"""`least_squares`: nonlinear least squares over pytrees of `Rotation`, `RigidTransform`
and arrays, an optimistix solve in the tangent space at a base point that is re-centred
on the estimate (optimistix and lineax are imported on first use: `import jaxrot` stays
light).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int, PyTree

from .._fitting._linear_solve import dense_qr
from .._fitting._solve import _solve_dtype as _fit_solve_dtype
from .._fitting._status import FitStatus, status_from_optimistix
from .._numerics._checks import Flag, Tolerance, _fmt_shape, check_flag, check_tolerance
from .._numerics._safe import safe_reciprocal
from .._numerics._tolerances import compute_dtype, default_atol
from ._tangent import _check_perturbation, _is_group, _plus_tree, _tangent_shape

_FN = "manifold.least_squares"

# A chart step whose rotation parts are all within this angle ends the re-centring: there
# the right Jacobian of exp, whose singular values are 1 and sin(|phi|/2) / (|phi|/2), is
# within 10 % of the identity (0.90 at pi/2), so the solver's step test in the chart is
# one on the group; it becomes singular at |phi| = 2 pi.
_CHART_RADIUS = 0.5 * math.pi


class LeastSquaresResult(eqx.Module):
    r"""The result of [`jaxrot.manifold.least_squares`][], a pytree (safe to return from
    `jit` and `vmap`; under `jax.vmap` every field gains the batch axis).

    With $r(x)$ the residuals of `residual_fn` flattened to $m$ entries and $n$ the number
    of tangent coordinates (the size of `ravel_pytree(zero_tangents(x0))[0]`):

    **Attributes:**

    - `value`: the estimate $x^\star$, a pytree of the structure of `x0`, each leaf of
        its type and shape.
    - `status`: a `FitStatus` item (the enumeration of `fit_rotation`), batched with
        shape `(...)`: `successful`, `max_steps_reached` (in a chart, or `max_charts`
        re-centrings without a small step), `divergence`, `nonfinite` (a non-finite
        residual or Jacobian during the solve, e.g. a NaN in `x0` or `args`) or
        `linear_solver_failure`.
    - `converged`: bool, shape `(...)`: `status == FitStatus.successful`.
    - `num_steps`: the solver's steps over all charts, int, shape `(...)`.
    - `num_charts`: how many charts (solves) were run, int, shape `(...)`, at least 1.
    - `cost`: $\tfrac12 |r(x^\star)|^2$, shape `(...)` (optimistix's convention).
    - `covariance`: `None` unless asked for; then the $n \times n$ covariance of the
        tangent $\delta$ of $x^\star \oplus \delta$, shape `(..., n, n)`: the
        Gauss-Newton $(J^T J)^{-1}$ with $J = \partial r(x^\star \oplus \delta) /
        \partial \delta$ at $\delta = 0$, times $\hat\sigma^2 = |r|^2 / (m - n)$ with
        `scale_covariance=True`. Rows and columns in the order of
        `jax.flatten_util.ravel_pytree(zero_tangents(x0))`; NaN where $J$ is
        rank-deficient (to rounding) or, scaled, where $m \le n$.
    """

    value: PyTree
    status: FitStatus
    converged: Bool[Array, " *batch"]
    num_steps: Int[Array, " *batch"]
    num_charts: Int[Array, " *batch"]
    cost: Float[Array, " *batch"]
    covariance: Float[Array, "*batch n n"] | None


# --------------------------------------------------------------------------------------
# Input checks (trace time)
# --------------------------------------------------------------------------------------


def _check_x0(x0):
    """The leaves of `x0` (groups as one leaf): at least one, each a group or a float
    array, else a `ValueError` naming `least_squares` and `x0`."""
    leaves = jax.tree_util.tree_leaves(x0, is_leaf=_is_group)
    if not leaves:
        raise ValueError(
            f"{_FN}: argument `x0` must hold at least one Rotation, RigidTransform or array "
            f"leaf, got {type(x0).__name__} with no leaves"
        )
    for leaf in leaves:
        if _is_group(leaf):
            continue
        if not hasattr(leaf, "dtype") and not isinstance(leaf, float | int):
            raise ValueError(
                f"{_FN}: argument `x0` must hold Rotation, RigidTransform or float array "
                f"leaves, got a leaf of type {type(leaf).__name__}"
            )
        if not jnp.issubdtype(jnp.result_type(leaf), jnp.floating):
            raise ValueError(
                f"{_FN}: argument `x0` must hold float arrays (they are optimised), got a "
                f"leaf of dtype {jnp.result_type(leaf)}"
            )


def _check_output(out):
    """Residuals (inside the shape trace): a pytree of float arrays with at least one
    entry, else a `ValueError` naming `residual_fn`."""
    leaves = jax.tree_util.tree_leaves(out, is_leaf=_is_group)
    bad = [v for v in leaves if not isinstance(v, jax.Array)]
    if bad or not leaves:
        got = type(bad[0]).__name__ if bad else f"{type(out).__name__} with no array leaves"
        raise ValueError(
            f"{_FN}: argument `residual_fn` must return an array (or a pytree of arrays) "
            f"of residuals, got {got}"
        )
    for v in leaves:
        if not jnp.issubdtype(v.dtype, jnp.floating):
            raise ValueError(
                f"{_FN}: argument `residual_fn` must return float residuals, got dtype "
                f"{v.dtype} of shape {_fmt_shape(tuple(v.shape))}"
            )
    if sum(v.size for v in leaves) == 0:
        raise ValueError(f"{_FN}: argument `residual_fn` returned no residuals (size 0)")


def _check_residuals(residual_fn, x0, args):
    """`residual_fn` is a function whose residuals at `x0` pass `_check_output` (traced
    for their shapes only, nothing is computed)."""
    if not callable(residual_fn):
        raise ValueError(
            f"{_FN}: argument `residual_fn` must be a function `residual_fn(x, args)`, got "
            f"{type(residual_fn).__name__}"
        )

    def checked(x, a):
        out = residual_fn(x, a)
        _check_output(out)
        return out

    jax.eval_shape(checked, x0, args)


def _check_count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{_FN}: option `{name}` must be a positive int, got {value!r}")
    return value


def _tangent_dtype(x0):
    leaves = jax.tree_util.tree_leaves(x0, is_leaf=_is_group)
    return jnp.result_type(*(v.wxyz if _is_group(v) else v for v in leaves))


# --------------------------------------------------------------------------------------
# The solve
# --------------------------------------------------------------------------------------


def _zeros(x):
    """Zero tangents of `x` (checked leaves), in each leaf's float dtype."""

    def leaf(v):
        dtype = v.wxyz.dtype if _is_group(v) else jnp.result_type(v)
        return jnp.zeros(_tangent_shape(v), dtype)

    return jax.tree_util.tree_map(leaf, x, is_leaf=_is_group)


def _as_float_arrays(x):
    """Array leaves of `x` as JAX float arrays (Python floats included)."""
    return jax.tree_util.tree_map(
        lambda v: v if _is_group(v) else jnp.asarray(v, jnp.result_type(v)), x, is_leaf=_is_group
    )


def _solve_dtype(dtype):
    """The dtype of the solve: float32 for half precision (no kernels), then
    `fit_rotation`'s optimistix 0.1.0 workaround (float32 solved in float64 when
    `jax_enable_x64` is on)."""
    return jnp.dtype(_fit_solve_dtype(compute_dtype(dtype)))


def _cast(x, dtype):
    """Every float leaf of `x` (the arrays inside groups included) in `dtype`."""
    return jax.tree_util.tree_map(lambda v: v if v.dtype == dtype else v.astype(dtype), x)


def _cast_back(res, x0, dtype):
    """The result in the dtypes of the input: each leaf of `value` in its start's dtype,
    cost and covariance in the tangent dtype."""
    if jnp.dtype(res.cost.dtype) == jnp.dtype(dtype):
        return res
    return LeastSquaresResult(
        value=jax.tree_util.tree_map(lambda v, v0: v.astype(v0.dtype), res.value, x0),
        status=res.status,
        converged=res.converged,
        num_steps=res.num_steps,
        num_charts=res.num_charts,
        cost=res.cost.astype(dtype),
        covariance=None if res.covariance is None else res.covariance.astype(dtype),
    )


def _largest_angle(x, delta):
    """The largest rotation angle |phi| among the group leaves' tangents (0 if none)."""
    angles = [jnp.zeros(())]
    for v, d in zip(
        jax.tree_util.tree_leaves(x, is_leaf=_is_group),
        jax.tree_util.tree_leaves(delta),
        strict=True,
    ):
        if _is_group(v):
            phi = d[..., :3]
            angles.append(jnp.max(jnp.sqrt(jnp.sum(phi * phi, axis=-1))).astype(angles[0].dtype))
    return jnp.max(jnp.stack(angles))


def _flat(tree):
    """The residuals as one vector (the solver then works on dense matrices)."""
    return jnp.concatenate([jnp.ravel(v) for v in jax.tree_util.tree_leaves(tree)])


def _covariance(s, vt, r, *, scale):
    """(J^T J)^-1 = V S^-2 V^T from the SVD of J (times |r|^2 / (m - n) with `scale`), NaN
    where J is rank-deficient to rounding or r is not finite. The Gauss-Newton
    covariance of a least-squares estimate (Nocedal and Wright 2006, sec. 10.3; the
    sigma^2 scaling as Bates and Watts 1988, sec. 2.3)."""
    # n from V's columns: with full_matrices=False, vt has min(m, n) rows
    m, n = r.shape[0], vt.shape[1]
    eps = jnp.finfo(s.dtype).eps
    ok = (s[-1] > max(m, n) * eps * s[0]) & jnp.all(jnp.isfinite(r)) if m >= n else False
    cov = (vt.T / (s * s)[None, :]) @ vt
    cov = 0.5 * (cov + cov.T)
    if scale:
        cov = cov * (r @ r) / (m - n) if m > n else cov * jnp.nan
    return jnp.where(ok, cov, jnp.nan)


@eqx.filter_jit
def _least_squares_jit(
    residual_fn, x0, args, solver, *, max_steps, max_charts, covariance, scale, perturbation
):
    """Everything after the checks, compiled once per function, solver, options and
    shapes (`residual_fn` and the solver's non-array fields are static, `max_charts` is
    traced)."""
    import optimistix as optx
    from jax.flatten_util import ravel_pytree

    # The unknowns as one vector y = ravel_pytree(delta): optimistix and lineax then
    # handle one dense Jacobian instead of a pytree of blocks (cheaper to compile).
    zeros, unravel = ravel_pytree(_zeros(x0))

    def chart_residuals(y, base_and_args):
        base, user_args = base_and_args
        return _flat(
            residual_fn(_plus_tree(_FN, "delta", base, unravel(y), perturbation), user_args)
        )

    def cond(carry):
        charts, _, status, _, far = carry
        return (charts < max_charts) & far & (status == FitStatus.successful)

    def body(carry):
        charts, x, _, steps, _ = carry
        sol = optx.least_squares(
            chart_residuals, solver, zeros, (x, args), max_steps=max_steps, throw=False
        )
        status = status_from_optimistix(sol.result)
        delta = unravel(sol.value)
        far = _largest_angle(x, delta) > _CHART_RADIUS
        steps = steps + jnp.asarray(sol.stats["num_steps"], jnp.int32)
        return charts + 1, _plus_tree(_FN, "delta", x, delta, perturbation), status, steps, far

    start = (jnp.int32(0), x0, FitStatus.successful, jnp.int32(0), jnp.array(True))
    charts, x, status, steps, far = jax.lax.while_loop(cond, body, start)
    # Charts ran out while the steps were still large: not converged.
    status = FitStatus.where(
        (status == FitStatus.successful) & far, FitStatus.max_steps_reached, status
    )

    # A last Gauss-Newton step from a successful solve, y = -J^+ r in the chart at the
    # estimate. The solvers' step acceptance compares cost values, which resolve the
    # minimum only to about sqrt(eps) relative (so no cost comparison here either);
    # J^T r resolves it to about eps.
    r, jvp = jax.linearize(lambda y: chart_residuals(y, (x, args)), zeros)
    jac = jax.vmap(jvp, out_axes=1)(jnp.eye(zeros.shape[0], dtype=zeros.dtype))
    u, s, vt = jnp.linalg.svd(jac, full_matrices=False)
    step = -(vt.T @ (safe_reciprocal(s, s[0]) * (u.T @ r)))
    take = (status == FitStatus.successful) & jnp.all(jnp.isfinite(step))
    step = jnp.where(take, step, 0.0)
    # the residuals there to first order: the error, O(|step|^2), is below rounding
    x, r = _plus_tree(_FN, "delta", x, unravel(step), perturbation), r + jac @ step

    # The covariance is that of J before the step: J moves by O(|step|), below rounding.
    cost = 0.5 * (r @ r)
    status = FitStatus.where(jnp.isfinite(cost), status, FitStatus.nonfinite)
    return LeastSquaresResult(
        value=x,
        status=status,
        converged=status == FitStatus.successful,
        num_steps=steps,
        num_charts=charts,
        cost=cost,
        covariance=_covariance(s, vt, r, scale=scale) if covariance else None,
    )


def least_squares(
    residual_fn: Callable[[PyTree, Any], PyTree],
    x0: PyTree,
    args: PyTree = None,
    *,
    solver: Any = None,
    rtol: Tolerance = None,
    atol: Tolerance = None,
    max_steps: int = 256,
    max_charts: int = 8,
    covariance: Flag = False,
    scale_covariance: Flag = False,
    perturbation: str = "right",
) -> LeastSquaresResult:
    r"""Minimise $\tfrac12 |r(x)|^2$ over a pytree $x$ of `Rotation`, `RigidTransform` and
    array leaves: an optimistix least-squares solve in the tangent space, on the manifold.

    The solver sees the residuals as a function of a tangent $\delta$ at a base point
    $x_k$, $\delta \mapsto r(x_k \oplus \delta)$ with
    $x_k \oplus \delta = $ `rplus(x_k, delta)` (the right perturbation
    $x \exp(\delta^\wedge)$ of [`jaxrot.manifold.rplus`][]; with `perturbation="left"`,
    `lplus(x_k, delta)`, $\exp(\delta^\wedge) x$), started at $\delta = 0$ and
    $x_0 = $ `x0`. A chart is good only locally (at $|\phi| = 2\pi$ the map is singular),
    so the base point is re-centred: after a solve ending at $\delta^\star$, $x_{k+1} =
    x_k \oplus \delta^\star$, and the solve runs again from $x_{k+1}$ while some rotation
    part of $\delta^\star$ is larger than $\pi/2$ (there the right Jacobian of exp is
    within 10 % of the identity, so the solver's step test in the chart is one on the
    group), at most `max_charts` times (a bounded `lax.while_loop`). A start near the
    solution takes one chart; one 170 degrees away two. A successful solve ends with one
    Gauss-Newton step $\delta = -J^+ r$ at the estimate: the solvers accept steps by
    comparing costs, which locate the minimum only to about $\sqrt{\varepsilon}$
    relative, and $J^T r$ locates it to rounding.

    The default solver is Levenberg-Marquardt, `optimistix.LevenbergMarquardt(rtol,
    atol)` with a dense QR linear solver; any optimistix least-squares solver (or
    minimiser) instance is accepted (`optimistix.GaussNewton`, `optimistix.Dogleg`, ...).
    Nothing raises at run time (optimistix's `throw=False`): failures are in `status`
    (per problem under `jax.vmap`), so it is safe under `jit` and `vmap`. The solve is
    compiled once per `residual_fn`, solver, options (but `max_charts`) and shapes
    (`eqx.filter_jit`): repeated eager calls with the same function do not recompile.
    Residuals that are not finite at the estimate give `FitStatus.nonfinite`. float32
    input is solved in float64 when `jax_enable_x64` is on (optimistix 0.1.0's
    trust-region searches mix dtypes otherwise), half precision in float32; the result
    has the input's dtypes.
    Reverse-mode derivatives through the solve are not available (the re-centring is a
    `lax.while_loop`); `fit_rotation` is the differentiable point fitter.

    With `covariance=True` the result carries the covariance of the tangent at the
    estimate, the Gauss-Newton $(J^T J)^{-1}$, $J = \partial r(x^\star \oplus \delta) /
    \partial \delta|_{\delta = 0}$: the covariance of $\delta$ in
    $x_{\text{true}} = x^\star \oplus \delta$ when the residuals are whitened (each
    divided by its noise standard deviation). With `scale_covariance=True` it is
    multiplied by the residual variance $\hat\sigma^2 = |r|^2 / (m - n)$ (for residuals of
    one unknown noise level). Its rows follow
    `jax.flatten_util.ravel_pytree(zero_tangents(x0))`: the leaves in `jax.tree` order,
    each tangent raveled C-order, a `RigidTransform`'s as $(\phi, \rho)$.

    **Arguments:**

    - `residual_fn`: `residual_fn(x, args)`, returning an array (or a pytree of float
      arrays) of residuals $r$, any shapes, $m$ entries in all.
    - `x0`: the start, a pytree of `Rotation`, `RigidTransform` and float array leaves
      (batched leaves are one problem with more unknowns: shape `(..., 4)` quaternions
      give `(..., 3)` tangents); `jax.vmap` over it for a batch of problems.
    - `args`: any pytree, passed to `residual_fn` unchanged.
    - `solver`: an optimistix least-squares solver or minimiser instance; default
      Levenberg-Marquardt as above.
    - `rtol`, `atol`: the default solver's tolerances (ignored if `solver` is given);
      default `1e-10` in float64, `1e-5` in float32.
    - `max_steps`: the most solver steps in one chart.
    - `max_charts`: the most charts (re-centrings).
    - `covariance`: also return the tangent covariance.
    - `scale_covariance`: multiply it by $\hat\sigma^2$.
    - `perturbation`: `"right"` (`rplus`) or `"left"` (`lplus`): the chart, and the
      tangent of the covariance (for a rotation the left covariance is
      $R\,\Sigma_{\text{right}} R^T$).

    All options are keyword-only.

    **Returns:**

    A [`jaxrot.manifold.LeastSquaresResult`][]: `value` (the structure of `x0`),
    `status`, `converged`, `num_steps`, `num_charts`, `cost` (shape `()` for one problem)
    and `covariance` (shape `(n, n)`, or `None`).
    """
    import optimistix as optx

    _check_x0(x0)
    x0 = _as_float_arrays(x0)
    _check_residuals(residual_fn, x0, args)
    dtype = _tangent_dtype(x0)
    if solver is None:
        tol = default_atol(dtype)
        rtol = check_tolerance(_FN, "rtol", rtol)
        atol = check_tolerance(_FN, "atol", atol)
        solver = optx.LevenbergMarquardt(
            rtol=tol if rtol is None else rtol,
            atol=tol if atol is None else atol,
            linear_solver=dense_qr(),
        )
    elif not isinstance(solver, optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser):
        raise ValueError(
            f"{_FN}: argument `solver` must be an optimistix least-squares solver or "
            f"minimiser instance, got {type(solver).__name__}"
        )
    res = _least_squares_jit(
        residual_fn,
        _cast(x0, _solve_dtype(dtype)),
        args,
        solver,
        max_steps=_check_count("max_steps", max_steps),
        # an array: traced, so another max_charts does not recompile
        max_charts=jnp.asarray(_check_count("max_charts", max_charts), jnp.int32),
        covariance=check_flag(_FN, "covariance", covariance),
        scale=check_flag(_FN, "scale_covariance", scale_covariance),
        perturbation=_check_perturbation(_FN, perturbation),
    )
    return _cast_back(res, x0, dtype)
