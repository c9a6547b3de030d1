"""What `fit_rotation` returns: the fitted model (`FitResult`) and how the solve ended
(`FitStatus`)."""

from __future__ import annotations

import equinox as eqx
from jaxtyping import Array, Bool, Float, Int


class FitStatus(eqx.Enumeration):
    r"""How a `fit_rotation` solve ended: an `equinox.Enumeration`, as `optimistix.RESULTS`
    (also the status of [`jaxrot.manifold.least_squares`][], which never gives
    `nonfinite_input` or `tolerance_not_met`).

    `FitResult.status` is one of its items (batched like the other fields); compare it
    with `==` (`fit.status == FitStatus.successful` is a boolean array of the batch
    shape), and for an unbatched, concrete result `FitStatus[fit.status]` is the message.
    `FitResult.converged` is `status == FitStatus.successful`. The members, with their
    integer codes (`status._value`) and messages:

    - `successful` (0): successful; the tolerances are met at the returned solution.
    - `max_steps_reached` (1): the solver reached `max_steps` without converging.
    - `divergence` (2): the nonlinear solve diverged.
    - `nonfinite` (3): non-finite (inf or NaN) values appeared during the solve.
    - `nonfinite_input` (4): invalid input: a non-finite value (inf or NaN), a negative
      weight, no positive weight (all weights zero, or no points) or a non-positive
      `loss_scale`; no fit was attempted and the outputs are NaN.
    - `linear_solver_failure` (5): a linear solve inside the solver failed.
    - `tolerance_not_met` (6): the solver stopped, but a Newton step from its solution is
      larger than `atol + rtol * |y|`: the tolerances are finer than rounding allows.
    """

    successful = "successful"
    max_steps_reached = "the solver reached `max_steps` without converging"
    divergence = "the nonlinear solve diverged"
    nonfinite = "non-finite (inf or NaN) values appeared during the solve"
    nonfinite_input = (
        "invalid input: a non-finite value (inf or NaN), a negative weight, no positive "
        "weight (all weights zero, or no points) or a non-positive loss_scale; no fit was "
        "attempted and the outputs are NaN"
    )
    linear_solver_failure = "a linear solve inside the solver failed"
    tolerance_not_met = (
        "the solver stopped, but a Newton step from its solution is larger than "
        "atol + rtol * |y|: the tolerances are finer than rounding allows for this problem"
    )


def status_from_optimistix(result):
    """The `FitStatus` of an (unbatched) `optimistix.RESULTS` item; every failure that is
    not a nonlinear one is a linear solver's."""
    import optimistix as optx

    status = FitStatus.linear_solver_failure
    for theirs, ours in (
        (optx.RESULTS.successful, FitStatus.successful),
        (optx.RESULTS.nonlinear_max_steps_reached, FitStatus.max_steps_reached),
        (optx.RESULTS.nonlinear_divergence, FitStatus.divergence),
        (optx.RESULTS.nonfinite, FitStatus.nonfinite),
    ):
        status = FitStatus.where(result == theirs, ours, status)
    return status


class FitResult(eqx.Module):
    r"""The result of `fit_rotation`, a pytree (safe to return from `jit` and `vmap`).

    Under `jax.vmap` (or for batched input) every field gains the batch axes. The float
    fields have the dtype of the input points.

    The fitted model is `dst ≈ scale * matrix @ src + translation`.

    **Attributes:**

    - `quat`: canonical unit quaternion `[w, x, y, z]`, shape `(..., 4)`.
    - `matrix`: the same rotation as a matrix, shape `(..., 3, 3)`.
    - `translation`: shape `(..., 3)`; zeros unless `with_translation=True`.
    - `scale`: shape `(...)`; ones unless `with_scale=True`.
    - `cost`: the robust cost $\sum_i w_i \rho(|e_i|)$ at the solution, with
        $e_i = s R\,\mathrm{src}_i + t - \mathrm{dst}_i$ and $\rho(r) = r^2/2$ for
        `"l2"`; shape `(...)`.
    - `rms`: weighted RMS residual $\sqrt{\sum_i w_i |e_i|^2 / \sum_i w_i}$, shape `(...)`
        (invariant to scaling the weights, so its gradient with respect to them is
        orthogonal to them).
    - `loss_scale`: the loss scale $c$ used (the default estimate or the one passed in;
        `nan` for `"l2"`), shape `(...)`.
    - `num_steps`: number of steps of the solver (not counting the final Newton
        refinement, see `fit_rotation`), int, shape `(...)`.
    - `converged`: bool, shape `(...)`: `status == FitStatus.successful`, i.e. the solver
        succeeded *and* the tolerances asked for are met at the returned solution.
    - `status`: a `FitStatus` item, batched with shape `(...)` as optimistix's
        `Solution.result`: how the solve ended (see `FitStatus` for the members).
    - `degenerate`: bool, shape `(...)`: the rotation is not determined by the data;
        always equal to `fit_is_degenerate(src, dst, weights=weights,
        with_translation=with_translation)`.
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
    status: FitStatus
    degenerate: Bool[Array, " *batch"]
