"""The fits over whole classes of input: every dtype, magnitudes from the smallest to the
largest representable, points far from the origin, input that defines no fit (negative,
non-finite or all-zero weights, no points), empty batches, `pmap` and leak checking, eager
calls (compiled once, constant memory) and what `converged` promises.

Each (shape, dtype, option) combination of `fit_rotation` is one compilation, so the fits
go through the few signatures of tests/fitting_programs.py: single problems of N = 30
points and batches of B = 16.
"""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import ml_dtypes
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot import FitStatus, fit_is_degenerate, fit_rotation, horn, kabsch, umeyama

from .fitting_programs import B, N, each, ones_like_points, rigid
from .helpers import assert_rotation_matrices

jax.config.update("jax_enable_x64", True)

RIGID = dict(with_translation=True)
ALL_DTYPES = (np.float16, ml_dtypes.bfloat16, np.float32, np.float64)
DTYPE_IDS = ["float16", "bfloat16", "float32", "float64"]
FLOAT_FIELDS = ("quat", "matrix", "translation", "scale", "cost", "rms")


def np64(x):
    return np.asarray(x, dtype=np.float64)


def angle_err(r1, r2):
    r1, r2 = np.broadcast_arrays(np64(r1), np64(r2))  # batches made explicit
    return np64(jaxrot.matrix_distance(jnp.asarray(r1), jnp.asarray(r2)))


def problems(seed, b=B, n=N, noise=0.01):
    """b anisotropic clouds, rotations, dst = 1.3 R src + t + noise (float64 NumPy)."""
    rng = np.random.default_rng(seed)
    src = rng.normal(size=(b, n, 3)) * np.array([1.0, 0.7, 0.4])
    rot = Rotation.random(b, random_state=seed).as_matrix()
    t = rng.uniform(-2, 2, size=(b, 1, 3))
    dst = 1.3 * np.einsum("bij,bnj->bni", rot, src) + t + noise * rng.normal(size=src.shape)
    return src, dst, rot


def fit_rigid(src, dst, weights=None):
    """The configuration shared by most tests here: a batch of B problems."""
    return rigid(src, dst, weights)


def fit_rigid_each(src, dst):
    """The same fit, one single-problem call per problem."""
    return each(src, dst, ones_like_points(src), **RIGID)


# --------------------------------------------------------------------------------------
# Magnitudes and dtypes
# --------------------------------------------------------------------------------------


def pow2_exponents(dtype, count=B):
    """`count` exponents k spanning the range where 2^k * (points of size 1e-3 .. 10) stays
    normal and finite in `dtype` (XLA flushes subnormals to zero)."""
    info = ml_dtypes.finfo(dtype)
    lo = int(np.ceil(np.log2(float(info.tiny)) + np.log2(1e3) + 1))
    hi = int(np.floor(np.log2(float(info.max)) - np.log2(16.0)))
    return np.round(np.linspace(lo, hi, count)).astype(int)  # repeats are harmless


