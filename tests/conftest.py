"""pytest configuration: float64 on for the suite, no implicit rank promotion, hypothesis
profiles, and the shared fixtures.

JAX is not imported here: the xdist controller process only collects and schedules, and
importing JAX there would cost every run about 200 MB. Workers get float64 and the
rank-promotion rule from environment variables, read when the first test module imports
JAX.
"""

import ctypes
import ctypes.util
import os
import sys

import numpy as np
import pytest
from hypothesis import settings

from ._params import BATCH_SHAPES, DTYPES

os.environ["JAX_ENABLE_X64"] = "1"
# The library promises no implicit rank promotion: broadcasting between arrays of
# different ranks raises, so every such broadcast in jaxrot and in the tests is explicit.
os.environ["JAX_NUMPY_RANK_PROMOTION"] = "raise"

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


@pytest.fixture(autouse=True, scope="module")
def _clear_jax_caches():
    """Free every compiled program after each test module.

    A test module compiles its programs and reuses them; the next module compiles its
    own. Keeping all of them made the suite peak above 4 GB; clearing per module keeps a
    worker's memory to what one module needs.
    """
    yield
    jax = sys.modules.get("jax")
    if jax is not None:
        jax.clear_caches()
        _malloc_trim()


def _malloc_trim():
    """Give freed memory back to the OS (glibc keeps it otherwise, and RSS only grows)."""
    name = ctypes.util.find_library("c")
    if name and sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(name).malloc_trim(0)
        except (OSError, AttributeError):
            pass
