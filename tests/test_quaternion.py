"""Quaternion algebra and quaternion <-> matrix, against SciPy (float64 reference)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

import jaxrot

from .helpers import (
    N_REF,
    assert_close,
    assert_quat_canonical,
    assert_quat_close,
    assert_rotation_matrices,
    fast_jit,
    random_quats,
    random_vectors,
    rounded,
    sample_matrices,
    sample_quats,
    sp_as_quat,
    sp_from_quat,
    tol,
)


class _Jitted:
    """jaxrot's functions, each jitted (one compiled program per function, argument
    shapes and dtypes; the tests call them at a few shapes), instead of op by op. Each
    program runs once or twice, so it is compiled without backend optimisation (the
    tolerances against SciPy are thousands of ulps)."""

    STATIC = {"quat_random": ("shape", "dtype"), "quat_identity": ("shape", "dtype")}

    def __getattr__(self, name):
        fn = fast_jit(getattr(jaxrot, name), static_argnames=self.STATIC.get(name, ()))
        setattr(self, name, fn)
        return fn


J = _Jitted()


def _notes_product(q, r):
    """The notes' fully expanded q·r."""
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    r0, r1, r2, r3 = np.moveaxis(r, -1, 0)
    return np.stack(
        [
            q0 * r0 - q1 * r1 - q2 * r2 - q3 * r3,
            r0 * q1 + q0 * r1 + q2 * r3 - q3 * r2,
            r0 * q2 + q0 * r2 + q3 * r1 - q1 * r3,
            r0 * q3 + q0 * r3 + q1 * r2 - q2 * r1,
        ],
        -1,
    )


def test_quat_multiply_matches_notes_and_scipy(dtype):
    rng = np.random.default_rng(40)
    q = rng.normal(size=(N_REF, 4)).astype(dtype)  # not unit: the product is bilinear
    r = rng.normal(size=(N_REF, 4)).astype(dtype)
    p = J.quat_multiply(q, r)
    assert p.dtype == dtype and p.shape == (N_REF, 4)
    assert_close(
        p, _notes_product(rounded(q, dtype), rounded(r, dtype)), 10 * tol(dtype), "q·r vs notes"
    )
    # As rotations: quat_multiply(r, q) is "q first, then r" (SciPy: r * q).
    qu, ru = sample_quats(seed=41), sample_quats(seed=42)[::-1]
    got = J.quat_multiply(ru.astype(dtype), qu.astype(dtype))
    ref = sp_as_quat(sp_from_quat(rounded(ru, dtype)) * sp_from_quat(rounded(qu, dtype)))
    assert_quat_close(got, ref, 10 * tol(dtype), "quat_multiply(r, q) vs SciPy r * q")


@pytest.mark.parametrize("jit", [False, True])
def test_quat_times_conjugate(dtype, jit):
    # q q* = q* q = (|q|², 0, 0, 0). Eagerly the terms cancel pairwise to exact zeros;
    # under jit XLA may contract a multiply-add into an FMA, which leaves an ulp or so.
    q = jnp.asarray(np.random.default_rng(46).normal(size=(N_REF, 4)).astype(dtype))
    mul = jax.jit(jaxrot.quat_multiply) if jit else jaxrot.quat_multiply
    n2 = np.sum(np.asarray(q, np.float64) ** 2, -1)
    for p in (mul(q, jaxrot.quat_conjugate(q)), mul(jaxrot.quat_conjugate(q), q)):
        if jit:
            bound = 4 * np.finfo(dtype).eps * n2[:, None]
            assert np.all(np.abs(np.asarray(p[:, 1:], np.float64)) <= bound)
        else:
            np.testing.assert_array_equal(np.asarray(p[:, 1:]), 0.0)
        assert_close(p[:, 0], n2, 10 * tol(dtype), "|q|²")