@pytest.mark.parametrize("dtype", ALL_DTYPES, ids=DTYPE_IDS)
def test_every_fit_at_every_magnitude(dtype):
    """One problem, rescaled by 2^k from the smallest to the largest normal magnitude of
    the dtype: the rotations are the same and translation, rms and cost scale with it
    (exactly, as the rescaling by powers of two is exact); the result keeps the input
    dtype (half precision is computed in float32) and matches float64 on the same input."""
    ks = pow2_exponents(dtype)
    b = len(ks)
    src1, dst1, rot = problems(0, b=1)
    src1 = src1.astype(dtype).astype(np.float64)  # exactly representable in `dtype`
    dst1 = dst1.astype(dtype).astype(np.float64)
    scale = np.ldexp(1.0, ks)
    src = (scale[:, None, None] * src1).astype(dtype)
    dst = (scale[:, None, None] * dst1).astype(dtype)
    assert np.all(np.isfinite(np64(src))) and np.all(np.isfinite(np64(dst)))

    k = kabsch(src, dst, with_translation=True)
    q = horn(src, dst, with_translation=True)
    r_u, t_u, s_u = umeyama(src, dst, with_translation=True, with_scale=True)
    deg = fit_is_degenerate(src, dst, with_translation=True)
    fit = fit_rigid_each(src, dst)
    for x in (k, q, r_u, t_u, s_u, fit.quat, fit.matrix, fit.translation, fit.rms, fit.cost):
        assert x.dtype == np.dtype(dtype)
    assert not np.any(np.asarray(deg)) and not np.any(np.asarray(fit.degenerate))
    assert np.all(np.asarray(fit.converged)), fit.status

    # magnitude does not matter: every problem equals the one nearest to unit size,
    # rescaled (where the rescaled value is a normal, finite number of the dtype)
    info = ml_dtypes.finfo(dtype)
    ulp, tiny = float(info.eps), float(info.tiny)
    i0 = int(np.argmin(np.abs(ks)))
    for name, x, power in [
        ("kabsch", k, 0),
        ("horn", q, 0),
        ("umeyama R", r_u, 0),
        ("umeyama s", s_u, 0),
        ("umeyama t", t_u, 1),
        ("fit quat", fit.quat, 0),
        ("fit t", fit.translation, 1),
        ("fit rms", fit.rms, 1),
        ("fit cost", fit.cost, 2),
    ]:
        x = np64(x).reshape(b, -1)
        with np.errstate(over="ignore"):
            expected = np.ldexp(1.0, power * (ks - ks[i0]))[:, None] * x[i0]
        size = np.abs(expected).max(-1)
        normal = (size >= tiny / ulp) & (size <= float(info.max))
        assert normal.sum() >= 3, name  # cost ~ 2^(2k) leaves the range sooner
        np.testing.assert_allclose(x[normal], expected[normal], rtol=2 * ulp, atol=0, err_msg=name)

    # the same answer as float64 on the same (rounded) input, to the dtype's precision
    ref = jax.tree_util.tree_map(lambda x: x[0], fit_rigid_each(src1, dst1))
    tol = 1e-9 if dtype == np.float64 else 8 * ulp
    assert np.all(angle_err(fit.matrix, np.broadcast_to(ref.matrix, (b, 3, 3))) <= tol)
    assert np.all(angle_err(k, np.broadcast_to(ref.matrix, (b, 3, 3))) <= tol)
    assert np.all(angle_err(jaxrot.quat_to_matrix(q.astype(np.float64)), ref.matrix) <= tol)
    assert np.all(angle_err(ref.matrix, rot) < 0.05)


