"""`jaxrot.average_rotations`: the chordal mean against `Rotation.mean` and SciPy, the
properties that separate the four methods (optimality of the geodesic mean, the median's
and the robust mean's indifference to outliers), weights, left-invariance, gradients
against finite differences, batches under jit and vmap, float32 and bad values."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciPyRotation

import jaxrot
from jaxrot import Rotation
from jaxrot._fitting._averaging import residuals

from .helpers import assert_close, fast_jit

METHODS = ("chordal", "geodesic", "median", "robust")
TRUTH = np.array([0.3, -0.2, 1.0])


def _cluster(n, spread, seed, center=TRUTH):
    """`n` quaternions (wxyz) at `center * exp(noise)`, per-axis noise `spread` rad."""
    rng = np.random.default_rng(seed)
    c = SciPyRotation.from_rotvec(center)
    q = (c * SciPyRotation.from_rotvec(rng.normal(size=(n, 3)) * spread)).as_quat()
    return np.roll(q, 1, axis=-1)


def _rot(q):
    return Rotation.from_quat(q, scalar_first=True)


def _angle(a, b):
    """Geodesic distance between wxyz quaternions (NumPy)."""
    d = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2 * np.arccos(np.clip(d, 0, 1))


def test_chordal_is_rotation_mean_and_scipy_mean():
    q = _cluster(12, 0.7, 0)
    w = np.random.default_rng(1).uniform(0.1, 2.0, 12)
    got = jaxrot.average_rotations(_rot(q), w).wxyz
    assert_close(got, _rot(q).mean(w).wxyz, 1e-14)
    ref = SciPyRotation.from_quat(np.roll(q, -1, axis=-1)).mean(w).as_quat()
    assert _angle(got, np.roll(ref, 1)) < 1e-7  # arccos of a dot product: ~1e-8 resolution
    assert_close(np.abs(np.sum(np.asarray(got) * np.roll(ref, 1))), 1.0, 1e-14)


# One program: every method on a tight, a spread and an outlier set, the zero-weight and
# left-invariance checks, and the optimality residual of the geodesic mean.
TIGHT, SPREAD = _cluster(40, 0.01, 2), _cluster(40, 0.6, 3)
WIDE = _cluster(40, 1.0, 4)
# 30 samples within ~0.05 rad of the truth and 10 outliers about 2.5 rad away from it.
INLIERS = _cluster(30, 0.015, 5)
OUTLIERS = _cluster(10, 0.2, 6, center=TRUTH + np.array([2.0, 1.0, -1.0]))
OUT = np.concatenate([INLIERS, OUTLIERS])
G = np.roll(SciPyRotation.from_rotvec([1.0, -2.0, 0.5]).as_quat(), 1)
W = np.random.default_rng(7).uniform(0.2, 1.5, 40)


PROBLEMS = ("tight", "spread", "wide_w", "out", "zero_w", "left")


@fast_jit
def _property_program():
    # The N = 40 problems as one (6, 40) batch per method; the inliers alone (N = 30).
    q = jnp.stack([TIGHT, SPREAD, WIDE, OUT, OUT, jaxrot.quat_multiply(G, SPREAD)])
    one = jnp.ones(40)
    w = jnp.stack([one, one, W, one, jnp.concatenate([jnp.ones(30), jnp.zeros(10)]), one])
    res = {}
    for m in METHODS:
        x = jaxrot.average_rotations(_rot(q), w, method=m).wxyz
        res[m] = dict(zip(PROBLEMS, x, strict=True))
        res[m]["inl"] = jaxrot.average_rotations(_rot(INLIERS), method=m).wxyz
    for name, qi, wi in (("spread", SPREAD, one), ("wide_w", WIDE, W)):
        x = res["geodesic"][name]
        res["geodesic"]["opt_" + name] = jnp.sum(wi[:, None] * residuals(x, jnp.asarray(qi)), 0)
    return res


@pytest.fixture(scope="module")
def props():
    return jax.tree_util.tree_map(np.asarray, _property_program())


def test_geodesic_mean_is_stationary(props):
    # sum_i w_i log(x^-1 r_i) = 0 at the Karcher mean (spreads 0.6 and 1 rad per axis).
    assert np.abs(props["geodesic"]["opt_spread"]).max() < 1e-10
    assert np.abs(props["geodesic"]["opt_wide_w"]).max() < 1e-10


def test_chordal_and_geodesic_agree_when_tight_differ_when_spread(props):
    c, g = props["chordal"], props["geodesic"]
    # Measured: 5.9e-8 rad apart for 0.01 rad of spread, 0.05 rad for 0.6 rad.
    assert _angle(c["tight"], g["tight"]) < 1e-6
    assert _angle(c["spread"], g["spread"]) > 1e-2


def test_median_and_robust_ignore_outliers(props):
    truth = np.roll(SciPyRotation.from_rotvec(TRUTH).as_quat(), 1)
    err = {m: _angle(props[m]["out"], truth) for m in METHODS}
    assert err["median"] < 0.02 and err["robust"] < 0.02, err
    # Measured: median 0.0076, robust 0.0074, chordal 0.29, geodesic 0.57 rad.
    assert err["chordal"] > 0.2 and err["geodesic"] > 0.3, err
    # The robust mean is the inliers' own mean, up to their small weight changes.
    assert _angle(props["robust"]["out"], props["geodesic"]["inl"]) < 0.01


def test_zero_weight_removes_a_sample_and_left_invariance(props):
    g = SciPyRotation.from_quat(np.roll(G, -1))
    for m in METHODS:
        assert _angle(props[m]["zero_w"], props[m]["inl"]) < 1e-7, m
        moved = np.roll((g * SciPyRotation.from_quat(np.roll(props[m]["spread"], -1))).as_quat(), 1)
        assert _angle(props[m]["left"], moved) < 1e-7, m


def _grad_program(method, q0, w0, dirs):
    """Reverse-mode (grad) and forward-mode (jvp) derivatives of a scalar of the mean with
    respect to tangent perturbations of the samples and to the weights, against central
    differences along `dirs`; vmapped over the problems of `q0` `(P, N, 4)`."""
    c = jnp.array([0.3, -0.7, 0.5])

    def f(q0, d, w):
        q = jaxrot.quat_multiply(q0, jaxrot.rotvec_to_quat(d))
        x = jaxrot.average_rotations(_rot(q), w, method=method)
        return jnp.dot(c, x.as_rotvec())

    def one(q0, u, v):
        d0 = jnp.zeros(q0.shape[:-1] + (3,))
        gd, gw = jax.grad(f, argnums=(1, 2))(q0, d0, w0)
        rev = jnp.sum(gd * u) + jnp.sum(gw * v)
        # One forward-mode program gives the jvp at 0 and the values at +-h (the central
        # difference): jvp at t * (u, v) for t = 0, h, -h.
        h = 1e-6
        vals, tans = jax.vmap(
            lambda t: jax.jvp(lambda d, w: f(q0, d, w), (t * u, w0 + t * v), (u, v))
        )(jnp.array([0.0, h, -h]))
        return rev, tans[0], (vals[1] - vals[2]) / (2 * h)

    return jax.vmap(one)(q0, *dirs)


def test_gradients_match_finite_differences():
    # Problems 0-1: six distinct samples; 2-3: the first three coincide (the median sits
    # on them, d_i = 0 for three samples at once); 4: all at the identity (d_i = 0 for
    # all); 5: a cluster around a half-turn. Derivatives must be finite everywhere.
    q = _cluster(6, 0.3, 8)
    dup = np.concatenate([q[:1], q[:1], q[:1], q[3:]])
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (6, 1))
    half = _cluster(6, 0.3, 12, center=np.array([np.pi, 0.0, 0.0]))
    rng = np.random.default_rng(10)
    P = 6
    q0 = jnp.asarray(np.stack([q, q, dup, dup, ident, half]))
    w0 = jnp.asarray(rng.uniform(0.5, 1.5, 6))
    dirs = (jnp.asarray(rng.normal(size=(P, 6, 3))), jnp.asarray(rng.normal(size=(P, 6))))
    # The chordal mean is quat_mean: test_gradients::test_quat_mean_gradients.
    iterative = METHODS[1:]
    prog = fast_jit(lambda: [_grad_program(m, q0, w0, dirs) for m in iterative])
    for m, (rev, fwd, fd) in zip(iterative, jax.device_get(prog()), strict=True):
        assert np.all(np.isfinite(rev)) and np.all(np.isfinite(fwd)), m
        assert_close(rev, fwd, 1e-9, m)
        assert_close(rev[[0, 1, 5]], fd[[0, 1, 5]], 1e-6, m)


def test_batches_vmap_float32_and_bad_values():
    # Rows 0-2: good problems; 3: a negative weight; 4: a NaN sample; 5: all weights 0.
    q = np.stack([_cluster(8, 0.4, s) for s in range(6)])  # (B, N) = (6, 8)
    w = np.random.default_rng(11).uniform(0.5, 1.5, (6, 8))
    w[3, 2] = -1.0
    q[4, 0] = np.nan
    w[5] = 0.0

    @fast_jit
    def program(q, w):
        out = {}
        for m in METHODS:
            avg = lambda q, w, m=m: jaxrot.average_rotations(_rot(q), w, method=m).wxyz  # noqa: E731
            out[m] = (
                avg(q, w),
                jax.vmap(avg)(q[:3], w[:3]),
                avg(q[:3].astype(jnp.float32), w[:3].astype(jnp.float32)),
            )
        return out

    for m, (batched, mapped, f32) in program(q, w).items():
        batched = np.asarray(batched)
        assert batched.shape == (6, 4) and f32.dtype == jnp.float32, m
        assert_close(batched[:3], mapped, 1e-12, m)
        assert_close(f32, batched[:3], 1e-5, m)
        assert np.all(np.isfinite(batched[:3])) and np.all(np.isnan(batched[3:])), m


def test_structural_errors_and_broadcast_weights():
    r = _rot(_cluster(4, 0.1, 0))
    # (N,) weights broadcast over a (2, N) batch; a flattened batch is one problem.
    two = np.stack([_cluster(4, 0.1, 0), _cluster(4, 0.5, 1)])
    w = np.array([1.0, 2.0, 0.5, 1.0])
    got = jaxrot.average_rotations(_rot(two), w).wxyz
    assert got.shape == (2, 4)
    assert_close(got[1], jaxrot.average_rotations(_rot(two[1]), w).wxyz, 1e-14)
    flat = Rotation.from_quat(_rot(two).as_quat().reshape(-1, 4))
    assert_close(jaxrot.average_rotations(flat).wxyz, _rot(two).mean().wxyz, 1e-14)
    with pytest.raises(ValueError, match="average_rotations.*empty"):
        jaxrot.average_rotations(r[:0])
    with pytest.raises(ValueError, match="average_rotations.*N >= 1"):
        jaxrot.average_rotations(r[0])
    with pytest.raises(ValueError, match="average_rotations.*weights"):
        jaxrot.average_rotations(r, np.ones(3))
    with pytest.raises(ValueError, match="average_rotations.*method"):
        jaxrot.average_rotations(r, method="mean")
