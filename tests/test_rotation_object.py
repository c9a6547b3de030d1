"""`jaxrot.Rotation` (src/jaxrot/_objects/_rotation.py): agreement with SciPy 1.17's
`Rotation` in float64, the identities with the function layer, jit/vmap/grad/pytrees,
single versus stacked semantics, and the bad-value rule.

Most values come from one compiled program over every batch shape (`_program`), checked
with NumPy afterwards."""

import inspect
import pickle
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciPyRotation

import jaxrot
from jaxrot import Rotation

from ._params import BATCH_SHAPES
from .helpers import (
    assert_angles_close,
    assert_close,
    assert_quat_canonical,
    fast_jit,
    without_hook,
)

EULER = ("xyz", "ZXZ")  # as_euler, compared away from gimbal lock
FROM_EULER = ("ZXZ", "y", "XZ")  # from_euler, 1 to 3 axes
POWERS = (-1.5,)  # traced exponents; 2.5 is a concrete one
# Davenport axes: the rows of a fixed rotation (orthogonal, not coordinate axes), and
# (n1, n2, n3) with n3 neither n1 nor orthogonal to it; the number of axes used per order.
_AX = SciPyRotation.from_rotvec([0.4, -0.7, 1.1]).as_matrix()
DAV_AXES = np.stack([_AX[0], _AX[1], np.cos(0.8) * _AX[0] + np.sin(0.8) * _AX[2]])
DAVENPORT = (("e", 3), ("intrinsic", 2), ("i", 1))
GROUPS = (("O", None), (None, "D3"))  # reduce(left, right)


def _inputs(shape, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=shape + (4,))
    small = 0.1 * rng.normal(size=shape + (3, 3))
    R = SciPyRotation.from_quat(q.reshape(-1, 4)).as_matrix().reshape(shape + (3, 3))
    return {
        "q": q,  # not unit
        "q2": rng.normal(size=(4,)),
        "M": R + small,  # not orthogonal, det > 0
        "v": rng.normal(size=shape + (3,)),
        "a": rng.uniform(-1.2, 1.2, size=shape + (3,)),  # away from gimbal lock
        "x": rng.normal(size=(5,) + (1,) * len(shape) + (3,)),
        "w": rng.uniform(0.1, 1.0, size=shape),
        "n": np.array(POWERS),
        "eps": 1e-9 * rng.normal(size=shape + (3,)),
        "va": rng.normal(size=(6, 3)),  # align_vectors: one problem of 6 pairs
        "vb": rng.normal(size=(6, 3)),
    }