def test_degenerate_far_from_origin():
    """Degeneracy is judged against the rounding noise of the centred points: clouds far
    from the origin are not degenerate, coincident or collinear points (whose centred
    spread is rounding noise) are, at every offset and magnitude, and the fit reports the
    same as `fit_is_degenerate`."""
    s = np.random.default_rng(0).normal(size=(20, 3))
    # the examples: a 50 m scan at an Earth-centred offset; a shifted cloud
    assert not bool(fit_is_degenerate(50 * s + 6.4e6, 50 * s + 6.4e6, with_translation=True))
    shifted = np.random.default_rng(0).normal(size=(N, 3)) + 1e5
    res = rigid(shifted, shifted @ np.asarray(jaxrot.rx(0.5)).T + 1)
    assert not bool(res.degenerate) and float(angle_err(res.matrix, jaxrot.rx(0.5))) < 1e-9

    rng = np.random.default_rng(1)
    rot = Rotation.random(random_state=2).as_matrix()
    cloud = rng.normal(size=(N, 3)) * np.array([1.0, 0.7, 0.4])
    plane = cloud * np.array([1.0, 1.0, 0.0])
    line = np.outer(rng.normal(size=N), [1.0, 2.0, -0.5])
    point = np.zeros((N, 3))
    offsets = [0.0, 1e3, 6.4e6, 1e8]
    direction = np.array([0.6, -0.48, 0.64])
    src, expect = [], []
    for off in offsets:
        for shape, degenerate in [(cloud, False), (plane, False), (line, True), (point, True)]:
            src.append(shape + off * direction)
            expect.append(degenerate)
    src = np.stack(src)
    dst = np.einsum("ij,bnj->bni", rot, src) + np.array([3.0, -1.0, 2.0])
    for k in (-900, 0, 900):  # the test is invariant to magnitude
        f = np.ldexp(1.0, k)
        deg = np.asarray(fit_is_degenerate(f * src, f * dst, with_translation=True))
        assert deg.tolist() == expect, (k, deg)
        res = fit_rigid(f * src, f * dst)
        assert np.asarray(res.degenerate).tolist() == expect, k
        good = ~np.array(expect)
        err = angle_err(res.matrix[good], np.broadcast_to(rot, (good.sum(), 3, 3)))
        assert np.all(err < 1e-6), err
    # ... and to rescaling one point set alone, or the weights
    w = np.ones(src.shape[:-1])
    for f_src, f_dst, f_w in [
        (2.0**-900, 1.0, 1.0),
        (1.0, 2.0**900, 2.0**-1000),
        (3.0, 1e-7, 1e300),
    ]:
        deg = fit_is_degenerate(f_src * src, f_dst * dst, weights=f_w * w, **RIGID)
        assert np.asarray(deg).tolist() == expect, (f_src, f_dst, f_w)
    # float32: its own tolerance (1e-5), the same classes at offsets it resolves (0, 1e3)
    src32, dst32 = src[:8].astype(np.float32), dst[:8].astype(np.float32)
    assert np.asarray(fit_is_degenerate(src32, dst32, **RIGID)).tolist() == expect[:8]
    # points equal up to rounding far from the origin: flagged, without centring too
    jitter = 6.4e6 + 1e-9 * rng.normal(size=(N, 3))
    assert bool(fit_is_degenerate(jitter, jitter, **RIGID))
    assert bool(fit_is_degenerate(jitter, jitter))


@pytest.mark.parametrize("batch", [(), (1, 16), (4, 1, 2, 2)], ids=["0d", "1x16", "4x1x2x2"])
def test_batch_shapes(batch):
    """Any leading batch shape: the same results as in a flat batch (to rounding: the
    vectorised kernels differ from the single-problem one), every field shaped like the
    batch; a single dst broadcasts against the batch of src. (Batches of one size share
    one compiled program: fit_rotation flattens them before it.)"""
    size = int(np.prod(batch))
    src, dst, _ = problems(8)  # (B, N, 3): the flat batch shares its compilation
    flat = fit_rigid(src, dst)
    src, dst = src[:size], dst[:size]
    shaped = fit_rigid(src.reshape(batch + (N, 3)), dst.reshape(batch + (N, 3)))
    fields = {f: (getattr(shaped, f), getattr(flat, f)) for f in FLOAT_FIELDS}
    fields["converged"] = (shaped.converged, flat.converged)
    fields["degenerate"] = (shaped.degenerate, flat.degenerate)
    fields["status"] = (shaped.status._value, flat.status._value)
    for f, (x, y) in fields.items():
        x, y = np.asarray(x), np.asarray(y)[:size]
        assert x.shape == batch + y.shape[1:], f
        np.testing.assert_allclose(np64(x).reshape(y.shape), np64(y), rtol=1e-13, err_msg=f)
    k = kabsch(src.reshape(batch + (N, 3)), dst[0])  # dst broadcasts
    assert k.shape == batch + (3, 3)
    np.testing.assert_array_equal(np64(k).reshape(-1, 3, 3), np64(kabsch(src, dst[:1])))
    assert horn(src.reshape(batch + (N, 3)), dst[0]).shape == batch + (4,)
    assert [x.shape for x in umeyama(src.reshape(batch + (N, 3)), dst[0])] == [
        batch + (3, 3),
        batch + (3,),
        batch,
    ]
    assert fit_is_degenerate(src.reshape(batch + (N, 3)), dst[0]).shape == batch
    fit = fit_rotation(src.reshape(batch + (N, 3)), dst[0], weights=np.ones(N), **RIGID)
    assert fit.matrix.shape == batch + (3, 3) and fit.status._value.shape == batch


