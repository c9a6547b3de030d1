"""`jaxrot.Slerp` (src/jaxrot/_objects/_slerp.py): agreement with SciPy 1.17's `Slerp` in
float64 and float32, its identities (keys reproduced, two keys are `quat_slerp`, constant
rate within a piece), jit/vmap/grad in the key rotations and all times (finite where
consecutive keys are equal or half a turn apart), pytrees and the bad-value rule."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciPyRotation
from scipy.spatial.transform import Slerp as SciPySlerp

import jaxrot
from jaxrot import Rotation, Slerp

from .helpers import assert_close, assert_quat_canonical, fast_jit, without_hook

KEY_TIMES = np.array([0.0, 0.7, 1.0, 2.5, 4.0])
# Key times, interior and mid-piece query times.
QUERY = np.concatenate([KEY_TIMES, [0.1, 0.35, 0.85, 1.7, 3.99, 4.0 - 1e-12]])


def _keys(seed=0):
    q = np.random.default_rng(seed).normal(size=(5, 4))
    # Consecutive keys equal (keys 2, 3) and half a turn apart (keys 3, 4): rotvec 0 and pi.
    q[3] = q[2]
    q[4] = np.asarray(jaxrot.quat_multiply(q[3] / np.linalg.norm(q[3]), [0.0, 0.0, 1.0, 0.0]))
    return q


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_agrees_with_scipy_and_identities(dtype):
    q = _keys()

    @fast_jit
    def run(q, key_times, query, t2):
        s = Slerp(key_times, Rotation.from_quat(q))
        two = Slerp(key_times[:2], Rotation.from_quat(q[:2]))
        return {
            "quat": s(query).as_quat(),
            "scalar": s(query[7]).as_quat(),
            "two": two(t2).as_quat(scalar_first=True),
            "times": s.times,
            "timedelta": s.timedelta,
            "rotvecs": s.rotvecs,
            "starts": s.rotations.as_quat(),
            "keys": Rotation.from_quat(q).as_quat(),
        }

    t2 = np.linspace(KEY_TIMES[0], KEY_TIMES[1], 7)
    out = jax.device_get(run(*(jnp.asarray(x, dtype) for x in (q, KEY_TIMES, QUERY, t2))))
    tol = 1e-12 if dtype == np.float64 else 2e-6
    ref = SciPySlerp(KEY_TIMES, SciPyRotation.from_quat(q))
    sp = ref(QUERY)
    # Same rotations (quaternions up to sign; jaxrot's are canonical, w >= 0).
    assert_close(Rotation.from_quat(out["quat"]).as_matrix(), sp.as_matrix(), 10 * tol, "vs SciPy")
    assert_quat_canonical(jaxrot.quat_from_xyzw(out["quat"]))
    assert out["scalar"].shape == (4,)
    assert_close(out["scalar"], out["quat"][7], 0.0, "scalar time is the single rotation")
    assert_close(out["times"], KEY_TIMES.astype(dtype), 0.0, "times in the keys' dtype")
    assert_close(out["timedelta"], np.diff(KEY_TIMES), tol, "timedelta")
    assert_close(out["rotvecs"], ref.rotvecs, 10 * tol, "rotvecs")
    assert_close(out["starts"], out["keys"][:-1], 0.0, "rotations are the starts")
    # Keys are reproduced at their times (the first five queries), the last one included.
    assert_close(out["quat"][:5], out["keys"], 10 * tol, "keys reproduced")
    # Two keys: quat_slerp between them.
    qa, qb = (jaxrot.quat_from_xyzw(q[i]) for i in (0, 1))  # from_quat is scalar last
    u = (t2 - KEY_TIMES[0]) / (KEY_TIMES[1] - KEY_TIMES[0])
    direct = jaxrot.quat_canonicalize(jaxrot.quat_slerp(qa, qb, u))
    assert_close(out["two"], direct, 10 * tol, "two keys == quat_slerp")
    # Constant rate within the piece [0, 0.7]: queries 0 (row 0), 0.1 (row 5), 0.35 (row 6)
    # and 0.7 (row 1).
    R = Rotation.from_quat(out["quat"])

    def angle(i, j):
        return (R[i].inv() * R[j]).magnitude()

    assert_close(angle(0, 6), angle(6, 1), 10 * tol, "equal steps, equal angles")
    assert_close(angle(0, 5), 0.1 / 0.7 * angle(0, 1), 10 * tol, "angle linear in time")


def test_gradients_in_keys_and_times_are_finite_and_match_fd():
    """grad in the key quaternions, key times and query times agrees with central
    differences, through equal consecutive keys (rotvec 0); it is finite at keys half a
    turn apart too (where the shortest path jumps, so differences do not apply)."""
    q = _keys(1)
    half_turn = q[4].copy()
    q[4] = np.random.default_rng(7).normal(size=4)
    w = np.random.default_rng(2).normal(size=(len(QUERY), 4))

    def loss(q, key_times, query):
        return jnp.sum(w * Slerp(key_times, Rotation.from_quat(q))(query).as_quat())

    # Away from the keys' own times (where the derivative in time jumps).
    query = np.array([0.1, 0.35, 0.85, 1.7, 3.2, 3.99, 0.2, 0.6, 1.1, 2.9, 3.0])
    args = (jnp.asarray(q), jnp.asarray(KEY_TIMES), jnp.asarray(query))
    grads = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))(*args)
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
        assert_close(g, fd, 1e-6, f"argument {k}")
    # At the keys' times and at equal keys, the gradient is finite too.
    q[4] = half_turn
    at_keys = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))(
        jnp.asarray(q), args[1], jnp.asarray(QUERY)
    )
    assert all(np.all(np.isfinite(np.asarray(g))) for g in at_keys)


def test_vmap_and_pytree():
    qs = np.stack([_keys(3), _keys(4)])
    ts = np.stack([KEY_TIMES, 2.0 * KEY_TIMES])

    def one(q, t, query):
        return Slerp(t, Rotation.from_quat(q))(query).as_quat()

    @fast_jit
    def run(qs, ts, query):
        s = Slerp(ts[0], Rotation.from_quat(qs[0]))
        leaves, tree = jax.tree_util.tree_flatten(s)
        rebuilt = jax.tree_util.tree_unflatten(tree, leaves)
        return {
            "direct": s(query).as_quat(),
            "rebuilt": rebuilt(query).as_quat(),
            # vmap over the query times, and over a batch of interpolators.
            "mapped": jax.vmap(lambda t: s(t).as_quat())(query),
            "batched": jax.vmap(one, in_axes=(0, 0, None))(qs, ts, 0.5 * query),
            "loop": jnp.stack([one(qs[b], ts[b], 0.5 * query) for b in range(2)]),
        }

    out = run(qs, ts, QUERY)
    assert_close(out["rebuilt"], out["direct"], 0.0, "tree_unflatten(tree_flatten(s))")
    assert_close(out["mapped"], out["direct"], 1e-15, "vmap over query times")
    assert_close(out["batched"], out["loop"], 1e-15, "vmap over interpolators")


def test_bad_values_raise_when_concrete_and_give_nan_when_traced():
    q = _keys(5)
    r = Rotation.from_quat(q)
    for t in ([0.0, 1.0, 1.0, 2.0, 3.0], [0.0, 2.0, 1.0, 3.0, 4.0]):
        with pytest.raises(ValueError, match="Slerp: Times must be in strictly increasing"):
            Slerp(t, r)
        s = jax.jit(lambda tt: Slerp(tt, r))(jnp.asarray(t))
        assert np.all(np.isnan(np.asarray(s.times)))
    s = Slerp(KEY_TIMES, r)
    for t in ([-0.1, 1.0], [4.0 + 1e-9], 5.0):
        with pytest.raises(ValueError, match=r"within the range \[0.0, 4.0\], both inclusive"):
            s(t)
    out = np.asarray(jax.jit(lambda tt: s(tt).as_quat())(jnp.array([-0.1, 1.0, 4.5, 4.0])))
    assert np.all(np.isnan(out[[0, 2]])) and np.all(np.isfinite(out[[1, 3]]))


def test_structural_errors():
    q = _keys(6)
    r = Rotation.from_quat(q)
    with pytest.raises(TypeError, match="rotations"):  # the annotation check, in the suite
        Slerp(KEY_TIMES, q)
    with pytest.raises(TypeError, match="Slerp: `rotations` must be a `Rotation` instance"):
        without_hook(Slerp.__init__)(object.__new__(Slerp), KEY_TIMES, q)
    for bad in (Rotation.from_quat(q[0]), Rotation.from_quat(q[:1])):
        with pytest.raises(ValueError, match="must be a sequence of at least 2 rotations"):
            Slerp([0.0], bad)
    with pytest.raises(ValueError, match=r"more than 1 leading dimension.*\(2, 2\)"):
        Slerp([0.0, 1.0], Rotation.from_quat(np.ones((2, 2, 4))))
    with pytest.raises(ValueError, match=r"1 dimensional array, got 2 dimensions.*\(5, 1\)"):
        Slerp(KEY_TIMES[:, None], r)
    with pytest.raises(ValueError, match="got 5 rotations and 4 timestamps"):
        Slerp(KEY_TIMES[:4], r)
    with pytest.raises(ValueError, match=r"at most 1-dimensional \(got shape \(2, 1\)\)"):
        Slerp(KEY_TIMES, r)(np.ones((2, 1)))
