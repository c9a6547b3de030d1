r"""`synchronize_rotations` (rotation averaging on a graph) and `synchronization_residuals`:
`Rotation`s in, `Rotation`s out; the array maths is in `_fitting/_synchronization.py`."""

from __future__ import annotations

import numbers

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._fitting._losses import LOSSES
from .._fitting._synchronization import (
    DEFAULT_ITERATIONS,
    INITS,
    edge_residuals,
    synchronize,
    synchronize_translations,
)
from .._numerics._checks import (
    RealArrayLike,
    _fmt_shape,
    broadcast_to_shape,
    common_float,
    float_input,
)
from .._numerics._safe import safe_norm
from .._objects._rigid_transform import RigidTransform
from .._objects._rotation import Rotation

_FN = "synchronize_rotations"


def _edges(fn: str, edges):
    e = jnp.asarray(edges)
    if not jnp.issubdtype(e.dtype, jnp.integer):
        raise ValueError(f"{fn}: argument `edges` must be integers (node indices), got {e.dtype}")
    if e.ndim != 2 or e.shape[1] != 2 or e.shape[0] == 0:
        raise ValueError(
            f"{fn}: argument `edges` must have shape (E, 2) with E >= 1, got {_fmt_shape(e.shape)}"
        )
    return e


def _relative(fn: str, name: str, rotations, n_edges: int):
    if not isinstance(rotations, Rotation):
        raise ValueError(
            f"{fn}: argument `{name}` must be a jaxrot.Rotation, got {type(rotations).__name__}"
        )
    if tuple(rotations.shape) != (n_edges,):
        raise ValueError(
            f"{fn}: argument `{name}` must have shape (E,) = ({n_edges},), one rotation per "
            f"edge, got {_fmt_shape(tuple(rotations.shape))}"
        )
    return rotations.wxyz


def _problem(fn, edges, q, num_nodes, weights, init, iterations, loss, loss_scale):
    """The checked arrays and options of a synchronisation problem."""
    e = edges
    if not isinstance(num_nodes, numbers.Integral) or isinstance(num_nodes, bool):
        raise ValueError(f"{fn}: argument `num_nodes` must be a Python int, got {num_nodes!r}")
    num_nodes = int(num_nodes)
    if num_nodes < 1:
        raise ValueError(f"{fn}: argument `num_nodes` must be >= 1, got {num_nodes}")
    if init not in INITS:
        raise ValueError(f"{fn}: argument `init` must be one of {INITS}, got {init!r}")
    if loss not in LOSSES:
        raise ValueError(f"{fn}: argument `loss` must be one of {LOSSES}, got {loss!r}")
    if iterations is None:
        iterations = DEFAULT_ITERATIONS
    if not isinstance(iterations, int) or isinstance(iterations, bool) or iterations < 0:
        raise ValueError(
            f"{fn}: argument `iterations` must be a non-negative int, got {iterations!r}"
        )
    n_edges = e.shape[0]
    if weights is None:
        w = jnp.ones((n_edges,), q.dtype)
    else:
        q, w = common_float(q, float_input(fn, "weights", weights))
        w = broadcast_to_shape(fn, "weights", w, (n_edges,), f"have shape (E,) = ({n_edges},)")
    c = None if loss_scale is None else float_input(fn, "loss_scale", loss_scale).astype(q.dtype)
    if c is not None and c.shape != ():
        raise ValueError(f"{fn}: argument `loss_scale` must be a scalar, got {_fmt_shape(c.shape)}")
    return e, q, w, num_nodes, iterations, c