def _program(inp):
    """Everything the agreement test compares, for one batch shape (traced)."""
    out = {}
    p = Rotation.from_quat(inp["q"])
    out["from_quat"] = p.as_quat()
    out["from_quat_wxyz"] = Rotation.from_quat(inp["q"], scalar_first=True).as_quat()
    out["init"] = Rotation(inp["q"]).as_quat(scalar_first=True)
    out["as_quat_sf"] = p.as_quat(scalar_first=True)
    out["from_matrix"] = Rotation.from_matrix(inp["M"]).as_matrix()
    out["from_rotvec"] = Rotation.from_rotvec(inp["v"]).as_quat()
    out["from_rotvec_deg"] = Rotation.from_rotvec(inp["v"] * 50.0, degrees=True).as_quat()
    for seq in FROM_EULER:
        a = inp["a"][..., : len(seq)]
        out[f"from_euler_{seq}"] = Rotation.from_euler(seq, a).as_quat()
    out["from_euler_deg"] = Rotation.from_euler(
        "zy", 40.0 * inp["a"][..., :2], degrees=True
    ).as_quat()
    out["as_matrix"] = p.as_matrix()
    out["as_rotvec"] = p.as_rotvec()
    out["as_rotvec_deg"] = p.as_rotvec(degrees=True)
    e = Rotation.from_euler("xyz", inp["a"])
    for seq in EULER:
        out[f"as_euler_{seq}"] = e.as_euler(seq)
    out["as_euler_deg"] = e.as_euler("zyx", degrees=True)
    out["apply"] = p.apply(inp["x"])
    out["apply_inv"] = p.apply(inp["x"], inverse=True)
    r = Rotation.from_quat(inp["q2"])
    out["mul"] = (p * r).as_quat()
    out["rmul"] = (r * p).as_quat()
    for i in range(len(POWERS)):
        out[f"pow_{i}"] = (p ** inp["n"][i]).as_quat()  # traced exponent
    out["inv"] = p.inv().as_quat()
    out["magnitude"] = p.magnitude()
    near = p * Rotation.from_rotvec(inp["eps"])
    out["approx_equal"] = p.approx_equal(near)
    out["approx_equal_tight"] = p.approx_equal(near, atol=1e-12)
    out["approx_equal_deg"] = p.approx_equal(near, atol=1e-10, degrees=True)
    out["mean"] = p.mean().as_quat()
    out["mean_w"] = p.mean(inp["w"]).as_quat()
    if len(inp["w"].shape) == 4:
        out["mean_axis0"] = p.mean(axis=0).as_quat()
        out["mean_axes"] = p.mean(inp["w"], axis=(0, 2)).as_quat()
    # The identities with the function layer.
    u = inp["q"] / jnp.linalg.norm(inp["q"], axis=-1, keepdims=True)
    out["id_quat"] = Rotation.from_quat(u, scalar_first=True).as_quat(scalar_first=True)
    out["id_quat_ref"] = jaxrot.quat_canonicalize(u)
    out["id_mul"] = (p * r).as_matrix() - p.as_matrix() @ r.as_matrix()
    out["id_apply"] = p.apply(inp["x"]) - (p.as_matrix() @ inp["x"][..., None])[..., 0]
    out["id_inv"] = p.inv().as_matrix() - jnp.swapaxes(p.as_matrix(), -1, -2)
    out["id_mag"] = p.magnitude() - jnp.linalg.norm(p.as_rotvec(), axis=-1)
    out["pow_c"] = (p**2.5).as_quat()
    out["id_pow"] = out["pow_c"] - Rotation.from_rotvec(2.5 * out["as_rotvec"]).as_quat()
    a = inp["a"]
    out["id_euler"] = e.as_matrix() - (
        jaxrot.rz(a[..., 2]) @ jaxrot.ry(a[..., 1]) @ jaxrot.rx(a[..., 0])
    )
    out["id_matrix"] = Rotation.from_matrix(inp["M"]).as_matrix() - jaxrot.project_to_rotation(
        inp["M"]
    )
    out["id_rotvec"] = Rotation.from_rotvec(inp["v"]).wxyz - jaxrot.rotvec_to_quat(inp["v"])
    if len(inp["w"].shape) == 1:
        return out  # the newer methods on () and ND only (compile time)
    out["from_mrp"] = Rotation.from_mrp(inp["v"]).as_quat()  # |p| > 1 too
    out["as_mrp"] = p.as_mrp()
    for order, k in DAVENPORT:
        a = inp["a"][..., :k]
        out[f"from_dav_{order}"] = Rotation.from_davenport(DAV_AXES[:k], order, a).as_quat()
        out[f"as_dav_{order}"] = p.as_davenport(DAV_AXES, order)
    out["from_dav_deg"] = Rotation.from_davenport(
        DAV_AXES[0], "e", 50.0 * inp["a"][..., :1], degrees=True
    ).as_quat()
    for left, right in GROUPS:
        g = [None if x is None else Rotation.create_group(x) for x in (left, right)]
        red, i, j = p.reduce(*g, return_indices=True)
        out[f"reduce_{left}_{right}"] = red.as_quat()
        out[f"reduce_idx_{left}_{right}"] = i if j is None else j
    if not inp["w"].shape:
        rot, rssd, sens = Rotation.align_vectors(
            inp["va"], inp["vb"], inp["w"] + inp["va"][:, 0] ** 2, True
        )
        out["align"], out["align_rssd"], out["align_sens"] = rot.as_quat(), rssd, sens
        rot1, rssd1 = Rotation.align_vectors(inp["va"][0], inp["vb"][0])
        out["align_1"], out["align_1_rssd"] = rot1.as_quat(), rssd1
    return out


@pytest.fixture(scope="module")
def results():
    inputs = [_inputs(s, seed=i) for i, s in enumerate(BATCH_SHAPES)]
    outs = fast_jit(lambda xs: [_program(x) for x in xs])(inputs)
    return list(zip(BATCH_SHAPES, inputs, outs, strict=True))


def _sp_quat(rot):
    return rot.as_quat(canonical=True)


