"""`jaxrot.manifold`: rplus/rminus round trips, the right-perturbation identities against
independent matrix exponentials (SciPy), tangent gradients against finite differences,
jit/vmap, float32, a hand-written SGD/momentum loop, and the bad-shape errors.

Few programs: each test compiles one `fast_jit` program over a pytree that holds every
case (batch shapes (), (5,), (2, 3); identities and half-turns among them).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from jax.flatten_util import ravel_pytree
from scipy.spatial.transform import Rotation as SpRotation

from jaxrot import RigidTransform, Rotation, manifold

from .helpers import assert_close, assert_quat_canonical, fast_jit, without_hook

SHAPES = [(), (5,), (2, 3)]
HALF_TURN = np.array([0.0, 1.0, 0.0, 0.0])  # pi about x, w = 0 exactly


def _quats(rng, shape, special=True):
    q = rng.normal(size=shape + (4,))
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    if shape and special:  # an identity and a half-turn in every batch
        flat = q.reshape(-1, 4)
        flat[0] = [1.0, 0.0, 0.0, 0.0]
        flat[-1] = HALF_TURN
        q = flat.reshape(q.shape)
    return q


def _arrays(rng, shape, special=True):
    """NumPy inputs of `_objects`: quaternions, transform quaternions and translations,
    an array leaf (objects are built inside the compiled programs: no eager ops)."""
    return {
        "R": _quats(rng, shape, special),
        "Tq": _quats(rng, shape, special),
        "Tt": rng.normal(size=shape + (3,)),
        "a": rng.normal(size=shape + (2,)),
    }


def _objects(arr):
    """{rotation, transform, array} of `_arrays` (inside a program)."""
    return {
        "R": Rotation.from_quat(arr["R"], scalar_first=True),
        "T": RigidTransform.from_components(
            arr["Tt"], Rotation.from_quat(arr["Tq"], scalar_first=True)
        ),
        "a": arr["a"],
    }


def _mats(tree):
    """Matrices of the group leaves (inside a program), arrays as they are."""
    return jax.tree.map(
        lambda v: v.as_matrix() if isinstance(v, Rotation | RigidTransform) else v,
        tree,
        is_leaf=lambda v: isinstance(v, Rotation | RigidTransform),
    )


def _small_tangents(rng, shape, max_angle=3.0):
    """Tangents with every rotation part of norm below `max_angle` (< pi)."""

    def rotvecs(n):
        v = rng.normal(size=shape + (n,))
        phi = v[..., :3]
        norm = np.linalg.norm(phi, axis=-1, keepdims=True)
        v[..., :3] = phi / norm * rng.uniform(0.0, max_angle, size=norm.shape)
        return v

    return {"R": rotvecs(3), "T": rotvecs(6), "a": rng.normal(size=shape + (2,))}


def _hat(phi):
    x, y, z = phi
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _twist(d):
    """4x4 twist matrix of SciPy-layout exp coords (phi, rho)."""
    M = np.zeros((4, 4))
    M[:3, :3] = _hat(d[:3])
    M[:3, 3] = d[3:]
    return M


def _canonical(q, msg):
    assert_quat_canonical(np.asarray(q), msg)


def test_round_trips_and_right_perturbation_identities():
    """On a mixed pytree of batch shape (5,) (an identity and half-turns in it):
    rplus(x, rminus(y, x)) == y, rminus(rplus(x, d), x) == d, rplus(x, 0) == x, canonical
    storage, rplus == retract == apply_updates, and the right-perturbation identities
    against SciPy's `expm`/`logm`. Batch shapes (), (5,), (2, 3): the shapes and dtypes of
    every result, traced only (each batch shape compiled costs seconds; the float32 test
    runs the (2, 3) round trip, the gradient test vmaps down to single leaves)."""
    rng = np.random.default_rng(0)
    xa = {str(s): _arrays(rng, s) for s in SHAPES}
    ya = {str(s): _arrays(rng, s) for s in SHAPES}
    d = _small_tangents(rng, (5,))
    d = jax.tree.map(lambda v: np.concatenate([np.zeros_like(v[:1]), v[1:]]), d)  # d[0] = 0
    # x^-1 y a half-turn (pi about x) for the last element of the (5,) batch: rminus at
    # |phi| = pi. q (0, 1, 0, 0) = (-x, w, z, -y) for q = (w, x, y, z).
    w_, x_, y_, z_ = xa[str((5,))]["R"][-1]
    ya[str((5,))]["R"][-1] = [-x_, w_, z_, -y_]

    def shapes(xa, ya):
        x = {k: _objects(v) for k, v in xa.items()}
        y = {k: _objects(v) for k, v in ya.items()}
        y_again = manifold.rplus(x, manifold.rminus(y, x))
        return manifold.zero_tangents(x), (y_again, y)

    traced = [str(s) for s in SHAPES if s != (5,)]  # (5,) is compiled below
    zeros, (y_again, y) = jax.eval_shape(
        shapes, {k: xa[k] for k in traced}, {k: ya[k] for k in traced}
    )
    assert jax.tree.structure(y_again) == jax.tree.structure(y)
    assert jax.tree.map(lambda v: (v.shape, v.dtype), y_again) == jax.tree.map(
        lambda v: (v.shape, v.dtype), y
    )
    for s in SHAPES:
        if str(s) not in traced:
            continue
        z = zeros[str(s)]
        assert (z["R"].shape, z["T"].shape, z["a"].shape) == (s + (3,), s + (6,), s + (2,))
        assert all(v.dtype == jnp.float64 for v in z.values())

    @fast_jit
    def program(xa, ya, d):
        x, y = _objects(xa), _objects(ya)
        y_minus_x = manifold.rminus(y, x)
        y_again = manifold.rplus(x, y_minus_x)
        x_plus_d = manifold.rplus(x, d)
        return {
            "x": _mats(x),
            "y": _mats(y),
            "y_again": _mats(y_again),
            "zeros": manifold.zero_tangents(x),
            "q": (y_again["R"].wxyz, y_again["T"].wxyz, x_plus_d["R"].wxyz, x_plus_d["T"].wxyz),
            "d_again": manifold.rminus(x_plus_d, x),
            "x_plus_d": _mats(x_plus_d),
            "y_minus_x": y_minus_x,
        }

    k = str((5,))
    out = jax.tree.map(np.asarray, program(xa[k], ya[k], d))
    for leaf in ("R", "T", "a"):
        assert_close(out["y_again"][leaf], out["y"][leaf], 1e-12, f"{leaf}: rplus(x, rminus(y, x))")
        assert not np.any(out["zeros"][leaf]), "zero_tangents"
    for q in out["q"]:
        _canonical(q, "canonical storage")
    x5, y5 = out["x"], out["y"]
    for leaf in ("R", "T", "a"):
        assert_close(out["d_again"][leaf], d[leaf], 1e-10, f"{leaf}: rminus(rplus(x, d), x)")
        assert_close(out["x_plus_d"][leaf][0], x5[leaf][0], 1e-15, f"{leaf}: rplus(x, 0)")

    # retract and apply_updates are rplus: the same program (traced, not compiled).
    def jaxpr(fn):
        return str(jax.make_jaxpr(lambda a, d: fn(_objects(a), d))(xa[str((5,))], d))

    assert jaxpr(manifold.retract) == jaxpr(manifold.rplus) == jaxpr(manifold.apply_updates)
    # The right perturbation against SciPy and the 4x4 matrix exponential:
    # rplus(R, d) = R expm(hat d), rplus(T, (phi, rho)) = T expm([[hat phi, rho], [0, 0]]).
    want_R = x5["R"] @ SpRotation.from_rotvec(d["R"]).as_matrix()
    expm = [scipy.linalg.expm(_twist(v)) for v in d["T"]]
    want_T = x5["T"] @ np.stack(expm)
    assert_close(out["x_plus_d"]["R"], want_R, 1e-12, "R exp(d)")
    assert_close(out["x_plus_d"]["T"], want_T, 1e-12, "T exp(d)")
    assert_close(out["x_plus_d"]["a"], x5["a"] + d["a"], 1e-15, "x + d")
    # rminus: log(x^-1 y), the rotation vector first for transforms (SciPy's layout).
    rel_R = np.swapaxes(x5["R"], -1, -2) @ y5["R"]
    want = SpRotation.from_matrix(rel_R).as_rotvec()
    mine = out["y_minus_x"]["R"]
    # The half-turn: phi or -phi, the same rotation.
    assert_close(np.abs(mine[-1]), np.abs(want[-1]), 1e-12, "half-turn")
    assert_close(np.linalg.norm(mine[-1]), np.pi, 1e-12, "half-turn angle")
    assert_close(mine[:-1], want[:-1], 1e-12, "rminus R")
    rel_T = np.linalg.inv(x5["T"]) @ y5["T"]
    tw = np.stack([np.real(scipy.linalg.logm(m)) for m in rel_T])
    want = np.concatenate([np.stack([tw[:, 2, 1], tw[:, 0, 2], tw[:, 1, 0]], -1), tw[:, :3, 3]], -1)
    assert_close(out["y_minus_x"]["T"], want, 1e-9, "rminus T")
    assert_close(out["y_minus_x"]["a"], y5["a"] - x5["a"], 1e-15, "y - x")


def _loss(x, targets):
    """Squared distances to targets: chordal for rotations, of moved points for
    transforms, Euclidean for arrays."""
    p = jnp.asarray([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0], [1.0, 1.0, 1.0]])
    r = jnp.sum((x["R"].as_matrix() - targets["R"].as_matrix()) ** 2)
    p = p.reshape((4,) + (1,) * len(x["T"].shape) + (3,))  # broadcasts against the batch
    moved = x["T"].apply(p) - targets["T"].apply(p)
    return r + jnp.sum(moved**2) + jnp.sum((x["a"] - targets["a"]) ** 2)


def test_grad_matches_finite_differences_at_identity_and_half_turn():
    """manifold.grad == jacfwd == jacrev == central differences of f(rplus(x, t e_i)) in
    float64, for rotations and transforms at the identity and at a half-turn (w = 0); the
    value, argnums tuples, has_aux, and vmap over single leaves."""
    rng = np.random.default_rng(1)
    xa = _arrays(rng, (3,))  # element 0 the identity, element 2 the half-turn
    ta = _arrays(rng, (3,), special=False)
    w = rng.normal(size=(4,))

    @fast_jit
    def program(xa, ta, w):
        x, targets = _objects(xa), _objects(ta)
        flat0, unravel = ravel_pytree(manifold.zero_tangents(x))

        def along(v):
            return _loss(manifold.rplus(x, unravel(v)), targets)

        h = 1e-6
        eye = jnp.eye(flat0.size)
        f = jax.vmap(along)(jnp.concatenate([h * eye, -h * eye]))  # one traced copy
        fd = (f[: flat0.size] - f[flat0.size :]) / (2 * h)
        value, g = manifold.value_and_grad(_loss)(x, targets)
        # argnums as a tuple with has_aux, jacfwd and vmap, on a small function of the
        # rotations and an array (the Euclidean argument gets its ordinary gradient).
        r = x["R"]

        def small(r, w):
            return jnp.sum(jnp.einsum("...j,j->...", r.as_matrix()[..., 0, :], w[:3])) + jnp.sum(
                w**2
            ), w

        (v2, aux), (gr, gw) = manifold.value_and_grad(small, argnums=(0, 1), has_aux=True)(r, w)
        gr_aux, aux2 = manifold.grad(small, has_aux=True)(r, w)
        gr_fwd = jax.jacfwd(lambda d: small(manifold.rplus(r, d), w)[0])(jnp.zeros((3, 3)))
        gr_vmap = jax.vmap(manifold.grad(lambda r: small(r, w)[0]))(r)
        return {
            "value": value,
            "direct": _loss(x, targets),
            "grad": ravel_pytree(g)[0],
            "fd": fd,
            "jacfwd": jax.jacfwd(along)(flat0),
            "small": (v2, small(r, w)[0], aux, gr, gw, gr_aux, aux2, gr_fwd, gr_vmap),
        }

    out = jax.tree.map(np.asarray, program(xa, ta, w))
    assert out["grad"].shape == (9 + 18 + 6,)
    # manifold.grad is reverse mode (jax.grad of `along`): with jacfwd both modes.
    for name in ("grad", "jacfwd"):
        assert np.all(np.isfinite(out[name])), f"{name}: not finite at identity / half-turn"
    assert np.abs(out["grad"]).max() > 0.1  # not a stationary point
    assert_close(out["grad"], out["fd"], 1e-7, "manifold.grad vs finite differences")
    assert_close(out["jacfwd"], out["grad"], 1e-12, "jacfwd")
    assert_close(out["value"], out["direct"], 0.0, "value")
    v2, direct, aux, gr, gw, gr_aux, aux2, gr_fwd, gr_vmap = out["small"]
    assert_close(v2, direct, 0.0, "value with argnums tuple")
    assert_close(aux, w, 0.0, "aux")
    assert_close(aux2, w, 0.0, "aux of grad")
    assert np.all(np.isfinite(gr)) and np.abs(gr).max() > 0.1
    assert_close(gr, gr_fwd, 1e-12, "tangent gradients of the rotations: jacfwd")
    # vmap over single rotations: the function is a sum over them.
    assert_close(gr_vmap, gr, 1e-12, "vmap of grad")
    assert_close(gr_aux, gr, 0.0, "grad with has_aux")
    rows0 = SpRotation.from_quat(xa["R"], scalar_first=True).as_matrix()[:, 0, :].sum(0)
    assert_close(gw, 2 * w + np.append(rows0, 0.0), 1e-12, "Euclidean gradient of w")


def test_float32_keeps_dtype_and_round_trips():
    rng = np.random.default_rng(2)
    xa, ya, ta = (jax.tree.map(np.float32, _arrays(rng, (2, 3))) for _ in range(3))

    @fast_jit
    def program(xa, ya, ta):
        x, y, targets = _objects(xa), _objects(ya), _objects(ta)
        d = manifold.rminus(y, x)
        y_again = manifold.rplus(x, d)
        grads = manifold.grad(_loss)(x, targets)
        fields = (y_again["R"].wxyz, y_again["T"].wxyz, y_again["T"].translation)
        return manifold.zero_tangents(x), d, grads, _mats(y_again), _mats(y), fields

    zeros, d, g, got, want, fields = program(xa, ya, ta)
    for tree in (zeros, d, g, got, fields):
        assert all(v.dtype == jnp.float32 for v in jax.tree.leaves(tree))
    for leaf in ("R", "T", "a"):
        assert_close(got[leaf], want[leaf], 2e-5, f"float32 {leaf}")
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree.leaves(g))


def test_momentum_sgd_on_the_manifold_converges_and_stays_on_the_groups():
    """A hand-written SGD-with-momentum step, as an optax update would do it: plain
    `tree_map` arithmetic on the tangent pytree, the state initialised on
    `zero_tangents(x)`, then `apply_updates`; inside `lax.scan`, whose carry requires the
    structure, shapes and dtypes to stay fixed from step to step. The result also checks
    that the tangent pytree is a plain pytree of arrays (optax's global norm of it)."""
    rng = np.random.default_rng(3)
    ta = _arrays(rng, (4,), special=False)
    lr, beta = 0.02, 0.9

    @fast_jit
    def program(ta):
        targets = _objects(ta)
        x0 = {"R": Rotation.identity(4), "T": RigidTransform.identity(4), "a": jnp.zeros((4, 2))}
        state0 = manifold.zero_tangents(x0)  # optax: opt.init(zero_tangents(x))

        def step(carry, _):
            x, m = carry
            loss, g = manifold.value_and_grad(_loss)(x, targets)
            m = jax.tree.map(lambda m, g: beta * m + g, m, g)  # the optimiser's state
            updates = jax.tree.map(lambda m: -lr * m, m)
            # optax's global norm of the gradient: leaves are plain arrays.
            norm = jnp.sqrt(sum(jnp.sum(v**2) for v in jax.tree.leaves(g)))
            # Checked while tracing: the gradients have the structure of the state.
            assert all(isinstance(v, jax.Array) for v in jax.tree.leaves(g))
            assert jax.tree.structure(g) == jax.tree.structure(state0)
            return (manifold.apply_updates(x, updates), m), (loss, norm)

        (x, m), (losses, norms) = jax.lax.scan(step, (x0, state0), None, length=300)
        return {
            "losses": losses,
            "q": (x["R"].wxyz, x["T"].wxyz),
            "x": _mats(x),
            "targets": _mats(targets),
            "norm": norms[0],
            "same": jax.tree.structure(m) == jax.tree.structure(state0),
            "plain": jax.tree.structure(m) == jax.tree.structure({"R": 0, "T": 0, "a": 0}),
        }

    out = jax.tree.map(np.asarray, program(ta))
    assert out["same"] and out["plain"]
    losses = out["losses"]
    assert np.isfinite(out["norm"]) and out["norm"] > 1.0
    assert losses[0] > 1.0 and losses[-1] < 1e-6 * losses[0], (losses[0], losses[-1])
    for q in out["q"]:
        assert_close(np.linalg.norm(q, axis=-1), np.ones(4), 1e-12, "unit")
        _canonical(q, "canonical after SGD")
    for leaf in ("R", "T", "a"):
        assert_close(out["x"][leaf], out["targets"][leaf], 1e-4, f"SGD reached the target {leaf}")


def test_bad_shapes_raise_at_trace_time_naming_everything():
    """On abstract values (`eval_shape`, `lower`): the errors come before any operation."""
    x, rt5, r4 = jax.eval_shape(
        lambda: (
            {"R": Rotation.identity(5), "T": RigidTransform.identity(5), "a": jnp.zeros(2)},
            RigidTransform.identity(5),
            Rotation.identity(4),
        )
    )
    z = jax.tree.map(lambda v: np.zeros(v.shape), jax.eval_shape(manifold.zero_tangents, x))
    bad = dict(z, R=np.zeros((5, 4)))
    msg = r"manifold\.rplus: argument `delta` must have shape \(5, 3\) .*Rotation.*got \(5, 4\)"
    with pytest.raises(ValueError, match=msg):
        jax.eval_shape(manifold.rplus, x, bad)
    with pytest.raises(ValueError, match=msg):
        jax.jit(manifold.rplus).lower(x, bad)
    with pytest.raises(ValueError, match=r"manifold\.apply_updates: argument `updates` .*\(5, 6\)"):
        jax.eval_shape(manifold.apply_updates, x, dict(z, T=np.zeros((5, 3))))
    with pytest.raises(
        ValueError, match=r"manifold\.retract: argument `delta` .*\(2,\).*got \(3,\)"
    ):
        jax.eval_shape(manifold.retract, x, dict(z, a=np.zeros(3)))
    with pytest.raises(ValueError, match=r"manifold\.rminus: argument `y` .*Rotation of shape"):
        jax.eval_shape(manifold.rminus, dict(x, R=rt5), x)
    with pytest.raises(ValueError, match=r"manifold\.rminus: argument `y` .*\(5,\).*got.*\(4,\)"):
        jax.eval_shape(manifold.rminus, dict(x, R=r4), x)
    with pytest.raises(TypeError, match=r"manifold\.grad: `argnums`"):
        jax.eval_shape(without_hook(manifold.grad)(lambda x: 0.0, argnums=(0.5,)), x)
    with pytest.raises(ValueError, match=r"manifold\.value_and_grad: `argnums` 2"):
        jax.eval_shape(manifold.value_and_grad(lambda x: 0.0, argnums=2), x)


def test_left_perturbation_identities_and_gradients():
    """The left side, on a mixed pytree of batch shape (5,) (an identity and a half-turn in
    it), in one program: lplus against SciPy's `expm` of the twist on the left,
    lplus(x, lminus(y, x)) == y, lminus(lplus(x, d), x) == d, the adjoint relations
    lplus(R, d) == rplus(R, R^T d) and lminus(y, R) == R rminus(y, R), and the left
    gradient == R @ the right gradient, which also matches central differences of
    lplus; `perturbation="left"` of retract and apply_updates is lplus."""
    rng = np.random.default_rng(7)
    xa, ya = _arrays(rng, (5,)), _arrays(rng, (5,))
    d = _small_tangents(rng, (5,))
    target = rng.normal(size=3)

    def f(x):
        return jnp.sum(jnp.sin(x["R"].apply(target))) + jnp.sum(x["T"].apply(target) ** 2)

    def run(xa, ya, d):
        x, y = _objects(xa), _objects(ya)
        left = manifold.lplus(x, d)
        g_r = jax.vmap(manifold.grad(f))(x)
        g_l = jax.vmap(manifold.grad(f, perturbation="left"))(x)
        Rm = x["R"].as_matrix()
        return {
            "left": _mats(left),
            "retract": _mats(manifold.retract(x, d, perturbation="left")),
            "updates": _mats(manifold.apply_updates(x, d, perturbation="left")),
            "back": manifold.lminus(left, x),
            "y_again": _mats(manifold.lplus(x, manifold.lminus(y, x))),
            "y": _mats(y),
            "adj_plus": manifold.rplus(x["R"], jnp.einsum("...ji,...j->...i", Rm, d["R"])),
            "adj_minus": jnp.einsum("...ij,...j->...i", Rm, manifold.rminus(y["R"], x["R"])),
            "lminus_R": manifold.lminus(y["R"], x["R"]),
            "R": Rm,
            "quats": (left["R"].wxyz, left["T"].rotation.wxyz),
            "g_r": g_r,
            "g_l": g_l,
        }

    out = jax.device_get(fast_jit(run)(xa, ya, d))
    x = jax.device_get(fast_jit(lambda a: _mats(_objects(a)))(xa))
    for i in range(5):
        assert_close(out["left"]["R"][i], scipy.linalg.expm(_hat(d["R"][i])) @ x["R"][i], 1e-12)
        assert_close(out["left"]["T"][i], scipy.linalg.expm(_twist(d["T"][i])) @ x["T"][i], 1e-12)
    assert_close(out["left"]["a"], xa["a"] + d["a"], 1e-15)
    for key in ("retract", "updates", "y_again"):
        ref = out["left"] if key != "y_again" else out["y"]
        for leaf in ("R", "T", "a"):
            assert_close(out[key][leaf], ref[leaf], 1e-12, f"{key} {leaf}")
    for leaf in ("R", "T", "a"):
        assert_close(out["back"][leaf], d[leaf], 1e-10, f"lminus(lplus) {leaf}")
    assert_close(out["adj_plus"].as_matrix(), out["left"]["R"], 1e-12)
    assert_close(out["adj_minus"], out["lminus_R"], 1e-12)
    for q in out["quats"]:
        _canonical(q, "lplus stores canonical quaternions")
    assert_close(out["g_l"]["R"], np.einsum("nij,nj->ni", out["R"], out["g_r"]["R"]), 1e-12)
    assert_close(out["g_l"]["a"], out["g_r"]["a"], 0.0)

    # central differences of f(lplus(x, e_k h)) at the first element (the identity)
    def f_left(xa, dv):
        x = jax.tree.map(lambda v: v[0], _objects(xa), is_leaf=lambda v: False)
        return f(manifold.lplus(x, dv))

    zeros = {"R": np.zeros(3), "T": np.zeros(6), "a": np.zeros(2)}
    h = 1e-6
    steps = []
    for leaf, n in (("R", 3), ("T", 6)):
        for k in range(n):
            for sign in (1.0, -1.0):
                dv = {key: v.copy() for key, v in zeros.items()}
                dv[leaf][k] = sign * h
                steps.append(dv)
    stacked = jax.tree.map(lambda *v: np.stack(v), *steps)
    values = np.asarray(fast_jit(jax.vmap(f_left, in_axes=(None, 0)))(xa, stacked))
    fd = (values[0::2] - values[1::2]) / (2 * h)
    assert_close(fd[:3], out["g_l"]["R"][0], 1e-7, "left gradient vs FD (rotation)")
    assert_close(fd[3:], out["g_l"]["T"][0], 1e-7, "left gradient vs FD (transform)")
    with pytest.raises(ValueError, match=r"manifold.grad: `perturbation`"):
        manifold.grad(f, perturbation="up")
    with pytest.raises(ValueError, match=r"manifold.retract: `perturbation`"):
        manifold.retract(_objects(xa), d, perturbation="both")
