"""pytest configuration: float64 on for the suite, no implicit rank promotion, hypothesis
profiles, and the shared fixtures.

JAX is not imported here: the xdist controller process only collects and schedules, and
importing JAX there would cost every run about 200 MB. Workers get float64 and the
rank-promotion rule from environment variables, read when the first test module imports
JAX.
"""

import os

import numpy as np
import pytest
from hypothesis import settings

from ._memory import free_compiled_programs
from ._params import BATCH_SHAPES, DTYPES

os.environ["JAX_ENABLE_X64"] = "1"
# The library promises no implicit rank promotion: broadcasting between arrays of
# different ranks raises, so every such broadcast in jaxrot and in the tests is explicit.
os.environ["JAX_NUMPY_RANK_PROMOTION"] = "raise"

# XLA:CPU spends most of the suite's time compiling programs that then run once on small
# inputs: without LLVM's optimisation passes and with the classic fusion emitters the
# whole suite took 510 instead of 1,055 CPU-s (2 cores, 2026-12-19). These options change
# how XLA generates machine code, not the program (the HLO passes are the same), but
# rounding may differ in the last bit
# (e.g. where LLVM would contract a multiply and an add into an FMA). So the tests whose
# claims are about the last bits, or about the optimised program itself, run in their own
# lane with the compiler as users get it (`PIPELINE_FILES`, run by
# tests/test_default_pipeline.py). JAXROT_TEST_LANE=default-pipeline turns this off.
# One case is not a last-bit difference: Davenport angles at gimbal lock came out pi/2 off
# in some programs at opt level 0 (tests/test_mrp_davenport.py, which runs in the lane).
FAST_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
PIPELINE_FILES = (
    "test_numerics.py",
    "test_scale_invariance.py",
    "test_vmap_programs.py",
    # the Davenport angles at gimbal lock: see the comment in the file
    "test_mrp_davenport.py",
)
IN_PIPELINE_LANE = os.environ.get("JAXROT_TEST_LANE") == "default-pipeline"
if not IN_PIPELINE_LANE and "JAXROT_TEST_USER_XLA_FLAGS" not in os.environ:
    os.environ["JAXROT_TEST_USER_XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + FAST_XLA_FLAGS).strip()


# Run first: the longest single test (one subprocess, about 90 s), so that it overlaps the
# rest of the suite on the other worker instead of running alone at the end. pytest-xdist
# would sort the files by their number of tests (this one has one) unless addopts says
# --no-loadscope-reorder.
FIRST_FILES = ("test_default_pipeline.py",)


def pytest_collection_modifyitems(session, config, items):
    """Put the tests of `FIRST_FILES` first (pytest-xdist then hands out files in the
    order of the collection)."""
    items.sort(key=lambda item: item.path.name not in FIRST_FILES)


def pytest_ignore_collect(collection_path, config):
    """The files of the default-pipeline lane are collected there only."""
    if not IN_PIPELINE_LANE and collection_path.name in PIPELINE_FILES:
        return True
    return None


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
    free_compiled_programs()


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "shares_compiled_programs: exempt from FREE_PROGRAMS_AFTER_EACH_TEST (the test "
        "reuses the programs of the tests before it)",
    )


@pytest.fixture(autouse=True)
def _free_programs_after_each_test(request):
    """In modules that set `FREE_PROGRAMS_AFTER_EACH_TEST = True` (their tests share few
    programs, and keeping them all grows a worker past 1 GB), free them after every test
    not marked `shares_compiled_programs`."""
    yield
    if getattr(request.module, "FREE_PROGRAMS_AFTER_EACH_TEST", False) and not (
        request.node.get_closest_marker("shares_compiled_programs")
    ):
        free_compiled_programs()
