"""`jaxrot.RigidTransform` (src/jaxrot/_objects/_rigid_transform.py): agreement with SciPy
1.17's `RigidTransform` in float64 over the batch shapes (), (1,), (3, 1, 2, 1) in one
compiled program, the identities of the docstrings, jit/vmap/grad (finite gradients at the
identity and at a half-turn), the bad-value rule and the structural errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import RigidTransform as SciPyRigidTransform
from scipy.spatial.transform import Rotation as SciPyRotation

import jaxrot
from jaxrot import RigidTransform, Rotation

from .helpers import BATCH_SHAPES, assert_close, assert_quat_canonical, fast_jit, without_hook

POWERS = (-0.7,)


def _inputs(shape, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=shape + (4,))
    if shape == (3, 1, 2, 1):  # a half-turn and the identity among them
        q[0, 0, 0, 0] = [0.0, 0.6, 0.8, 0.0]
        q[1, 0, 1, 0] = [0.0, 0.0, 0.0, 1.0]
    return {
        "q": q,  # scalar last, as SciPy
        "t": rng.normal(size=shape + (3,)),
        "q2": rng.normal(size=shape + (4,)),
        "t2": rng.normal(size=shape + (3,)),
        "v": rng.normal(size=shape + (3,)),
        "c": rng.uniform(-1.5, 1.5, size=shape + (6,)),
        "w": rng.uniform(0.1, 1.0, size=shape),
        "dq": rng.normal(size=shape + (8,)),  # neither unit nor orthogonal: normalised
    }


FULL = BATCH_SHAPES[-1]  # the identities on the largest batch; SciPy's values on all


def _ours(x):
    """The methods under test on one batch shape (traced): SciPy's values on every shape,
    the identities of the docstrings on `FULL` only (one compiled program stays small)."""
    r = Rotation.from_quat(x["q"])
    a = RigidTransform.from_components(x["t"], r)
    b = RigidTransform.from_components(x["t2"], Rotation.from_quat(x["q2"]))
    M = a.as_matrix()
    out = {
        "matrix": M,
        "apply": a.apply(x["v"]),
        "apply_inv": a.apply(x["v"], inverse=True),
        "apply_one": a.apply(x["v"][(0,) * (x["v"].ndim - 1)]),
        "mul": (a * b).as_matrix(),
        "inv": a.inv().as_matrix(),
        "exp_coords": a.as_exp_coords(),
        "from_exp": RigidTransform.from_exp_coords(x["c"]).as_matrix(),
        "dual": a.as_dual_quat(),
        "from_dual_raw": RigidTransform.from_dual_quat(x["dq"]).as_matrix(),
        "mean": a.mean().as_matrix(),
    }
    for n in POWERS:
        out[f"pow{n}"] = (a**n).as_matrix()
    if a.shape:  # SciPy's single transforms take no weights
        out["mean_w"] = a.mean(weights=x["w"]).as_matrix()
        out["mean_axis0"] = a.mean(axis=0).as_matrix()
    if x["q"].shape[:-1] != FULL:
        return out
    t_back, r_back = a.as_components()
    dual_sf = a.as_dual_quat(scalar_first=True)
    out |= {
        "from_matrix": RigidTransform.from_matrix(M).as_matrix(),
        "translation": a.translation,
        "rotation": a.rotation.as_matrix(),
        "from_rotation": RigidTransform.from_rotation(r).as_matrix(),
        "from_translation": RigidTransform.from_translation(x["t"]).as_matrix(),
        "a_inv_a": (a * a.inv()).as_matrix(),
        "se3_exp": jaxrot.se3_exp(jnp.concatenate([x["c"][..., 3:], x["c"][..., :3]], -1)),
        "dual_sf": dual_sf,
        "from_dual": RigidTransform.from_dual_quat(out["dual"]).as_matrix(),
        "from_dual_sf": RigidTransform.from_dual_quat(dual_sf, scalar_first=True).as_matrix(),
        "components": RigidTransform.from_components(t_back, r_back).as_matrix(),
        "wxyz": a.wxyz,
    }
    return out


def _scipy(x):
    a = SciPyRigidTransform.from_components(x["t"], SciPyRotation.from_quat(x["q"]))
    b = SciPyRigidTransform.from_components(x["t2"], SciPyRotation.from_quat(x["q2"]))
    ref = {
        "matrix": a.as_matrix(),
        "apply": a.apply(x["v"]),
        "apply_inv": a.apply(x["v"], inverse=True),
        "mul": (a * b).as_matrix(),
        "inv": a.inv().as_matrix(),
        "exp_coords": a.as_exp_coords(),
        "from_exp": SciPyRigidTransform.from_exp_coords(x["c"]).as_matrix(),
        "dual": a.as_dual_quat(),
        "from_dual_raw": SciPyRigidTransform.from_dual_quat(x["dq"]).as_matrix(),
        "mean": a.mean().as_matrix(),
    }
    # Powers: against expm(n logm(M)); SciPy's compiled backend is off by up to 3e-8 there.
    M = a.as_matrix().reshape(-1, 4, 4)
    for n in POWERS:
        p = [np.real(scipy.linalg.expm(n * scipy.linalg.logm(m))) for m in M]
        ref[f"pow{n}"] = np.stack(p).reshape(a.as_matrix().shape)
    if a.shape:
        ref["mean_w"] = a.mean(weights=x["w"]).as_matrix()
        ref["mean_axis0"] = a.mean(axis=0).as_matrix()
    return ref


def test_agrees_with_scipy_and_identities():
    inputs = {s: _inputs(s, i) for i, s in enumerate(BATCH_SHAPES)}
    run = fast_jit(lambda xs: {s: _ours(x) for s, x in xs.items()})
    outs = jax.tree_util.tree_map(
        np.array, run({s: {k: jnp.asarray(v) for k, v in x.items()} for s, x in inputs.items()})
    )
    tol = 1e-12
    for shape, out in outs.items():
        x, ref = inputs[shape], _scipy(inputs[shape])
        where = f"shape {shape}"
        for key, want in ref.items():
            if key.startswith("pow") and shape == (3, 1, 2, 1):
                # The half-turn: its powers depend on the sign of the axis (either is right).
                out[key][0, 0, 0, 0] = want[0, 0, 0, 0]
            if key == "dual":  # the double cover: real and dual part flip together
                sign = np.sign(np.sum(out[key][..., :4] * want[..., :4], -1, keepdims=True))
                want = sign * want
            assert_close(out[key], want, 1e-10 if key.startswith("pow") else tol, f"{key}, {where}")
        M = out["matrix"]
        homog = np.concatenate([x["v"], np.ones(shape + (1,))], -1)
        assert_close(out["apply"], np.einsum("...ij,...j->...i", M, homog)[..., :3], tol, where)
        assert out["apply_one"].shape == shape + (3,)
        if shape != FULL:
            continue
        for key in ("from_matrix", "from_dual", "from_dual_sf", "components"):
            assert_close(out[key], M, tol, f"{key} round trip, {where}")
        assert_close(out["translation"], x["t"], 0.0, f"translation, {where}")
        assert_close(out["rotation"], M[..., :3, :3], 0.0, f"rotation, {where}")
        assert_close(out["from_rotation"][..., :3, 3], np.zeros(shape + (3,)), 0.0, where)
        assert_close(
            out["from_translation"][..., :3, :3],
            np.broadcast_to(np.eye(3), shape + (3, 3)),
            0.0,
            where,
        )
        assert_close(
            out["a_inv_a"], np.broadcast_to(np.eye(4), shape + (4, 4)), tol, f"a * a.inv(), {where}"
        )
        assert_close(
            out["from_exp"], out["se3_exp"], 1e-15, f"from_exp_coords is se3_exp reordered, {where}"
        )
        assert_close(out["dual_sf"][..., :4], out["wxyz"], 0.0, f"as_dual_quat real part, {where}")
        assert_quat_canonical(out["wxyz"], where)


def _transform(c):
    return RigidTransform.from_exp_coords(c)


def test_jit_vmap_grad_finite_at_identity_and_half_turn():
    points = np.array([[1.0, -2.0, 0.5], [0.3, 0.2, -1.0]])
    axis = np.array([0.0, 0.6, 0.8])
    specials = np.stack(
        [
            np.zeros(6),  # the identity
            np.concatenate([np.pi * axis, [0.5, -1.0, 2.0]]),  # a half-turn
            np.concatenate([1e-8 * axis, [0.5, -1.0, 2.0]]),
        ]
    )

    def loss(c):
        tf = _transform(c)
        return (
            jnp.sum(tf.apply(points) ** 2)
            + jnp.sum(tf.as_exp_coords() * jnp.arange(6.0))
            + jnp.sum(tf.inv().as_dual_quat())
        )

    @fast_jit
    def run(cs):
        batched = _transform(cs).apply(points[0])
        mapped = jax.vmap(lambda c: _transform(c).apply(points[0]))(cs)
        tfs = jax.vmap(_transform)(cs)
        return {
            "batched": batched,
            "mapped": mapped,
            "tree": tfs.as_matrix(),
            "rev": jax.vmap(jax.grad(loss))(cs),
            "round": jax.vmap(jax.jacfwd(lambda c: _transform(c).as_exp_coords()))(cs),
        }

    out = jax.device_get(run(jnp.asarray(specials)))
    assert_close(out["mapped"], out["batched"], 1e-15, "vmap")
    assert out["tree"].shape == (3, 4, 4), "a vmapped RigidTransform is a batch"
    assert np.all(np.isfinite(out["rev"])), "grad finite at the identity and the half-turn"
    assert np.all(np.isfinite(out["round"]))
    # below pi the exp coordinates of from_exp_coords(c) are c: the Jacobian is I.
    assert_close(out["round"][[0, 2]], np.broadcast_to(np.eye(6), (2, 6, 6)), 1e-8, "d(log exp)")
    leaves = jax.tree_util.tree_leaves(_transform(specials))
    assert [leaf.shape for leaf in leaves] == [(3, 4), (3, 3)], "fields wxyz, translation"


def test_bad_values():
    good = np.eye(4)
    bad_row = good.copy()
    bad_row[3] = [1.0, 0.0, 0.0, 1.0]
    reflection = good.copy()
    reflection[0, 0] = -1.0
    with pytest.raises(ValueError, match=r"RigidTransform.from_matrix: Expected last row"):
        RigidTransform.from_matrix(np.stack([good, bad_row]))
    with pytest.raises(ValueError, match=r"RigidTransform.from_matrix: Non-positive determinant"):
        RigidTransform.from_matrix(reflection)
    with pytest.raises(ValueError, match=r"RigidTransform: Non-positive determinant"):
        RigidTransform(reflection)
    tf = RigidTransform.identity(3)
    with pytest.raises(ValueError, match=r"^RigidTransform.mean: Mean of an empty rotation set"):
        RigidTransform.identity(3)[:0].mean()
    with pytest.raises(ValueError, match=r"RigidTransform.mean: .*non-negative"):
        tf.mean(weights=np.array([1.0, -1.0, 1.0]))

    @fast_jit
    def traced(ms, w, dq):
        tf32 = RigidTransform.from_matrix(ms[:1].astype(jnp.float32))
        return {
            "f32": (tf32.as_matrix(), tf32.apply(jnp.ones(3, jnp.float32)), tf32.as_exp_coords()),
            "matrix": RigidTransform.from_matrix(ms).as_matrix(),
            "mean": tf.mean(weights=w).as_matrix(),
            "dual": RigidTransform.from_dual_quat(dq).as_matrix(),
        }

    ms = np.stack([good, bad_row, reflection])
    dq = np.zeros((2, 8))
    dq[0, 3] = 1.0  # the identity, scalar last; row 1 has a zero real part
    out = jax.device_get(traced(ms, np.array([1.0, -1.0, 1.0]), dq))
    assert all(x.dtype == np.float32 for x in out["f32"]), "float32 stays float32"
    assert_close(out["matrix"][0], good, 0.0, "valid matrix next to bad ones")
    assert np.all(np.isnan(out["matrix"][1, :3])), "bad last row: NaN when traced"
    assert np.all(np.isnan(out["matrix"][2, :3, :3])), "reflection: NaN when traced"
    assert np.all(np.isnan(out["mean"][:3])), "negative weight: NaN when traced"
    assert_close(out["dual"][0], good, 0.0, "identity dual quaternion")
    assert np.all(np.isnan(out["dual"][1, :3])), "zero real part: NaN, never a transform"


def test_structural_errors():
    single = RigidTransform.identity()
    many = RigidTransform.from_translation(np.ones((2, 3)))
    for fn, args, pattern in [
        (
            RigidTransform.from_matrix,
            (np.eye(3),),
            r"from_matrix: Expected `matrix` to have shape \(\.\.\., 4, 4\), got \(3, 3\)",
        ),
        (
            RigidTransform.from_translation,
            (np.ones(2),),
            r"from_translation: Expected `translation` to have shape \(\.\.\., 3\), got \(2,\)",
        ),
        (
            RigidTransform.from_exp_coords,
            (np.ones(3),),
            r"from_exp_coords: Expected `exp_coords` to have shape \(\.\.\., 6\)",
        ),
        (
            RigidTransform.from_dual_quat,
            (np.ones(4),),
            r"from_dual_quat: Expected `dual_quat` to have shape \(\.\.\., 8\)",
        ),
        (
            many.apply,
            (np.ones(2),),
            r"apply: Expected vector to have shape \(\.\.\., 3\), got \(2,\)",
        ),
        (many.apply, (np.ones((3, 3)),), r"apply: operands could not be broadcast together"),
        (
            many.__mul__,
            (RigidTransform.identity(3),),
            r"__mul__: Cannot broadcast \(2,\) transforms",
        ),
        (RigidTransform.identity, (2,), None),
    ]:
        if pattern is None:
            with pytest.raises(ValueError, match="Only one of `num` and `shape`"):
                fn(*args, shape=(2,))
            continue
        with pytest.raises(ValueError, match=pattern):
            fn(*args)
    with pytest.raises(TypeError, match="Expected `rotation` to be a `Rotation` instance"):
        without_hook(RigidTransform.from_rotation)(np.eye(3))
    with pytest.raises(TypeError, match="Single transform has no len"):
        len(single)
    with pytest.raises(TypeError, match="Single transform is not subscriptable"):
        single[0]
    with pytest.raises(TypeError, match="Single transform is not iterable"):
        iter(single)
    with pytest.raises(TypeError, match="input must contain RigidTransform objects only"):
        without_hook(RigidTransform.concatenate)([many, np.eye(4)])
    with pytest.raises(TypeError, match="value must be a RigidTransform"):
        without_hook(RigidTransform.__setitem__)(many, 0, np.eye(4))
    with pytest.raises(IndexError):
        many[5]
    # Container behaviour: indexing, setitem (rebinds, the old array unchanged), iteration.
    old = many.translation
    many[1] = RigidTransform.from_translation(np.array([5.0, 6.0, 7.0]))
    assert_close(many.translation, np.array([[1.0, 1, 1], [5, 6, 7]]), 0.0, "setitem")
    assert_close(old, np.ones((2, 3)), 0.0, "the old array is not mutated")
    assert [t.shape for t in many] == [(), ()] and many[:1].shape == (1,)
    assert RigidTransform.concatenate([single, many]).shape == (3,)
    assert_close(RigidTransform(single.as_matrix()).as_matrix(), np.eye(4), 0.0, "constructor")
    assert repr(single).startswith("RigidTransform.from_matrix(array([[1., 0., 0., 0.],")
    with pytest.raises(AttributeError):
        single.translation = np.zeros(3)  # immutable (equinox Module)
