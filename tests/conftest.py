"""pytest configuration: float64 on for the suite, hypothesis profiles, and the shared
fixtures."""

import os

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

from .helpers import BATCH_SHAPES, DTYPES  # noqa: E402

# Hypothesis: "ci" (the default) is reproducible and quick, with half hypothesis's
# default number of examples; "dev" searches ten times longer. HYPOTHESIS_PROFILE=dev.
settings.register_profile("ci", max_examples=50, deadline=None, derandomize=True)
settings.register_profile("dev", max_examples=500, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(params=DTYPES, ids=lambda d: np.dtype(d).name)
def dtype(request):
    return request.param


@pytest.fixture(params=BATCH_SHAPES, ids=lambda s: "shape" + "x".join(map(str, s)))
def batch_shape(request):
    return request.param