def test_agrees_with_scipy(results):
    S = SciPyRotation
    for shape, inp, out in results:
        ctx = f"batch {shape}"
        p = S.from_quat(inp["q"])
        r = S.from_quat(inp["q2"])
        # jaxrot's quaternions are canonical, so SciPy's are compared with canonical=True.
        want = {
            "from_quat": _sp_quat(p),
            "from_quat_wxyz": _sp_quat(S.from_quat(inp["q"], scalar_first=True)),
            "init": p.as_quat(canonical=True, scalar_first=True),
            "as_quat_sf": p.as_quat(canonical=True, scalar_first=True),
            "from_matrix": S.from_matrix(inp["M"]).as_matrix(),
            "from_rotvec": _sp_quat(S.from_rotvec(inp["v"])),
            "from_rotvec_deg": _sp_quat(S.from_rotvec(inp["v"] * 50.0, degrees=True)),
            "as_matrix": p.as_matrix(),
            "as_rotvec": p.as_rotvec(),
            "as_rotvec_deg": p.as_rotvec(degrees=True),
            "apply": p.apply(inp["x"]),
            "apply_inv": p.apply(inp["x"], inverse=True),
            "mul": _sp_quat(p * r),
            "rmul": _sp_quat(r * p),
            "inv": _sp_quat(p.inv()),
            "magnitude": p.magnitude(),
            "mean": _sp_quat(p.mean()),
        }
        if shape:  # SciPy takes no weights for a single rotation
            want["mean_w"] = _sp_quat(p.mean(inp["w"]))
        for seq in FROM_EULER:
            a = inp["a"][..., : len(seq)]
            want[f"from_euler_{seq}"] = _sp_quat(S.from_euler(seq, a))
        want["from_euler_deg"] = _sp_quat(S.from_euler("zy", 40 * inp["a"][..., :2], degrees=True))
        for i, n in enumerate(POWERS):
            want[f"pow_{i}"] = _sp_quat(p**n)
        want["pow_c"] = _sp_quat(p**2.5)
        if len(shape) == 4:
            want["mean_axis0"] = _sp_quat(p.mean(axis=0))
            want["mean_axes"] = _sp_quat(p.mean(inp["w"], axis=(0, 2)))
        for key, value in want.items():
            assert np.shape(out[key]) == np.shape(value), f"{ctx}: {key}"
            assert_close(out[key], value, 1e-12, f"{ctx}: {key}")
        e = S.from_euler("xyz", inp["a"])
        for seq in EULER:
            assert_angles_close(out[f"as_euler_{seq}"], e.as_euler(seq), 1e-12, f"{ctx}: {seq}")
        assert_close(out["as_euler_deg"], e.as_euler("zyx", degrees=True), 1e-10, ctx)
        near = p * S.from_rotvec(inp["eps"])
        for key, kw in [("approx_equal", {}), ("approx_equal_tight", {"atol": 1e-12})]:
            np.testing.assert_array_equal(out[key], p.approx_equal(near, **kw).reshape(shape))
        np.testing.assert_array_equal(
            out["approx_equal_deg"],
            p.approx_equal(near, atol=1e-10, degrees=True).reshape(shape),
        )
        assert np.any(out["approx_equal"]) and not np.all(out["approx_equal_tight"]), ctx
        assert_quat_canonical(out["as_quat_sf"], ctx)
        assert_quat_canonical(out["init"], ctx)
        if len(shape) != 1:
            _check_newer_methods(shape, inp, out, p, ctx)


def _check_newer_methods(shape, inp, out, p, ctx):
    """MRPs, Davenport angles, reduce and align_vectors against SciPy (shapes () and ND)."""
    S = SciPyRotation
    want = {}
    want["from_mrp"] = _sp_quat(S.from_mrp(inp["v"]))
    want["as_mrp"] = p.as_mrp()
    for order, k in DAVENPORT:
        a = inp["a"][..., :k]
        want[f"from_dav_{order}"] = _sp_quat(S.from_davenport(DAV_AXES[:k], order, a))
    want["from_dav_deg"] = _sp_quat(
        S.from_davenport(DAV_AXES[0], "e", 50.0 * inp["a"][..., :1], degrees=True)
    )
    for left, right in GROUPS:
        g = [None if x is None else S.create_group(x) for x in (left, right)]
        # SciPy's ND reduce fails (its NumPy ND path): the flat batch, reshaped.
        flat = p if len(shape) < 2 else S.from_quat(inp["q"].reshape(-1, 4))
        red, i, j = flat.reduce(*g, return_indices=True)
        idx = i if j is None else j  # shape (1,) for a single rotation
        want[f"reduce_{left}_{right}"] = _sp_quat(red).reshape(shape + (4,))
        want[f"reduce_idx_{left}_{right}"] = idx if not shape else idx.reshape(shape)
    if not shape:
        w = inp["w"] + inp["va"][:, 0] ** 2
        rot, rssd, sens = S.align_vectors(inp["va"], inp["vb"], w, True)
        want.update(align=_sp_quat(rot), align_rssd=rssd, align_sens=sens)
        rot1, rssd1 = S.align_vectors(inp["va"][0], inp["vb"][0])
        want.update(align_1=_sp_quat(rot1), align_1_rssd=rssd1)
    for key, value in want.items():
        assert np.shape(out[key]) == np.shape(value), f"{ctx}: {key}"
        assert_close(out[key], value, 1e-12, f"{ctx}: {key}")
    for order, _ in DAVENPORT:
        want_dav = p.as_davenport(DAV_AXES, order)
        assert_angles_close(out[f"as_dav_{order}"], want_dav, 1e-12, f"{ctx}: {order}")