def test_quat_multiply_value_under_jvp_and_broadcasting(dtype):
    rng = np.random.default_rng(47)
    q = jnp.asarray(rng.normal(size=(5, 1, 4)).astype(dtype))
    r = jnp.asarray(rng.normal(size=(3, 4)).astype(dtype))
    p = J.quat_multiply(q, r)
    assert p.shape == (5, 3, 4)
    assert_close(p, _notes_product(np.asarray(q), np.asarray(r)), 10 * tol(dtype), "broadcast")
    # The derivatives go through the component form; the value agrees to rounding.
    dq = np.asarray(r[:1, None, :]) + 0 * np.asarray(q)
    val, tan = jax.jit(lambda q, r, dq: jax.jvp(jaxrot.quat_multiply, (q, r), (dq, 2 * r)))(
        q, r, dq
    )
    eps = np.finfo(dtype).eps
    np.testing.assert_allclose(val, p, rtol=0, atol=4 * eps * float(np.max(np.abs(p))))
    expected = _notes_product(dq, np.asarray(r))
    expected = expected + _notes_product(np.asarray(q), 2 * np.asarray(r))
    assert_close(tan, expected, 10 * tol(dtype), "tangent")


def test_quat_to_matrix_vs_scipy(dtype):
    q = sample_quats(seed=43)
    R = J.quat_to_matrix(q.astype(dtype))
    assert R.dtype == dtype and R.shape == (len(q), 3, 3)
    assert_close(R, sp_from_quat(rounded(q, dtype)).as_matrix(), tol(dtype), "quat_to_matrix")
    assert_rotation_matrices(R, 10 * tol(dtype), "quat_to_matrix")


def test_quat_to_matrix_scale_invariant(dtype):
    q = random_quats(N_REF, 44)
    s = np.random.default_rng(45).uniform(0.1, 10.0, size=(N_REF, 1))
    s *= np.where(np.arange(N_REF)[:, None] % 2, -1.0, 1.0)
    Rq = J.quat_to_matrix(q.astype(dtype))
    Rsq = J.quat_to_matrix((s * q).astype(dtype))
    assert_close(Rsq, Rq, 10 * tol(dtype), "R(s q) = R(q)")
    assert_close(
        Rsq, sp_from_quat(rounded(s * q, dtype)).as_matrix(), 10 * tol(dtype), "R(s q) vs SciPy"
    )


def test_matrix_to_quat_vs_scipy(dtype):
    R = sample_matrices(seed=46)
    q = J.matrix_to_quat(R.astype(dtype))
    assert q.dtype == dtype and q.shape == (len(R), 4)
    ref = sp_as_quat(Rotation.from_matrix(rounded(R, dtype)))
    assert_quat_close(q, ref, tol(dtype), "matrix_to_quat vs SciPy")
    assert_quat_canonical(q, "matrix_to_quat")
    assert_close(
        np.linalg.norm(np.asarray(q, np.float64), axis=-1), np.ones(len(R)), tol(dtype), "unit"
    )
    assert_close(J.quat_to_matrix(q), rounded(R, dtype), 10 * tol(dtype), "round trip")


def test_matrix_to_quat_half_turns_exact():
    """Half-turns about the axes (w = 0): every Shepperd branch, canonical sign."""
    cases = {
        (1.0, 1.0, 1.0): [1.0, 0.0, 0.0, 0.0],
        (1.0, -1.0, -1.0): [0.0, 1.0, 0.0, 0.0],
        (-1.0, 1.0, -1.0): [0.0, 0.0, 1.0, 0.0],
        (-1.0, -1.0, 1.0): [0.0, 0.0, 0.0, 1.0],
    }
    for diag, expected in cases.items():
        q = J.matrix_to_quat(np.diag(diag))
        assert_close(q, np.array(expected), 1e-14, f"matrix_to_quat(diag{diag})")
    # Half-turns about diagonal axes: axis (a, -b, 0) must come out with x > 0.
    for axis in ([1.0, -1.0, 0.0], [0.0, 1.0, -2.0], [-1.0, 2.0, 3.0], [0.0, 0.0, -1.0]):
        r = np.array(axis) / np.linalg.norm(axis)
        R = 2 * np.outer(r, r) - np.eye(3)
        q = J.matrix_to_quat(R)
        assert_quat_close(q, np.concatenate([[0.0], r]), 1e-14, f"half-turn about {axis}")
        assert abs(float(q[0])) < 1e-14


