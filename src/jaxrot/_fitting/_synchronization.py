r"""Rotation synchronisation (multiple rotation averaging) on arrays: absolute rotations
$R_0, \dots, R_{N-1}$ from relative measurements $R_{ij} \approx R_j R_i^{-1}$ on the
edges $(i, j)$ of a graph (the public `jaxrot.synchronize_rotations` wraps it).

Everything is matrix-free: the graph enters only through `segment_sum` over the edge
arrays (`src`, `dst`), so memory and time are linear in the edges. Two initialisations,
both L2 relaxations, then a robust refinement on the manifold:

- spectral: the top three eigenvectors of the degree-normalised $3N \times 3N$ block
  matrix $G$ with blocks $G_{ji} = R_{ij}$, $G_{ij} = R_{ij}^T$, by subspace iteration
  (Singer 2011, "Angular synchronization by eigenvectors and semidefinite programming";
  Arie-Nachimson, Kovalsky, Kemelmacher-Shlizerman, Singer and Basri 2012, "Global motion
  estimation from point matches"); noiseless, $G X = D X$ for $X = [R_0; \dots; R_{N-1}]$.
- chordal: $\min \sum_e w_e \lVert X_j - R_{ij} X_i \rVert_F^2$ over $3 \times 3$
  matrices with $X_0 = I$, a sparse linear least-squares problem (Martinec and Pajdla
  2007, "Robust rotation and translation estimation in multiview reconstruction";
  Carlone, Tron, Daniilidis and Dellaert 2015, "Initialization techniques for 3D SLAM"),
  solved by conjugate gradients.

Each block is projected to SO(3) and the gauge fixed by $R_0 = I$. The refinement is
iteratively reweighted Gauss-Newton on the right tangent, $R_i \leftarrow R_i
\exp(\delta_i)$, of the edge residuals $e_{ij} = \log(R_j^T R_{ij} R_i)$ (Chatterjee and
Govindu 2013, "Efficient and robust large-scale rotation averaging"; 2017, "Robust
relative rotation averaging"), whose normal equations are a weighted graph Laplacian,
solved by Jacobi-preconditioned conjugate gradients.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._numerics._safe import guarded, safe_sqrt
from .._numerics._tolerances import eps
from .._representations._linalg import polar_rotation
from .._representations._quaternion import (
    _canonical,
    _conj,
    _exp_unit,
    _log_unit,
    _matrix_to_quat,
    _normalize,
    _product,
    matrix_from_quat_parts,
)
from ._losses import default_loss_scale, irls_weight

INITS = ("spectral", "chordal")
DEFAULT_ITERATIONS = 30
# The smallest loss scale (radians) of the data-driven default, as average_rotations.
LOSS_SCALE_FLOOR = 1e-6
# The smallest residual (radians) an L1 step divides by.
L1_FLOOR = 1e-9
# Step caps of the inner iterations; each stops earlier at its tolerance.
MAX_CG_STEPS = 2000
MAX_SPECTRAL_STEPS = 2000


def _tolerances(dtype):
    """(conjugate gradients' relative residual, subspace iteration's residual). Loose:
    each Gauss-Newton step needs only a fraction of its error removed (an inexact Newton
    method), and an initialisation only needs to be in the refinement's basin."""
    e = eps(dtype)
    return max(1e-6, 100.0 * e), max(1e-6, 1000.0 * e)


def _sum_at(values, index, n):
    return jax.ops.segment_sum(values, index, num_segments=n)