def synchronize_rotations(
    edges: RealArrayLike,
    relative: Rotation,
    num_nodes: int,
    *,
    weights: RealArrayLike | None = None,
    init: str = "spectral",
    iterations: int | None = None,
    loss: str = "cauchy",
    loss_scale: float | None = None,
) -> Rotation:
    r"""Absolute rotations $R_0, \dots, R_{N-1}$ from relative ones on the edges of a graph
    (rotation synchronisation, multiple rotation averaging).

    Each edge $e = (i, j)$ measures $R_{ij} \approx R_j R_i^{-1}$, so that noiselessly
    $R_j = R_{ij} R_i$; in `Rotation`s, `relative[e] ≅ absolute[j] * absolute[i].inv()`.
    The absolute rotations are determined up to one global rotation,
    $R_i \mapsto R_i G$; the result fixes it by $R_0 = I$. It minimises
    $$\sum_e w_e\, \rho(|e_{ij}|), \qquad e_{ij} = \log(R_j^{-1} R_{ij} R_i)^\vee,$$
    $|e_{ij}|$ the angle by which edge $e$ disagrees with the estimate (see
    [`jaxrot.synchronization_residuals`][]), for the loss $\rho$ of `loss`.

    **Method.** An L2 relaxation gives the start: `"spectral"`, the top three eigenvectors
    of the degree-normalised $3N \times 3N$ block matrix of the $R_{ij}$, by subspace
    iteration (Singer 2011; Arie-Nachimson et al. 2012), or `"chordal"`, linear least
    squares $\min \sum_e w_e \lVert X_j - R_{ij} X_i \rVert_F^2$ with $X_0 = I$ (Martinec
    and Pajdla 2007; Carlone et al. 2015), by conjugate gradients; each $3 \times 3$ block
    is projected to SO(3). Then `iterations` steps of iteratively reweighted Gauss-Newton
    on the right tangent, $R_i \leftarrow R_i \exp(\delta_i)$, with IRLS weights
    $w_e \rho'(r_e)/r_e$ (Chatterjee and Govindu 2013, 2017): each step solves a weighted
    graph Laplacian by Jacobi-preconditioned conjugate gradients. Nothing is dense: time
    and memory are linear in the number of edges (matrix-free, `segment_sum` over the
    edges), and the whole solve runs under `jit` (`num_nodes` and the options static).

    **Derivatives** (with respect to `relative`'s quaternions, `weights` and
    `loss_scale`) are those of the unrolled Gauss-Newton steps from the initialisation,
    which is held constant; each step's linear solve is differentiated implicitly
    (`jax.lax.custom_linear_solve`), not through the conjugate-gradient iterates.

    **Bad values.** An index outside `[0, num_nodes)`, a negative or non-finite weight,
    a non-finite relative rotation or a non-positive `loss_scale` give NaN at every node
    (no error under `jit`). Nodes that no edge of positive weight connects to node 0
    are undetermined: NaN there. A zero weight removes its edge.

    **Arguments:**

    - `edges`: integer node indices, shape `(E, 2)`: edge `e` joins `edges[e, 0] = i`
      to `edges[e, 1] = j`.
    - `relative`: a `Rotation` of shape `(E,)`, $R_{ij} \approx R_j R_i^{-1}$ per edge.
    - `num_nodes`: the number of nodes $N \ge 1$ (a Python int: the output shape).
    - `weights`: non-negative edge weights, shape `(E,)` (or broadcasting to it);
      default all 1.
    - `init`: `"spectral"` (default) or `"chordal"`.
    - `iterations`: Gauss-Newton (IRLS) steps, default 30; 0 returns the projected
      initialisation. With a robust loss the first third are L1 steps, weights
      $w_e / |e_{ij}|$ (Chatterjee and Govindu 2017: from an L2 start, a node whose edges
      are partly outliers can sit in a local minimum of the Cauchy loss, not of L1's).
    - `loss`: `"cauchy"` (default; $\rho(r) = \tfrac{c^2}{2} \log(1 + r^2/c^2)$),
      `"huber"` or `"l2"` ($\rho(r) = r^2/2$). Cauchy's redescending weights reject
      gross outliers (wrong matches); Huber's only bound their pull.
    - `loss_scale`: the scale $c$ in radians; default re-estimated at every step as
      $c = k\, \hat\sigma$ with $\hat\sigma = \operatorname{median}_e |e_{ij}| / 1.5382$
      and $k = 2.3849$ (Cauchy) or $1.345$ (Huber), at least $10^{-6}$.

    **Returns:**

    A `Rotation` of shape `(num_nodes,)`, the estimate of $R_i R_0^{-1}$ at node $i$.
    """
    e = _edges(_FN, edges)
    q = _relative(_FN, "relative", relative, e.shape[0])
    args = _problem(_FN, e, q, num_nodes, weights, init, iterations, loss, loss_scale)
    e, q, w, num_nodes, iterations, c = args
    out, _ = synchronize(e, q, w, num_nodes, init, iterations, loss, c)
    return Rotation._new(out)


