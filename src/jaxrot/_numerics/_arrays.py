"""Array assembly that keeps the batch axis where `vmap` wants it."""

from __future__ import annotations

import jax.numpy as jnp


def stack(arrays, axis: int):
    """`jnp.stack(arrays, axis)` for a negative `axis`, as a concatenation of expanded arrays.

    The values are the same. The reason is `vmap`: JAX's batching rule for `stack` puts the
    new axis in front of the batch axis, so a function that builds its `(..., 3, 3)` output
    from per-element components comes out of `vmap` as `(3, 3, N)` plus a transpose, which
    XLA:CPU fuses into the last kernel at the cost of its vectorisation (measured in
    benchmarks/RESULTS.md, "vmap": `quat_to_matrix` 3.1-3.5x slower under `vmap` with
    `jnp.stack`). Concatenation keeps the batch axis first, and the `vmap` of a function
    compiles to the same program as the function on the batched array.
    """
    if axis >= 0:
        raise ValueError(f"stack: axis must be negative (counted from the end), got {axis}")
    return jnp.concatenate([jnp.expand_dims(a, axis) for a in arrays], axis)