def test_matrix_to_quat_every_branch(dtype):
    """Rotations near each of the four Shepperd branches, and near their boundaries."""
    eps = [0.0, 1e-9, 1e-4, 0.3]
    qs = []
    for i in range(4):
        for e in eps:
            for j in range(4):
                if j != i:
                    q = np.zeros(4)
                    q[i] = 1.0
                    q[j] = e
                    qs.append(q)
    # equal-magnitude components: branch ties
    qs += [
        np.array([0.5, 0.5, 0.5, 0.5]),
        np.array([0.5, -0.5, 0.5, -0.5]),
        np.array([0.0, 1.0, 1.0, 0.0]),
        np.array([1.0, 0.0, 0.0, 1.0]),
    ]
    q = np.array(qs)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    R = sp_from_quat(q).as_matrix()
    got = J.matrix_to_quat(R.astype(dtype))
    assert_quat_close(
        got, sp_as_quat(Rotation.from_matrix(rounded(R, dtype))), tol(dtype), "branches"
    )
    assert_quat_canonical(got, "branches")


def test_quat_rotate_vs_scipy(dtype):
    q = sample_quats(seed=47)
    v = random_vectors(len(q), 48, scale=3.0)
    got = J.quat_rotate(q.astype(dtype), v.astype(dtype))
    assert got.dtype == dtype and got.shape == v.shape
    ref = sp_from_quat(rounded(q, dtype)).apply(rounded(v, dtype))
    assert_close(got, ref, 10 * tol(dtype), "quat_rotate vs SciPy apply")
    # Non-unit q: the norm cancels.
    got = J.quat_rotate((3.0 * q).astype(dtype), v.astype(dtype))
    assert_close(got, ref, 10 * tol(dtype), "quat_rotate(3 q)")


def test_conjugate_inverse_norm_normalize(dtype):
    rng = np.random.default_rng(49)
    q = (rng.normal(size=(N_REF, 4)) * rng.uniform(0.1, 10, size=(N_REF, 1))).astype(dtype)
    q64 = rounded(q, dtype)
    n2 = np.sum(q64**2, -1, keepdims=True)
    conj = q64 * np.array([1, -1, -1, -1])
    t = 10 * tol(dtype)
    for name, got, exp in [
        ("conjugate", J.quat_conjugate(q), conj),
        ("inverse", J.quat_inverse(q), conj / n2),
        ("norm", J.quat_norm(q), np.sqrt(n2[:, 0])),
        ("normalize", J.quat_normalize(q), q64 / np.sqrt(n2)),
    ]:
        assert got.dtype == dtype, name
        assert_close(got, exp, t * (1 + np.abs(exp).max()), name)
    # normalize keeps the sign; inverse matches SciPy's inverse rotation for unit q
    qu = sample_quats(seed=50)
    assert_close(J.quat_normalize(-qu), -qu, 1e-14, "normalize keeps sign")
    assert_quat_close(
        J.quat_inverse(qu), sp_as_quat(sp_from_quat(qu).inv()), 1e-14, "inverse vs SciPy"
    )


def test_quat_identity():
    one = J.quat_identity()
    assert one.shape == (4,) and one.dtype == jnp.float64
    assert_close(one, np.array([1.0, 0.0, 0.0, 0.0]), 0.0, "identity")
    batch = J.quat_identity((3, 2), dtype=jnp.float32)
    assert batch.shape == (3, 2, 4) and batch.dtype == jnp.float32
    assert_close(batch, np.broadcast_to([1.0, 0.0, 0.0, 0.0], (3, 2, 4)), 0.0, "batched")
    assert_close(J.quat_to_matrix(one), np.eye(3), 0.0, "identity matrix")
    q = random_quats(N_REF, 51)
    assert_close(J.quat_multiply(one, q), q, 0.0, "1 q = q")
    assert_close(J.quat_multiply(q, one), q, 0.0, "q 1 = q")


def test_quat_canonicalize():
    cases = [
        ([-0.5, 0.5, 0.5, 0.5], [0.5, -0.5, -0.5, -0.5]),
        ([0.5, -0.5, 0.5, -0.5], [0.5, -0.5, 0.5, -0.5]),
        ([0.0, -1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]),
        ([0.0, 0.0, -1.0, 0.0], [0.0, 0.0, 1.0, 0.0]),
        ([0.0, 0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.0]),
        ([0.0, 0.0, -0.6, 0.8], [0.0, 0.0, 0.6, -0.8]),
        ([0.0, 0.6, -0.8, 0.0], [0.0, 0.6, -0.8, 0.0]),
        ([-2.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]),  # the norm is kept
    ]
    q = np.array([c[0] for c in cases])
    got = J.quat_canonicalize(q)
    assert_close(got, np.array([c[1] for c in cases]), 0.0, "quat_canonicalize")
    assert_quat_canonical(got, "canonicalize")
    qs = sample_quats(seed=52)
    got = J.quat_canonicalize(qs)
    assert_quat_canonical(got, "canonicalize random")
    assert_quat_close(got, qs, 0.0, "same up to sign")
    assert_close(J.quat_canonicalize(-got), got, 0.0, "q and -q map to one")


