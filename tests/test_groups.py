"""The finite rotation groups (`quat_group`) and the reduction by them (`quat_reduce`),
against SciPy's `Rotation.create_group` and `Rotation.reduce` (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot

from .helpers import (
    assert_close,
    assert_quat_canonical,
    assert_quat_close,
    fast_jit,
    sp_quat_to_matrix,
    without_hook,
)

NS = range(1, 13)
# SciPy's test names (tests/test_rotation_groups.py), each with its order, and the axes.
ORDERS = {"I": 60, "O": 24, "T": 12, **{f"C{n}": n for n in NS}, **{f"D{n}": 2 * n for n in NS}}
CASES = [(g, a) for g in ORDERS for a in ("XYZ" if g[0] in "CD" else "Z")]


def _scipy_group(group, axis):
    return np.roll(Rotation.create_group(group, axis).as_quat(), 1, -1)


def _np_mul(a, b):
    """The Hamilton product in NumPy (scalar first), broadcasting."""
    a0, a1, a2, a3 = np.moveaxis(a, -1, 0)
    b0, b1, b2, b3 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ],
        -1,
    )


def _member_distance(x, g):
    """For each quaternion of x, the distance (up to sign, max norm) to the nearest of g."""
    d = np.minimum(np.abs(x[:, None, :] - g[None]).max(-1), np.abs(x[:, None, :] + g[None]).max(-1))
    return d.min(-1)


def test_groups_are_scipys_groups():
    """All 75 groups (SciPy's names, every axis): the order, unit norm, canonical, no two
    elements the same rotation, identity present, closed under quat_multiply (up to sign)
    and under quat_inverse, and SciPy's elements in SciPy's order (up to sign)."""
    groups = {c: np.asarray(jaxrot.quat_group(c[0], axis=c[1])) for c in CASES}
    # Every product g_i g_j and every inverse, in one program.
    a = np.concatenate([np.repeat(g, len(g), 0) for g in groups.values()])
    b = np.concatenate([np.tile(g, (len(g), 1)) for g in groups.values()])
    allg = np.concatenate(list(groups.values()))
    prod, inv = fast_jit(lambda a, b, g: (jaxrot.quat_multiply(a, b), jaxrot.quat_inverse(g)))(
        a, b, allg
    )
    prod, inv = np.asarray(prod), np.asarray(inv)
    start_p = start_g = 0
    for (group, axis), g in groups.items():
        n = ORDERS[group]
        what = f"{group} axis {axis}"
        assert g.shape == (n, 4) and g.dtype == np.float64, what
        assert_close(np.linalg.norm(g, axis=-1), np.ones(n), 4e-16, what)
        assert_quat_canonical(g, what)
        d = np.minimum(np.abs(g[:, None] - g[None]).max(-1), np.abs(g[:, None] + g[None]).max(-1))
        assert np.all(d[~np.eye(n, dtype=bool)] > 1e-3), f"{what}: duplicate elements"
        assert np.any(np.all(g == [1.0, 0.0, 0.0, 0.0], -1)), f"{what}: no identity"
        p = prod[start_p : start_p + n * n]
        assert _member_distance(p, g).max() < 1e-14, f"{what}: not closed"
        assert _member_distance(inv[start_g : start_g + n], g).max() < 1e-15, f"{what}: inverses"
        start_p, start_g = start_p + n * n, start_g + n
        ref = _scipy_group(group, axis)
        assert_quat_close(g, ref, 4e-16, f"{what} vs SciPy, in order")  # measured 3.3e-16


def _polyhedron(group, axis):
    """The vertices of the solid whose rotations the group is (SciPy's tests' solids)."""
    phi = (1 + np.sqrt(5)) / 2
    if group == "I":
        x = np.array([[0, -1, -phi], [0, -1, phi], [0, 1, -phi], [0, 1, phi]])
        return np.concatenate([np.roll(x, k, 1) for k in range(3)])
    if group == "O":
        return np.concatenate([np.eye(3), -np.eye(3)])
    if group == "T":
        return np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    n, a = int(group[1:]), "XYZ".index(axis)
    t = 2 * np.pi * np.arange(n) / n
    ring = np.stack([np.zeros(n), np.cos(t), np.sin(t)], -1)
    if group[0] == "C":  # a pyramid: the ring and an apex on the axis
        pts = np.concatenate([ring, [[1.0, 0, 0]]])
    else:  # a prism: two rings
        pts = np.concatenate([ring - [1.0, 0, 0], ring + [1.0, 0, 0]])
    return np.roll(pts, a, 1)


def test_groups_fix_their_solids():
    """Every element maps the solid's vertices onto themselves (a permutation)."""
    for group, axis in CASES:
        P = _polyhedron(group, axis)
        R = sp_quat_to_matrix(np.asarray(jaxrot.quat_group(group, axis=axis)))
        moved = np.einsum("gij,pj->gpi", R, P)
        d = np.linalg.norm(moved[:, :, None] - P[None, None], axis=-1)  # (g, p, p')
        assert d.min(-1).max() < 1e-12, (group, axis)
        assert np.all(np.sort(d.argmin(-1), -1) == np.arange(len(P))), (group, axis)


def test_exact_entries():
    """Half-turns have w == 0 exactly; cos pi/4 == sin pi/4; the multiples of pi/6 give 1/2."""
    for group in ("I", "O", "D7", "C8", "D12"):
        g = np.asarray(jaxrot.quat_group(group, axis="Y"))
        assert np.all((g[:, 0] == 0) | (np.abs(g[:, 0]) > 1e-3)), group
    c4 = np.asarray(jaxrot.quat_group("C4", axis="X"))
    assert c4[1, 0] == c4[1, 1] == np.sqrt(0.5)
    assert np.asarray(jaxrot.quat_group("C3"))[1, 0] == 0.5  # cos pi/3
    assert np.asarray(jaxrot.quat_group("C6"))[1, 3] == 0.5  # sin pi/6
    assert np.asarray(jaxrot.quat_group("D3"))[4, 1] == 0.5  # cos of the axis at pi/3


def test_group_dtype_jit_and_axes():
    f32 = jax.jit(lambda: jaxrot.quat_group("O", dtype=jnp.float32))()
    assert f32.dtype == jnp.float32 and f32.shape == (24, 4)
    assert jaxrot.quat_group("I").dtype == jnp.float64  # the default float (x64 on here)
    # Lowercase axes as SciPy; the axis is the rotation axis of the cyclic part.
    assert np.array_equal(jaxrot.quat_group("D5", axis="x"), jaxrot.quat_group("D5", axis="X"))
    assert np.array_equal(jaxrot.quat_group("T", axis="y"), jaxrot.quat_group("T"))
    c3y = np.asarray(jaxrot.quat_group("C3", axis="Y"))
    assert np.all(c3y[:, [1, 3]] == 0) and c3y[1, 2] > 0


@pytest.mark.parametrize(
    "group,axis,match",
    [
        ("Q", "Z", "`group` must be one of 'I', 'O', 'T', 'Dn', 'Cn'"),
        ("C ", "Z", "`group` must be one of"),
        ("DA", "Z", "`group` must be one of"),
        ("I2", "Z", "`group` must be one of"),
        ("", "Z", "`group` must be one of"),
        ("C0", "Z", "Group order must be positive"),
        ("D0", "Z", "Group order must be positive"),
        ("C1", "A", "`axis` must be one of 'X', 'Y', 'Z'"),
        ("C1", "XY", "`axis` must be one of"),
        ("C1", "", "`axis` must be one of"),
    ],
)
def test_group_errors_at_trace_time(group, axis, match):
    with pytest.raises(ValueError, match=match) as info:
        jax.jit(lambda: jaxrot.quat_group(group, axis=axis))()
    assert str(info.value).startswith("quat_group: argument `")


def test_group_not_a_string():
    """Without the hook (whose annotation check raises a TypeError first), SciPy's error."""
    fn = without_hook(jaxrot.quat_group)
    for bad in (-1, None, True, np.array(["C3"])):
        with pytest.raises(ValueError, match="quat_group: argument `group` must be a string"):
            fn(bad)
    for bad in (0, 2, False, None):
        with pytest.raises(ValueError, match="quat_group: argument `axis` must be one of"):
            fn("C1", axis=bad)


# --------------------------------------------------------------------------------------
# quat_reduce
# --------------------------------------------------------------------------------------

PAIRS = [(None, None), ("O", None), (None, "O"), ("O", "C4"), ("I", "D3"), ("T", "T")]
SELF = ["I", "O", "T", "C7", "D12"]  # SciPy's test_reduction: g reduced by g is 1


def _group(name):
    return None if name is None else jaxrot.quat_group(name)


def _reduce_all(q, selfs):
    pairs = [
        jaxrot.quat_reduce(q, left=_group(left), right=_group(right), return_indices=True)
        for left, right in PAIRS
    ]
    return pairs, [jaxrot.quat_reduce(g, left=_group(n)) for n, g in zip(SELF, selfs, strict=True)]


def _np_table(q, left, right):
    """|w| of l_i q r_j for all (i, j), flattened row-major, in NumPy."""
    lq = _np_mul(left[None, :, :], q[:, None, :])
    prod = _np_mul(lq[:, :, None, :], right[None, None, :, :])
    return np.abs(prod[..., 0]).reshape(len(q), -1)


def test_reduce_against_scipy():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(300, 4))
    q[0] = [1.0, 0.0, 0.0, 0.0]  # the identity: exact ties for (T, T)
    q[1] = [0.0, 2.0, 0.0, 0.0]  # a half-turn in the groups (not unit)
    selfs = [np.asarray(jaxrot.quat_group(n)) for n in SELF]
    pairs, reduced_selfs = fast_jit(_reduce_all)(q, selfs)
    sp = Rotation.from_quat(np.roll(q, -1, -1))
    u = q / np.linalg.norm(q, axis=-1, keepdims=True)
    for (left, right), (out, i, j) in zip(PAIRS, pairs, strict=True):
        what = f"left {left}, right {right}"
        out = np.asarray(out)
        assert_quat_canonical(out, what)
        spl = None if left is None else Rotation.create_group(left)
        spr = None if right is None else Rotation.create_group(right)
        ref, ri, rj = sp.reduce(left=spl, right=spr, return_indices=True)
        # The smallest angle is SciPy's everywhere.
        mag = Rotation.from_quat(np.roll(out, -1, -1)).magnitude()
        assert_close(mag, ref.magnitude(), 1e-7, what + ": magnitude")  # arccos near 1
        assert_close(np.abs(out[:, 0]), np.abs(ref.as_quat()[:, 3]), 1e-15, what + ": |w|")
        assert (i is None) == (left is None) and (j is None) == (right is None), what
        if left is None and right is None:
            assert_close(out, np.where(u[:, :1] < 0, -u, u), 1e-16, what)  # q / |q|, canonical
            continue
        L = np.array([[1.0, 0, 0, 0]]) if left is None else np.asarray(_group(left))
        R = np.array([[1.0, 0, 0, 0]]) if right is None else np.asarray(_group(right))
        i = np.zeros(len(q), int) if i is None else np.asarray(i)
        j = np.zeros(len(q), int) if j is None else np.asarray(j)
        # The result is l_i q r_j of the returned indices: as matrices, L_i R(q) R_j.
        want = np.einsum(
            "nab,nbc,ncd->nad",
            sp_quat_to_matrix(L[i]),
            sp_quat_to_matrix(u),
            sp_quat_to_matrix(R[j]),
        )
        assert_close(sp_quat_to_matrix(out), want, 1e-15, what + ": L_i R(q) R_j")
        # The pick: the first (row-major) pair within 8 ulp of the largest |w|.
        table = _np_table(u, L, R)
        best = table.max(-1, keepdims=True)
        first = np.argmax(table >= best - 1e-15, axis=-1)
        assert np.array_equal(i * len(R) + j, first), what
        # Where no other pair comes near, SciPy picks the same pair and the same rotation.
        clear = np.sort(table, -1)[:, -2] < best[:, 0] - 1e-9
        if None in (left, right):
            assert clear.all(), (what, (~clear).sum())  # one group: no ties at random q
        if left is not None:
            assert np.array_equal(i[clear], ri[clear]), what
        if right is not None:
            assert np.array_equal(j[clear], rj[clear]), what
        assert_quat_close(out[clear], np.roll(ref.as_quat()[clear], 1, -1), 1e-15, what)
    # The identity with (T, T): every pair (g, g^-1) ties at |w| = 1; the first is (0, 0).
    _, i, j = pairs[PAIRS.index(("T", "T"))]
    assert int(i[0]) == 0 and int(j[0]) == 0
    for name, got in zip(SELF, reduced_selfs, strict=True):
        assert_close(got, np.tile([1.0, 0, 0, 0], (ORDERS[name], 1)), 1e-15, name)


