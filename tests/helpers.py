"""Shared test helpers: conventions, batch shapes, dtypes, tolerances, random inputs and
the SciPy reference (scalar-first conversions).

Importing this module enables float64 in JAX (as `conftest.py` does for every test), so
arrays are float64 unless a test asks for float32 explicitly; the users' default (x64 off)
has its own lane, `tests/test_float32_lane.py`.
"""

import functools
import inspect
import os
import re

import jax
import numpy as np
from scipy.spatial.transform import Rotation

# The grids, re-exported: test modules import them from here with the helpers.
from ._params import (  # noqa: F401
    AXIS_SEQS,
    BATCH_SHAPES,
    DTYPES,
    EULER_SEQS,
    INVALID_SEQS,
    N_REF,
    PROPER_EULER_SEQS,
    TAIT_BRYAN_SEQS,
)

jax.config.update("jax_enable_x64", True)

import jaxtyping  # noqa: E402
import pytest  # noqa: E402

# --------------------------------------------------------------------------------------
# Conventions, shapes, dtypes
# --------------------------------------------------------------------------------------

AXES = np.eye(3)


def is_proper(seq: str) -> bool:
    """Proper Euler sequence (first and third axis equal), e.g. "zxz"."""
    return seq[0].lower() == seq[2].lower()


def tol(dtype) -> float:
    """The reference tolerance of the issue: 1e-12 in float64, 1e-5 in float32."""
    return 1e-12 if np.dtype(dtype) == np.float64 else 1e-5


# --------------------------------------------------------------------------------------
# Numbers and comparisons
# --------------------------------------------------------------------------------------


def np64(x) -> np.ndarray:
    """A JAX/NumPy array as float64 NumPy (for comparisons against the reference)."""
    return np.asarray(x, dtype=np.float64)


def rounded(x, dtype) -> np.ndarray:
    """`x` rounded to `dtype` and back to float64: the exact input a `dtype` run sees."""
    return np.asarray(x, dtype=dtype).astype(np.float64)


def wrap(x):
    """Wrap angles to (-pi, pi] (NumPy)."""
    x = np.asarray(x, dtype=np.float64)
    return x - 2 * np.pi * np.ceil((x - np.pi) / (2 * np.pi))


def assert_close(actual, desired, atol, msg=""):
    """Max-abs comparison that reports the worst index."""
    actual = np64(actual)
    desired = np64(desired)
    assert actual.shape == desired.shape, f"{msg}: shape {actual.shape} != {desired.shape}"
    err = np.abs(actual - desired)
    if err.size and not np.all(err <= atol):
        i = np.unravel_index(np.nanargmax(np.where(np.isnan(err), np.inf, err)), err.shape)
        raise AssertionError(
            f"{msg}: max error {np.nanmax(np.where(np.isnan(err), np.inf, err)):.3e} > {atol:.1e} "
            f"at {i}: actual {actual[i]!r}, desired {desired[i]!r}"
        )


def assert_angles_close(actual, desired, atol, msg=""):
    """Compare angles modulo 2 pi."""
    assert_close(wrap(np64(actual) - np64(desired)), np.zeros(np.shape(desired)), atol, msg)


def quat_sign_distance(a, b):
    """min(|a - b|, |a + b|) per quaternion (max norm): q and -q are the same rotation."""
    a = np64(a)
    b = np64(b)
    return np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1))


def assert_quat_close(actual, desired, atol, msg=""):
    """Compare quaternions up to the sign (double cover)."""
    d = quat_sign_distance(actual, desired)
    if not np.all(d <= atol):
        i = np.unravel_index(np.nanargmax(np.where(np.isnan(d), np.inf, d)), d.shape)
        raise AssertionError(
            f"{msg}: quaternion error (up to sign) {d[i]:.3e} > {atol:.1e} at {i}: "
            f"actual {np64(actual)[i]!r}, desired {np64(desired)[i]!r}"
        )


