"""Inputs at the edges: huge and tiny quaternions, matrices that are no rotation, weights
that define no mean. Each must give the right rotation or NaN, never a wrong finite one."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

HALF_TURN_Z = np.diag([-1.0, -1.0, 1.0])


@pytest.mark.parametrize("dtype, scale", [(jnp.float64, 1e100), (jnp.float32, 1e15)])
def test_scaled_quaternions_keep_their_rotation(dtype, scale):
    q = jnp.asarray([0.0, 0.0, 0.0, scale], dtype)  # a half-turn about z, far from unit norm
    np.testing.assert_allclose(jaxrot.quat_to_matrix(q), HALF_TURN_Z, atol=1e-6)
    np.testing.assert_allclose(jaxrot.quat_normalize(q), [0.0, 0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(jaxrot.quat_rotate(q, jnp.ones(3, dtype)), [-1, -1, 1], atol=1e-6)
    R = jaxrot.euler_to_matrix(jaxrot.quat_to_euler(q), "xyz")
    np.testing.assert_allclose(R, HALF_TURN_Z, atol=1e-6)
    assert jaxrot.quat_to_matrix(q).dtype == dtype


@pytest.mark.parametrize(
    "dtype, scale",
    [(jnp.float64, 1e160), (jnp.float64, 1e-170), (jnp.float32, 1e20), (jnp.float32, 1e-25)],
)
def test_quaternions_whose_norm_over_or_underflows_keep_their_rotation(dtype, scale):
    """|q|² is not representable, q is: scaled before squaring, it is the same rotation
    (never NaN, the identity from 2/inf = 0, or a zero vector). The whole class, every
    dtype and scale, is in test_scale_invariance.py."""
    q = jnp.asarray([0.0, 0.0, 0.0, scale], dtype)
    np.testing.assert_allclose(jaxrot.quat_to_matrix(q), HALF_TURN_Z, atol=1e-6)
    np.testing.assert_allclose(jaxrot.quat_normalize(q), [0.0, 0.0, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(jaxrot.quat_rotate(q, jnp.ones(3, dtype)), [-1, -1, 1], atol=1e-6)
    R = jaxrot.euler_to_matrix(jaxrot.quat_to_euler(q), "xyz")
    np.testing.assert_allclose(R, HALF_TURN_Z, atol=1e-6)


@pytest.mark.parametrize(
    "M", [np.zeros((3, 3)), -np.eye(3), np.diag([1.0, 1.0, -1.0]), np.diag([1.0, 1.0, 0.0])]
)
def test_matrix_to_quat_rejects_non_rotations(M):
    assert np.all(np.isnan(jaxrot.matrix_to_quat(M)))
    assert np.all(np.isnan(jaxrot.matrix_to_rotvec(M)))
    assert np.all(np.isnan(jaxrot.matrix_to_euler(M, "zyx")))


def test_matrix_to_quat_still_accepts_near_rotations():
    R = np.asarray(jaxrot.rotvec_to_matrix(jnp.array([0.3, -0.2, 0.1])))
    q = jaxrot.matrix_to_quat(R * (1 + 1e-6))
    np.testing.assert_allclose(jaxrot.quat_to_matrix(q), R, atol=1e-6)


@pytest.mark.parametrize("weights", [[0.0, 0.0], [1.0, -0.5]])
def test_quat_mean_without_a_meaningful_weighting_is_nan(weights):
    q = jnp.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    assert np.all(np.isnan(jaxrot.quat_mean(q, weights=jnp.asarray(weights))))
    assert np.all(np.isfinite(jaxrot.quat_mean(q, weights=jnp.array([1.0, 0.0]))))