def _batch_program(q, qs, steps, left, right):
    def f(x):
        return jaxrot.quat_reduce(x, left=left, right=right, return_indices=True)

    flat = f(q.reshape(-1, 4))
    return {
        "batched": f(q),
        "flat": flat,
        "vmap": jax.vmap(jax.vmap(f))(q[:, 0]),
        "single": f(q[0, 0, 0]),
        "jacfwd": jax.vmap(jax.jacfwd(lambda x: f(x)[0]))(qs),
        "jacrev": jax.vmap(jax.jacrev(lambda x: f(x)[0]))(qs),
        "steps": f(steps)[0],
    }


def test_reduce_batches_jit_vmap_and_gradients():
    """Any batch shape of q (the elements equal the flat call's), vmap, a single q; and the
    Jacobians of the reduced quaternion (jacfwd == jacrev, finite, and equal to the
    Jacobian of l_i q / |q| r_j with the pick held: a finite difference) at generic points,
    at the identity and a half-turn (where pairs tie) and at a group element."""
    rng = np.random.default_rng(1)
    q = rng.normal(size=(3, 1, 2, 4))
    left, right = np.asarray(_group("O")), np.asarray(_group("D2"))
    generic = rng.normal(size=(4, 4))
    special = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], left[17], [0.5, 0.5, 0.5, 0.5]])
    qs = np.concatenate([generic, special])
    h = 1e-6
    offsets = np.array([h, -h])[:, None, None] * np.eye(4)  # (sign, direction, 4)
    steps = generic[:, None, None, :] + offsets
    out = fast_jit(_batch_program)(q, qs, steps, left, right)
    out = jax.tree_util.tree_map(np.asarray, out)
    r, i, j = out["batched"]
    assert r.shape == (3, 1, 2, 4) and i.shape == j.shape == (3, 1, 2)
    assert np.issubdtype(i.dtype, np.integer)
    for got, ref in zip(out["batched"], out["flat"], strict=True):
        assert_close(got.reshape(ref.shape), ref, 1e-15, "batched vs flat")
    for got, ref in zip(out["vmap"], out["batched"], strict=True):
        assert_close(got, ref[:, 0], 1e-15, "vmap")
    for got, ref in zip(out["single"], out["batched"], strict=True):
        assert_close(got, ref[0, 0, 0], 1e-15, "single")
    jf, jr = out["jacfwd"], out["jacrev"]
    assert np.all(np.isfinite(jf)) and np.all(np.isfinite(jr))
    assert_close(jf, jr, 1e-14, "jacfwd vs jacrev")
    # Central differences at the generic points (the pick does not change within h).
    fd = (out["steps"][:, 0] - out["steps"][:, 1]) / (2 * h)  # (point, direction, 4)
    assert_close(jf[: len(generic)], np.swapaxes(fd, -1, -2), 1e-8, "finite differences")


