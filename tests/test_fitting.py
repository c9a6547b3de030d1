"""Tests of the point-correspondence fits: kabsch, horn, umeyama and fit_rotation.

Each distinct (shape, dtype, option) combination of `fit_rotation` costs one compilation
of an optimistix solve (seconds on CPU), so the fits go through the few signatures of
tests/fitting_programs.py, shared between tests.
"""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot import FitResult, FitStatus, fit_is_degenerate, fit_rotation, horn, kabsch, umeyama
from jaxrot._fitting._closed_form import horn_matrix

from .fitting_programs import B, N, each

jax.config.update("jax_enable_x64", True)


def angle_err(r1, r2):
    r1, r2 = np.broadcast_arrays(np.asarray(r1), np.asarray(r2))  # batches made explicit
    return np.asarray(jaxrot.matrix_distance(jnp.asarray(r1), jnp.asarray(r2)), np.float64)


def ground_truth_rotations():
    """B rotations: identity, half-turns about x, y, z and two oblique axes, a turn just
    short of pi, and random ones."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, -2, 0.5], [0, 1, 1]])
    axes = axes / np.linalg.norm(axes, axis=-1, keepdims=True)
    rotvecs = [np.zeros(3)] + [np.pi * a for a in axes[:5]] + [(np.pi - 1e-7) * axes[5]]
    rest = Rotation.random(B - len(rotvecs), random_state=0).as_rotvec()
    return Rotation.from_rotvec(np.concatenate([np.array(rotvecs), rest])).as_matrix()


def clouds(seed, b=B, n=N):
    """Anisotropic random clouds, shape (b, n, 3)."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(b, n, 3)) * np.array([1.0, 0.7, 0.4])


SIM = dict(with_translation=True, with_scale=True)


def fit_rot(src, dst, w):
    return each(src, dst, w)


def fit_sim(src, dst, w):
    return each(src, dst, w, **SIM)


def fit_cauchy(src, dst, w):
    return each(src, dst, w, loss="cauchy")


def fit_huber(src, dst, w):
    return each(src, dst, w, loss="huber")


def ones(dtype=np.float64):
    return np.ones((B, N), dtype)


# --------------------------------------------------------------------------------------
# Noise-free data, up to and including 180 degrees
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_noise_free_every_fit(dtype):
    tol = 1e-10 if dtype == np.float64 else 1e-5
    rot = ground_truth_rotations()
    src = clouds(1)
    rng = np.random.default_rng(2)
    t = rng.uniform(-3, 3, size=(B, 3))
    s = rng.uniform(0.3, 3.0, size=B)
    dst = np.einsum("bij,bnj->bni", rot, src)
    dst_sim = s[:, None, None] * dst + t[:, None, :]
    src, dst, dst_sim = (jnp.asarray(x, dtype) for x in (src, dst, dst_sim))

    r_k = kabsch(src, dst)
    r_h = jaxrot.quat_to_matrix(horn(src, dst))
    r_u, t_u, s_u = umeyama(src, dst_sim, **SIM)
    res = fit_rot(src, dst, ones(dtype))
    res_sim = fit_sim(src, dst_sim, ones(dtype))
    for name, r in [
        ("kabsch", r_k),
        ("horn", r_h),
        ("umeyama", r_u),
        ("fit", res.matrix),
        ("fit_sim", res_sim.matrix),
    ]:
        assert r.dtype == dtype, name
        err = angle_err(r, rot)
        assert np.all(err <= tol), f"{name}: angular errors {err}"
        assert np.allclose(np.linalg.det(np.asarray(r, np.float64)), 1.0, atol=10 * tol), name
    # the quaternion field is the same rotation as the matrix field
    assert np.all(angle_err(jaxrot.quat_to_matrix(res.quat), rot) <= tol)
    assert res.quat.dtype == dtype and res_sim.translation.dtype == dtype
    rel = 10 * tol
    for name, (tt, ss) in [
        ("umeyama", (t_u, s_u)),
        ("fit_sim", (res_sim.translation, res_sim.scale)),
    ]:
        np.testing.assert_allclose(np.asarray(tt, np.float64), t, atol=rel * 3, err_msg=name)
        np.testing.assert_allclose(np.asarray(ss, np.float64), s, rtol=rel, err_msg=name)
    for r in (res, res_sim):
        assert r.converged.shape == (B,)
        assert np.all(np.asarray(r.converged)), r.status
        assert not np.any(np.asarray(r.degenerate))
        assert np.all(np.asarray(r.status == FitStatus.successful))
    # rotation-only fit: translation 0, scale 1
    assert np.all(np.asarray(res.translation) == 0) and np.all(np.asarray(res.scale) == 1)
    if dtype == np.float32:
        # With x64 on (as here) float32 problems are solved in float64 internally (an
        # optimistix 0.1.0 workaround); the users' default, x64 off, solves in float32.
        with jax.enable_x64(False):
            res32 = fit_sim(src, dst_sim, ones(dtype))
            assert res32.matrix.dtype == np.float32
            err = angle_err(np.asarray(res32.matrix, np.float64), rot)
        assert np.all(err <= tol), err
        np.testing.assert_allclose(np.asarray(res32.scale, np.float64), s, rtol=10 * tol)
        assert np.all(np.asarray(res32.converged))