def assert_quat_canonical(q, msg=""):
    """w >= 0, and when w == 0 the first non-zero component is positive."""
    q = np64(q).reshape(-1, 4)
    assert not np.any(np.isnan(q)), f"{msg}: NaN in quaternion"
    ok = q[:, 0] > 0
    zero_w = q[:, 0] == 0
    for i in np.nonzero(zero_w)[0]:
        nz = q[i, 1:][q[i, 1:] != 0]
        ok[i] = nz.size > 0 and nz[0] > 0
    bad = np.nonzero(~ok)[0]
    assert bad.size == 0, f"{msg}: non-canonical quaternions, e.g. {q[bad[:3]]!r}"


def assert_rotation_matrices(R, atol, msg=""):
    """Orthogonal with determinant +1."""
    R = np64(R)
    eye = np.broadcast_to(np.eye(R.shape[-1]), R.shape)
    assert_close(np.swapaxes(R, -1, -2) @ R, eye, atol, f"{msg}: R^T R != I")
    assert_close(np.linalg.det(R), np.ones(R.shape[:-2]), atol, f"{msg}: det R != 1")


def euler_ranges_ok(angles, seq, dtype=None):
    """Boolean mask: first/third in (-pi, pi], middle in [-pi/2, pi/2] or [0, pi].

    The bounds are pi rounded to `dtype` (default: the dtype of `angles`), so a float32
    angle equal to float32(pi), which is slightly above pi, counts as pi.
    """
    a = np.asarray(angles)
    dtype = a.dtype if dtype is None else np.dtype(dtype)
    if not np.issubdtype(dtype, np.floating):
        dtype = np.float64
    a = a.astype(dtype)
    pi = np.asarray(np.pi, dtype)
    half = np.asarray(np.pi / 2, dtype)
    lo1, hi1 = (np.asarray(0, dtype), pi) if is_proper(seq) else (-half, half)
    ok = (a[..., 0] > -pi) & (a[..., 0] <= pi)
    ok &= (a[..., 2] > -pi) & (a[..., 2] <= pi)
    ok &= (a[..., 1] >= lo1) & (a[..., 1] <= hi1)
    return ok


# --------------------------------------------------------------------------------------
# SciPy reference (float64, NumPy backend). SciPy quaternions are scalar-last.
# --------------------------------------------------------------------------------------


def sp_from_quat(q) -> Rotation:
    """SciPy rotation from scalar-first quaternions."""
    q = np64(q)
    return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], -1))


def sp_as_quat(rot: Rotation) -> np.ndarray:
    """Scalar-first quaternion of a SciPy rotation (SciPy's own sign choice)."""
    q = rot.as_quat()
    return np.concatenate([q[..., 3:], q[..., :3]], -1)


def sp_quat_to_matrix(q):
    return sp_from_quat(q).as_matrix()


# --------------------------------------------------------------------------------------
# Random and special inputs (float64 NumPy)
# --------------------------------------------------------------------------------------


def random_quats(n=N_REF, seed=0):
    """Unit quaternions, uniform on SO(3), scalar-first, random sign."""
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def random_unit_vectors(n=N_REF, seed=1):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_vectors(n=N_REF, seed=2, scale=1.0):
    return scale * np.random.default_rng(seed).normal(size=(n, 3))


def special_axis_angles(seed=3):
    """(axes, angles): identity, pi about each axis and random axes, 1e-9, pi - 1e-9."""
    rand_axes = random_unit_vectors(4, seed)
    axes = [AXES[0], AXES[1], AXES[2], -AXES[0], *rand_axes]
    out_axes, out_angles = [AXES[0]], [0.0]
    for ax in axes:
        for ang in (np.pi, 1e-9, np.pi - 1e-9, -1e-9, np.pi / 2, 1.0):
            out_axes.append(ax)
            out_angles.append(ang)
    return np.array(out_axes), np.array(out_angles)