def test_identities_with_the_function_layer(results):
    for shape, _, out in results:
        ctx = f"batch {shape}"
        assert_close(out["id_quat"], out["id_quat_ref"], 1e-15, f"{ctx}: from_quat/as_quat")
        for key in ("id_mul", "id_apply", "id_inv", "id_mag", "id_pow", "id_euler", "id_matrix"):
            assert_close(out[key], np.zeros(np.shape(out[key])), 1e-14, f"{ctx}: {key}")
        np.testing.assert_array_equal(out["id_rotvec"], 0.0)


def test_exact_special_powers_and_identity():
    p = Rotation.from_quat(np.random.default_rng(3).normal(size=(2, 4)))
    np.testing.assert_array_equal((p**0).as_quat(), Rotation.identity(2).as_quat())
    np.testing.assert_array_equal((p**1).as_quat(), p.as_quat())
    np.testing.assert_array_equal((p**-1).as_quat(), p.inv().as_quat())
    np.testing.assert_array_equal((p ** np.array([1.0])).as_quat(), p.as_quat())
    assert Rotation.identity().single and Rotation.identity(shape=(2, 3)).shape == (2, 3)
    np.testing.assert_array_equal(
        Rotation.identity(shape=3).as_quat(), SciPyRotation.identity(3).as_quat()
    )
    assert repr(Rotation.identity()) == repr(SciPyRotation.identity())
    # normalize=False keeps the values and picks the canonical sign only.
    u = -np.array([0.0, 0.6, 0.0, 0.8])
    np.testing.assert_array_equal(
        Rotation(u, normalize=False).wxyz, jaxrot.quat_canonicalize(jaxrot.quat_from_xyzw(u))
    )
    np.testing.assert_array_equal(Rotation(2 * u, normalize=False).as_quat(), -2 * u)


def test_random():
    for kw in [{}, {"num": 4}, {"shape": (2, 3)}]:
        ours, theirs = Rotation.random(rng=7, **kw), SciPyRotation.random(rng=7, **kw)
        assert ours.shape == theirs.shape and ours.single == theirs.single
        assert_close(ours.as_quat(), theirs.as_quat(canonical=True), 1e-15, str(kw))
    gen = Rotation.random(3, rng=np.random.default_rng(1))
    assert_close(gen.as_matrix(), SciPyRotation.random(3, rng=1).as_matrix(), 1e-15)
    key = jax.random.key(0)
    np.testing.assert_array_equal(
        Rotation.random(shape=(2, 5), rng=key).wxyz, jaxrot.quat_random(key, (2, 5))
    )
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    batched = fast_jit(jax.vmap(lambda k: Rotation.random(rng=k)))(keys)
    assert batched.shape == (3,)
    np.testing.assert_array_equal(batched.wxyz[1], Rotation.random(rng=keys[1]).wxyz)
    with pytest.raises(ValueError, match="Only one of `num` or `shape`"):
        Rotation.random(2, shape=(2,))
    # SciPy's legacy keyword, with its legacy stream: a seed or a RandomState.
    theirs = SciPyRotation.random(3, random_state=5).as_quat(canonical=True)
    for state in (5, np.random.RandomState(5)):
        ours = Rotation.random(3, random_state=state)
        assert_close(ours.as_quat(), theirs, 1e-15, "random_state")
    with pytest.raises(TypeError, match="not both"):
        Rotation.random(3, rng=1, random_state=1)


def test_jit_vmap_and_pytrees():
    rng = np.random.default_rng(4)
    q, v = rng.normal(size=(6, 4)), rng.normal(size=(6, 3))
    r = Rotation.from_quat(q)
    seen = []

    def f(rot, x):
        seen.append(rot.single)
        return rot.apply(x), rot.inv()

    applied, inverse = fast_jit(jax.vmap(f))(r, v)
    assert seen == [True]  # inside vmap the rotation is the single element
    assert isinstance(inverse, Rotation) and inverse.shape == (6,)
    assert_close(applied, r.apply(v), 1e-14)
    assert_close(inverse.wxyz, r.inv().wxyz, 1e-15)
    made = jax.vmap(Rotation.from_rotvec)(v)  # a Rotation as the return value of vmap
    assert_close(made.wxyz, Rotation.from_rotvec(v).wxyz, 1e-15)
    # jit with a Rotation in and out; the pytree has the one leaf.
    composed = fast_jit(lambda a, b: a * b)(r, r[0])
    assert_close(composed.wxyz, (r * r[0]).wxyz, 1e-15)
    leaves, treedef = jax.tree_util.tree_flatten(r)
    assert len(leaves) == 1 and leaves[0] is r.wxyz
    back = jax.tree_util.tree_unflatten(treedef, [2 * leaves[0]])
    assert isinstance(back, Rotation) and back.shape == (6,)
    np.testing.assert_array_equal(back.wxyz, 2 * r.wxyz)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(r)).wxyz, r.wxyz)