def test_horn_matrix_derivation():
    """q^T N q equals the correlation sum_i w_i dst_i . R(q) src_i for any unit q (the
    derivation of N from T_q and T^_r), so its top eigenvector maximises it."""
    rng = np.random.default_rng(3)
    src, dst = rng.normal(size=(2, 7, 3))
    w = rng.uniform(0.1, 2.0, size=7)
    n = np.asarray(horn_matrix(jnp.asarray(src), jnp.asarray(dst), jnp.asarray(w)))
    np.testing.assert_allclose(n, n.T, atol=1e-14)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    rmat = np.asarray(jaxrot.quat_to_matrix(jnp.asarray(q)))
    corr = np.einsum("n,ni,qij,nj->q", w, dst, rmat, src)
    np.testing.assert_allclose(np.einsum("qi,ij,qj->q", q, n, q), corr, atol=1e-12)


# --------------------------------------------------------------------------------------
# Gaussian noise: SciPy's align_vectors, kabsch vs horn, weights
# --------------------------------------------------------------------------------------


def test_gaussian_noise_matches_scipy():
    rot = ground_truth_rotations()
    src = clouds(4)
    rng = np.random.default_rng(5)
    dst = np.einsum("bij,bnj->bni", rot, src) + 0.05 * rng.normal(size=src.shape)
    w = rng.uniform(0.2, 2.0, size=(B, N))
    ref = np.stack(
        [Rotation.align_vectors(dst[i], src[i], weights=w[i])[0].as_matrix() for i in range(B)]
    )
    ref_unweighted = np.stack(
        [Rotation.align_vectors(dst[i], src[i])[0].as_matrix() for i in range(B)]
    )
    r_k = kabsch(src, dst, weights=w)
    q_h = horn(src, dst, weights=w)
    res = fit_rot(src, dst, w)
    for name, r in [
        ("kabsch", r_k),
        ("horn", jaxrot.quat_to_matrix(q_h)),
        ("fit", res.matrix),
        ("fit(quat)", jaxrot.quat_to_matrix(res.quat)),
    ]:
        err = angle_err(r, ref)
        assert np.all(err <= 1e-9), f"{name}: {err.max():.2e}"
    assert np.all(angle_err(kabsch(src, dst), ref_unweighted) <= 1e-9)
    assert np.all(angle_err(fit_rot(src, dst, ones()).matrix, ref_unweighted) <= 1e-9)
    # horn agrees with kabsch to 1e-10 and returns canonical unit quaternions
    assert np.all(angle_err(jaxrot.quat_to_matrix(q_h), r_k) <= 1e-10)
    q_h = np.asarray(q_h)
    np.testing.assert_allclose(np.linalg.norm(q_h, axis=-1), 1.0, atol=1e-14)
    assert np.all(q_h[:, 0] >= 0)
    # weights are honoured: zero weight == dropping the point
    w0 = w.copy()
    w0[:, :5] = 0.0
    r_drop = kabsch(src[:, 5:], dst[:, 5:], weights=w[:, 5:])
    assert np.all(angle_err(kabsch(src, dst, weights=w0), r_drop) <= 1e-12)
    # with_translation=True: the rotation part of umeyama's rigid fit
    shifted = dst + np.array([1.0, -2.0, 0.5])
    r_rigid, t_rigid, s_rigid = umeyama(src, shifted, weights=w, with_translation=True)
    assert np.all(np.asarray(s_rigid) == 1) and np.all(np.isfinite(np.asarray(t_rigid)))
    rigid_k = kabsch(src, shifted, weights=w, with_translation=True)
    assert np.all(angle_err(rigid_k, r_rigid) <= 1e-12)
    rigid_h = horn(src, shifted, weights=w, with_translation=True)
    assert np.all(angle_err(jaxrot.quat_to_matrix(rigid_h), r_rigid) <= 1e-10)
    # umeyama's defaults are kabsch's: a rotation about the origin, t = 0, s = 1
    r_0, t_0, s_0 = umeyama(src, dst, weights=w)
    assert np.all(angle_err(r_0, r_k) <= 1e-12)
    assert np.all(np.asarray(t_0) == 0) and np.all(np.asarray(s_0) == 1)