def special_quats(seed=4):
    """Unit quaternions (scalar-first) for the special inputs, including w = 0.

    The last 11 rows are the w = 0 half-turns (9 rows) and the identity as -1 and +1.
    """
    axes, angles = special_axis_angles(seed)
    q = np.concatenate([np.cos(angles / 2)[:, None], np.sin(angles / 2)[:, None] * axes], axis=-1)
    w0 = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 0.0],
            [0.0, 0.0, 0.0, -1.0],
            [0.0, 0.0, 0.6, -0.8],
            [0.0, -0.6, 0.0, 0.8],
            [0.0, 0.48, -0.6, 0.64],
            [-1.0, 0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.0],
        ]
    )
    q = np.concatenate([q, -q[:5], w0], axis=0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def sample_quats(seed=0):
    """`N_REF` unit quaternions: the special ones first, then random ones."""
    sq = special_quats()
    return np.concatenate([sq, random_quats(N_REF - len(sq), seed)], axis=0)


def sample_matrices(seed=0):
    """`N_REF` rotation matrices: exact half-turns, then those of `sample_quats`."""
    exact = np.array(
        [
            np.eye(3),
            np.diag([1.0, -1.0, -1.0]),
            np.diag([-1.0, 1.0, -1.0]),
            np.diag([-1.0, -1.0, 1.0]),
        ]
    )
    q = sample_quats(seed)[: N_REF - len(exact)]
    return np.concatenate([exact, sp_quat_to_matrix(q)], axis=0)


def random_euler(seq, n=N_REF, seed=5):
    """Angles in the documented output ranges of `seq`."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, size=(n, 3))
    if is_proper(seq):
        a[:, 1] = rng.uniform(0.0, np.pi, size=n)
    else:
        a[:, 1] = rng.uniform(-np.pi / 2, np.pi / 2, size=n)
    return a


def gimbal_euler(seq, offset=0.0, seed=6, n=6):
    """Angles at (offset=0) or `offset` away from gimbal lock of `seq`."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, size=(2 * n, 3))
    if is_proper(seq):
        mids = np.array([0.0 + offset, np.pi - offset])
    else:
        mids = np.array([np.pi / 2 - offset, -np.pi / 2 + offset])
    a[:, 1] = np.repeat(mids, n)
    return a


def lock_distance(angles, seq):
    """Distance of the middle angle from gimbal lock."""
    mid = np64(angles)[..., 1]
    return np.abs(np.sin(mid)) if is_proper(seq) else np.abs(np.cos(mid))


def _fast_compile_options():
    """XLA options that make CPU compilation several times faster: each test program
    runs once, on small inputs, so backend optimisation and fusion only cost time.
    Falls back to the defaults where this XLA does not know the options, and gives the
    defaults in the default-pipeline lane (conftest.py), whose tests are about the
    compiler as users get it."""
    if os.environ.get("JAXROT_TEST_LANE") == "default-pipeline":
        return {}
    opts = {"xla_backend_optimization_level": 0, "xla_cpu_use_fusion_emitters": False}
    try:
        jax.jit(lambda x: x + 1, compiler_options=opts)(1.0)
    except Exception:
        return {}
    return opts


# Tests compile many small programs that each run once: see `_fast_compile_options`.
FAST_COMPILE = _fast_compile_options()
fast_jit = functools.partial(jax.jit, compiler_options=FAST_COMPILE)


# --------------------------------------------------------------------------------------
# The jaxtyping import hook
# --------------------------------------------------------------------------------------


def without_hook(fn):
    """`fn` as users call it without the jaxtyping import hook.

    The suite runs under tests/_annotation_hook.py, which wraps every annotated jaxrot
    function in a jaxtyping + beartype check; `inspect.unwrap` gives the function that
    the wrapper calls, whose own checks are what users get without the hook."""
    return inspect.unwrap(fn)


def raise_type_error(fn, name: str, arg: str, *args, **kwargs) -> str:
    """Check that `fn(*args, **kwargs)` raises a `TypeError` about argument `arg`, with and
    without the hook, and return the message of our own check (without the hook).

    Under the hook a Python type that the annotation excludes (`None` for an array, a
    string for a flag) is rejected first by jaxtyping/beartype: a `TypeCheckError`, a
    `TypeError` too, which names the function `name` and the parameter `arg`."""
    with pytest.raises(TypeError) as info:
        fn(*args, **kwargs)
    if isinstance(info.value, jaxtyping.TypeCheckError):
        msg = str(info.value)
        assert re.search(rf"\.{re.escape(name)}\.\n", msg), msg
        assert f"parameter '{arg}'" in msg, msg
    with pytest.raises(TypeError) as info:
        without_hook(fn)(*args, **kwargs)
    assert not isinstance(info.value, jaxtyping.TypeCheckError), "the hook is still on"
    return str(info.value)
