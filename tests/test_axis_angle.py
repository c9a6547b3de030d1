"""Axis-angle pairs and rotation vectors, against SciPy (float64 reference)."""

import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

import jaxrot

from .helpers import (
    AXES,
    N_REF,
    assert_close,
    assert_quat_canonical,
    assert_quat_close,
    assert_rotation_matrices,
    np64,
    random_unit_vectors,
    rounded,
    sample_matrices,
    sample_quats,
    sp_as_quat,
    sp_from_quat,
    special_axis_angles,
    tol,
)


def _inputs(seed):
    """(axes, angles), N_REF of them: the special ones, then random (angles in [-2 pi, 2 pi])."""
    rng = np.random.default_rng(seed)
    sa, sg = special_axis_angles()
    n = N_REF - len(sg)
    axes = random_unit_vectors(n, seed)
    angles = rng.uniform(-2 * np.pi, 2 * np.pi, n)
    return np.concatenate([sa, axes]), np.concatenate([sg, angles])


def _rotvecs(seed):
    """Rotation vectors with |v| in [0, pi] (random and special) and a few beyond pi."""
    axes, angles = _inputs(seed)
    angles = np.where(np.abs(angles) > np.pi, angles / 2, angles)
    v = axes * angles[:, None]
    v[-3:] = [[4.0, 0.0, 0.0], [0.0, -5.0, 1.0], [0.0, 0.0, 0.0]]
    return v


def _assert_rotvec_close(got, ref, dtype, msg):
    """Exact comparison, except within ~10 tol of a half-turn where v and -v coincide."""
    got, ref = np64(got), np64(ref)
    near_pi = np.linalg.norm(ref, axis=-1) > np.pi - 10 * tol(dtype)
    assert_close(got[~near_pi], ref[~near_pi], 10 * tol(dtype), msg)
    d = np.minimum(np.abs(got - ref).max(-1), np.abs(got + ref).max(-1))[near_pi]
    assert np.all(d <= 10 * tol(dtype)), f"{msg}: near pi, error up to sign {d.max():.2e}"


def _notes_axis_angle(r, a):
    """cos a I + (1 - cos a) D_r + sin a S_r, by hand."""
    c, s = np.cos(a)[:, None, None], np.sin(a)[:, None, None]
    D = np.einsum("bi,bj->bij", r, r)
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    o = np.zeros_like(x)
    S = np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)
    return c * np.eye(3) + (1 - c) * D + s * S


def test_axis_angle_to_matrix_vs_notes_and_scipy(dtype):
    axes, angles = _inputs(90)
    R = jaxrot.axis_angle_to_matrix(axes.astype(dtype), angles.astype(dtype))
    assert R.dtype == dtype and R.shape == (len(angles), 3, 3)
    r64, a64 = rounded(axes, dtype), rounded(angles, dtype)
    r64 = r64 / np.linalg.norm(r64, axis=-1, keepdims=True)
    assert_close(R, _notes_axis_angle(r64, a64), tol(dtype), "vs notes' formula")
    assert_close(R, Rotation.from_rotvec(r64 * a64[:, None]).as_matrix(), tol(dtype), "vs SciPy")
    assert_rotation_matrices(R, 10 * tol(dtype), "axis_angle_to_matrix")


def test_axis_angle_axis_is_normalised(dtype):
    axes, angles = _inputs(91)
    s = np.random.default_rng(92).uniform(0.01, 100, size=(len(angles), 1))
    R1 = jaxrot.axis_angle_to_matrix((s * axes).astype(dtype), angles.astype(dtype))
    R2 = jaxrot.axis_angle_to_matrix(axes.astype(dtype), angles.astype(dtype))
    assert_close(R1, R2, 10 * tol(dtype), "R(s r, a) = R(r, a)")
    q1 = jaxrot.axis_angle_to_quat((s * axes).astype(dtype), angles.astype(dtype))
    q2 = jaxrot.axis_angle_to_quat(axes.astype(dtype), angles.astype(dtype))
    assert_close(q1, q2, 10 * tol(dtype), "q(s r, a) = q(r, a)")