def test_translation_and_scale_with_noise():
    """Ground truth recovered (to the noise level), and the L2 fit equals the closed form."""
    rot = ground_truth_rotations()
    src = clouds(6)
    rng = np.random.default_rng(7)
    t = rng.uniform(-5, 5, size=(B, 3))
    s = rng.uniform(0.2, 4.0, size=B)
    dst = s[:, None, None] * np.einsum("bij,bnj->bni", rot, src) + t[:, None, :]
    dst = dst + 1e-3 * s[:, None, None] * rng.normal(size=dst.shape)
    r_u, t_u, s_u = umeyama(src, dst, **SIM)
    res = fit_sim(src, dst, ones())
    assert np.all(np.asarray(res.converged))
    for r, tt, ss in [(r_u, t_u, s_u), (res.matrix, res.translation, res.scale)]:
        assert np.all(angle_err(r, rot) < 3e-3)
        np.testing.assert_allclose(np.asarray(ss), s, rtol=3e-3)
        assert np.all(np.linalg.norm(np.asarray(tt) - t, axis=-1) < 3e-3 * s)
    assert np.all(angle_err(res.matrix, r_u) <= 1e-9)
    np.testing.assert_allclose(np.asarray(res.scale), np.asarray(s_u), rtol=1e-9)
    np.testing.assert_allclose(np.asarray(res.translation), np.asarray(t_u), atol=1e-8)
    # the closed-form rigid fit (scale fixed to 1) on scale-free data
    dst_rigid = np.einsum("bij,bnj->bni", rot, src) + t[:, None, :]
    r_r, t_r, s_r = umeyama(src, dst_rigid, with_translation=True)
    assert np.all(angle_err(r_r, rot) <= 1e-10) and np.all(np.asarray(s_r) == 1)
    np.testing.assert_allclose(np.asarray(t_r), t, atol=1e-10)
    # cost and rms are the documented quantities
    e = (
        np.asarray(res.scale)[:, None, None] * np.einsum("bij,bnj->bni", res.matrix, src)
        + np.asarray(res.translation)[:, None, :]
        - dst
    )
    e2 = np.sum(e * e, axis=-1)
    np.testing.assert_allclose(np.asarray(res.cost), 0.5 * e2.sum(-1), rtol=1e-8)
    np.testing.assert_allclose(np.asarray(res.rms), np.sqrt(e2.mean(-1)), rtol=1e-8)


# --------------------------------------------------------------------------------------
# Gross outliers: robust losses
# --------------------------------------------------------------------------------------