def test_reduce_eager_dtypes_and_bad_values():
    q = np.array([[0.3, -0.2, 0.9, 0.1], [0.0, 0.0, 0.0, 0.0], [np.nan, 0, 0, 1]])
    g = np.asarray(_group("O"))
    eager = np.asarray(jaxrot.quat_reduce(q, right=g))
    jitted, i, j = jax.jit(lambda q: jaxrot.quat_reduce(q, right=g, return_indices=True))(q)
    assert_close(eager[0], jitted[0], 1e-15, "eager vs jit")
    assert np.all(np.isnan(eager[1:])) and np.all(np.isnan(jitted[1:])), "zero, NaN -> NaN"
    assert i is None and np.all(np.asarray(j)[1:] == 0), "indices 0"
    # float32 stays float32 (its values: the float32 lane); a float64 group promotes.
    q32, g32 = q[0].astype(np.float32), g.astype(np.float32)
    assert jax.eval_shape(lambda: jaxrot.quat_reduce(q32, left=g32)).dtype == jnp.float32
    assert jax.eval_shape(lambda: jaxrot.quat_reduce(q32, right=g)).dtype == jnp.float64


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"left": np.zeros(4)}, r"`left` must have shape \(m, 4\), got \(4,\)"),
        ({"right": np.zeros((2, 3, 4))}, r"`right` must have shape \(m, 4\), got \(2, 3, 4\)"),
        ({"left": np.zeros((0, 4))}, r"`left` must have shape \(m, 4\), got \(0, 4\)"),
        ({"right": np.zeros((5, 3))}, r"`right` must have shape \(\.\.\., 4\), got \(5, 3\)"),
    ],
)
def test_reduce_shape_errors(kwargs, match):
    with pytest.raises(ValueError, match="quat_reduce: argument " + match):
        jax.eval_shape(lambda: jaxrot.quat_reduce(np.ones(4), **kwargs))
