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


BAD_TIMES = np.array([0.0, 2.0, 1.0, 3.0, 4.0, 5.0, 6.0])  # not increasing
INTERIOR = KEY_TIMES[1:-1]
# The evaluation times: the queries, steps of H and 100 H to either side of the interior
# keys (for the continuity checks), and a NaN.
TIMES = np.concatenate(
    [QUERY, INTERIOR - H, INTERIOR + H, INTERIOR - 100 * H, INTERIOR + 100 * H, [np.nan]]
)
M, NI = len(QUERY), len(INTERIOR)


@pytest.fixture(scope="module")
def out():
    """One compiled program for the checks of this module: a batch (vmap over the key
    rotations and the key times) of three splines, `_keys` and `_mild_keys` at
    `KEY_TIMES` and `_keys` at `BAD_TIMES`, each also with its first two keys alone, its
    pytree rebuilt, and vmap over the query times; and the mild spline in float32."""
    qs = np.stack([_keys(), _mild_keys(), _keys()])
    ts = np.stack([KEY_TIMES, KEY_TIMES, BAD_TIMES])

    def one(q, key_times, times):
        s = RotationSpline(key_times, Rotation.from_quat(q))
        two = RotationSpline(key_times[:2], Rotation.from_quat(q[:2]))
        tree = jax.tree_util.tree_flatten(s)
        return {
            "coeffs": s.coeffs,
            "times": s.times,
            "keys": Rotation.from_quat(q).as_quat(),
            "out": (s(times).as_quat(), s(times, 1), s(times, 2)),
            "scalar": (s(times[8]).as_quat(), s(times[8], 2)),
            "two": (two(times[:M]).as_quat(), two(times[:M], 2)),
            "slerp": Slerp(key_times[:2], Rotation.from_quat(q[:2]))(times[:2]).as_quat(),
            "rebuilt": jax.tree_util.tree_unflatten(*tree[::-1])(times[:M]).as_quat(),
            "mapped": jax.vmap(lambda t: s(t).as_quat())(times[:M]),
        }

    @fast_jit
    def run(qs, ts, times):
        s32 = RotationSpline(
            ts[1].astype(jnp.float32), Rotation.from_quat(qs[1].astype(jnp.float32))
        )
        t32 = times[:M].astype(jnp.float32)
        return {
            "batch": jax.vmap(one, in_axes=(0, 0, None))(qs, ts, times),
            "f32": (s32(t32).as_quat(), s32(t32, 2)),
        }

    res = jax.device_get(run(qs, ts, TIMES))
    res["qs"] = qs
    return res


def _spline(res, b):
    return jax.tree_util.tree_map(lambda x: x[b], res["batch"])


@pytest.mark.parametrize("b", [0, 1], ids=["far_keys", "mild_keys"])
def test_agrees_with_scipy(out, b):
    """Coefficients, rotations, rates and accelerations at the key times, within the
    pieces and extrapolated, against SciPy (float64); within SciPy's stopping tolerance
    (1e-9 in the rates: jaxrot runs all 10 sweeps, SciPy stops on convergence)."""
    o, q = _spline(out, b), out["qs"][b]
    ref = SciPySpline(KEY_TIMES, SciPyRotation.from_quat(q))
    sp = [ref(QUERY).as_matrix(), ref(QUERY, 1), ref(QUERY, 2)]
    scale = [1.0 + np.abs(v).max() for v in sp]
    c = ref.interpolator.c
    assert_close(o["coeffs"], c, 1e-10 * np.abs(c).max(), "coefficients vs PPoly's")
    assert_close(o["times"], KEY_TIMES, 0.0, "times")
    quat, rate, accel = (x[:M] for x in o["out"])
    assert_close(Rotation.from_quat(quat).as_matrix(), sp[0], 1e-10, "rotations")
    assert_close(rate, sp[1], 1e-10 * scale[1], "rates vs SciPy")
    assert_close(accel, sp[2], 1e-10 * scale[2], "accelerations vs SciPy")
    assert_quat_canonical(quat[:, [3, 0, 1, 2]])
    if b == 1:  # float32: the same spline within float32 rounding
        R32 = Rotation.from_quat(out["f32"][0].astype(np.float64)).as_matrix()
        assert_close(R32, sp[0], 1e-4, "float32 rotations")
        assert_close(out["f32"][1], sp[2], 1e-4 * scale[2], "float32 accelerations")
        assert out["f32"][1].dtype == np.float32
    # Two keys: SciPy's constant-rate piece (Slerp's rotation, no acceleration).
    sp2 = SciPySpline(KEY_TIMES[:2], SciPyRotation.from_quat(q[:2]))
    R2 = Rotation.from_quat(o["two"][0]).as_matrix()
    assert_close(R2, sp2(QUERY).as_matrix(), 1e-12, "two keys vs SciPy")
    assert_close(o["two"][0][:2], o["slerp"], 1e-12, "two keys == Slerp")
    assert_close(o["two"][1], np.zeros((M, 3)), 1e-12, "two keys: no acceleration")


def test_passes_through_keys_and_scalar_times(out):
    for b in (0, 1):
        o = _spline(out, b)
        # The key times are the first 7 queries, the last one included.
        assert_close(o["out"][0][:7], o["keys"], 1e-12, f"{b}: keys reproduced")
        # A scalar time gives a single rotation and (3,) vectors.
        assert [x.shape for x in o["scalar"]] == [(4,), (3,)]
        assert_close(o["scalar"][0], o["out"][0][8], 1e-15, "scalar time")
        assert_close(o["scalar"][1], o["out"][2][8], 1e-12, "scalar time, order 2")