def test_outliers_cauchy_vs_l2():
    n_out = N // 5  # 20% gross outliers
    rot = ground_truth_rotations()
    src = clouds(8)
    rng = np.random.default_rng(9)
    dst = np.einsum("bij,bnj->bni", rot, src) + 0.01 * rng.normal(size=src.shape)
    dst[:, :n_out] = rng.uniform(-2, 2, size=(B, n_out, 3))
    err_inliers = angle_err(kabsch(src[:, n_out:], dst[:, n_out:]), rot)
    res_l2 = fit_rot(src, dst, ones())
    res_cauchy = fit_cauchy(src, dst, ones())
    res_huber = fit_huber(src, dst, ones())
    err_l2 = angle_err(res_l2.matrix, rot)
    err_cauchy = angle_err(res_cauchy.matrix, rot)
    err_huber = angle_err(res_huber.matrix, rot)
    for r in (res_l2, res_cauchy, res_huber):
        assert np.all(np.asarray(r.converged)) and not np.any(np.asarray(r.degenerate))
    assert np.all(err_cauchy <= 2 * err_inliers), (err_cauchy, err_inliers)
    assert np.all(err_l2 >= 10 * err_inliers), (err_l2, err_inliers)
    # Huber only bounds the outliers' influence (it does not reject them): better than L2
    assert np.all(err_huber <= 0.2 * err_l2), (err_huber, err_l2)
    # the default loss scale is of the order of the noise (per-axis sigma 0.01)
    c = np.asarray(res_cauchy.loss_scale)
    assert np.all((c > 0.01) & (c < 0.06)), c
    assert np.all(np.isnan(np.asarray(res_l2.loss_scale)))


# --------------------------------------------------------------------------------------
# jit / vmap
# --------------------------------------------------------------------------------------


def test_vmap_256_agrees_with_loop():
    """One compiled, vmapped Cauchy fit of 256 problems against the single-problem
    program (the one the outlier test uses) called on each."""
    rng = np.random.default_rng(10)
    n_prob = 256
    src = rng.normal(size=(n_prob, N, 3))
    rot = Rotation.random(n_prob, random_state=11).as_matrix()
    dst = np.einsum("bij,bnj->bni", rot, src) + 0.02 * rng.normal(size=src.shape)
    dst[:, :3] += rng.normal(size=(n_prob, 3, 3))  # a few outliers: the solver has work
    w = np.ones((n_prob, N))

    def single(s, d, w):
        return fit_rotation(s, d, weights=w, loss="cauchy")

    batched = jax.jit(jax.vmap(single))(src, dst, w)
    assert isinstance(batched, FitResult)
    assert batched.quat.shape == (n_prob, 4) and batched.status._value.shape == (n_prob,)
    loop = jax.tree_util.tree_map(np.asarray, fit_cauchy(src, dst, w))
    # Near the minimum the solver's accept/reject decisions compare cost values at
    # rounding level, so batched and unbatched kernels may take different step counts;
    # the solutions agree to the solver's resolution.
    np.testing.assert_allclose(np.asarray(batched.quat), loop.quat, atol=1e-8)
    np.testing.assert_allclose(np.asarray(batched.cost), loop.cost, rtol=1e-10)
    np.testing.assert_array_equal(np.asarray(batched.converged), loop.converged)
    assert np.all(loop.converged) and np.all(loop.num_steps >= 1)
    assert np.all(np.asarray(batched.status == FitStatus.successful))
    assert FitStatus[jax.tree_util.tree_map(lambda x: x[0], batched.status)] == "successful"


# --------------------------------------------------------------------------------------
# Degenerate and bad input
# --------------------------------------------------------------------------------------


