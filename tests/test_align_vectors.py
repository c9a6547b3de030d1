"""Tests of align_vectors against SciPy's `Rotation.align_vectors` (float64): random
weighted problems, one infinite weight, single pairs, rssd, the sensitivity matrix, bad
values, derivatives and batch shapes. Each test runs its cases as one batch through one
compiled program and checks them with NumPy afterwards."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot import align_vectors

from . import registry
from .helpers import assert_quat_canonical, fast_jit, np64

jax.config.update("jax_enable_x64", True)

N = 6  # vectors per problem


def scipy_align(a, b, w=None, sensitivity=False):
    """SciPy's (q scalar-first, rssd[, sensitivity]) of one problem."""
    out = Rotation.align_vectors(a, b, w, return_sensitivity=sensitivity)
    return (np.roll(out[0].as_quat(), 1), *out[1:])


def same_rotation(q1, q2):
    """|<q1, q2>| = 1: the same rotation (q and -q)."""
    return np.abs(np.sum(np64(q1) * np64(q2), axis=-1))


def rotate(q, v):
    """R(q) v for q (..., 4) and v (..., 3) or (..., N, 3)."""
    q, v = jnp.asarray(q), jnp.asarray(v)
    return np.asarray(jaxrot.quat_rotate(q[..., None, :] if v.ndim > q.ndim else q, v))


@fast_jit
def _align_with_sensitivity(a, b, w):
    return align_vectors(a, b, w, return_sensitivity=True)


@fast_jit
def _align(a, b, w):
    return align_vectors(a, b, w)


def weighted_problems(seed, k=48):
    """k problems of N random vectors: the first 32 Kabsch problems (random weights,
    some zero; every fourth noise-free), the rest with one infinite weight."""
    rng = np.random.default_rng(seed)
    b = rng.normal(size=(k, N, 3)) * rng.uniform(0.2, 3.0, size=(k, N, 1))
    rot = Rotation.random(k, random_state=seed)
    a = np.einsum("kij,knj->kni", rot.as_matrix(), b)
    noisy = np.arange(k) % 4 != 0
    a[noisy] += 0.3 * rng.normal(size=a[noisy].shape)
    w = rng.uniform(0.1, 2.0, size=(k, N))
    w[::5, 1] = 0.0
    w[np.arange(32, k), np.arange(k - 32) % N] = np.inf
    return a, b, w, rot


def test_weighted_problems_match_scipy():
    a, b, w, rot = weighted_problems(0)
    q, rssd, sens = (np.asarray(x) for x in _align_with_sensitivity(a, b, w))
    assert_quat_canonical(q)
    for i in range(len(a)):
        inf = np.isinf(w[i]).any()
        want = scipy_align(a[i], b[i], w[i], sensitivity=not inf)
        assert same_rotation(q[i], want[0]) >= 1 - 1e-13, i
        # SciPy's rssd^2 is sum w (|a|^2 + |b|^2) - 2 sum s, which cancels: compared
        # relative to that sum
        fin = np.where(np.isinf(w[i]), 0.0, w[i])
        scale = np.sum(fin * np.sum(a[i] ** 2 + b[i] ** 2, -1))
        assert abs(rssd[i] ** 2 - want[1] ** 2) <= 1e-13 * scale, i
        if inf:  # traced weights holding inf: NaN (SciPy raises)
            assert np.all(np.isnan(sens[i]))
            j = np.argmax(np.isinf(w[i]))  # the primary pair is aligned exactly
            np.testing.assert_allclose(
                rotate(q[i], b[i, j]) / np.linalg.norm(b[i, j]),
                a[i, j] / np.linalg.norm(a[i, j]),
                atol=1e-14,
            )
        else:
            np.testing.assert_allclose(sens[i], want[2], rtol=1e-10, atol=1e-12, err_msg=str(i))
    # rssd as defined: sqrt(sum_i w_i |a_i - R b_i|^2), the infinite-weight pair left out
    fin = np.where(np.isinf(w), 0.0, w)
    d = a - rotate(q, b)
    want_rssd = np.sqrt(np.sum(fin * np.sum(d * d, -1), -1))
    np.testing.assert_allclose(rssd, want_rssd, rtol=1e-12, atol=1e-14)
    # noise-free Kabsch problems give the rotation, with rssd 0 to rounding
    exact = np.arange(32) % 4 == 0
    want_q = np.roll(rot.as_quat()[:32][exact], 1, axis=-1)
    assert np.all(same_rotation(q[:32][exact], want_q) >= 1 - 1e-14)
    assert np.all(rssd[:32][exact] <= 1e-13)
    # every magnitude: a, b and the weights rescaled by powers of two (the same program)
    scaled = _align_with_sensitivity(a * 2.0**-500, b * 2.0**-520, w * 2.0**700)
    q2, _, sens2 = (np.asarray(x) for x in scaled)
    np.testing.assert_allclose(q2, q, atol=1e-13)
    rssd3 = np.asarray(_align_with_sensitivity(a * 2.0**400, b * 2.0**400, w * 2.0**-301)[1])
    np.testing.assert_allclose(rssd3, rssd * 2.0**400 * 2.0**-150.5, rtol=1e-12)
    # S scales as 1/(|a| |b|) and not with the weights
    ok = ~np.isinf(w).any(-1)
    np.testing.assert_allclose(sens2[ok], sens[ok] * 2.0**1020, rtol=1e-10)