def test_c2_at_interior_keys_from_both_sides(out):
    """Where SciPy's 10 sweeps converge (`_mild_keys`): the gap between the two sides of each
    interior key shrinks with the step (about 100 times from 100 H to H), where a jump
    would not; the rotations and the rates are smooth there (the value at the key is the
    mean of the two sides)."""
    far = _spline(out, 0)["out"][2][M:-1].reshape(4, NI, 3)
    # Where they do not (`_keys`, pieces up to 2.9 rad), SciPy's acceleration (so
    # jaxrot's) jumps at a key: the gap does not shrink with the step.
    gap, wide = np.abs(far[1] - far[0]).max(axis=-1), np.abs(far[3] - far[2]).max(axis=-1)
    assert np.any(gap > 0.1 * wide), (gap, wide)
    o = _spline(out, 1)
    for k in range(3):
        v = o["out"][k][M:-1].reshape(4, NI, -1)
        scale = 1.0 + np.abs(o["out"][k][:M]).max()
        gap, wide = np.abs(v[1] - v[0]).max(axis=-1), np.abs(v[3] - v[2]).max(axis=-1)
        assert np.all(gap <= 0.02 * wide + 1e-9 * scale) and np.all(wide > 0), (k, gap, wide)
        if k < 2:
            mid = o["out"][k][1 : NI + 1]
            assert_close(0.5 * (v[0] + v[1]), mid, 1e-9 * scale, f"output {k}: mean of sides")


def test_vmap_and_pytree(out):
    """The splines of the module's program are a vmap over key rotations and key times
    (each agrees with SciPy: `test_agrees_with_scipy`); in each, the pytree rebuilt from
    its leaves is the same spline, and vmap over the query times is the batch call."""
    for b in (0, 1):
        o = _spline(out, b)
        assert_close(o["rebuilt"], o["out"][0][:M], 1e-15, "tree_unflatten(tree_flatten(s))")
        assert_close(o["mapped"], o["out"][0][:M], 1e-15, "vmap over query times")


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
    # One program: the differences use its values (no second compile).
    value_and_grad = fast_jit(jax.value_and_grad(loss, argnums=(0, 1, 2)))
    _, grads = value_and_grad(*args)

    def f(*a):
        return value_and_grad(*a)[0]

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
    at_keys = jnp.asarray(np.concatenate([KEY_TIMES, [0.5, 2.0]]))
    _, g = value_and_grad(args[0], args[1], at_keys)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in g), "at the key times"
    # Special keys (the same program): all keys the identity (every piece of rotation
    # vector 0), and a piece of exactly half a turn.
    half = q.copy()
    half[5] = (SciPyRotation.from_quat(q[4]) * SciPyRotation.from_rotvec([0, 0, np.pi])).as_quat()
    for keys in (np.tile([0.0, 0.0, 0.0, 1.0], (len(KEY_TIMES), 1)), half):
        _, g = value_and_grad(jnp.asarray(keys), args[1], at_keys)
        assert all(np.all(np.isfinite(np.asarray(x))) for x in g), keys


def test_jacfwd_finite_at_identity_and_half_turn_keys():
    """Forward mode too (jacfwd of the acceleration in the keys and all times) is finite
    where every piece is the identity and where one is exactly half a turn."""
    t = jnp.array([0.0, 1.0, 2.5])
    query = jnp.array([0.0, 0.4, 1.0, 2.0])
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    half = ident.copy()
    half[2] = [0.0, 0.0, 1.0, 0.0]  # half a turn about z after the identity

    def accel(q, t, query):
        return RotationSpline(t, Rotation.from_quat(q))(query, 2)

    jac = fast_jit(jax.vmap(jax.jacfwd(accel, argnums=(0, 1, 2)), in_axes=(0, None, None)))
    for g in jac(jnp.asarray(np.stack([ident, half])), t, query):
        assert np.all(np.isfinite(np.asarray(g)))


def test_bad_values_raise_when_concrete_and_give_nan_when_traced(out):
    r = Rotation.from_quat(_keys(5))
    for t in ([0.0, 1.0, 1.0, 2.0, 3.0, 4.0, 5.0], BAD_TIMES):
        with pytest.raises(ValueError, match="RotationSpline: Values in `times` must be in a"):
            RotationSpline(t, r)
    # Traced (the batch of the module's program): NaN times, NaN everything.
    bad = _spline(out, 2)
    assert np.all(np.isnan(bad["times"])) and np.all(np.isnan(bad["coeffs"][:3]))
    assert all(np.all(np.isnan(x)) for x in bad["out"])
    # A NaN query time gives NaN (SciPy raises on the zero quaternion it makes of it).
    for x in _spline(out, 0)["out"]:
        assert np.all(np.isnan(x[-1])) and np.all(np.isfinite(x[:-1]))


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
    # A spline of the right structure, made without compiling one (its values are unused).
    shapes = jax.eval_shape(RotationSpline, KEY_TIMES, r)
    s = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)
    for order in (-1, 3, True):
        with pytest.raises(ValueError, match=r"RotationSpline.__call__: `order` must be 0, 1"):
            s(1.0, order)
    with pytest.raises(ValueError, match=r"at most 1-dimensional \(got shape \(2, 1\)\)"):
        s(np.ones((2, 1)))