# --------------------------------------------------------------------------------------
# Input that defines no fit
# --------------------------------------------------------------------------------------


def test_one_rule_for_bad_weights_and_values():
    """A negative, NaN or inf weight, all-zero weights or a non-finite point: NaN from
    every fitter (fit_rotation: `FitStatus.nonfinite_input`, whose message names the
    causes);
    fit_is_degenerate says True for negative and all-zero weights (no rotation is
    determined) and False for inf/NaN. Neighbours in the batch are unaffected."""
    src, dst, _ = problems(3)
    w = np.random.default_rng(4).uniform(0.5, 1.5, size=(B, N))
    bad = {
        1: "negative",
        2: "nan_w",
        3: "inf_w",
        4: "zero",
        5: "nan_src",
        6: "inf_dst",
        8: "tiny_negative",
        9: "all_negative",
    }
    w[1, 3] = -0.5
    w[2, 0] = np.nan
    w[3, 7] = np.inf
    w[4] = 0.0
    src[5, 2, 1] = np.nan
    dst[6, 0, 0] = -np.inf
    w[8, 5] = -1e-300
    w[9] = -1.0
    w[10, 4] = -0.0  # negative zero is a zero weight: a valid problem
    invalid = np.zeros(B, bool)
    invalid[list(bad)] = True
    expect_degenerate = np.zeros(B, bool)
    expect_degenerate[[1, 4, 8, 9]] = True

    sim = dict(with_translation=True, with_scale=True)
    outs = {
        "kabsch": kabsch(src, dst, weights=w),
        "horn": horn(src, dst, weights=w),
        "umeyama R": umeyama(src, dst, weights=w, **sim)[0],
        "umeyama t": umeyama(src, dst, weights=w, **sim)[1],
        "umeyama s": umeyama(src, dst, weights=w, **sim)[2],
    }
    fit = fit_rigid(src, dst, w)
    outs.update({f"fit {f}": getattr(fit, f) for f in FLOAT_FIELDS})
    for name, x in outs.items():
        x = np64(x).reshape(B, -1)
        assert np.all(np.isnan(x[invalid])), name
        assert np.all(np.isfinite(x[~invalid])), name
    assert np.asarray(fit.status == FitStatus.nonfinite_input).tolist() == invalid.tolist()
    assert not np.any(np.asarray(fit.converged)[invalid])
    assert np.all(np.asarray(fit.converged)[~invalid])
    text = FitStatus[jax.tree_util.tree_map(lambda x: x[1], fit.status)]
    assert "negative weight" in text and "non-finite" in text and "loss_scale" in text
    deg = np.asarray(fit_is_degenerate(src, dst, weights=w, **RIGID))
    assert deg.tolist() == expect_degenerate.tolist()
    assert np.asarray(fit.degenerate).tolist() == expect_degenerate.tolist()
    # the valid problems are those of the same batch with every problem repaired
    src_ok, dst_ok, _ = problems(3)
    w_ok = np.where(np.isfinite(w) & (w >= 0), w, 1.0)
    w_ok[4] = w_ok[9] = 1.0
    ref = fit_rigid(src_ok, dst_ok, w_ok)
    valid = np.nonzero(~invalid)[0]
    np.testing.assert_array_equal(np64(fit.matrix)[valid], np64(ref.matrix)[valid])
    # weights of any magnitude: the same fit, and the cost scales with them
    for f in (2.0**-1000, 2.0**1000):
        scaled = fit_rigid(src_ok, dst_ok, f * w_ok)
        np.testing.assert_array_equal(np64(scaled.matrix), np64(ref.matrix))
        np.testing.assert_allclose(np64(scaled.cost) / f, np64(ref.cost), rtol=1e-15)
        np.testing.assert_array_equal(
            np64(kabsch(src_ok, dst_ok, weights=f * w_ok)),
            np64(kabsch(src_ok, dst_ok, weights=w_ok)),
        )
    np.testing.assert_array_equal(
        np64(outs["kabsch"])[valid], np64(kabsch(src_ok, dst_ok, weights=w_ok))[valid]
    )