def test_axis_angle_degrees():
    axes, angles = _inputs(93)
    assert_close(
        jaxrot.axis_angle_to_matrix(axes, np.rad2deg(angles), degrees=True),
        jaxrot.axis_angle_to_matrix(axes, angles),
        1e-13,
        "matrix degrees",
    )
    assert_close(
        jaxrot.axis_angle_to_quat(axes, np.rad2deg(angles), degrees=True),
        jaxrot.axis_angle_to_quat(axes, angles),
        1e-13,
        "quat degrees",
    )
    R = jaxrot.axis_angle_to_matrix(axes, angles)
    ax_d, ang_d = jaxrot.matrix_to_axis_angle(R, degrees=True)
    ax_r, ang_r = jaxrot.matrix_to_axis_angle(R)
    assert_close(ang_d, np.rad2deg(np.asarray(ang_r)), 1e-11, "matrix_to_axis_angle degrees")
    assert_close(ax_d, ax_r, 0.0, "axis does not depend on degrees")
    q = jaxrot.axis_angle_to_quat(axes, angles)
    assert_close(
        jaxrot.quat_to_axis_angle(q, degrees=True)[1],
        np.rad2deg(np.asarray(jaxrot.quat_to_axis_angle(q)[1])),
        1e-11,
        "quat degrees",
    )


def test_axis_angle_to_quat_vs_scipy(dtype):
    axes, angles = _inputs(94)
    q = jaxrot.axis_angle_to_quat(axes.astype(dtype), angles.astype(dtype))
    assert q.dtype == dtype and q.shape == (len(angles), 4)
    r64, a64 = rounded(axes, dtype), rounded(angles, dtype)
    r64 = r64 / np.linalg.norm(r64, axis=-1, keepdims=True)
    assert_quat_close(
        q, sp_as_quat(Rotation.from_rotvec(r64 * a64[:, None])), tol(dtype), "vs SciPy"
    )
    assert_quat_canonical(q, "axis_angle_to_quat")
    assert_close(
        jaxrot.quat_to_matrix(q),
        jaxrot.axis_angle_to_matrix(axes.astype(dtype), angles.astype(dtype)),
        10 * tol(dtype),
        "same rotation as axis_angle_to_matrix",
    )


def _check_axis_angle_output(axis, angle, rot, dtype, msg):
    """Against a SciPy rotation: angle = magnitude, axis = rotvec / |rotvec|, ranges."""
    axis, angle = np64(axis), np64(angle)
    assert np.all((angle >= 0) & (angle <= np.float64(np.asarray(np.pi, dtype)))), msg
    ref_angle = rot.magnitude()
    assert_close(angle, ref_angle, 10 * tol(dtype), f"{msg}: angle")
    assert_close(
        np.linalg.norm(axis, axis=-1), np.ones(len(angle)), 10 * tol(dtype), f"{msg}: unit axis"
    )
    v = rot.as_rotvec()
    # The axis is defined where the angle is not tiny; then compare it (up to sign at pi).
    defined = ref_angle > 1e-6
    ref_axis = v[defined] / ref_angle[defined, None]
    _assert_rotvec_close(
        axis[defined] * np.pi, ref_axis * np.pi, dtype, f"{msg}: axis (scaled by pi)"
    )
    # Always: the pair reproduces the rotation.
    R_back = _notes_axis_angle(axis, angle)
    assert_close(R_back, rot.as_matrix(), 10 * tol(dtype), f"{msg}: round trip")


def test_matrix_to_axis_angle_vs_scipy(dtype):
    R = sample_matrices(seed=95)
    axis, angle = jaxrot.matrix_to_axis_angle(R.astype(dtype))
    assert axis.dtype == dtype and angle.dtype == dtype
    assert axis.shape == (len(R), 3) and angle.shape == (len(R),)
    _check_axis_angle_output(
        axis, angle, Rotation.from_matrix(rounded(R, dtype)), dtype, "matrix_to_axis_angle"
    )


def test_quat_to_axis_angle_vs_scipy(dtype):
    q = sample_quats(seed=96)
    axis, angle = jaxrot.quat_to_axis_angle(q.astype(dtype))
    assert axis.dtype == dtype and angle.dtype == dtype
    _check_axis_angle_output(
        axis, angle, sp_from_quat(rounded(q, dtype)), dtype, "quat_to_axis_angle"
    )
    # Sign and scale do not matter.
    axis2, angle2 = jaxrot.quat_to_axis_angle((-3.0 * q).astype(dtype))
    assert_close(angle2, angle, 10 * tol(dtype), "angle of -3q")