def test_xyzw_matches_scipy():
    q = sample_quats(seed=53)
    xyzw = J.quat_to_xyzw(q)
    assert_close(xyzw, np.concatenate([q[:, 1:], q[:, :1]], -1), 0.0, "to_xyzw")
    assert_close(J.quat_from_xyzw(xyzw), q, 0.0, "from_xyzw")
    rot = Rotation.from_quat(np.asarray(xyzw))
    assert_close(rot.as_matrix(), J.quat_to_matrix(q), 1e-12, "xyzw is SciPy's layout")
    assert_quat_close(J.quat_from_xyzw(rot.as_quat()), q, 1e-14, "from SciPy")


def test_quat_slerp_vs_scipy(dtype):
    q0, q1 = random_quats(N_REF, 54), random_quats(N_REF, 55)
    t = np.random.default_rng(56).uniform(0, 1, N_REF)
    got = J.quat_slerp(q0.astype(dtype), q1.astype(dtype), t.astype(dtype))
    assert got.dtype == dtype and got.shape == (N_REF, 4)
    r0, r1, t64 = (rounded(x, dtype) for x in (q0, q1, t))
    # SciPy's Slerp, vectorised: r0 * exp(t log(r0⁻¹ r1)).
    s0, s1 = sp_from_quat(r0), sp_from_quat(r1)
    ref = sp_as_quat(s0 * Rotation.from_rotvec(t64[:, None] * (s0.inv() * s1).as_rotvec()))
    assert_quat_close(got, ref, 100 * tol(dtype), "slerp vs SciPy")
    one = Slerp([0.0, 1.0], sp_from_quat(np.stack([r0[0], r1[0]])))(t64)
    got = J.quat_slerp(q0[0].astype(dtype), q1[0].astype(dtype), t.astype(dtype))
    assert_quat_close(got, sp_as_quat(one), 100 * tol(dtype), "slerp vs SciPy Slerp")
    # Endpoints, the shortest path (sign of q1 irrelevant), constant angular speed.
    assert_quat_close(J.quat_slerp(q0, q1, 0.0), q0, 1e-12, "t = 0")
    assert_quat_close(J.quat_slerp(q0, q1, 1.0), q1, 1e-12, "t = 1")
    assert_quat_close(
        J.quat_slerp(q0, -q1, t),
        J.quat_slerp(q0, q1, t),
        1e-12,
        "slerp(q0, -q1) = slerp(q0, q1)",
    )
    d = np.asarray(J.quat_distance(q0, q1))
    assert np.all(d <= np.pi + 1e-12)
    assert_close(
        J.quat_distance(q0, J.quat_slerp(q0, q1, t)),
        t * d,
        1e-10,
        "angle grows linearly in t",
    )


def test_quat_slerp_equal_endpoints():
    q = random_quats(N_REF, 57)
    assert_quat_close(J.quat_slerp(q, q, 0.3), q, 1e-14, "slerp(q, q, t) = q")
    assert_quat_close(J.quat_slerp(q, -q, 0.3), q, 1e-14, "slerp(q, -q, t) = q")


def test_quat_random_dtype_and_canonical(dtype):
    q = J.quat_random(jax.random.key(3), (N_REF,), dtype=dtype)
    assert q.shape == (N_REF, 4) and q.dtype == dtype
    assert_quat_canonical(q, "quat_random")
    assert_close(
        np.linalg.norm(np.asarray(q, np.float64), axis=-1), np.ones(N_REF), 10 * tol(dtype), "unit"
    )


