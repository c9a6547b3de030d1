"""Interop with SciPy and jaxlie, scalar-last order, and non-JAX inputs."""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot._tools._interop import from_jaxlie, from_scipy, to_jaxlie, to_scipy

from .helpers import sp_from_quat, sp_quat_to_matrix


def unit_quats(shape, seed=0):
    q = np.random.default_rng(seed).normal(size=(*shape, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# --------------------------------------------------------------------------------------
# Scalar-last order (SciPy, ROS, Eigen's coeffs(), ...)
# --------------------------------------------------------------------------------------


def test_xyzw_order_matches_scipy_and_ros():
    # 90° about z: w = cos 45°, z = sin 45°; ROS geometry_msgs/Quaternion and SciPy both
    # store (x, y, z, w).
    h = np.sqrt(0.5)
    q = jaxrot.euler_to_quat([0.0, 0.0, np.pi / 2], "xyz")
    np.testing.assert_allclose(q, [h, 0, 0, h], atol=1e-15)
    np.testing.assert_allclose(jaxrot.quat_to_xyzw(q), [0, 0, h, h], atol=1e-15)
    np.testing.assert_allclose(
        Rotation.from_euler("z", 90, degrees=True).as_quat(), [0, 0, h, h], atol=1e-15
    )
    # Batched, against SciPy's own quaternions and back.
    rot = Rotation.from_quat(unit_quats((50,)))
    xyzw = rot.as_quat()
    wxyz = jaxrot.quat_from_xyzw(xyzw)
    np.testing.assert_allclose(sp_quat_to_matrix(wxyz), rot.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(jaxrot.quat_to_xyzw(wxyz), xyzw, atol=0)


# --------------------------------------------------------------------------------------
# SciPy
# --------------------------------------------------------------------------------------


def test_to_scipy_matches_quat_to_matrix():
    q = unit_quats((3, 5)) * 2.5  # non-unit: SciPy normalises, quat_to_matrix is invariant
    rot = to_scipy(q)
    assert isinstance(rot, Rotation)
    np.testing.assert_allclose(rot.as_matrix(), jaxrot.quat_to_matrix(q), atol=1e-14)
    single = to_scipy(jnp.asarray([1.0, 0.0, 0.0, 0.0]))
    assert single.single and np.allclose(single.as_matrix(), np.eye(3))
    # Active rotation on column vectors on both sides.
    v = np.array([1.0, 2.0, 3.0])
    qz = jaxrot.euler_to_quat([0.0, 0.0, 0.4], "xyz")
    np.testing.assert_allclose(to_scipy(qz).apply(v), jaxrot.quat_rotate(qz, v), atol=1e-14)


def test_from_scipy_round_trip_and_canonical():
    rot = Rotation.random(64, random_state=1)
    q = from_scipy(rot)
    assert isinstance(q, jax.Array) and q.shape == (64, 4) and q.dtype == jnp.float64
    assert np.all(np.asarray(q[:, 0]) >= 0)
    np.testing.assert_allclose(sp_quat_to_matrix(q), rot.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(to_scipy(q).as_matrix(), rot.as_matrix(), atol=1e-14)
    # Composition agrees: scipy's a * b (b first) is quat_multiply(a, b).
    a, b = Rotation.random(2, random_state=2)
    np.testing.assert_allclose(
        sp_quat_to_matrix(jaxrot.quat_multiply(from_scipy(a), from_scipy(b))),
        (a * b).as_matrix(),
        atol=1e-14,
    )
    assert from_scipy(a, dtype=jnp.float32).dtype == jnp.float32
    with pytest.raises(TypeError, match="Rotation"):
        from_scipy(np.eye(3))


# --------------------------------------------------------------------------------------
# jaxlie
# --------------------------------------------------------------------------------------


def test_jaxlie_round_trip_jit_vmap():
    jaxlie = pytest.importorskip("jaxlie")
    q = jnp.asarray(unit_quats((8,), seed=3))
    so3 = to_jaxlie(q)
    assert isinstance(so3, jaxlie.SO3)
    np.testing.assert_allclose(so3.as_matrix(), sp_quat_to_matrix(q), atol=1e-14)
    # canonical: w >= 0 (w != 0 for these)
    q_canonical = np.asarray(q) * np.sign(np.asarray(q)[:, :1])
    np.testing.assert_allclose(from_jaxlie(so3), q_canonical, atol=1e-15)
    # jaxlie's roll-pitch-yaw is Rz(yaw) Ry(pitch) Rx(roll): jaxrot's extrinsic "xyz".
    rpy = jaxlie.SO3.from_rpy_radians(0.1, -0.2, 0.3)
    np.testing.assert_allclose(
        sp_quat_to_matrix(from_jaxlie(rpy)),
        Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix(),
        atol=1e-14,
    )
    # Traceable: under jit and vmap, and composition agrees with jaxlie's `@`.
    f = jax.jit(jax.vmap(lambda a, b: from_jaxlie(to_jaxlie(a) @ to_jaxlie(b))))
    np.testing.assert_allclose(
        sp_quat_to_matrix(f(q, q[::-1])),
        (sp_from_quat(q) * sp_from_quat(q[::-1])).as_matrix(),
        atol=1e-14,
    )
    with pytest.raises(TypeError, match="jaxlie.SO3"):
        from_jaxlie(q)


def test_missing_optional_dependency_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "jaxlie", None)  # makes `import jaxlie` fail
    with pytest.raises(ImportError, match="pip install jaxlie"):
        to_jaxlie(jnp.asarray([1.0, 0.0, 0.0, 0.0]))
    monkeypatch.setitem(sys.modules, "scipy.spatial.transform", None)
    with pytest.raises(ImportError, match="pip install scipy"):
        to_scipy([1.0, 0.0, 0.0, 0.0])


# --------------------------------------------------------------------------------------
# NumPy arrays and Python lists in, JAX arrays out
# --------------------------------------------------------------------------------------


def test_numpy_and_lists_in_jax_arrays_out():
    q_list = [0.5, 0.5, 0.5, 0.5]
    cases = [
        (jaxrot.quat_to_matrix, (q_list,)),
        (jaxrot.quat_to_matrix, (np.array(q_list),)),
        (jaxrot.quat_multiply, (q_list, np.array(q_list))),
        (jaxrot.quat_rotate, (q_list, [1, 2, 3])),  # ints promote to float
        (jaxrot.euler_to_matrix, ([0.1, 0.2, 0.3], "ZYX")),
        (jaxrot.euler_to_quat, (np.array([[0.1, 0.2, 0.3]]),)),
        (jaxrot.matrix_to_quat, (np.eye(3),)),
        (jaxrot.matrix_to_quat, (np.eye(3).tolist(),)),
        (jaxrot.rotvec_to_matrix, ([0, 0, 1],)),
        (jaxrot.axis_angle_to_quat, ([0, 0, 1], 0.5)),
        (jaxrot.skew, ([1.0, 2.0, 3.0],)),
        (jaxrot.rx, (0.3,)),
        (jaxrot.so2_matrix, (np.array([0.1, 0.2]),)),
    ]
    for fn, args in cases:
        out = fn(*args)
        assert isinstance(out, jax.Array), fn.__name__
        assert jnp.issubdtype(out.dtype, jnp.floating), fn.__name__
    # Same values whatever the container.
    np.testing.assert_array_equal(
        jaxrot.quat_to_matrix(q_list), jaxrot.quat_to_matrix(jnp.asarray(q_list))
    )
    axis, angle = jaxrot.matrix_to_axis_angle(np.eye(3).tolist())
    assert isinstance(axis, jax.Array) and isinstance(angle, jax.Array)


# --------------------------------------------------------------------------------------
# Every dtype and batch shape, empty ones included
# --------------------------------------------------------------------------------------

DTYPES = (jnp.float16, jnp.bfloat16, jnp.float32, jnp.float64)
SHAPES = ((), (1,), (3, 1, 2, 1), (0,), (3, 0), (0, 2), (2, 0, 1))


@jax.jit
def _jaxlie_every_shape(qs):
    """to_jaxlie, from_jaxlie and jaxlie's as_matrix of each q, in one program."""
    return [(to_jaxlie(q), from_jaxlie(to_jaxlie(q)), to_jaxlie(q).as_matrix()) for q in qs]


@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: jnp.dtype(d).name)
def test_scipy_and_jaxlie_every_dtype_and_shape(dtype):
    # (0, 4) in float64 used to give a Rotation whose every method raised "buffer source
    # array is read-only": SciPy kept the read-only NumPy view of the JAX buffer.
    for shape in SHAPES:
        q = jnp.asarray(unit_quats(shape, seed=len(shape)), dtype=dtype)
        # The reference: SciPy's matrix of q (rounded to dtype) in float64.
        want = sp_quat_to_matrix(np.asarray(q, np.float64).reshape(-1, 4)).reshape(*shape, 3, 3)
        rot = to_scipy(q)
        assert rot.as_matrix().shape == (*shape, 3, 3)
        np.testing.assert_allclose(rot.as_matrix(), want, atol=1e-14)
        assert rot.inv().as_quat().shape == (*shape, 4)
        back = from_scipy(rot, dtype=dtype)
        assert back.shape == (*shape, 4) and back.dtype == dtype
        back64 = np.asarray(back, np.float64).reshape(-1, 4)
        np.testing.assert_allclose(
            sp_quat_to_matrix(back64).reshape(*shape, 3, 3),
            want,
            atol=float(jnp.finfo(dtype).eps) * 4,
        )
        if shape and 0 in shape:
            assert from_scipy(rot).shape == (*shape, 4)
            assert from_scipy(Rotation.from_quat(np.zeros((*shape, 4)))).shape == (*shape, 4)
    jaxlie = pytest.importorskip("jaxlie")
    qs = [jnp.asarray(unit_quats(shape, seed=1), dtype=dtype) for shape in SHAPES]
    for shape, (so3, back, matrix) in zip(SHAPES, _jaxlie_every_shape(qs), strict=True):
        assert isinstance(so3, jaxlie.SO3) and so3.wxyz.shape == (*shape, 4)
        assert so3.wxyz.dtype == dtype
        assert back.shape == (*shape, 4) and back.dtype == dtype
        assert matrix.shape == (*shape, 3, 3)


def test_to_scipy_undefined_quaternions_and_bad_options():
    # A SciPy Rotation cannot hold NaN: say which quaternion, naming to_scipy.
    for bad, where in (
        (np.zeros(4), ""),
        (np.array([[1.0, 0, 0, 0], [np.nan, 0, 0, 1]]), "at index (1,)"),
        (np.array([[[1.0, 0, 0, 0]], [[0, np.inf, 0, 0]]]), "at index (1, 0)"),
    ):
        with pytest.raises(
            ValueError, match=r"^to_scipy: argument `q`.*zero or not finite"
        ) as info:
            to_scipy(bad)
        assert where in str(info.value)
    with pytest.raises(TypeError, match=r"^to_scipy: argument `q` must be real"):
        to_scipy(np.zeros(4, np.complex64))
    rot = Rotation.identity()
    for bad in (jnp.int32, "int8", bool):
        with pytest.raises(TypeError, match=r"^from_scipy: option `dtype` must be a floating"):
            from_scipy(rot, dtype=bad)
    with pytest.raises(TypeError, match=r"^from_scipy: option `dtype` must be a dtype"):
        from_scipy(rot, dtype="not a dtype")