def test_no_points_and_empty_batches():
    """N = 0 defines no fit (NaN, `FitStatus.nonfinite_input`, degenerate), for every loss,
    eagerly and under jit; an empty batch gives empty results, and its gradient is an
    empty array."""
    empty = jnp.zeros((0, 3))
    for loss in ("l2", "huber", "cauchy"):
        res = fit_rotation(empty, empty, loss=loss)
        assert bool(res.status == FitStatus.nonfinite_input) and bool(res.degenerate)
        assert np.all(np.isnan(np64(res.matrix))) and not bool(res.converged)
    res = jax.jit(lambda s, d: fit_rotation(s, d, loss="huber"))(empty, empty)
    assert bool(res.status == FitStatus.nonfinite_input) and np.isnan(float(res.rms))
    res = fit_rotation(jnp.zeros((2, 0, 3)), jnp.zeros((2, 0, 3)), loss="huber")
    assert np.asarray(res.status == FitStatus.nonfinite_input).tolist() == [True] * 2
    assert np.all(np.isnan(np64(kabsch(empty, empty))))
    assert np.all(np.isnan(np64(horn(empty, empty))))
    assert all(np.all(np.isnan(np64(x))) for x in umeyama(empty, empty))
    assert bool(fit_is_degenerate(empty, empty))

    batch = jnp.ones((0, 5, 3))
    res = fit_rotation(batch, batch)
    assert res.matrix.shape == (0, 3, 3) and res.status._value.shape == (0,)
    assert kabsch(batch, batch).shape == (0, 3, 3) and horn(batch, batch).shape == (0, 4)
    assert [x.shape for x in umeyama(batch, batch, with_scale=True)] == [(0, 3, 3), (0, 3), (0,)]
    assert fit_is_degenerate(batch, batch).shape == (0,)
    grad = jax.grad(lambda s: jnp.sum(fit_rotation(s, s[..., ::-1]).rms))(batch)
    assert grad.shape == (0, 5, 3)
    grad = jax.grad(lambda s: jnp.sum(kabsch(s, s[..., ::-1])))(batch)
    assert grad.shape == (0, 5, 3)


# --------------------------------------------------------------------------------------
# Transformations (a fresh process: leaked-tracer checks concern the first trace)
# --------------------------------------------------------------------------------------