def test_gradients_finite_at_special_points():
    x = jnp.array([0.3, -1.2, 2.0])

    def loss(v):
        return Rotation.from_rotvec(v).apply(x).sum()

    def ref(v):
        return (jaxrot.rotvec_to_matrix(v) @ x).sum()

    half = jnp.array([np.pi, 0.0, 0.0])
    points = jnp.stack([jnp.zeros(3), half, jnp.array([0.2, -0.4, 0.9])])

    def all_derivatives(vs):
        g = jax.vmap(jax.grad(loss))(vs)
        jf = jax.vmap(jax.jacfwd(lambda v: Rotation.from_rotvec(v).as_quat()))(vs)
        jr = jax.vmap(jax.jacrev(lambda v: Rotation.from_rotvec(v).as_matrix()))(vs)
        mag = jax.vmap(jax.grad(lambda v: (Rotation.from_rotvec(v) ** 0.5).magnitude()))(vs)
        # grad through from_quat, mul, inv, apply and mean.
        quat = jax.vmap(
            jax.grad(
                lambda v: (
                    Rotation.concatenate([Rotation.from_rotvec(v), Rotation.from_rotvec(-v)])
                    .mean()
                    .apply(x)
                    .sum()
                    + (Rotation.from_rotvec(v) * Rotation.from_rotvec(v).inv()).apply(x).sum()
                )
            )
        )(vs)
        # grad through from_matrix (projection to SO(3), Shepperd) at rotation matrices.
        mat = jax.vmap(
            jax.grad(lambda v: Rotation.from_matrix(jaxrot.rotvec_to_matrix(v)).apply(x).sum())
        )(vs)
        return g, jax.vmap(jax.grad(ref))(vs), jf, jr, mag, quat, mat

    g, g_ref, jf, jr, mag, quat, mat = fast_jit(all_derivatives)(points)
    named = [("grad", g), ("jacfwd", jf), ("jacrev", jr), ("pow", mag), ("mean", quat)]
    for name, value in named + [("from_matrix", mat)]:
        assert np.all(np.isfinite(value)), name
    assert_close(mat, g_ref, 1e-10, "grad through from_matrix")
    assert_close(g, g_ref, 1e-12, "grad of apply against rotvec_to_matrix")