def test_single_pair_is_the_shortest_rotation():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(20, 3))
    u = rng.normal(size=(20, 3))
    pairs = [
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),  # 90 degrees (kabsch gave 120 before)
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),  # SciPy's docstring example
        ([1.0, 2.0, 3.0], [2.0, 4.0, 6.0]),  # parallel
        ([1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]),  # antiparallel: SciPy's axis e_0 x a
        ([1.0, 0.0, 0.0], [-2.0, 0.0, 0.0]),  # antiparallel: axis e_1 x a
        ([0.0, 3.0, 4.0], [0.0, -3.0, -4.0]),  # antiparallel: axis e_0 x a
        ([1.0, 2.0, 3.0], [-1.0, -2.0, -3.0 - 1e-7]),  # next to antiparallel
        ([1.0, 2.0, 3.0], [1.0, 2.0, 3.0 + 1e-9]),  # next to parallel
    ] + list(zip(v, u, strict=True))
    a = np.array([p[0] for p in pairs])[:, None, :]
    b = np.array([p[1] for p in pairs])[:, None, :]
    w = rng.uniform(0.5, 2.0, size=(len(pairs), 1))
    w[5] = np.inf
    q, rssd = (np.asarray(x) for x in _align(a, b, w))
    assert_quat_canonical(q)
    au = a[:, 0] / np.linalg.norm(a[:, 0], axis=-1, keepdims=True)
    bu = b[:, 0] / np.linalg.norm(b[:, 0], axis=-1, keepdims=True)
    # R b/|b| = a/|a|, by the smallest angle arccos(a . b / |a| |b|)
    np.testing.assert_allclose(rotate(q, bu), au, atol=2e-15)
    angle = 2 * np.arctan2(np.linalg.norm(q[:, 1:], axis=-1), np.abs(q[:, 0]))
    np.testing.assert_allclose(angle, np.arccos(np.clip(np.sum(au * bu, -1), -1, 1)), atol=2e-8)
    assert abs(np.degrees(angle[0]) - 90.0) <= 1e-12
    # docs/fitting.md: kabsch([[0, 0, 1]], [[1, 0, 0]]) is the 90 degree turn about y
    np.testing.assert_allclose(
        np.asarray(jaxrot.kabsch([[0.0, 0, 1]], [[1.0, 0, 0]])),
        np.asarray(jaxrot.ry(np.pi / 2)),
        atol=1e-15,
    )
    for i in range(len(pairs)):
        want = scipy_align(a[i], b[i], w[i])
        tol = 1e-7 if i == 6 else 1e-14  # conditioning next to antiparallel: eps / |a^ + b^|
        assert same_rotation(q[i], want[0]) >= 1 - tol, i
        # rssd: sqrt(w) ||a| - |b||; 0 for an infinite weight (SciPy's rule)
        np.testing.assert_allclose(rssd[i], want[1], atol=1e-13, err_msg=str(i))
    assert rssd[5] == 0.0
    # kabsch, horn and umeyama give the same shortest rotation for one pair (R src = dst)
    r = np.asarray(jaxrot.kabsch(b, a))
    np.testing.assert_allclose(r, np.asarray(jaxrot.quat_to_matrix(q)), atol=1e-15)
    assert np.all(same_rotation(jaxrot.horn(b, a), q) >= 1 - 1e-15)
    r_u, _, s_u = jaxrot.umeyama(b, a, with_scale=True)
    np.testing.assert_allclose(np.asarray(r_u), r, atol=1e-15)
    np.testing.assert_allclose(
        np.asarray(s_u), np.linalg.norm(a[:, 0], axis=-1) / np.linalg.norm(b[:, 0], axis=-1)
    )
    assert bool(jnp.all(jaxrot.fit_is_degenerate(b, a)))  # a single pair is degenerate