def test_axis_angle_identity_and_half_turns():
    """Axis (1, 0, 0) at the identity; half-turns about the axes, whatever the input sign."""
    R = sample_matrices(seed=103).copy()
    q = sample_quats(seed=104).copy()
    R[0], q[0], q[1] = np.eye(3), [1.0, 0.0, 0.0, 0.0], [-2.0, 0.0, 0.0, 0.0]
    for i in range(3):
        R[1 + i] = 2 * np.outer(AXES[i], AXES[i]) - np.eye(3)
        q[2 + i] = np.concatenate([[0.0], AXES[i]])
        q[5 + i] = np.concatenate([[0.0], -AXES[i]])
    for name, (axis, angle) in [
        ("matrix", jaxrot.matrix_to_axis_angle(R)),
        ("quat", jaxrot.quat_to_axis_angle(q)),
    ]:
        axis, angle = np64(axis), np64(angle)
        assert_close(axis[0], AXES[0], 0.0, f"{name}: axis at identity is (1, 0, 0)")
        assert angle[0] == 0.0
        if name == "quat":
            assert_close(axis[1], AXES[0], 0.0, "quat: axis at identity is (1, 0, 0)")
            assert angle[1] == 0.0
            for i in range(3):
                for j in (2 + i, 5 + i):
                    assert_close(axis[j], AXES[i], 0.0, f"quat half-turn about axis {i}")
                    assert_close(angle[j], np.array(np.pi), 1e-14, "angle pi")
        else:
            for i in range(3):
                assert_close(axis[1 + i], AXES[i], 1e-14, f"matrix half-turn about axis {i}")
                assert_close(angle[1 + i], np.array(np.pi), 1e-14, "angle pi")


def test_half_turn_axis_sign():
    """Exact half-turns 2 r rᵀ - I: the axis is ±r with its first non-zero component > 0."""
    r = random_unit_vectors(N_REF, 105)
    r[:3] = [[0.0, -0.6, 0.8], [0.0, 0.0, -1.0], [0.0, 0.8, -0.6]]
    R = 2 * np.einsum("bi,bj->bij", r, r) - np.eye(3)
    axis, angle = (np64(x) for x in jaxrot.matrix_to_axis_angle(R))
    assert_close(angle, np.full(N_REF, np.pi), 1e-14, "angle pi")
    first = np.array([row[np.nonzero(np.abs(row) > 1e-12)[0][0]] for row in axis])
    assert np.all(first > 0), "axis sign at a half-turn"
    assert_close(np.abs(np.sum(axis * r, -1)), np.ones(N_REF), 1e-14, "axis = ±r")
    v = np64(jaxrot.matrix_to_rotvec(R))
    assert_close(v, np.pi * axis, 1e-14, "rotvec = pi * axis at a half-turn")


def test_rotvec_to_matrix_vs_scipy(dtype):
    v = _rotvecs(97)
    R = jaxrot.rotvec_to_matrix(v.astype(dtype))
    assert R.dtype == dtype and R.shape == (len(v), 3, 3)
    assert_close(R, Rotation.from_rotvec(rounded(v, dtype)).as_matrix(), tol(dtype), "vs SciPy")
    assert_close(jaxrot.rotvec_to_matrix(np.zeros(3, dtype)), np.eye(3), 0.0, "exp(0) = I")


def test_rotvec_to_quat_vs_scipy(dtype):
    v = _rotvecs(98)
    q = jaxrot.rotvec_to_quat(v.astype(dtype))
    assert q.dtype == dtype and q.shape == (len(v), 4)
    assert_quat_close(
        q, sp_as_quat(Rotation.from_rotvec(rounded(v, dtype))), tol(dtype), "vs SciPy"
    )
    assert_quat_canonical(q, "rotvec_to_quat")


def test_matrix_to_rotvec_vs_scipy(dtype):
    R = sample_matrices(seed=99)
    v = jaxrot.matrix_to_rotvec(R.astype(dtype))
    assert v.dtype == dtype and v.shape == (len(R), 3)
    ref = Rotation.from_matrix(rounded(R, dtype)).as_rotvec()
    _assert_rotvec_close(v, ref, dtype, "matrix_to_rotvec vs SciPy")
    n = np.linalg.norm(np64(v), axis=-1)
    assert np.all(n <= np.pi + 10 * tol(dtype)), "|v| in [0, pi]"
    assert_close(jaxrot.rotvec_to_matrix(v), rounded(R, dtype), 10 * tol(dtype), "exp(log R)")


