"""How the fitting tests call `fit_rotation`, so that they share compiled programs.

Each (options, shapes, dtype) of `fit_rotation` is one compilation (seconds on CPU), and a
single-problem program compiles in about half the time of a batched one. `fit_rotation`
caches its compiled programs on exactly that, so the tests call it eagerly with few
signatures: single problems of N = 30 points with explicit weights, looped with `each`,
and batches of B = 16 problems (any batch shape of 16 problems shares one program) where
the batch itself is under test. Float16, bfloat16 and float32 input share the float32
programs.
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxrot import fit_rotation

B, N = 16, 30


def each(src, dst, weights, **options):
    """`fit_rotation` of every problem of a batch, one eager single-problem call each,
    stacked into one `FitResult`."""
    out = [fit_rotation(src[i], dst[i], weights=weights[i], **options) for i in range(len(src))]
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *out)


def ones_like_points(x):
    """Unit weights, shape (..., N), in the dtype of the points."""
    x = np.asarray(x)
    return np.ones(x.shape[:-1], x.dtype)


def rigid(src, dst, weights=None, **options):
    """The rigid fit (with translation) with explicit weights: the configuration shared by
    most tests of tests/test_fitting_classes.py."""
    if weights is None:
        weights = ones_like_points(src)
    return fit_rotation(src, dst, weights=weights, with_translation=True, **options)