def test_quat_random():
    key = jax.random.key(0)
    q = J.quat_random(key, (20000,))
    assert q.shape == (20000, 4) and q.dtype == jnp.float64
    assert_quat_canonical(q, "quat_random")
    # Uniform on SO(3): E[R] = 0, and the angle has CDF (t - sin t) / pi.
    R = sp_from_quat(np.asarray(q, np.float64)).as_matrix()
    assert np.abs(R.mean(0)).max() < 0.03
    angle = np.sort(
        2
        * np.arctan2(
            np.linalg.norm(np.asarray(q[:, 1:], np.float64), axis=-1),
            np.abs(np.asarray(q[:, 0], np.float64)),
        )
    )
    cdf = (angle - np.sin(angle)) / np.pi
    ks = np.abs(cdf - np.arange(1, 20001) / 20000).max()
    assert ks < 0.015, f"Kolmogorov-Smirnov distance {ks}"
    # Deterministic in the key; different keys differ.
    assert_close(J.quat_random(key, (20000,)), q, 0.0, "same key")
    a = J.quat_random(jax.random.key(1), (20000,))
    b = J.quat_random(jax.random.key(2), (20000,))
    assert not np.allclose(np.asarray(a), np.asarray(b))
    assert J.quat_random(key).shape == (4,)


def test_quat_distance_vs_scipy(dtype):
    q, r = sample_quats(seed=58), sample_quats(seed=59)[::-1]
    got = J.quat_distance(q.astype(dtype), r.astype(dtype))
    assert got.dtype == dtype and got.shape == (len(q),)
    ref = (sp_from_quat(rounded(q, dtype)).inv() * sp_from_quat(rounded(r, dtype))).magnitude()
    assert_close(got, ref, 10 * tol(dtype), "quat_distance vs SciPy")
    assert np.all((np.asarray(got) >= 0) & (np.asarray(got) <= np.pi + 1e-6))
    assert_close(J.quat_distance(-q, r), J.quat_distance(q, r), 1e-12, "sign-blind")
    assert_close(J.quat_distance(q, q), np.zeros(len(q)), 1e-7, "d(q, q) = 0")


