"""pytest configuration: float64 on for the suite, no implicit rank promotion, and the
shared fixtures."""

import jax

jax.config.update("jax_enable_x64", True)
# The library promises no implicit rank promotion: broadcasting between arrays of
# different ranks raises, so every such broadcast in jaxrot and in the tests is explicit.
jax.config.update("jax_numpy_rank_promotion", "raise")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from .helpers import BATCH_SHAPES, DTYPES  # noqa: E402


@pytest.fixture(params=DTYPES, ids=lambda d: np.dtype(d).name)
def dtype(request):
    return request.param


@pytest.fixture(params=BATCH_SHAPES, ids=lambda s: "shape" + "x".join(map(str, s)))
def batch_shape(request):
    return request.param
