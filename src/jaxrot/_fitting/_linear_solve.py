"""The dense QR linear solver of the default `fit_rotation` solver (lineax, imported
lazily: `import jaxrot` does not import lineax)."""

from __future__ import annotations

import functools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp


class _Structure(eqx.Module):
    """Shapes and dtypes of a pytree of arrays, without sharding annotations."""

    treedef: Any = eqx.field(static=True)
    shapes: tuple = eqx.field(static=True)
    dtypes: tuple = eqx.field(static=True)


def _structure(tree) -> _Structure:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return _Structure(
        treedef, tuple(tuple(x.shape) for x in leaves), tuple(jnp.dtype(x.dtype) for x in leaves)
    )


@functools.cache
def _dense_qr_class():
    """The lineax solver class, defined on first use."""
    import lineax as lx

    class DenseQR(lx.AbstractLinearSolver):
        """Least squares by a dense QR factorisation, as `lineax.QR`, but comparing no
        pytree structures. Workaround (lineax 0.1.1, JAX 0.10): `lineax.QR` checks the
        vector against the operator's stored structure, and under `pmap`/`shard_map` that
        structure carries a sharding annotation the vector has lost, so every solve there
        raises."""

        def init(self, operator, options):
            del options
            return (
                operator.as_matrix(),
                _structure(operator.in_structure()),
                _structure(operator.out_structure()),
            )

        def compute(self, state, vector, options):
            del options
            a, in_structure, _ = state
            b = jnp.concatenate(
                [jnp.ravel(x).astype(a.dtype) for x in jax.tree_util.tree_leaves(vector)]
            )
            m, n = a.shape
            if m >= n:
                # least squares: A = QR, x = R^-1 Q^T b, Q kept as Householder reflectors
                h, taus = jnp.linalg.qr(a, mode="raw")
                qtb = jax.lax.linalg.ormqr(h.T, taus, b[:, None], left=True, transpose=True)
                x = jax.scipy.linalg.solve_triangular(h.T[:n], qtb[:n, 0])
            else:  # minimum norm: A^T = QR, x = Q R^-T b
                q, r = jnp.linalg.qr(a.T)
                x = q @ jax.scipy.linalg.solve_triangular(r, b, trans="T")
            leaves, offset = [], 0
            for shape, dtype in zip(in_structure.shapes, in_structure.dtypes, strict=True):
                size = math.prod(shape)
                leaves.append(x[offset : offset + size].reshape(shape).astype(dtype))
                offset += size
            solution = jax.tree_util.tree_unflatten(in_structure.treedef, leaves)
            return solution, lx.RESULTS.successful, {}

        def transpose(self, state, options):
            a, in_structure, out_structure = state
            return (a.T, out_structure, in_structure), {}

        def conj(self, state, options):
            return state, {}

        def assume_full_rank(self):
            return True

    return DenseQR


def dense_qr():
    """A lineax linear solver: least squares by a dense QR factorisation."""
    return _dense_qr_class()()