def test_quat_to_rotvec_vs_scipy(dtype):
    q = sample_quats(seed=100)
    v = jaxrot.quat_to_rotvec(q.astype(dtype))
    assert v.dtype == dtype and v.shape == (len(q), 3)
    ref = sp_from_quat(rounded(q, dtype)).as_rotvec()
    _assert_rotvec_close(v, ref, dtype, "quat_to_rotvec vs SciPy")
    assert np.all(np.linalg.norm(np64(v), axis=-1) <= np.pi + 10 * tol(dtype))
    # q and -q (and s q) have the same logarithm (|v| <= pi picks the short way).
    v2 = jaxrot.quat_to_rotvec((-0.5 * q).astype(dtype))
    _assert_rotvec_close(v2, ref, dtype, "quat_to_rotvec(-q / 2)")
    assert_quat_close(
        jaxrot.rotvec_to_quat(v), rounded(q, dtype), 10 * tol(dtype), "exp(log q) = ±q"
    )


def test_small_and_near_pi_rotvecs_are_accurate():
    """Relative accuracy at 1e-9 (no catastrophic cancellation), absolute near pi."""
    r = random_unit_vectors(N_REF, 101)
    for angle in (1e-12, 1e-9, 1e-6, np.pi - 1e-9, np.pi - 1e-6):
        v = r * angle
        R = Rotation.from_rotvec(v).as_matrix()
        err = np.abs(np64(jaxrot.matrix_to_rotvec(R)) - v).max()
        assert err <= (1e-6 * angle if angle < 1 else 1e-12), (angle, err)
        err = np.abs(np64(jaxrot.quat_to_rotvec(jaxrot.rotvec_to_quat(v))) - v).max()
        assert err <= 1e-14 * max(angle, 1), (angle, err)


def test_zero_axis_is_nan():
    R = jaxrot.axis_angle_to_matrix(np.zeros(3), 0.5)
    assert bool(jnp.all(jnp.isnan(R))), f"zero axis must give NaN, got {R}"
    q = jaxrot.axis_angle_to_quat(np.zeros(3), 0.5)
    assert bool(jnp.all(jnp.isnan(q))), (
        f"axis_angle_to_quat(0, 0.5) = {q}: a zero axis must give an all-NaN quaternion "
        "(as axis_angle_to_matrix does), not a finite w = cos(angle/2)"
    )


def test_one_axis_many_angles():
    """The axis broadcasts against the angles: about z it is rz."""
    a = np.random.default_rng(102).uniform(-4, 4, N_REF)
    R = jaxrot.axis_angle_to_matrix(np.array([0.0, 0.0, 2.0]), a)
    assert R.shape == (N_REF, 3, 3)
    assert_close(R, jaxrot.rz(a), 1e-14, "axis z = rz")


def test_rotvec_degrees_option():
    """|v| in degrees: f(v, degrees=True) == f(v * pi / 180) for the exponential maps, and
    the log maps return the radians times 180 / pi (|v| in [0, 180])."""
    v = np.array([[30.0, -60.0, 100.0], [0.0, 0.0, 0.0], [179.0, 0.0, 1.0], [0, 0, 90.0]])
    for fn in (jaxrot.rotvec_to_matrix, jaxrot.rotvec_to_quat):
        assert_close(fn(v, degrees=True), fn(np.deg2rad(v)), 1e-15, fn.__name__)
    q = jaxrot.rotvec_to_quat(v, degrees=True)
    assert_close(jaxrot.quat_to_rotvec(q, degrees=True), v, 1e-10, "quat round trip")
    R = jaxrot.rotvec_to_matrix(v, degrees=True)
    assert_close(jaxrot.matrix_to_rotvec(R, degrees=True), v, 1e-10, "matrix round trip")
    assert_close(
        jaxrot.rotvec_to_matrix(v[3], degrees=True),
        jaxrot.rz(90.0, degrees=True),
        1e-15,
        "90 degrees about z",
    )
    # Half precision: the conversion runs in float32, the result is float16.
    h = jaxrot.rotvec_to_matrix(v.astype(np.float16), degrees=True)
    assert h.dtype == np.float16
    assert_close(h, jaxrot.rotvec_to_matrix(np.deg2rad(v)), 2e-3, "float16")