def test_single_and_stacked_semantics():
    S = SciPyRotation
    q = np.random.default_rng(5).normal(size=(4, 4))
    cases = [
        (Rotation.from_quat(q[0]), S.from_quat(q[0])),
        (Rotation.from_quat(q[:1]), S.from_quat(q[:1])),
        (Rotation.from_euler("x", 0.3), S.from_euler("x", 0.3)),
        (Rotation.from_euler("x", [0.3]), S.from_euler("x", [0.3])),
        (Rotation.from_euler("x", [[0.3]]), S.from_euler("x", [[0.3]])),
        (Rotation.from_quat(q).mean(), S.from_quat(q).mean()),
        (Rotation.identity(1), S.identity(1)),
        (Rotation.from_mrp(q[0, :3]), S.from_mrp(q[0, :3])),
        (Rotation.from_davenport([0, 0, 1], "e", 0.3), S.from_davenport([0, 0, 1], "e", 0.3)),
        (
            Rotation.from_davenport([[0, 0, 1]], "e", [0.3]),
            S.from_davenport([[0, 0, 1]], "e", [0.3]),
        ),
        (
            Rotation.from_davenport([0, 0, 1], "e", [[0.3]]),
            S.from_davenport([0, 0, 1], "e", [[0.3]]),
        ),
        (
            Rotation.from_davenport(np.eye(3), "i", q[:2, :3]),
            S.from_davenport(np.eye(3), "i", q[:2, :3]),
        ),
        (Rotation.create_group("C1"), S.create_group("C1")),
    ]
    for ours, theirs in cases:
        assert ours.single == theirs.single and ours.shape == theirs.shape, theirs
    single = cases[0][0]
    for op in (len, iter, lambda r: r[0]):
        with pytest.raises(TypeError):
            op(single)
    with pytest.raises(TypeError):
        single[0] = single
    r = Rotation.from_quat(q)
    s = S.from_quat(q)
    assert len(r) == 4 and [p.single for p in r] == [True] * 4
    assert_close(Rotation.concatenate(list(r)).as_quat(), s.as_quat(canonical=True), 1e-15)
    for idx in (1, -1, slice(1, 3), [0, 2], np.array([True, False, True, True]), []):
        ours, theirs = r[idx], s[idx]
        assert ours.shape == theirs.shape, idx
        assert_close(ours.as_quat(), theirs.as_quat(canonical=True), 1e-15, str(idx))
    np.testing.assert_array_equal(r[...].wxyz, r.wxyz)
    with pytest.raises(IndexError):
        r[4]
    old = r.wxyz
    r[1:3] = Rotation.identity()
    s[1:3] = S.identity()
    assert_close(r.as_quat(), s.as_quat(canonical=True), 1e-15)
    np.testing.assert_array_equal(old, Rotation.from_quat(q).wxyz)  # not mutated
    # Under the suite's annotation check, `value: Rotation` rejects an array first; our own
    # check (what users get) says the same.
    with pytest.raises(TypeError, match="parameter 'value'"):
        r[0] = q[0]
    with pytest.raises(TypeError, match="Rotation object"):
        without_hook(Rotation.__setitem__)(r, 0, q[0])
    nd = Rotation.from_rotvec(np.ones((2, 3, 3)))
    assert nd.shape == (2, 3) and len(nd) == 2 and nd[1].shape == (3,)
    both = Rotation.concatenate([single, r])
    assert both.shape == (5,)
    # Broadcasting as SciPy: the result shape of apply and of composition.
    a, b = Rotation.random(shape=(5, 1), rng=0), Rotation.random(shape=(1, 6), rng=1)
    assert (a * b).shape == (5, 6) and a.apply(np.ones((1, 6, 3))).shape == (5, 6, 3)
    assert single.apply(np.ones(3)).shape == (3,)
    # float32 stays float32 (SciPy computes in float64).
    r32 = Rotation.from_quat(q.astype(np.float32))
    assert r32.wxyz.dtype == np.float32 and r32.apply(np.ones(3, np.float32)).dtype == np.float32
    assert Rotation.identity(1).apply(np.ones(3)).shape == (1, 3)


def test_bad_values_raise_when_concrete_and_give_nan_when_traced():
    zero, reflection = np.zeros(4), np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ValueError, match="zero norm"):
        Rotation.from_quat(zero)
    with pytest.raises(ValueError, match="zero norm"):
        Rotation(np.stack([np.ones(4), zero]))
    for M in (reflection, -np.eye(3), np.zeros((3, 3))):
        with pytest.raises(ValueError, match="Non-positive determinant"):
            Rotation.from_matrix(M)
    r = Rotation.random(3, rng=0)
    with pytest.raises(ValueError, match="non-negative"):
        r.mean(np.array([1.0, -1.0, 1.0]))
    skew = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 1.0], [1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="must be orthogonal"):
        Rotation.from_davenport(skew, "e", np.zeros(3))
    with pytest.raises(ValueError, match="must be orthogonal"):
        r.as_davenport(skew, "e")
    a, b = np.eye(3), np.eye(3)[::-1]
    for args, pattern in [
        ((a, b, [1.0, -1.0, 1.0]), "may not contain negative"),
        ((a, b, [np.inf, np.inf, 1.0]), "Only one infinite weight"),
        ((np.zeros(3), b[0]), "zero length primary"),
        ((a, b, [np.inf, 1.0, 1.0], True), "Cannot return sensitivity"),
    ]:
        with pytest.raises(ValueError, match=pattern):
            Rotation.align_vectors(*args)
    for group, axis in [(1, "Z"), ("C2", 0)]:
        with pytest.raises(ValueError, match="must be a string|`axis` must be one of"):
            Rotation.create_group(group, axis)

    def traced_new(axes, w):
        return (
            Rotation.from_davenport(axes, "e", np.zeros(3)).wxyz,
            r.as_davenport(axes, "e"),
            Rotation.align_vectors(a, b, w)[0].wxyz,
        )

    for value in fast_jit(traced_new)(skew, np.array([1.0, -1.0, 1.0])):
        assert np.all(np.isnan(value))

    def traced(q, M, w):
        return (
            Rotation.from_quat(q).wxyz,
            Rotation.from_matrix(M).wxyz,
            r.mean(w).wxyz,
        )

    q = np.stack([zero, np.ones(4)])
    M = np.stack([reflection, np.eye(3)])
    out = fast_jit(traced)(q, M, np.array([1.0, -1.0, 1.0]))
    for value in out[:2]:
        assert np.all(np.isnan(value[0])) and np.all(np.isfinite(value[1]))
    assert np.all(np.isnan(out[2]))