def test_degenerate_and_nonfinite_input():
    rng = np.random.default_rng(12)
    good = rng.normal(size=(N, 3))
    rot = Rotation.random(random_state=13).as_matrix()
    line = np.outer(rng.normal(size=N), [1.0, 2.0, -0.5]) + np.array([0.3, -1.0, 2.0])
    coincident = np.broadcast_to([1.0, 2.0, 3.0], (N, 3)) + 0.0
    plane = good * np.array([1.0, 1.0, 0.0])  # rank 2: not degenerate
    problems = [good, line, coincident, good, good, plane, good, good] + [good] * (B - 8)
    src = np.stack(problems)
    dst = 1.5 * np.einsum("ij,bnj->bni", rot, src) + 0.5
    w = np.ones((B, N))
    w[3, 2:] = 0.0  # only two points with positive weight
    nan_dst = dst.copy()
    nan_dst[6, 4, 1] = np.nan  # NaN input
    w[7, 0] = np.inf  # inf weight
    nan_dst[8] = 0.0  # zero-length dst: no information about the rotation (H = 0)
    expect_degenerate = [False, True, True, True, False, False, False, False, True]
    expect_degenerate += [False] * (B - 9)

    deg = np.asarray(fit_is_degenerate(src, dst, weights=w, with_translation=True))
    assert deg[:6].tolist() == [False, True, True, True, False, False]
    # without a translation (the default), a line that misses the origin does fix a
    # rotation about it
    deg = np.asarray(fit_is_degenerate(src, dst, weights=w))
    assert deg[:6].tolist() == [False, False, True, True, False, False]
    assert bool(fit_is_degenerate(good[:2], good[:2]))  # N < 3
    assert not bool(fit_is_degenerate(good, good))
    # a line through the origin is degenerate also without centring
    assert bool(fit_is_degenerate(line - line[0], line - line[0]))
    # float32 uses its own tolerance
    deg32 = fit_is_degenerate(
        src.astype(np.float32),
        dst.astype(np.float32),
        weights=w.astype(np.float32),
        with_translation=True,
    )
    assert np.asarray(deg32)[:6].tolist() == [False, True, True, True, False, False]

    # the batched rigid fit (the signature of tests/test_fitting_classes.py)
    res = fit_rotation(src, nan_dst, weights=w, with_translation=True)
    assert np.asarray(res.degenerate).tolist() == expect_degenerate
    conv = np.asarray(res.converged)
    assert conv[[0, 4, 5]].all()
    assert not conv[6] and not conv[7]
    invalid = np.asarray(res.status == FitStatus.nonfinite_input)
    assert invalid.tolist() == [i in (6, 7) for i in range(B)]
    assert np.all(np.isnan(np.asarray(res.quat)[[6, 7]]))
    assert np.all(np.isnan(np.asarray(res.matrix)[[6, 7]]))
    assert "inf or NaN" in FitStatus[FitStatus.nonfinite_input]
    # the good problems are unaffected by their bad neighbours
    assert np.all(angle_err(res.matrix[np.array([0, 4, 5])], rot) <= 1e-10)
    # degenerate problems still return proper rotations, never NaN (H = 0 included: it is
    # flagged by `degenerate`, not by the status)
    assert not invalid[8]
    for i in (1, 2, 3, 8):
        m = np.asarray(res.matrix[i])
        assert np.all(np.isfinite(m)) and np.isclose(np.linalg.det(m), 1.0)

    # the closed forms on degenerate input: documented outputs
    for s, d in [(line, line @ rot.T), (coincident, coincident @ rot.T), (good[:2], good[:2])]:
        r = np.asarray(kabsch(s, d))
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1.0)
        q = np.asarray(horn(s, d))
        assert np.isclose(np.linalg.norm(q), 1.0)
    # coincident src points: the scale is undefined (one rule for umeyama and the warm
    # start of fit_rotation, which then starts at s = 1 and still fits)
    _, t_c, s_c = umeyama(coincident, coincident @ rot.T, **SIM)
    assert np.isnan(float(s_c)) and np.all(np.isnan(np.asarray(t_c)))
    sim = fit_rotation(coincident, coincident @ rot.T, weights=np.ones(N), **SIM)
    assert abs(float(sim.scale) - 1.0) <= 1e-12 and bool(sim.degenerate)
    assert np.all(np.isfinite(np.asarray(sim.matrix)))
    # no information about the rotation at all (H = 0): NaN from the closed forms, not
    # an arbitrary rotation (kabsch([[1, 2, 3]], [[0, 0, 0]]) was the identity)
    zero = np.zeros((N, 3))
    for s, d, kw in [
        ([[1.0, 2.0, 3.0]], [[0.0, 0.0, 0.0]], {}),
        (zero, good, {}),
        (good, zero, {}),
        (good[:1], good[:1], {"with_translation": True}),  # one point is its centroid
        (coincident, good, {"with_translation": True}),
    ]:
        assert np.all(np.isnan(np.asarray(kabsch(s, d, **kw)))), (s, d, kw)
        assert np.all(np.isnan(np.asarray(horn(s, d, **kw))))
        for x in umeyama(s, d, **kw, with_scale=True):
            assert np.all(np.isnan(np.asarray(x)))
        assert bool(fit_is_degenerate(s, d, **kw))
    # next to good problems in a batch, which are unaffected
    batch_src = np.stack([good, zero, good])
    batch_dst = np.stack([good @ rot.T, good, zero])
    k = np.asarray(kabsch(batch_src, batch_dst))
    assert np.all(np.isnan(k[1:])) and angle_err(k[0], rot) <= 1e-12
    # NaN in -> NaN out for the closed forms
    assert np.all(np.isnan(np.asarray(kabsch(good, nan_dst[6]))))
    assert np.all(np.isnan(np.asarray(horn(good, nan_dst[6]))))