def test_bad_values_give_nan_next_to_good_problems():
    rng = np.random.default_rng(2)
    b = rng.normal(size=(10, N, 3))
    a = rng.normal(size=(10, N, 3))
    w = np.ones((10, N))
    a[1, 2, 0] = np.nan  # NaN vector
    w[2, 3] = -1.0  # negative weight
    w[3, 0] = np.nan  # NaN weight
    w[4, :2] = np.inf  # two infinite weights
    w[5] = 0.0  # no positive weight
    b[6] = 0.0  # every b of zero length: B = 0
    w[7, 4] = np.inf
    a[7, 4] = 0.0  # zero-length primary vector
    a[8, 3] = 0.0  # a zero-length vector among others: fine, as in SciPy
    b[9, :, 2] = np.inf
    q, rssd, sens = (np.asarray(x) for x in _align_with_sensitivity(a, b, w))
    bad = [1, 2, 3, 4, 5, 6, 7, 9]
    assert np.all(np.isnan(q[bad])) and np.all(np.isnan(rssd[bad]))
    assert np.all(np.isnan(sens[bad]))
    for i in (0, 8):
        want = scipy_align(a[i], b[i], w[i], sensitivity=True)
        assert same_rotation(q[i], want[0]) >= 1 - 1e-13
        np.testing.assert_allclose(rssd[i], want[1], rtol=1e-10)
        np.testing.assert_allclose(sens[i], want[2], rtol=1e-10)
    # a single pair with a zero-length vector or zero weight (SciPy: raises, or returns
    # the rotation whatever the weight)
    q1, r1 = _align(
        np.array([[[1.0, 2.0, 3.0]], [[0.0, 0.0, 0.0]], [[1.0, 0, 0]]]),
        np.array([[[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]], [[0, 1.0, 0]]]),
        np.array([[1.0], [1.0], [0.0]]),
    )
    assert np.all(np.isnan(np.asarray(q1))) and np.all(np.isnan(np.asarray(r1)))