def test_pmap_and_leak_checking_in_fresh_process():
    script = textwrap.dedent(
        """
        import jax, jax.numpy as jnp, numpy as np
        jax.config.update("jax_enable_x64", True)
        import jaxrot as jr
        assert jax.device_count() == 2
        rng = np.random.default_rng(0)
        s = rng.normal(size=(2, 8, 3))
        d = s @ np.asarray(jr.rx(0.7)).T + 0.01 * rng.normal(size=(2, 8, 3))
        pm = jax.pmap(lambda a, b: jr.fit_rotation(a, b).matrix)(s, d)
        ref = jr.kabsch(s, d)  # the L2 rotation-only fit is the Kabsch rotation
        assert np.allclose(pm, ref, atol=1e-10), (pm, ref)
        one = jax.pmap(lambda a, b: jr.kabsch(a, b))(s[:1], d[:1])
        assert np.allclose(one[0], ref[0], atol=1e-12)
        f = lambda a: jr.fit_rotation(a, a[::-1] * 2, loss="cauchy", loss_scale=1.0).cost
        with jax.checking_leaks():
            g = jax.jit(jax.grad(f))(s[0])
        assert g.shape == (8, 3) and np.all(np.isfinite(g))
        print("OK")
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    env["PYTHONPATH"] = os.pathsep.join([p for p in sys.path if p])
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0 and "OK" in out.stdout, out.stderr[-3000:]


# --------------------------------------------------------------------------------------
# Eager calls
# --------------------------------------------------------------------------------------


def _maps():
    with open("/proc/self/maps") as f:
        return sum(1 for _ in f)


@pytest.mark.skipif(not os.path.exists("/proc/self/maps"), reason="needs /proc")
def test_eager_calls_compile_once_and_run_in_constant_memory():
    """Repeated eager calls (and eager gradients) with the same shapes and options reuse
    one compiled program: no compilation and no new memory maps after the first call."""
    compiles = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(event)

    jax.monitoring.register_event_duration_secs_listener(listener)
    src, dst, _ = problems(5, b=1)
    src, dst = src[0], dst[0]

    def calls():
        rigid(src, dst).quat.block_until_ready()
        jax.grad(lambda d: fit_rotation(src, d).rms)(dst).block_until_ready()
        kabsch(src, dst).block_until_ready()
        fit_is_degenerate(src, dst).block_until_ready()

    try:
        calls()
        calls()
        n_compiles, maps = len(compiles), _maps()
        for _ in range(30):
            calls()
        assert len(compiles) == n_compiles, f"{len(compiles) - n_compiles} recompilations"
        # the leak was ~150 maps per call; allow the allocator a few
        assert _maps() - maps < 10, _maps() - maps
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


# --------------------------------------------------------------------------------------
# What `converged` promises
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(("loss", "tol"), [("cauchy", 1e-14), ("huber", 1e-16)])
def test_converged_means_the_tolerances_are_met(loss, tol):
    """Robust fits with outliers, solved from the true rotation and from a perturbed start
    (one compiled single-problem program for both): where both report `converged`, the
    solutions agree to the tolerance asked for (plus rounding). A tolerance below
    rounding (1e-16) is reported as not met (`tolerance_not_met`), never as a plausible
    success; no other failure occurs."""
    src, dst, rot = problems(6, noise=0.01)
    rng = np.random.default_rng(7)
    dst[:, :6] = rng.uniform(-2, 2, size=(B, 6, 3))  # 20% outliers
    start = Rotation.from_matrix(rot) * Rotation.from_rotvec(0.05 * rng.normal(size=(B, 3)))
    start = start.as_matrix()
    w = rng.uniform(0.5, 2.0, size=(B, N))
    w[:, 10:12] = 0.0  # zero weights are ignored (and keep the Jacobian finite)
    opts = dict(loss=loss, loss_scale=0.05, with_translation=True, with_scale=True)

    def fits(init):
        out = [
            fit_rotation(src[i], dst[i], weights=w[i], init=init[i], rtol=tol, atol=tol, **opts)
            for i in range(B)
        ]
        return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *out)

    a, b = fits(rot), fits(start)
    ok = (FitStatus.successful, FitStatus.tolerance_not_met)
    for res in (a, b):
        ours = np.zeros(B, bool)
        for item in ok:
            ours |= np.asarray(res.status == item)
        assert np.all(ours)
    conv = np.asarray(a.converged & b.converged)
    assert conv.sum() >= B // 4
    diff = angle_err(a.matrix, b.matrix)[conv]
    assert np.all(diff <= 10 * tol + 2e-15), diff.max()
    t_diff = np.abs(np64(a.translation) - np64(b.translation)).max(-1)[conv]
    assert np.all(t_diff <= 10 * tol + 4e-15), t_diff.max()
    assert np.all(np.asarray(a.converged) == np.asarray(a.status == FitStatus.successful))
    assert_rotation_matrices(a.matrix, 1e-12)