def test_max_steps_and_custom_solver():
    """Failures are reported, not raised; any optimistix least-squares solver works."""
    rng = np.random.default_rng(14)
    src = clouds(14)[0]
    rot = Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix()
    dst = src @ rot.T + 0.05 * rng.normal(size=src.shape)
    w = np.ones(N)
    ref = kabsch(src, dst)
    ident = np.eye(3)
    # from the identity (not the closed form) the solver needs several steps
    starved = fit_rotation(src, dst, weights=w, init=ident, max_steps=2)
    assert not bool(starved.converged)
    assert bool(starved.status == FitStatus.max_steps_reached) and int(starved.num_steps) == 2
    assert FitStatus[starved.status].startswith("the solver reached `max_steps`")
    solver = optx.Dogleg(rtol=1e-10, atol=1e-10)
    res = fit_rotation(src, dst, weights=w, init=ident, solver=solver)
    assert bool(res.converged) and int(res.num_steps) > 2
    assert float(angle_err(res.matrix, ref)) <= 1e-9


def test_shape_errors():
    src = np.zeros((5, 3))
    with pytest.raises(ValueError, match=r"src \(5, 3\) and dst \(4, 3\)"):
        kabsch(src, np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"src \(2, 5, 3\) and dst \(3, 5, 3\)"):
        fit_rotation(np.zeros((2, 5, 3)), np.zeros((3, 5, 3)))
    with pytest.raises(
        ValueError, match=r"umeyama: argument `dst` must have shape \(\.\.\., N, 3\), got \(5, 2\)"
    ):
        umeyama(src, np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"horn: argument `src` must have shape"):
        horn(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match=r"weights \(4,\)"):
        fit_rotation(src, src, weights=np.ones(4))
    with pytest.raises(
        ValueError, match=r"`init` must have shape \(\.\.\., 4\) or \(\.\.\., 3, 3\), got \(3,\)"
    ):
        fit_rotation(src, src, init=np.ones(3))
    with pytest.raises(ValueError, match="`loss` must be one of"):
        fit_rotation(src, src, loss="l1")
    with pytest.raises(ValueError, match="`loss_scale` must be positive"):
        fit_rotation(src, src, loss="cauchy", loss_scale=0.0)
    with pytest.raises(TypeError, match="optimistix"):
        fit_rotation(src, src, solver="lm")
    with pytest.raises(ValueError, match="fit_is_degenerate"):
        fit_is_degenerate(src, np.zeros((6, 3)))
    # the options are keyword-only, weights included
    for fn in (kabsch, horn, umeyama, fit_is_degenerate, fit_rotation):
        with pytest.raises(TypeError):
            fn(src, src, np.ones(5))
    # batch shapes broadcast (one src cloud, several dst clouds)
    assert kabsch(np.ones((5, 3)), np.ones((2, 5, 3))).shape == (2, 3, 3)


def test_import_does_not_load_the_solvers():
    """`import jaxrot` imports neither optimistix nor lineax (they load on the first
    fit_rotation call)."""
    import os
    import subprocess
    import sys

    code = (
        "import jaxrot, sys; "
        "assert 'optimistix' not in sys.modules and 'lineax' not in sys.modules, "
        "[m for m in sys.modules if m.startswith(('optimistix', 'lineax'))]"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([p for p in sys.path if p]))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
