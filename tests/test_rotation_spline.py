"""`jaxrot.RotationSpline` (src/jaxrot/_objects/_spline.py, src/jaxrot/_lie/_spline.py):
agreement with SciPy 1.17's `RotationSpline` in float64 (coefficients, rotations, angular
rates and accelerations at key, interior and extrapolated times; float32 within its
rounding), the identities (keys reproduced, C2 at the interior keys from both sides, two
keys are `Slerp`), jit/vmap/grad in the key rotations and all times (finite through equal
consecutive keys), pytrees, the bad-value rule and the structural errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciPyRotation
from scipy.spatial.transform import RotationSpline as SciPySpline

from jaxrot import Rotation, RotationSpline, Slerp

from .helpers import assert_close, assert_quat_canonical, fast_jit, without_hook

KEY_TIMES = np.array([0.0, 0.7, 1.0, 2.5, 4.0, 4.6, 6.0])
# Key times, interior and end-of-range times, and times outside the range (extrapolated).
QUERY = np.concatenate([KEY_TIMES, [0.1, 0.35, 0.85, 1.7, 3.99, 5.2, 6.0 - 1e-12, -0.5, 6.8]])
H = 1e-6  # the step to either side of a key for the continuity checks


def _keys(seed=0):
    """Scalar-last key quaternions, with two equal consecutive keys (a piece of rotation
    vector 0) and a piece of almost half a turn."""
    q = np.random.default_rng(seed).normal(size=(len(KEY_TIMES), 4))
    q[3] = q[2]
    turn = SciPyRotation.from_rotvec([0.3, -0.2, np.pi - 0.05] / np.linalg.norm([0.3, -0.2, 1.0]))
    q[5] = (SciPyRotation.from_quat(q[4]) * turn).as_quat()
    return q


def _mild_keys(seed=0):
    """Keys less than 0.8 rad apart, where SciPy's 10 sweeps converge: on `_keys`, whose
    pieces turn by up to 2.9 rad, they do not, and SciPy's spline (so jaxrot's) has small
    jumps in the acceleration at the keys next to the longest pieces."""
    steps = np.random.default_rng(seed).uniform(-0.45, 0.45, size=(len(KEY_TIMES), 3))
    r = SciPyRotation.from_rotvec(steps[0])
    out = [r]
    for v in steps[1:]:
        out.append(out[-1] * SciPyRotation.from_rotvec(v))
    return SciPyRotation.concatenate(out).as_quat()


def test_agrees_with_scipy_and_identities():
    qs = np.stack([_keys(), _mild_keys()])
    interior = KEY_TIMES[1:-1]
    n, m = len(interior), len(QUERY)
    # Steps of H and 100 H to either side of the interior keys, after the queries.
    steps = np.concatenate([-H + interior, H + interior, -100 * H + interior, 100 * H + interior])
    times = np.concatenate([QUERY, steps])

    def one(q, key_times, times):
        s = RotationSpline(key_times, Rotation.from_quat(q))
        two = RotationSpline(key_times[:2], Rotation.from_quat(q[:2]))
        return {
            "coeffs": s.coeffs,
            "times": s.times,
            "keys": Rotation.from_quat(q).as_quat(),
            "out": (s(times).as_quat(), s(times, 1), s(times, 2)),
            "scalar": (s(times[8]).as_quat(), s(times[8], 2)),
            "two": (two(times[:m]).as_quat(), two(times[:m], 1), two(times[:m], 2)),
            "slerp": Slerp(key_times[:2], Rotation.from_quat(q[:2]))(times[:2]).as_quat(),
        }

    @fast_jit
    def run(qs, key_times, times, qs32, key_times32, times32):
        # Both key sets in one program (vmap), and again in float32.
        return (
            jax.vmap(one, in_axes=(0, None, None))(qs, key_times, times),
            jax.vmap(one, in_axes=(0, None, None))(qs32, key_times32, times32),
        )

    args = (qs, KEY_TIMES, times)
    outs = jax.device_get(
        run(*map(jnp.asarray, args), *(jnp.asarray(x, jnp.float32) for x in args))
    )
    for b, q in enumerate(qs):
        out, out32 = jax.tree_util.tree_map(lambda x, b=b: x[b], outs)
        ref = SciPySpline(KEY_TIMES, SciPyRotation.from_quat(q))
        sp = [ref(QUERY).as_matrix(), ref(QUERY, 1), ref(QUERY, 2)]
        scale = [1.0 + np.abs(v).max() for v in sp]
        c = ref.interpolator.c
        assert_close(out["coeffs"], c, 1e-10 * np.abs(c).max(), f"{b}: coefficients vs PPoly's")
        assert_close(out["times"], KEY_TIMES, 0.0, "times")
        quat, rate, accel = (x[:m] for x in out["out"])
        assert_close(Rotation.from_quat(quat).as_matrix(), sp[0], 1e-10, f"{b}: rotations")
        assert_close(rate, sp[1], 1e-10 * scale[1], f"{b}: rates vs SciPy")
        assert_close(accel, sp[2], 1e-10 * scale[2], f"{b}: accelerations vs SciPy")
        assert_quat_canonical(quat[:, [3, 0, 1, 2]])
        # float32: the same spline within float32 rounding.
        R32 = Rotation.from_quat(out32["out"][0][:m].astype(np.float64)).as_matrix()
        assert_close(R32, sp[0], 1e-4, f"{b}: float32 rotations")
        assert_close(out32["out"][1][:m], sp[1], 1e-4 * scale[1], f"{b}: float32 rates")
        assert_close(out32["out"][2][:m], sp[2], 1e-4 * scale[2], f"{b}: float32 accelerations")
        assert out32["out"][2].dtype == np.float32
        # A scalar time gives a single rotation and (3,) vectors.
        assert [x.shape for x in out["scalar"]] == [(4,), (3,)]
        assert_close(out["scalar"][0], quat[8], 0.0, "scalar time")
        assert_close(out["scalar"][1], accel[8], 0.0, "scalar time, order 2")
        # The spline passes through the keys (the first 7 queries), the last one included.
        assert_close(quat[:7], out["keys"], 1e-12, f"{b}: keys reproduced")
        # Two keys: SciPy's constant-rate piece, Slerp's rotation, constant rate, no
        # acceleration.
        sp2 = SciPySpline(KEY_TIMES[:2], SciPyRotation.from_quat(q[:2]))
        R2 = Rotation.from_quat(out["two"][0]).as_matrix()
        assert_close(R2, sp2(QUERY).as_matrix(), 1e-12, "two keys vs SciPy")
        assert_close(out["two"][0][:2], out["slerp"], 1e-12, "two keys == Slerp")
        assert_close(out["two"][1], np.broadcast_to(out["two"][1][0], (m, 3)), 1e-12, "rate")
        assert_close(out["two"][2], np.zeros((m, 3)), 1e-12, "two keys: no acceleration")
        if b == 0:
            continue
        # C2 at the interior keys (where the sweeps converge), measured from both sides:
        # the gap between the two sides of each key shrinks with the step (about 100
        # times from 100 H to H), where a jump would not; the rotations and the rates are
        # smooth there too (the value at the key is the mean of the two sides).
        for k in range(3):
            v = out["out"][k][m:].reshape(4, n, -1)
            gap, wide = np.abs(v[1] - v[0]).max(axis=-1), np.abs(v[3] - v[2]).max(axis=-1)
            assert np.all(gap <= 0.02 * wide + 1e-9 * scale[k]) and np.all(wide > 0), (k, gap)
            if k < 2:
                mid = out["out"][k][1 : n + 1]
                assert_close(0.5 * (v[0] + v[1]), mid, 1e-9 * scale[k], f"output {k}: mean")


def test_gradients_in_keys_and_times_are_finite_and_match_fd():
    """grad of rotations, rates and accelerations in the key quaternions, key times and
    query times agrees with central differences, through equal consecutive keys."""
    q = _keys(1)
    query = np.array([0.1, 0.35, 0.85, 1.7, 3.2, 3.99, 5.2, 5.9, -0.3])
    rng = np.random.default_rng(2)
    w = [rng.normal(size=(len(query), k)) for k in (4, 3, 3)]

    def loss(q, key_times, query):
        s = RotationSpline(key_times, Rotation.from_quat(q))
        return (
            jnp.sum(w[0] * s(query).as_quat())
            + jnp.sum(w[1] * s(query, 1))
            + 0.1 * jnp.sum(w[2] * s(query, 2))
        )

    args = (jnp.asarray(q), jnp.asarray(KEY_TIMES), jnp.asarray(query))
    grad = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))
    grads = grad(*args)
    f = jax.jit(loss)
    eps = 1e-6
    for k, g in enumerate(grads):
        g = np.asarray(g)
        assert np.all(np.isfinite(g)), k
        x = np.asarray(args[k])
        fd = np.zeros_like(x)
        for idx in np.ndindex(x.shape):
            hi, lo = x.copy(), x.copy()
            hi[idx] += eps
            lo[idx] -= eps
            a_hi = tuple(jnp.asarray(hi) if j == k else a for j, a in enumerate(args))
            a_lo = tuple(jnp.asarray(lo) if j == k else a for j, a in enumerate(args))
            fd[idx] = (float(f(*a_hi)) - float(f(*a_lo))) / (2 * eps)
        assert_close(g, fd, 1e-5 * (1 + np.abs(fd).max()), f"argument {k}")
    # At the keys' own times too (where the piece changes) the gradient is finite.
    at_keys = grad(args[0], args[1], jnp.asarray(np.concatenate([KEY_TIMES, [0.5, 2.0]])))
    assert all(np.all(np.isfinite(np.asarray(g))) for g in at_keys)


def test_vmap_and_pytree():
    qs = np.stack([_keys(3), _mild_keys(4)])
    ts = np.stack([KEY_TIMES, 2.0 * KEY_TIMES])

    def one(q, t, query):
        s = RotationSpline(t, Rotation.from_quat(q))
        return s(query).as_quat(), s(query, 1), s(query, 2)

    @fast_jit
    def run(qs, ts, query):
        s = RotationSpline(ts[0], Rotation.from_quat(qs[0]))
        leaves, tree = jax.tree_util.tree_flatten(s)
        rebuilt = jax.tree_util.tree_unflatten(tree, leaves)
        return {
            "direct": s(query, 2),
            "rebuilt": rebuilt(query, 2),
            "mapped": jax.vmap(lambda t: s(t, 2))(query),
            "batched": jax.vmap(one, in_axes=(0, 0, None))(qs, ts, query),
        }

    out = jax.device_get(run(qs, ts, QUERY))
    assert_close(out["rebuilt"], out["direct"], 0.0, "tree_unflatten(tree_flatten(s))")
    assert_close(out["mapped"], out["direct"], 1e-12, "vmap over query times")
    assert_close(out["batched"][2][0], out["direct"], 1e-12, "vmap over splines")
    # Each spline of the batch is SciPy's spline of its keys and times.
    for b in range(2):
        ref = SciPySpline(ts[b], SciPyRotation.from_quat(qs[b]))
        R = Rotation.from_quat(out["batched"][0][b]).as_matrix()
        assert_close(R, ref(QUERY).as_matrix(), 1e-10, f"spline {b}: rotations")
        for k in (1, 2):
            sp = ref(QUERY, k)
            assert_close(out["batched"][k][b], sp, 1e-10 * (1 + np.abs(sp).max()), f"{b}, {k}")


def test_bad_values_raise_when_concrete_and_give_nan_when_traced():
    r = Rotation.from_quat(_keys(5))
    for t in ([0.0, 1.0, 1.0, 2.0, 3.0, 4.0, 5.0], [0.0, 2.0, 1.0, 3.0, 4.0, 5.0, 6.0]):
        with pytest.raises(ValueError, match="RotationSpline: Values in `times` must be in a"):
            RotationSpline(t, r)

    @fast_jit
    def traced(tt, query):
        s = RotationSpline(tt, r)
        return s.times, s(query).as_quat(), s(query, 1), s(query, 2)

    bad = traced(jnp.asarray([0.0, 2.0, 1.0, 3.0, 4.0, 5.0, 6.0]), jnp.array([0.5, 3.0]))
    assert all(np.all(np.isnan(np.asarray(x))) for x in bad)
    # A NaN query time gives NaN (SciPy raises on the zero quaternion it makes of it).
    _, *out = traced(jnp.asarray(KEY_TIMES), jnp.array([np.nan, 1.0]))
    assert all(np.all(np.isnan(x[0])) and np.all(np.isfinite(x[1])) for x in map(np.asarray, out))


def test_structural_errors():
    q = _keys(6)
    r = Rotation.from_quat(q)
    with pytest.raises(TypeError, match="rotations"):  # the annotation check, in the suite
        RotationSpline(KEY_TIMES, q)
    with pytest.raises(TypeError, match="RotationSpline: `rotations` must be a `Rotation`"):
        without_hook(RotationSpline.__init__)(object.__new__(RotationSpline), KEY_TIMES, q)
    with pytest.raises(ValueError, match="RotationSpline: `rotations` must be a sequence"):
        RotationSpline([0.0], Rotation.from_quat(q[0]))
    with pytest.raises(ValueError, match="must contain at least 2 rotations"):
        RotationSpline([0.0], Rotation.from_quat(q[:1]))
    with pytest.raises(ValueError, match=r"more than 1 leading dimension.*\(2, 2\)"):
        RotationSpline([0.0, 1.0], Rotation.from_quat(np.ones((2, 2, 4))))
    with pytest.raises(ValueError, match=r"`times` must be 1-dimensional \(got shape \(7, 1\)\)"):
        RotationSpline(KEY_TIMES[:, None], r)
    with pytest.raises(ValueError, match="got 7 rotations and 6 timestamps"):
        RotationSpline(KEY_TIMES[:6], r)
    s = fast_jit(RotationSpline)(KEY_TIMES, r)
    for order in (-1, 3, True):
        with pytest.raises(ValueError, match=r"RotationSpline.__call__: `order` must be 0, 1"):
            s(1.0, order)
    with pytest.raises(ValueError, match=r"at most 1-dimensional \(got shape \(2, 1\)\)"):
        s(np.ones((2, 1)))