def test_structural_errors_name_method_argument_and_shapes():
    """Shape errors carry SciPy's phrase (what SciPy's tests match, `tools/scipy_suite`)
    and jaxrot's rule: the method, the argument, the expected and the received shape."""
    r = Rotation.random(3, rng=0)
    cases = [
        (
            lambda: Rotation.from_quat(np.ones(3)),
            r"^Rotation.from_quat: Expected `quat` to have shape \(\.\.\., 4\), got \(3,\)\.",
        ),
        (
            lambda: Rotation(np.ones((2, 5))),
            r"^Rotation: Expected `quat` to have shape \(\.\.\., 4\), got \(2, 5\)\.",
        ),
        (
            lambda: Rotation.from_matrix(np.ones((3, 2))),
            r"Rotation.from_matrix: Expected `matrix` to have shape \(\.\.\., 3, 3\), "
            r"got \(3, 2\)\.",
        ),
        (
            lambda: Rotation.from_rotvec(np.ones((2, 4))),
            r"Rotation.from_rotvec: Expected `rot_vec` to have shape \(\.\.\., 3\), got \(2, 4\) "
            r"\(`rot_vec`: the argument `rotvec`\)\.",
        ),
        (
            lambda: Rotation.from_euler("xy", np.ones(3)),
            r"Rotation.from_euler: Expected last dimension of `angles` to match number of "
            r"sequence axes specified, shape \(\.\.\., 2\) for seq 'xy', got \(3,\)\.",
        ),
        (lambda: Rotation.from_euler("xxy", np.ones(3)), r"Rotation.from_euler: argument `seq`"),
        (lambda: r.as_euler("xy"), r"Rotation.as_euler: argument `seq`"),
        (
            lambda: r.apply(np.ones(2)),
            r"Rotation.apply: Expected input of shape \(\.\.\., 3\) as `vectors`, got \(2,\)\.",
        ),
        (
            lambda: r.apply(np.ones((2, 3))),
            r"Rotation.apply: Cannot broadcast \(3,\) rotations to \(2,\) vectors "
            r"\(`vectors` of shape \(2, 3\)\)\.",
        ),
        (
            lambda: r * Rotation.random(2, rng=0),
            r"Rotation.__mul__: Cannot broadcast \(3,\) rotations in first \(`self`\) to "
            r"\(2,\) rotations in second object \(`other`\)\.",
        ),
        (
            lambda: r.approx_equal(Rotation.random(2, rng=0)),
            r"Rotation.approx_equal: Expected broadcastable shapes in both rotations, got "
            r"`self` of shape \(3,\) and `other` of shape \(2,\)\.",
        ),
        (
            lambda: r ** np.ones(2),
            r"Rotation.__pow__: .*argument `n` must have shape \(\) or \(1,\), got \(2,\)",
        ),
        (lambda: r.mean(axis=1), r"Rotation.mean: axis"),
        (
            lambda: r.mean(np.ones(2)),
            r"Rotation.mean: Expected `weights` to be broadcastable to rotation shape \(3,\), "
            r"got \(2,\)\.",
        ),
        (
            lambda: r.mean(np.ones((2, 3))),
            r"Rotation.mean: Expected `weights` to be broadcastable to rotation shape \(3,\), "
            r"got \(2, 3\)\.",
        ),
        (lambda: Rotation.identity(2, shape=(2,)), r"Only one of `num` or `shape`"),
        (
            lambda: Rotation.from_mrp(np.ones(2)),
            r"Rotation.from_mrp: Expected `mrp` to have shape \(\.\.\., 3\), got \(2,\)\.",
        ),
        (
            lambda: Rotation.from_davenport(np.eye(4)[:, :3], "e", np.ones(4)),
            r"Rotation.from_davenport: Expected `axes` to have shape \(3,\) or "
            r"\(\.\.\., k, 3\), up to 3 axes \(k from 1 to 3\), got \(4, 3\)\.",
        ),
        (
            lambda: Rotation.from_davenport(np.eye(3)[:2], "e", np.ones(3)),
            r"Rotation.from_davenport: Expected `angles` to match number of axes, shape "
            r"\(\.\.\., 2\) for 2 axes, got \(3,\)\.",
        ),
        (
            lambda: Rotation.from_davenport(np.stack([np.eye(3)] * 2), "e", np.ones((3, 3))),
            r"Rotation.from_davenport: Expected `angles` to match the axes, got `angles` of "
            r"batch shape \(3,\) and `axes` of batch shape \(2,\), which do not broadcast\.",
        ),
        (lambda: Rotation.from_davenport(np.eye(3), "E", np.ones(3)), r"order should be"),
        (
            lambda: r.as_davenport(np.eye(3)[:2], "e"),
            r"Rotation.as_davenport: Expected `axes` \(3 axes as rows\) to have shape "
            r"\(\.\.\., 3, 3\), got \(2, 3\)\.",
        ),
        (
            lambda: r.as_davenport(np.stack([np.eye(3)] * 2), "e"),
            r"Rotation.as_davenport: Expected `axes` to match number of rotations, got `axes` "
            r"of batch shape \(2,\) for rotations of shape \(3,\)",
        ),
        (
            lambda: Rotation.align_vectors(np.ones(4), np.ones(3)),
            r"Rotation.align_vectors: Expected input `a` to have shape \(3,\), \(N, 3\) or "
            r"\(\.\.\., N, 3\), got \(4,\)\.",
        ),
        (
            lambda: Rotation.align_vectors(np.ones(3), np.ones((2, 4))),
            r"Rotation.align_vectors: Expected input `b` to have shape .*, got \(2, 4\)\.",
        ),
        (
            lambda: Rotation.align_vectors(np.ones((2, 3)), np.ones((3, 3))),
            r"Rotation.align_vectors: Expected inputs `a` and `b` to have same shapes "
            r"\(\.\.\., N, 3\) .*, got \(2, 3\) and \(3, 3\)\.",
        ),
        (
            lambda: Rotation.align_vectors(np.ones((2, 2, 3)), np.ones((3, 2, 3))),
            r"Rotation.align_vectors: Expected inputs `a` and `b` to have same shapes .*"
            r"got \(2, 2, 3\) and \(3, 2, 3\)\.",
        ),
        (
            lambda: Rotation.align_vectors(np.ones((2, 3)), np.ones((2, 3)), np.ones(3)),
            r"Rotation.align_vectors: Expected `weights` to have number of values equal to "
            r"number of input vectors, shape \(\.\.\., 2\), got \(3,\)\.",
        ),
        (
            lambda: Rotation.align_vectors(np.ones((2, 3)), np.ones((2, 3)), 1.0),
            r"Rotation.align_vectors: Expected `weights` to be 1 dimensional.*got shape \(\)\.",
        ),
        (
            lambda: Rotation.align_vectors(np.ones((2, 2, 3)), np.ones((2, 3)), np.ones((3, 2))),
            r"Rotation.align_vectors: Expected `weights` of shape \(3, 2\) to broadcast "
            r"against the batch \(2,\) of `a` and `b`\.",
        ),
    ]
    for call, pattern in cases:
        with pytest.raises(ValueError, match=pattern):
            jax.eval_shape(call)
    # identity and random are staticmethods, as SciPy's, so that Python's TypeError counts
    # the positional arguments as SciPy's ("takes from 0 to 1"; the annotation hook's
    # wrapper words it otherwise, so the structure is checked here, the text by the suite).
    for name, n_positional in (("identity", 1), ("random", 2)):
        assert isinstance(inspect.getattr_static(Rotation, name), staticmethod), name
        params = inspect.signature(getattr(Rotation, name)).parameters.values()
        assert sum(p.kind == p.POSITIONAL_OR_KEYWORD for p in params) == n_positional, name
    with pytest.raises(TypeError):
        Rotation.identity(3, 3)
    with pytest.raises(TypeError):
        Rotation.random(1, 0, None)


def test_warnings_as_scipy():
    locked = Rotation.from_euler("xyz", [0.1, np.pi / 2, 0.3])
    with pytest.warns(UserWarning, match="Gimbal lock"):
        angles = locked.as_euler("xyz")
    expected = SciPyRotation.from_euler("xyz", [0.1, np.pi / 2, 0.3])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert_close(angles, expected.as_euler("xyz"), 1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        locked.as_euler("xyz", suppress_warnings=True)
        fast_jit(lambda r: r.as_euler("xyz"))(locked)  # traced: no warning, no error
    zxz = np.eye(3)[[2, 0, 2]]
    with pytest.warns(UserWarning, match="Gimbal lock"):
        Rotation.from_euler("zxz", [0.3, 0.0, 0.2]).as_davenport(zxz, "e")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Rotation.from_euler("zxz", [0.3, 0.0, 0.2]).as_davenport(zxz, "e", suppress_warnings=True)
        Rotation.from_euler("zxz", [0.3, 0.1, 0.2]).as_davenport(zxz, "e")
    with pytest.warns(UserWarning, match="atol must be set"):
        locked.approx_equal(locked, degrees=True)