def test_distances_small_angles_are_accurate():
    """No arccos: a rotation by 1e-9 is measured as 1e-9 (relative accuracy 1e-6)."""
    q = random_quats(N_REF, 60)
    rng = np.random.default_rng(61)
    axis = rng.normal(size=(N_REF, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    for angle in (1e-9, 1e-6, np.pi - 1e-9):
        dq = np.concatenate([np.full((N_REF, 1), np.cos(angle / 2)), np.sin(angle / 2) * axis], -1)
        r = np.asarray(J.quat_multiply(q, dq))
        d = np.asarray(J.quat_distance(q, r))
        assert_close(d, np.full(N_REF, angle), max(1e-6 * angle, 1e-12), f"quat_distance {angle}")
        R1, R2 = J.quat_to_matrix(q), J.quat_to_matrix(r)
        dm = np.asarray(J.matrix_distance(R1, R2))
        assert_close(dm, np.full(N_REF, angle), max(1e-6 * angle, 1e-8), f"matrix_distance {angle}")


def test_matrix_distance_vs_scipy(dtype):
    R1, R2 = sample_matrices(seed=62), sample_matrices(seed=63)[::-1]
    got = J.matrix_distance(R1.astype(dtype), R2.astype(dtype))
    assert got.dtype == dtype and got.shape == (len(R1),)
    ref = (
        Rotation.from_matrix(rounded(R1, dtype)).inv() * Rotation.from_matrix(rounded(R2, dtype))
    ).magnitude()
    # Near pi the angle is ill-conditioned in the matrix entries (sqrt of the error).
    near_pi = ref > np.pi - 1e-3
    t = 10 * tol(dtype)
    assert_close(np.asarray(got)[~near_pi], ref[~near_pi], t, "matrix_distance vs SciPy")
    assert_close(np.asarray(got)[near_pi], ref[near_pi], np.sqrt(t), "near pi")
    assert_close(J.matrix_distance(R1, R1), np.zeros(len(R1)), 1e-7, "d(R, R) = 0")


def test_quat_mean_vs_scipy(dtype):
    rng = np.random.default_rng(64)
    center = random_quats(20, 65)
    # 20 clouds of 30 rotations around each center, with random signs.
    noise = rng.normal(scale=0.3, size=(20, 30, 3))
    qs = sp_as_quat(
        sp_from_quat(np.repeat(center[:, None], 30, 1).reshape(-1, 4))
        * Rotation.from_rotvec(noise.reshape(-1, 3))
    ).reshape(20, 30, 4)
    qs *= np.where(rng.uniform(size=(20, 30, 1)) < 0.5, -1.0, 1.0)
    w = rng.uniform(0.1, 2.0, size=(20, 30))
    for weights in (None, w):
        got = J.quat_mean(
            qs.astype(dtype), weights=None if weights is None else weights.astype(dtype)
        )
        assert got.dtype == dtype and got.shape == (20, 4)
        assert_quat_canonical(got, "quat_mean")
        qs64 = rounded(qs, dtype)
        ref = np.array(
            [
                sp_as_quat(
                    sp_from_quat(qs64[i]).mean(
                        None if weights is None else rounded(weights[i], dtype)
                    )
                )
                for i in range(20)
            ]
        )
        assert_quat_close(got, ref, 100 * tol(dtype), f"quat_mean weights={weights is not None}")
    # One rotation, repeated: its own mean.
    q = random_quats(1, 66)
    assert_quat_close(J.quat_mean(np.repeat(q, 5, 0)), q[0], 1e-12, "mean of copies")


def test_quat_mean_derivative_without_a_unique_mean_is_zero():
    """Two equally weighted rotations half a turn apart (q . r = 0): the top eigenvalue of
    M repeats, the mean is not unique, and the derivative is 0 (finite), in both modes."""
    import jax

    qs = jnp.asarray([[[1.0, 0, 0, 0], [0, 1, 0, 0]], [[0.6, 0.8, 0, 0], [0, 0, 0.6, 0.8]]])
    C = jnp.asarray([1.0, -2.0, 0.5, 3.0])

    def f(q):
        return jnp.dot(C, jaxrot.quat_mean(q))

    g, gf = jax.jit(jax.vmap(lambda q: (jax.grad(f)(q), jax.jacfwd(f)(q))))(qs)
    assert np.array_equal(np.asarray(g), np.zeros(qs.shape))
    assert np.array_equal(np.asarray(gf), np.zeros(qs.shape))


def test_quat_mean_half_precision():
    """float16 and bfloat16 are computed in float32 and returned in the input dtype."""
    qs = random_quats(40, 69).reshape(10, 4, 4)
    w = np.random.default_rng(70).uniform(0.1, 2.0, (10, 4))
    halves = (jnp.float16, jnp.bfloat16)
    args = [(jnp.asarray(qs, h), jnp.asarray(w, h)) for h in halves]
    args += [(q.astype(jnp.float32), v.astype(jnp.float32)) for q, v in args]
    args += [(q, -v) for q, v in args[:2]]
    # One compiled program for all the calls.
    out = fast_jit(lambda xs: [jaxrot.quat_mean(q, weights=v) for q, v in xs])(args)
    for i, half in enumerate(halves):
        got, want, bad = out[i], out[i + 2], out[i + 4]
        assert got.dtype == half and got.shape == (10, 4) and want.dtype == jnp.float32
        assert_quat_close(np.asarray(got, np.float32), np.asarray(want), float(jnp.finfo(half).eps))
        assert bad.dtype == half and np.all(np.isnan(np.asarray(bad, np.float32)))


@pytest.mark.parametrize("fn", [jaxrot.quat_to_matrix, jaxrot.quat_normalize])
def test_int_quaternion_promotes(fn):
    out = fn(np.array([1, 0, 0, 0]))
    assert out.dtype == jnp.result_type(float)


def test_distances_in_degrees():
    """quat_distance / matrix_distance(..., degrees=True) == the radians times 180 / pi."""
    q = np.asarray(jaxrot.quat_random(jax.random.key(5), (50,)))
    r = np.asarray(jaxrot.quat_random(jax.random.key(6), (50,)))
    d = np.asarray(jaxrot.quat_distance(q, r))
    assert_close(jaxrot.quat_distance(q, r, degrees=True), np.rad2deg(d), 1e-12, "quat")
    R1, R2 = jaxrot.quat_to_matrix(q), jaxrot.quat_to_matrix(r)
    assert_close(jaxrot.matrix_distance(R1, R2, degrees=True), np.rad2deg(d), 1e-9, "matrix")
    # A 90° turn about z is 90 degrees away from the identity.
    one = jaxrot.quat_identity()
    assert_close(
        jaxrot.quat_distance(one, jaxrot.rotvec_to_quat([0, 0, 90], degrees=True), degrees=True),
        90.0,
        1e-12,
        "90 degrees",
    )
