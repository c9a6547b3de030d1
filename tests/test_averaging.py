"""`jaxrot.average_rotations`: the chordal mean against `Rotation.mean` and SciPy, the
properties that separate the four methods (optimality of the geodesic mean, the median's
and the robust mean's indifference to outliers), weights, left-invariance, implicit
derivatives against finite differences and the unrolled iteration (jacfwd, jacrev,
float32), batches under jit and vmap, float32 and bad values.

Two compiled programs (values, derivatives) check every method at once: each compile
costs seconds on this suite's machines."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciPyRotation

import jaxrot
from jaxrot import Rotation
from jaxrot._fitting._averaging import average_quats, residuals

from .helpers import assert_close, fast_jit

METHODS = ("chordal", "geodesic", "median", "robust")
ITERATIVE = METHODS[1:]
TRUTH = np.array([0.3, -0.2, 1.0])


def _cluster(n, spread, seed, center=TRUTH):
    """`n` quaternions (wxyz) at `center * exp(noise)`, per-axis noise `spread` rad."""
    rng = np.random.default_rng(seed)
    c = SciPyRotation.from_rotvec(center)
    q = (c * SciPyRotation.from_rotvec(rng.normal(size=(n, 3)) * spread)).as_quat()
    return np.roll(q, 1, axis=-1)


def _rot(q):
    return Rotation.from_quat(q, scalar_first=True)


def _scipy(q):
    return SciPyRotation.from_quat(np.roll(q, -1, axis=-1))


def _angle(a, b):
    """Geodesic distance between wxyz quaternions (NumPy)."""
    d = np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1))
    return 2 * np.arccos(np.clip(d, 0, 1))


# --------------------------------------------------------------------------------------
# Values: one program, every method on a (6, 40) batch of problems
# --------------------------------------------------------------------------------------

TIGHT, SPREAD = _cluster(40, 0.01, 2), _cluster(40, 0.6, 3)
WIDE = _cluster(40, 1.0, 4)
# 30 samples within ~0.05 rad of the truth and 10 outliers about 2.5 rad away from it.
INLIERS = _cluster(30, 0.015, 5)
OUTLIERS = _cluster(10, 0.2, 6, center=TRUTH + np.array([2.0, 1.0, -1.0]))
OUT = np.concatenate([INLIERS, OUTLIERS])
G = np.roll(SciPyRotation.from_rotvec([1.0, -2.0, 0.5]).as_quat(), 1)
W = np.random.default_rng(7).uniform(0.2, 1.5, 40)
# Chordal against SciPy: 12 samples with weights.
CHORDAL_Q = _cluster(12, 0.7, 0)
CHORDAL_W = np.random.default_rng(1).uniform(0.1, 2.0, 12)
# Broadcasting: (N,) weights over a (2, N) batch.
TWO = np.stack([_cluster(4, 0.1, 0), _cluster(4, 0.5, 1)])
TWO_W = np.array([1.0, 2.0, 0.5, 1.0])

PROBLEMS = ("tight", "spread", "wide_w", "out", "zero_w", "left")


def _value_problems():
    one = np.ones(40)
    left = np.roll((SciPyRotation.from_quat(np.roll(G, -1)) * _scipy(SPREAD)).as_quat(), 1, -1)
    q = np.stack([TIGHT, SPREAD, WIDE, OUT, OUT, left])
    zero_w = np.concatenate([np.ones(30), np.zeros(10)])
    return q, np.stack([one, one, W, one, zero_w, one])


@fast_jit
def _value_program(q, w):
    res = {}
    for m in METHODS:
        avg = lambda q, w, m=m: jaxrot.average_rotations(_rot(q), w, method=m).wxyz  # noqa: E731
        res[m] = dict(zip(PROBLEMS, avg(q, w), strict=True))
        res[m]["inl"] = avg(INLIERS, None)
    for name, qi, wi in (("spread", SPREAD, np.ones(40)), ("wide_w", WIDE, W)):
        x = res["geodesic"][name]
        res["geodesic"]["opt_" + name] = jnp.sum(wi[:, None] * residuals(x, jnp.asarray(qi)), 0)
    res["chordal_w"] = jaxrot.average_rotations(_rot(CHORDAL_Q), CHORDAL_W).wxyz
    res["rotation_mean_w"] = _rot(CHORDAL_Q).mean(CHORDAL_W).wxyz
    res["two"] = jaxrot.average_rotations(_rot(TWO), TWO_W).wxyz
    res["two_1"] = jaxrot.average_rotations(_rot(TWO[1]), TWO_W).wxyz
    res["two_flat"] = jaxrot.average_rotations(_rot(TWO.reshape(-1, 4))).wxyz
    res["two_mean"] = _rot(TWO).mean().wxyz
    return res


@pytest.fixture(scope="module")
def props():
    return jax.tree_util.tree_map(np.asarray, _value_program(*_value_problems()))


def test_chordal_is_rotation_mean_and_scipy_mean(props):
    got = props["chordal_w"]
    assert_close(got, props["rotation_mean_w"], 1e-14)
    ref = SciPyRotation.from_quat(np.roll(CHORDAL_Q, -1, axis=-1)).mean(CHORDAL_W).as_quat()
    assert _angle(got, np.roll(ref, 1)) < 1e-7  # arccos of a dot product: ~1e-8 resolution
    assert_close(np.abs(np.sum(got * np.roll(ref, 1))), 1.0, 1e-14)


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


def test_broadcast_weights_and_flattened_batches(props):
    # (N,) weights broadcast over a (2, N) batch; a flattened batch is one problem.
    assert props["two"].shape == (2, 4)
    assert_close(props["two"][1], props["two_1"], 1e-14)
    assert_close(props["two_flat"], props["two_mean"], 1e-14)


def test_structural_errors():
    # Shape and option errors are raised while tracing: eval_shape traces, compiles nothing.
    def raises(match, *args, **kwargs):
        with pytest.raises(ValueError, match=match):
            jax.eval_shape(lambda: jaxrot.average_rotations(*args, **kwargs))

    r = jax.eval_shape(lambda: _rot(_cluster(4, 0.1, 0)))
    r = Rotation._new(jnp.zeros(r.wxyz.shape))
    raises("average_rotations.*empty", r[:0])
    raises("average_rotations.*N >= 1", r[0])
    raises("average_rotations.*weights", r, np.ones(3))
    raises("average_rotations.*method", r, method="mean")


# --------------------------------------------------------------------------------------
# Derivatives: one program, implicit (jacfwd, jacrev, float32) and unrolled
# --------------------------------------------------------------------------------------

# Problems 0-1: six distinct samples; 2-3: the first three coincide (the median sits on
# them, d_i = 0 for three samples at once); 4: all at the identity (d_i = 0 for all);
# 5: a cluster around a half-turn. Bad values: 6 a negative weight, 7 a NaN sample,
# 8 all weights zero.
_Q6 = _cluster(6, 0.3, 8)
_DUP = np.concatenate([_Q6[:1], _Q6[:1], _Q6[:1], _Q6[3:]])
_NAN = _Q6.copy()
_NAN[0] = np.nan
DERIV_Q = np.stack(
    [
        _Q6,
        _Q6,
        _DUP,
        _DUP,
        np.tile([1.0, 0.0, 0.0, 0.0], (6, 1)),
        _cluster(6, 0.3, 12, center=np.array([np.pi, 0.0, 0.0])),
        _Q6,
        _NAN,
        _Q6,
    ]
)
GOOD = 6
_RNG = np.random.default_rng(10)
W6 = _RNG.uniform(0.5, 1.5, 6)
DERIV_W = np.tile(W6, (9, 1))
DERIV_W[6, 2] = -1.0
DERIV_W[8] = 0.0
# Perturbations of the samples q_i + t q_i [0, u_i] and of the weights. The samples go
# in as they are (`Rotation._new`, no normalisation: fewer ops to compile); the means
# do not depend on |q_i|, and the perturbation is tangent to the unit sphere anyway. Where
# samples coincide they move together (the mean of separating coincident samples is not
# differentiable: the median sits on them).
_U = _RNG.normal(size=(9, 6, 3))
_U[2:4, 1:3] = _U[2:4, :1]
_U[4, :] = _U[4, :1]
DIR_Q = np.concatenate([0 * _U[..., :1], _U], -1)
DIR_Q = np.stack(  # q [0, u] (NumPy Hamilton product)
    [
        DERIV_Q[..., 0] * DIR_Q[..., 0] - np.sum(DERIV_Q[..., 1:] * DIR_Q[..., 1:], -1),
        *np.moveaxis(
            DERIV_Q[..., :1] * DIR_Q[..., 1:] + np.cross(DERIV_Q[..., 1:], DIR_Q[..., 1:]),
            -1,
            0,
        ),
    ],
    -1,
)
DIR_W = _RNG.normal(size=(9, 6))
H = 1e-6
UNROLLED_STEPS = 200


@fast_jit
def _derivative_program(q0, w0, dq, dw):
    # Per method four transformations, each over every problem at once (tracing and
    # compiling them is what costs here): jacfwd of the batched call, on the batch
    # (q0, q0 + h dq, q0 - h dq) that also gives the central differences; jacrev of the
    # call vmapped over the problems (the vmap check); a float32 jvp; the jvp of the
    # unrolled steps. The Jacobians are block-diagonal over the problems.
    q3 = jnp.concatenate([q0, q0 + H * dq, q0 - H * dq])
    w3 = jnp.concatenate([w0, w0 + H * dw, w0 - H * dw])
    p = len(q0)
    res = {}
    for m in ITERATIVE:

        def mean(q, w, m=m):
            x = jaxrot.average_rotations(Rotation._new(q), w, method=m).wxyz
            return x, x

        def unrolled(q, w, m=m):
            return jax.vmap(lambda q, w: average_quats(q, w, m, UNROLLED_STEPS, implicit=False))(
                q, w
            )

        def mapped(q, w, m=m):
            # The public function under vmap, one problem at a time.
            x = jax.vmap(lambda q, w: mean(q, w)[0])(q, w)
            return x, x

        fwd, vals = jax.jacfwd(mean, (0, 1), has_aux=True)(q3, w3)
        rev, vmapped = jax.jacrev(mapped, (0, 1), has_aux=True)(q0, w0)
        f32 = (q0.astype(jnp.float32), w0.astype(jnp.float32))
        val32, along32 = jax.jvp(
            lambda q, w: mean(q, w)[0], f32, (dq.astype(f32[0].dtype), dw.astype(f32[1].dtype))
        )
        res[m] = {
            "fwd": (fwd[0][:p, :, :p], fwd[1][:p, :, :p]),
            "fd": (vals[p : 2 * p] - vals[2 * p :]) / (2 * H),
            "rev": rev,
            "vmap": vmapped,
            "val": vals[:p],
            "val32": val32,
            "along32": along32,
            "unrolled": jax.jvp(unrolled, (q0, w0), (dq, dw))[1],
        }
    return res


def _blocks(jac):
    """The diagonal blocks (P, 4, N, 4) and (P, 4, N) of Jacobians over a batch of P."""
    p = np.arange(jac[0].shape[0])
    return jac[0][p, :, p], jac[1][p, :, p]


@pytest.fixture(scope="module")
def derivs():
    out = jax.device_get(_derivative_program(DERIV_Q, DERIV_W, DIR_Q, DIR_W))
    for d in out.values():
        d["fwd"], d["rev"] = _blocks(d["fwd"]), _blocks(d["rev"])
        d["along"] = _along(d["fwd"], DIR_Q, DIR_W)
    return out


def _along(jac, dq, dw):
    """The Jacobians (P, 4, N, 4) and (P, 4, N) applied to the directions (dq, dw)."""
    return np.einsum("pink,pnk->pi", jac[0], dq) + np.einsum("pin,pn->pi", jac[1], dw)


def test_implicit_derivatives_match_finite_differences(derivs):
    for m in ITERATIVE:
        d = derivs[m]
        for j in (*d["fwd"], *d["rev"]):
            assert np.all(np.isfinite(j[:GOOD])), m
        # Measured: 5e-10 (geodesic, median); robust 3e-7, its problems 2-3 short of
        # their fixed point after the default 30 + 30 steps.
        assert_close(d["along"][:GOOD], d["fd"][:GOOD], 1e-6, m)


def test_jacfwd_and_jacrev_agree(derivs):
    for m in ITERATIVE:
        for fwd, rev in zip(derivs[m]["fwd"], derivs[m]["rev"], strict=True):
            assert_close(fwd[:GOOD], rev[:GOOD], 1e-9, m)


def test_implicit_derivatives_are_the_limit_of_the_unrolled_ones(derivs):
    # The derivative (forward mode through the loop) of 200 unrolled steps, along the
    # directions of the central differences. The robust mean's default steps (30 L1,
    # then 30 IRLS) bring its problems 2-3 to 3e-8 of their fixed point.
    for m in ITERATIVE:
        assert_close(derivs[m]["along"][:GOOD], derivs[m]["unrolled"][:GOOD], 1e-7, m)


def test_median_on_coincident_samples_follows_them(derivs):
    # Problems 2-3: the median sits on samples 0-2, and stays there for small moves of
    # the others and of the weights; it moves with the three (their mean tangent).
    jq, jw = derivs["median"]["fwd"]
    assert np.abs(jq[2:4, :, 3:]).max() < 1e-12 and np.abs(jw[2:4]).max() < 1e-12
    # Each of the three in proportion to its weight (the weighted mean of their tangents).
    per_weight = jq[2:4, :, :3] / W6[:3, None]
    assert_close(per_weight, np.broadcast_to(per_weight[:, :, :1], per_weight.shape), 1e-12)
    assert np.abs(per_weight).max() > 0.1


def test_float32_values_and_derivatives(derivs):
    for m in ITERATIVE:
        d = derivs[m]
        assert d["val32"].dtype == np.float32 and d["along32"].dtype == np.float32, m
        assert_close(d["val32"][:GOOD], d["val"][:GOOD], 1e-5, m)
        assert np.all(np.isfinite(d["along32"][:GOOD])), m
        # Measured: 3e-7 at most (the directional derivatives are of order 1).
        assert_close(d["along32"][:GOOD], d["along"][:GOOD], 1e-5, m)


def test_batches_vmap_and_bad_values(derivs):
    # A (9, 6) batch against the public function vmapped over it, one problem at a time.
    for m in ITERATIVE:
        batched, mapped = derivs[m]["val"], derivs[m]["vmap"]
        assert batched.shape == (len(DERIV_Q), 4), m
        assert_close(batched[:GOOD], mapped[:GOOD], 1e-12, m)
        assert np.all(np.isfinite(batched[:GOOD])), m
        assert np.all(np.isnan(batched[GOOD:])) and np.all(np.isnan(mapped[GOOD:])), m