def test_sensitivity_is_refused_where_scipy_refuses():
    a, b = np.eye(3), np.eye(3)[[1, 2, 0]]
    for w in ([np.inf, 1.0, 1.0], jnp.array([1.0, np.inf, 1.0])):
        with pytest.raises(ValueError, match="align_vectors: argument `return_sensitivity`"):
            align_vectors(a, b, w, return_sensitivity=True)
        with pytest.raises(ValueError):
            Rotation.align_vectors(a, b, w, return_sensitivity=True)
    with pytest.raises(ValueError, match="single pair"):
        align_vectors(a[:1], b[:1], return_sensitivity=True)
    with pytest.raises(ValueError):
        Rotation.align_vectors(a[0], b[0], return_sensitivity=True)
    # SciPy's docstring example: sensitivity [[0.2, 0, 0], [0, 1.5, 1], [0, 1, 1]]
    q, rssd, s = align_vectors(
        [[0, 1, 0], [0, 1, 1], [0, 1, 1]],
        [[1, 0, 0], [1, 1.1, 0], [1, 0.9, 0]],
        return_sensitivity=True,
    )
    np.testing.assert_allclose(np.asarray(s), [[0.2, 0, 0], [0, 1.5, 1], [0, 1, 1]], atol=1e-12)
    np.testing.assert_allclose(float(rssd), 0.141421356237308, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(q), [0.5, 0.5, 0.5, 0.5], atol=1e-15)
    # an infinite weight whose other pairs carry no information (parallel to the primary
    # axis): phi = 0, the shortest rotation of the primary pair (as SciPy)
    a2, b2 = [[1.0, 0, 0], [2.0, 0, 0]], [[0, 1.0, 0], [0, 3.0, 0]]
    q, rssd = align_vectors(a2, b2, [np.inf, 1.0])
    np.testing.assert_allclose(np.asarray(q), np.asarray(align_vectors(a2[0], b2[0])[0]))
    assert same_rotation(q, scipy_align(a2, b2, [np.inf, 1.0])[0]) >= 1 - 1e-15
    np.testing.assert_allclose(float(rssd), 1.0)
    # a single vector of shape (3,), as in SciPy: 90 degrees about -z
    q, _ = align_vectors([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(np.asarray(q), [0.5**0.5, 0, 0, -(0.5**0.5)], atol=1e-15)


def _pair_values(a, b):
    q, rssd = align_vectors(a, b)
    return jnp.concatenate([q, rssd[None], jaxrot.kabsch(b, a).ravel()])  # kabsch: one pair


def _values(a, b, w):
    q, rssd, s = align_vectors(a, b, w, return_sensitivity=True)
    return jnp.concatenate([q, rssd[None], s.ravel()])


@fast_jit
def _jacobians(a, b, w, a1, b1):
    both = jnp.concatenate([a, b], axis=0)  # one array in: one Jacobian per mode

    def f(ab, w):
        return _values(ab[:N], ab[N:], w)

    fw = jax.jacfwd(f, argnums=(0, 1))(both, w)
    rv = jax.jacrev(f, argnums=(0, 1))(both, w)
    pairs = jnp.concatenate([a1, b1], axis=-2)

    def f1(ab):
        return _pair_values(ab[..., :1, :], ab[..., 1:, :])

    # central differences in b, in the same program
    h = 1e-6
    steps = h * jnp.eye(N * 3, dtype=a.dtype).reshape(-1, N, 3)
    fd = jax.vmap(lambda e: (_values(a, b + e, w) - _values(a, b - e, w)) / (2 * h))(steps)
    return fw, rv, jax.vmap(jax.jacfwd(f1))(pairs), jax.vmap(jax.jacrev(f1))(pairs), fd.T


def test_derivatives_are_finite():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    w = rng.uniform(0.5, 2.0, size=N)
    u = np.array([1.0, 2.0, 3.0])
    # single pairs at and next to parallel vectors, exactly opposite ones, and generic
    b1 = np.stack([u, u * 2, u + [0, 0, 1e-6], u + [1e-9, 0, 0], -u, rng.normal(size=3)])
    b1 = b1[:, None]
    a1 = np.broadcast_to(u, b1.shape)
    fw, rv, fw1, rv1, fd = _jacobians(a, b, w, a1, b1)
    for x, y in zip(
        jax.tree_util.tree_leaves((fw, fw1)), jax.tree_util.tree_leaves((rv, rv1)), strict=True
    ):
        assert np.all(np.isfinite(np.asarray(x))) and np.all(np.isfinite(np.asarray(y)))
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=1e-9)
    # against central differences of the function itself, in b (generic point)
    np.testing.assert_allclose(np.asarray(fw[0])[:, N:].reshape(fd.shape), fd, atol=1e-6)


@pytest.mark.parametrize("batch", [(), (3, 1)], ids=str)
def test_batch_shapes(batch):
    """The registry entry's example at a batch shape: each problem as on its own, a's
    batch broadcast against b's."""
    entry = registry.REGISTRY["align_vectors"]
    a, b, w = registry.example(entry, batch, seed=4)
    q, rssd = entry(a, b, w)
    assert q.shape == batch + (4,) and rssd.shape == batch
    flat_q = np.asarray(q).reshape(-1, 4)
    for i, (ai, bi, wi) in enumerate(
        zip(a.reshape(-1, 5, 3), b.reshape(-1, 5, 3), w.reshape(-1, 5), strict=True)
    ):
        assert same_rotation(flat_q[i], scipy_align(ai, bi, wi)[0]) >= 1 - 1e-13
    # one b for the whole batch broadcasts
    q_b, _ = entry(a, b.reshape(-1, 5, 3)[0], w)
    assert q_b.shape == batch + (4,)