def _matrices(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return matrix_from_quat_parts(w, x, y, z, 2.0)


def edge_residuals(q_abs, q_rel, src, dst):
    r"""$e_{ij} = \log(R_j^T R_{ij} R_i)^\vee$, shape `(E, 3)`: zero where the edge is
    consistent with the absolute rotations."""
    err = _product(_product(_conj(q_abs[dst]), q_rel), q_abs[src])
    return _log_unit(_canonical(err), q_abs.dtype)


def reachable_from_zero(src, dst, active, n):
    """Nodes connected to node 0 by active edges, shape `(N,)` bool: label propagation,
    one edge sweep per step (as many steps as the graph's eccentricity of node 0)."""
    start = jnp.zeros((n,), bool).at[0].set(True)

    def sweep(state):
        seen, _ = state
        hit = (seen[src] | seen[dst]) & active
        grown = seen | (_sum_at(hit.astype(jnp.int32), src, n) > 0)
        grown = grown | (_sum_at(hit.astype(jnp.int32), dst, n) > 0)
        return grown, jnp.any(grown != seen)

    seen, _ = jax.lax.while_loop(lambda s: s[1], sweep, (start, jnp.array(True)))
    return seen


def _pcg(matvec, b, inv_diag, rtol, max_steps, atol=0.0):
    """Jacobi-preconditioned conjugate gradients (Hestenes and Stiefel 1952) from x = 0
    for a symmetric positive definite `matvec` on arrays of `b`'s shape; stops where
    |r| <= max(rtol |b|, atol). Returns (x, steps)."""

    def dot(u, v):
        return jnp.sum(u * v)

    x = jnp.zeros_like(b)
    z = inv_diag * b
    tol2 = jnp.maximum((rtol * rtol) * dot(b, b), atol * atol)
    state = (x, b, z, z, dot(b, z), jnp.array(0, jnp.int32))

    def cond(s):
        _, r, _, _, _, k = s
        return (k < max_steps) & (dot(r, r) > tol2)

    def step(s):
        x, r, z, p, rz, k = s
        ap = matvec(p)
        pap = dot(p, ap)
        alpha = guarded(pap > 0, lambda d: rz / d, pap, 0.0)
        x = x + alpha * p
        r = r - alpha * ap
        z = inv_diag * r
        rz_new = dot(r, z)
        beta = guarded(rz > 0, lambda d: rz_new / d, rz, 0.0)
        return x, r, z, z + beta * p, rz_new, k + 1

    x, *_, k = jax.lax.while_loop(cond, step, state)
    return x, k


def _jacobi(deg, mask):
    """The Jacobi preconditioner of a weighted Laplacian: 1/deg on the nodes of `mask`
    (node-first, `deg` broadcast over its trailing axes), 1 elsewhere and at nodes
    without edges."""
    d = deg.reshape(deg.shape + (1,) * (mask.ndim - 1))
    return guarded(mask & (d > 0), lambda v: 1.0 / v, d, 1.0)


def _solve_spd(matvec, b, inv_diag, rtol, max_steps, atol):
    """The solve of `_pcg`, differentiated implicitly (`custom_linear_solve`): the
    derivative of A^{-1} b is that of the exact solution, not of the CG iterates."""

    def solve(mv, rhs):
        return _pcg(mv, rhs, inv_diag, rtol, max_steps, atol)

    return jax.lax.custom_linear_solve(matvec, b, solve, symmetric=True, has_aux=True)


# --------------------------------------------------------------------------------------
# Initialisations (constants of the refinement: no derivatives flow through them)
# --------------------------------------------------------------------------------------


def _block_product(Rm, w, src, dst, n, Y):
    """G Y for node blocks Y `(N, 3, k)`: (G Y)_j += w R_ij Y_i, (G Y)_i += w R_ij^T Y_j."""
    wR = w[:, None, None] * Rm
    to_dst = jnp.einsum("eab,ebk->eak", wR, Y[src])
    to_src = jnp.einsum("eba,ebk->eak", wR, Y[dst])
    return _sum_at(to_dst, dst, n) + _sum_at(to_src, src, n)


def _project_and_fix_gauge(X):
    """Each block to SO(3), then right-multiplied by R_0^T so that R_0 = I."""
    R = polar_rotation(X)
    return jnp.einsum("nab,cb->nac", R, R[0])


def _hashed_uniform(size, dtype):
    """`size` numbers in [-1/2, 1/2) from an integer hash of their index (the same in
    every precision)."""
    x = jnp.arange(size, dtype=jnp.uint32) * jnp.uint32(0x9E3779B9)
    x = (x ^ (x >> 16)) * jnp.uint32(0x45D9F3B)
    x = x ^ (x >> 16)
    return (x >> 8).astype(dtype) / float(1 << 24) - 0.5


def spectral_init(Rm, w, src, dst, n, nodes):
    """Rotation matrices `(N, 3, 3)` of the spectral relaxation and the number of
    subspace-iteration steps."""
    deg = _sum_at(w, src, n) + _sum_at(w, dst, n)
    inv_sqrt = guarded(nodes & (deg > 0), jax.lax.rsqrt, deg, 0.0)
    scale = inv_sqrt[:, None, None]

    def shifted(Y):
        # (I + D^{-1/2} G D^{-1/2}) / 2: eigenvalues in [0, 1], so that the -1 of
        # bipartite graphs (rings of even length, grids) do not compete with the top.
        return 0.5 * (Y + scale * _block_product(Rm, w, src, dst, n, scale * Y))

    def orthonormal(Y):
        Q, _ = jnp.linalg.qr(Y.reshape(3 * n, 3))
        return Q.reshape(n, 3, 3)

    _, tol = _tolerances(Rm.dtype)
    # A fixed start without structure (overlaps the top eigenspace unless by accident);
    # not jax.random, whose hash would add to the compile time.
    start = _hashed_uniform(9 * n, Rm.dtype).reshape(n, 3, 3)
    Y0 = orthonormal(start * nodes[:, None, None])

    def cond(s):
        _, res, k = s
        return (k < MAX_SPECTRAL_STEPS) & (res > tol)

    def step(s):
        Y, _, k = s
        Z = shifted(Y)
        lam = jnp.einsum("nak,nal->kl", Y, Z)
        res = jnp.sqrt(jnp.sum((Z - jnp.einsum("nak,kl->nal", Y, lam)) ** 2))
        return orthonormal(Z), res, k + 1

    Y, _, steps = jax.lax.while_loop(cond, step, (Y0, jnp.array(jnp.inf, Rm.dtype), 0))
    # Y = D^{1/2} X A with A orthogonal up to scale; det A < 0 would make every block a
    # reflection: flip the sign (odd dimension) where the blocks' determinants sum < 0.
    X = scale * Y
    X = X * jnp.where(jnp.sum(jnp.linalg.det(X)) < 0, -1.0, 1.0)
    X = jnp.where(nodes[:, None, None], X, jnp.eye(3, dtype=X.dtype))
    return _project_and_fix_gauge(X), steps


def chordal_init(Rm, w, src, dst, n, nodes):
    """Rotation matrices `(N, 3, 3)` of the chordal relaxation and the number of
    conjugate-gradient steps."""
    deg = _sum_at(w, src, n) + _sum_at(w, dst, n)
    free = nodes.at[0].set(False)[:, None, None]

    def laplacian(X):  # (D - G) X
        return deg[:, None, None] * X - _block_product(Rm, w, src, dst, n, X)

    def reduced(X):  # on the free nodes; the identity on the fixed ones (SPD)
        return jnp.where(free, laplacian(jnp.where(free, X, 0.0)), X)

    anchor = jnp.zeros((n, 3, 3), Rm.dtype).at[0].set(jnp.eye(3, dtype=Rm.dtype))
    b = jnp.where(free, -laplacian(anchor), 0.0)
    inv_diag = _jacobi(deg, free)
    rtol, _ = _tolerances(Rm.dtype)
    X, steps = _pcg(reduced, b, inv_diag, rtol, MAX_CG_STEPS)
    X = jnp.where(nodes[:, None, None], X + anchor, jnp.eye(3, dtype=Rm.dtype))
    return _project_and_fix_gauge(X), steps


# --------------------------------------------------------------------------------------
# Refinement
# --------------------------------------------------------------------------------------


def _laplacian_solve(w, src, dst, n, free, g):
    """delta `(N, 3)` solving L delta = -g on the free nodes (0 on the fixed ones), with L
    the graph Laplacian of the edge weights w, and the CG steps."""
    deg = _sum_at(w, src, n) + _sum_at(w, dst, n)
    mask = free[:, None]

    def laplacian(d):
        d0 = jnp.where(mask, d, 0.0)
        flow = w[:, None] * (d0[src] - d0[dst])
        return jnp.where(mask, _sum_at(flow, src, n) - _sum_at(flow, dst, n), d)

    inv_diag = _jacobi(deg, mask)
    rtol, _ = _tolerances(w.dtype)
    # Converged: a gradient at rounding level (residuals of a few eps) needs no step.
    atol = 8.0 * eps(w.dtype) * jnp.sum(w)
    b = jnp.where(mask, -g, 0.0)
    return _solve_spd(laplacian, b, inv_diag, rtol, MAX_CG_STEPS, jax.lax.stop_gradient(atol))


def _gn_step(q, q_rel, w, src, dst, n, free, loss, loss_scale, l1):
    r"""One IRLS Gauss-Newton step (an L1 step where the traced `l1`). With
    $R_i \leftarrow R_i \exp(\delta_i)$ the residual moves as
    $e_{ij} \approx e_{ij} + \delta_i - \delta_j$: the Jacobian's blocks are $\pm I$
    (Chatterjee and Govindu 2013). That is exact for the gradient (as
    $J_r^{-1}(e)^T e = e$), so the fixed point is a stationary point of
    $\sum_e w_e \rho(|e|)$; the Hessian is Gauss-Newton's with the $J^{-1}(e) \approx I$
    of small residuals."""
    e = edge_residuals(q, q_rel, src, dst)
    r2 = jnp.sum(e * e, axis=-1)
    if loss == "l2":
        we = w
    else:
        c = default_loss_scale(loss, r2, w, LOSS_SCALE_FLOOR) if loss_scale is None else loss_scale
        # Weights 1/|e| (Weiszfeld), floored: the L1 stage of Chatterjee and Govindu.
        # Selected, not branched: one loop body for both stages compiles once.
        l1_weight = 1.0 / jnp.maximum(safe_sqrt(r2), L1_FLOOR)
        we = w * jnp.where(l1, l1_weight, irls_weight(loss, r2 / (c * c)))
    flow = we[:, None] * e
    g = _sum_at(flow, src, n) - _sum_at(flow, dst, n)
    delta, steps = _laplacian_solve(we, src, dst, n, free, g)
    return _normalize(_product(q, _exp_unit(delta))), steps


def l1_steps(loss: str, iterations: int) -> int:
    """The L1 steps that start a robust refinement: a third of them (none for L2)."""
    return 0 if loss == "l2" else iterations // 3


def synchronize(edges, q_rel, w, n: int, init: str, iterations: int, loss: str, loss_scale=None):
    """Absolute unit quaternions `(N, 4)` (canonical, node 0 the identity) from the
    relative ones `q_rel` `(E, 4)` on `edges` `(E, 2)` with weights `w` `(E,)`, and a dict
    of diagnostics. NaN everywhere where an index is out of range, a weight negative or
    not finite, or a relative rotation not finite; NaN at the nodes not connected to node
    0 by edges of positive weight."""
    dtype = q_rel.dtype
    src, dst = edges[:, 0], edges[:, 1]
    in_range = jnp.all((edges >= 0) & (edges < n))
    ok = in_range & jnp.all(w >= 0) & jnp.all(jnp.isfinite(w)) & jnp.all(jnp.isfinite(q_rel))
    if loss_scale is not None:
        ok = ok & jnp.isfinite(loss_scale) & (loss_scale > 0)
        loss_scale = jnp.where(loss_scale > 0, loss_scale, 1.0)
    # Sanitised problem: a bad one is solved as a harmless one and its answer set to NaN.
    src, dst = jnp.clip(src, 0, n - 1), jnp.clip(dst, 0, n - 1)
    w = jnp.where(ok, w, 1.0)
    q_rel = jnp.where(ok, q_rel, jnp.zeros_like(q_rel).at[:, 0].set(1.0))
    nodes = reachable_from_zero(src, dst, w > 0, n)
    free = nodes.at[0].set(False)

    # Edges off node 0's component have both ends off it: left out of every sum.
    w = jnp.where(nodes[src], w, 0.0)
    frozen_q, frozen_w = jax.lax.stop_gradient((q_rel, w))
    R0, init_steps = (spectral_init if init == "spectral" else chordal_init)(
        _matrices(frozen_q), frozen_w, src, dst, n, nodes
    )
    q0 = _matrix_to_quat(R0)
    q0 = q0.at[0].set(jnp.array([1.0, 0.0, 0.0, 0.0], dtype))

    # A robust loss starts with L1 steps: an L2 start far off at a node whose edges are
    # partly outliers is a local minimum of the redescending Cauchy loss, not of L1's
    # (Chatterjee and Govindu 2017: L1 averaging, then IRLS).
    first = l1_steps(loss, iterations)

    def body(k, state):
        q, total = state
        q, steps = _gn_step(q, q_rel, w, src, dst, n, free, loss, loss_scale, k < first)
        return q, total + steps

    q, cg_steps = jax.lax.fori_loop(0, iterations, body, (q0, jnp.array(0, jnp.int32)))
    q = _canonical(q)
    # The weights of the last step's cost at the result: near 0 on the outlier edges.
    r2 = jnp.sum(edge_residuals(q, q_rel, src, dst) ** 2, axis=-1)
    if loss == "l2":
        edge_weights = w
    else:
        c = default_loss_scale(loss, r2, w, LOSS_SCALE_FLOOR) if loss_scale is None else loss_scale
        edge_weights = w * irls_weight(loss, r2 / (c * c))
    q = jnp.where(ok & nodes[:, None], q, jnp.nan)
    info = {
        "initial": jnp.where(ok & nodes[:, None], _canonical(q0), jnp.nan),
        "init_steps": init_steps,
        "cg_steps": cg_steps,
        "connected": nodes,
        "edge_weights": edge_weights,
        "valid": ok,
    }
    return q, info


def synchronize_translations(q_abs, t_rel, w, edges, n: int):
    r"""Translations `(N, 3)` with $t_0 = 0$ given the absolute rotations `q_abs` `(N, 4)`
    (node 0 the identity; NaN at nodes off node 0's component), from relative poses
    $T_{ij} = T_j T_i^{-1}$, whose translations are $t_{ij} = t_j - R_j R_i^T t_i$:
    $\min \sum_e w_e |t_j - R_j R_i^T t_i - t_{ij}|^2$, linear least squares. With
    $u_i = R_i^T t_i$ the residual is $R_j (u_j - u_i - R_j^T t_{ij})$, so the normal
    equations are the weighted graph Laplacian of the rotation step (the rotations
    first, then the translations: Govindu 2001, "Combining two-view constraints for
    motion estimation"). NaN where `q_abs` or a translation is not finite."""
    src, dst = jnp.clip(edges[:, 0], 0, n - 1), jnp.clip(edges[:, 1], 0, n - 1)
    nodes = jnp.all(jnp.isfinite(q_abs), axis=-1)
    ok = jnp.all(jnp.isfinite(t_rel)) & nodes[0]
    q = jnp.where(nodes[:, None], q_abs, jnp.zeros_like(q_abs).at[:, 0].set(1.0))
    t_rel = jnp.where(ok, t_rel, 0.0)
    w = jnp.where(nodes[src] & nodes[dst], w, 0.0)
    # d_e = R_j^T t_ij: the conjugate rotation applied by the matrix of q_j.
    d = jnp.einsum("eba,eb->ea", _matrices(q[dst]), t_rel)
    free = nodes.at[0].set(False)
    u = jnp.zeros((n, 3), d.dtype)
    # Two solves: the second on the residual of the first (iterative refinement) takes
    # the conjugate gradients' relative 1e-6 to 1e-12.
    for _ in range(2):
        flow = w[:, None] * (d + u[src] - u[dst])
        g = _sum_at(flow, src, n) - _sum_at(flow, dst, n)
        u = u + _laplacian_solve(w, src, dst, n, free, g)[0]
    t = jnp.einsum("nab,nb->na", _matrices(q), u)
    return jnp.where(ok & nodes[:, None], t, jnp.nan)