def synchronization_residuals(
    edges: RealArrayLike, relative: Rotation, rotations: Rotation
) -> Float[Array, " E"]:
    r"""The angle by which each edge's relative rotation disagrees with absolute ones.

    $r_e = |\log(R_j^{-1} R_{ij} R_i)^\vee| = d(R_{ij}, R_j R_i^{-1}) \in [0, \pi]$ for
    edge $e = (i, j)$: zero where `relative[e] == rotations[j] * rotations[i].inv()`.
    The cost that [`jaxrot.synchronize_rotations`][] minimises is $\sum_e w_e \rho(r_e)$;
    after it, large $r_e$ flag the outlier edges. An index outside `[0, len(rotations))`
    gives NaN for its edge.

    **Arguments:**

    - `edges`: integer node indices, shape `(E, 2)`, rows `(i, j)`.
    - `relative`: a `Rotation` of shape `(E,)`, $R_{ij}$ per edge.
    - `rotations`: a `Rotation` of shape `(N,)`, the absolute $R_i$.

    **Returns:**

    Angles in radians, shape `(E,)`.
    """
    fn = "synchronization_residuals"
    e = _edges(fn, edges)
    q_rel = _relative(fn, "relative", relative, e.shape[0])
    if not isinstance(rotations, Rotation) or len(tuple(rotations.shape)) != 1:
        shape = tuple(rotations.shape) if isinstance(rotations, Rotation) else None
        raise ValueError(
            f"{fn}: argument `rotations` must be a jaxrot.Rotation of shape (N,), got "
            f"{type(rotations).__name__ if shape is None else _fmt_shape(shape)}"
        )
    q_abs, q_rel = common_float(rotations.wxyz, q_rel)
    n = q_abs.shape[0]
    inside = jnp.all((e >= 0) & (e < n), axis=-1)
    e = jnp.clip(e, 0, n - 1)
    r = safe_norm(edge_residuals(q_abs, q_rel, e[:, 0], e[:, 1]))
    return jnp.where(inside, r, jnp.nan)


def synchronize_poses(
    edges: RealArrayLike,
    relative: RigidTransform,
    num_nodes: int,
    *,
    weights: RealArrayLike | None = None,
    init: str = "spectral",
    iterations: int | None = None,
    loss: str = "cauchy",
    loss_scale: float | None = None,
) -> RigidTransform:
    r"""Absolute poses $T_0, \dots, T_{N-1}$ from relative ones on the edges of a graph:
    the rotations as [`jaxrot.synchronize_rotations`][], then the translations by linear
    least squares.

    Edge $e = (i, j)$ measures $T_{ij} \approx T_j T_i^{-1}$, in `RigidTransform`s
    `relative[e] ≅ absolute[j] * absolute[i].inv()`: rotation $R_{ij} = R_j R_i^{-1}$ and
    translation $t_{ij} = t_j - R_{ij} t_i$. The gauge is fixed by $T_0 = I$. The
    rotations are those of `synchronize_rotations` on `relative.rotation` with the same
    options; given them, the translations minimise
    $$\sum_e w'_e\, |t_j - R_j R_i^{-1} t_i - t_{ij}|^2, \qquad t_0 = 0,$$
    with $w'_e = w_e \rho'(r_e)/r_e$ the robust weights of the rotation step at its
    result ($w_e$ for `loss="l2"`): an edge whose rotation is an outlier counts little
    for the translations too. With $u_i = R_i^{-1} t_i$ this is a weighted graph
    Laplacian (solved by conjugate gradients, as the rotation steps; Govindu 2001).

    The bad-value rule is `synchronize_rotations`'s, and a non-finite translation gives
    NaN at every node; derivatives are its too, the translation solve differentiated
    implicitly.

    **Arguments:**

    - `edges`: integer node indices, shape `(E, 2)`, rows `(i, j)`.
    - `relative`: a `RigidTransform` of shape `(E,)`, $T_{ij} \approx T_j T_i^{-1}$.
    - `num_nodes`: the number of nodes $N \ge 1$ (a Python int).
    - `weights`: non-negative edge weights, shape `(E,)`; default all 1.
    - `init`, `iterations`, `loss`, `loss_scale`: the rotation step's, as in
      `synchronize_rotations`.

    **Returns:**

    A `RigidTransform` of shape `(num_nodes,)`, the estimate of $T_i T_0^{-1}$.
    """
    fn = "synchronize_poses"
    e = _edges(fn, edges)
    if not isinstance(relative, RigidTransform):
        raise ValueError(
            f"{fn}: argument `relative` must be a jaxrot.RigidTransform, got "
            f"{type(relative).__name__}"
        )
    if tuple(relative.shape) != (e.shape[0],):
        raise ValueError(
            f"{fn}: argument `relative` must have shape (E,) = ({e.shape[0]},), one pose per "
            f"edge, got {_fmt_shape(tuple(relative.shape))}"
        )
    q, t = common_float(relative.wxyz, relative.translation)
    args = _problem(fn, e, q, num_nodes, weights, init, iterations, loss, loss_scale)
    e, q, w, num_nodes, iterations, c = args
    t = t.astype(q.dtype)
    out, info = synchronize(e, q, w, num_nodes, init, iterations, loss, c)
    translation = synchronize_translations(out, t, info["edge_weights"], e, num_nodes)
    return RigidTransform._new(out, translation)
