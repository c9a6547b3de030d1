r"""`average_rotations`: the chordal, geodesic (Karcher), L1 (Weiszfeld) and robust (IRLS)
means of a batch of `Rotation`s; the quaternion math is in `_fitting/_averaging.py`."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._fitting._averaging import DEFAULT_ITERATIONS, METHODS, average_quats
from .._fitting._losses import LOSSES
from .._numerics._checks import (
    RealArrayLike,
    _fmt_shape,
    broadcast_to_shape,
    common_float,
    float_input,
)
from .._objects._rotation import Rotation

_FN = "average_rotations"


def average_rotations(
    rotations: Rotation,
    weights: RealArrayLike | None = None,
    *,
    method: str = "chordal",
    iterations: int | None = None,
    loss: str = "cauchy",
    loss_scale: float | None = None,
) -> Rotation:
    r"""The weighted mean of rotations over the **last** axis of `rotations.shape`: a
    `Rotation` of shape `(N,)` gives one rotation, one of shape `(B, N)` gives `B`
    (SciPy's `Rotation.mean` averages over all axes; for that, flatten the batch first:
    `Rotation.from_quat(r.as_quat().reshape(-1, 4))`).

    | `method` | minimises over $x$ | how |
    |---|---|---|
    | `"chordal"` | $\sum_i w_i \lVert R(x) - R_i \rVert_F^2$ | closed form, `Rotation.mean` |
    | `"geodesic"` | $\sum_i w_i\, d(x, R_i)^2$ | steps $x \exp(\sum_i w_i v_i / \sum_i w_i)$ |
    | `"median"` | $\sum_i w_i\, d(x, R_i)$ | Weiszfeld: the same, weights $w_i / d_i$ |
    | `"robust"` | $\sum_i w_i\, \rho(d(x, R_i))$ | IRLS, weights $w_i \rho'(d_i)/d_i$ |

    with $v_i = \log(x^{-1} R_i)^\vee$ and $d(x, R_i) = |v_i|$ the geodesic distance
    (the rotation angle of $x^{-1} R_i$). Every iterative method starts from the chordal
    mean. At its fixed point the geodesic mean satisfies $\sum_i w_i v_i = 0$ (Hartley,
    Trumpf, Dai and Li 2013, "Rotation averaging"); the median is the L1 Weiszfeld
    algorithm of Hartley, Aftab and Trumpf 2011, which leaves out of a step a sample that
    the estimate coincides with. All are left-invariant:
    `average_rotations(g * r) == g * average_rotations(r)`.

    Derivatives (with respect to the rotations' quaternions, the weights and, for the
    robust mean, through its default loss scale) are implicit: those of the fixed point
    $\sum_i a_i v_i = 0$ of each iteration ($a_i = w_i$, $w_i/d_i$ or
    $w_i \rho'(d_i)/d_i$), by the implicit function theorem in the tangent
    $x \exp(\epsilon)$, not of the unrolled steps; `jax.jvp`, `jax.grad`, `jacfwd` and
    `jacrev` all work. They are exact where the iteration has converged (an iterate short
    of its fixed point gets the fixed point's derivative at the iterate). Where the
    median sits on samples ($d_j \le \sqrt{\varepsilon}$) the Weiszfeld condition is
    not differentiable: the derivative returned is that of the median staying on them,
    which it does for small moves while their weight exceeds the pull of the others,
    $\sum_{j \in C} w_j > |\sum_{i \notin C} w_i v_i / d_i|$: $x$ moves with the weighted mean
    tangent of the coincident samples, not with the others or the weights (finite; exact
    where the coincident samples move together).

    **Arguments:**

    - `rotations`: a `Rotation` of shape `(..., N)`, `N >= 1`.
    - `weights`: non-negative weights broadcasting against `rotations.shape`; default
      equal. A negative or NaN weight, all weights zero, or a NaN rotation give a NaN
      rotation (no error under `jit`). A zero weight removes its sample.
    - `method`: `"chordal"`, `"geodesic"`, `"median"` or `"robust"`.
    - `iterations`: steps of the iterative methods (default 20 geodesic, 60 median;
      robust: 30 Weiszfeld steps, then 30 IRLS steps); `0` gives the chordal mean, with
      its own derivatives.
    - `loss`: the robust loss, `"cauchy"` (default; $\rho(r) = \tfrac{c^2}{2}
      \log(1 + r^2/c^2)$) or `"huber"`.
    - `loss_scale`: the loss scale $c$ in radians; default $c = k\, \hat\sigma$ with
      $\hat\sigma = \operatorname{median}_i d_i / 1.5382$ at the L1 median (the per-axis
      noise of isotropic Gaussian tangent residuals) and $k = 2.3849$ (Cauchy) or
      $1.345$ (Huber), at least $10^{-6}$.

    **Returns:**

    A `Rotation` of shape `rotations.shape[:-1]`.
    """
    if not isinstance(rotations, Rotation):
        raise ValueError(
            f"{_FN}: argument `rotations` must be a jaxrot.Rotation, got {type(rotations).__name__}"
        )
    if method not in METHODS:
        raise ValueError(f"{_FN}: argument `method` must be one of {METHODS}, got {method!r}")
    if loss not in LOSSES[1:]:
        raise ValueError(f"{_FN}: argument `loss` must be 'cauchy' or 'huber', got {loss!r}")
    shape = tuple(rotations.shape)
    if len(shape) == 0 or shape[-1] == 0:
        raise ValueError(
            f"{_FN}: argument `rotations` must have shape (..., N) with N >= 1 (the mean of "
            f"an empty set is undefined), got {_fmt_shape(shape)}"
        )
    if iterations is None:
        iterations = DEFAULT_ITERATIONS[method]
    if not isinstance(iterations, int) or isinstance(iterations, bool) or iterations < 0:
        raise ValueError(
            f"{_FN}: argument `iterations` must be a non-negative int, got {iterations!r}"
        )
    q = rotations.wxyz
    if weights is None:
        w = jnp.ones(shape, q.dtype)
    else:
        q, w = common_float(q, float_input(_FN, "weights", weights))
        w = broadcast_to_shape(
            _FN, "weights", w, shape, f"broadcast to the rotations' shape {_fmt_shape(shape)}"
        )
    n = shape[-1]

    def one(qi, wi):
        return average_quats(qi, wi, method, iterations, loss, loss_scale)

    if len(shape) == 1:
        # One problem: no vmap to trace (a vmap of size 1 costs tracing and compile time).
        return Rotation._new(one(q, w))
    out = jax.vmap(one)(q.reshape(-1, n, 4), w.reshape(-1, n))
    return Rotation._new(out.reshape(shape[:-1] + (4,)))
