"""Batch shapes (), (1,), (3, 1, 2, 1), broadcasting, jit, vmap and dtypes, for every
public function.

To keep compilation cheap, all functions are run together: one jitted program per batch
shape, checked element by element against the unbatched (shape `()`) program.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

from .helpers import BATCH_SHAPES, assert_close, sp_quat_to_matrix

# name -> (function, argument kinds, output trailing shapes (one per output))
SPECS = {
    "skew": (jaxrot.skew, ("v3",), ((3, 3),)),
    "vee": (jaxrot.vee, ("m33",), ((3,),)),
    "dyadic": (jaxrot.dyadic, ("v3", "v3b"), ((3, 3),)),
    "dyadic_self": (lambda x: jaxrot.dyadic(x), ("v3",), ((3, 3),)),
    "is_orthogonal": (jaxrot.is_orthogonal, ("m33",), ((),)),
    "is_rotation": (jaxrot.is_rotation, ("m33",), ((),)),
    "project_to_rotation": (jaxrot.project_to_rotation, ("m33n",), ((3, 3),)),
    "so2_matrix": (jaxrot.so2_matrix, ("ang",), ((2, 2),)),
    "so2_angle": (jaxrot.so2_angle, ("m22",), ((),)),
    "so2_reflection": (jaxrot.so2_reflection, ("ang",), ((2, 2),)),
    "so2_to_complex_re": (lambda R: jnp.real(jaxrot.so2_to_complex(R)), ("m22",), ((),)),
    "so2_from_complex": (
        lambda a, b: jaxrot.so2_from_complex(jax.lax.complex(a * 1.0, b * 1.0)),
        ("ang", "ang2"),
        ((2, 2),),
    ),
    "rx": (jaxrot.rx, ("ang",), ((3, 3),)),
    "ry": (jaxrot.ry, ("ang",), ((3, 3),)),
    "rz": (lambda a: jaxrot.rz(a, degrees=True), ("ang",), ((3, 3),)),
    "euler_to_matrix_zyx": (lambda a: jaxrot.euler_to_matrix(a, "zyx"), ("e3",), ((3, 3),)),
    "euler_to_matrix_XZX": (lambda a: jaxrot.euler_to_matrix(a, "XZX"), ("e3",), ((3, 3),)),
    "matrix_to_euler_zyx": (lambda R: jaxrot.matrix_to_euler(R, "zyx"), ("m33",), ((3,),)),
    "matrix_to_euler_XZX": (lambda R: jaxrot.matrix_to_euler(R, "XZX"), ("m33",), ((3,),)),
    "euler_to_quat": (lambda a: jaxrot.euler_to_quat(a, "yxz"), ("e3",), ((4,),)),
    "quat_to_euler": (lambda q: jaxrot.quat_to_euler(q, "ZYZ"), ("q4",), ((3,),)),
    "euler_variants": (jaxrot.euler_variants, ("e3",), ((4, 3, 3),)),
    "small_angle_matrix": (jaxrot.small_angle_matrix, ("e3",), ((3, 3),)),
    "euler_is_gimbal_locked": (jaxrot.euler_is_gimbal_locked, ("e3",), ((),)),
    "axis_angle_to_matrix": (jaxrot.axis_angle_to_matrix, ("v3", "ang"), ((3, 3),)),
    "matrix_to_axis_angle": (jaxrot.matrix_to_axis_angle, ("m33",), ((3,), ())),
    "rotvec_to_matrix": (jaxrot.rotvec_to_matrix, ("v3",), ((3, 3),)),
    "matrix_to_rotvec": (jaxrot.matrix_to_rotvec, ("m33",), ((3,),)),
    "axis_angle_to_quat": (jaxrot.axis_angle_to_quat, ("v3", "ang"), ((4,),)),
    "quat_to_axis_angle": (jaxrot.quat_to_axis_angle, ("q4",), ((3,), ())),
    "rotvec_to_quat": (jaxrot.rotvec_to_quat, ("v3",), ((4,),)),
    "quat_to_rotvec": (jaxrot.quat_to_rotvec, ("q4",), ((3,),)),
    "quat_multiply": (jaxrot.quat_multiply, ("q4", "q4b"), ((4,),)),
    "quat_conjugate": (jaxrot.quat_conjugate, ("q4",), ((4,),)),
    "quat_inverse": (jaxrot.quat_inverse, ("q4",), ((4,),)),
    "quat_norm": (jaxrot.quat_norm, ("q4",), ((),)),
    "quat_normalize": (jaxrot.quat_normalize, ("q4",), ((4,),)),
    "quat_left_matrix": (jaxrot.quat_left_matrix, ("q4",), ((4, 4),)),
    "quat_right_matrix": (jaxrot.quat_right_matrix, ("q4",), ((4, 4),)),
    "quat_rotate": (jaxrot.quat_rotate, ("q4", "v3"), ((3,),)),
    "quat_to_matrix": (jaxrot.quat_to_matrix, ("q4",), ((3, 3),)),
    "matrix_to_quat": (jaxrot.matrix_to_quat, ("m33",), ((4,),)),
    "quat_canonicalize": (jaxrot.quat_canonicalize, ("q4",), ((4,),)),
    "quat_to_xyzw": (jaxrot.quat_to_xyzw, ("q4",), ((4,),)),
    "quat_from_xyzw": (jaxrot.quat_from_xyzw, ("q4",), ((4,),)),
    "quat_slerp": (jaxrot.quat_slerp, ("q4", "q4b", "t"), ((4,),)),
    "quat_distance": (jaxrot.quat_distance, ("q4", "q4b"), ((),)),
    "matrix_distance": (jaxrot.matrix_distance, ("m33", "m33b"), ((),)),
    "quat_mean": (jaxrot.quat_mean, ("q54",), ((4,),)),
    "quat_mean_weighted": (jaxrot.quat_mean, ("q54", "w5"), ((4,),)),
    "quat_identity": (
        lambda a: jaxrot.quat_identity(a.shape, dtype=(a * 1.0).dtype),
        ("ang",),
        ((4,),),
    ),
}

# Random draws differ between batch shapes: checked for shape and dtype only.
RANDOM = {
    "quat_random": (
        lambda a: jaxrot.quat_random(jax.random.key(0), a.shape, dtype=(a * 1.0).dtype),
        ("ang",),
        ((4,),),
    ),
}


def _inputs(shape, seed=0, dtype=np.float64):
    """One input of each kind for batch shape `shape`."""
    rng = np.random.default_rng(seed)
    n = int(np.prod(shape, dtype=int))

    def quats(m):
        q = rng.normal(size=(m, 4))
        return q / np.linalg.norm(q, axis=-1, keepdims=True)

    q4, q4b = quats(n), quats(n)
    x = {
        "q4": q4.reshape(shape + (4,)),
        "q4b": q4b.reshape(shape + (4,)),
        "q54": quats(5 * n).reshape(shape + (5, 4)),
        "w5": rng.uniform(0.1, 1.0, size=shape + (5,)),
        "v3": rng.normal(size=shape + (3,)),
        "v3b": rng.normal(size=shape + (3,)),
        "e3": rng.uniform(-3, 3, size=shape + (3,)),
        "ang": rng.uniform(-3, 3, size=shape),
        "ang2": rng.uniform(-3, 3, size=shape),
        "t": rng.uniform(0, 1, size=shape),
        "m33": sp_quat_to_matrix(q4).reshape(shape + (3, 3)),
        "m33b": sp_quat_to_matrix(q4b).reshape(shape + (3, 3)),
        "m33n": rng.normal(size=shape + (3, 3)),
    }
    a = rng.uniform(-3, 3, size=shape)
    x["m22"] = np.stack(
        [np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2
    )
    return {k: np.asarray(v, dtype) for k, v in x.items()}


def _run_all(x, specs=None):
    specs = ALL_SPECS if specs is None else specs
    out = {}
    for name, (fn, kinds, _) in specs.items():
        res = fn(*(x[k] for k in kinds))
        out[name] = res if isinstance(res, tuple) else (res,)
    return out


ALL_SPECS = {**SPECS, **RANDOM}
_run_all_jit = jax.jit(_run_all)


def _check_shapes(out, shape):
    for name, (_, _, trailing) in ALL_SPECS.items():
        assert len(out[name]) == len(trailing), name
        for res, tr in zip(out[name], trailing, strict=True):
            assert res.shape == tuple(shape) + tr, f"{name}: shape {res.shape}, want {shape}+{tr}"


def _check_elementwise(out, x, shape):
    """Each batch element equals the unbatched result on that element."""
    for idx in np.ndindex(*shape):
        single = _run_all_jit({k: v[idx] for k, v in x.items()})
        for name in SPECS:
            for res, ref in zip(out[name], single[name], strict=True):
                assert_close(np.asarray(res)[idx], ref, 1e-12, f"{name} element {idx}")


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_batch_shapes_jit(shape):
    x = _inputs(shape, seed=1)
    out = _run_all_jit(x)
    _check_shapes(out, shape)
    _check_elementwise(out, x, shape)


def test_batch_shapes_eager():
    """Without jit (op by op), on the largest batch shape, against the jitted result."""
    shape = BATCH_SHAPES[-1]
    x = _inputs(shape, seed=1)
    out = _run_all(x)
    _check_shapes(out, shape)
    ref = _run_all_jit(x)
    for name in SPECS:
        for res, r in zip(out[name], ref[name], strict=True):
            assert_close(res, r, 1e-12, f"{name} eager vs jit")


def test_vmap():
    """jit(vmap(f)) over the leading axis equals the batched call."""
    x = _inputs(BATCH_SHAPES[-1], seed=1)
    batched = _run_all_jit(x)
    vmapped = jax.jit(jax.vmap(_run_all))(x)
    for name in SPECS:
        if name == "quat_identity":
            continue  # its shape comes from the (unbatched) argument
        for res, ref in zip(vmapped[name], batched[name], strict=True):
            assert_close(res, ref, 1e-12, f"{name} jit(vmap)")


def test_vmap_with_broadcast_argument():
    """vmap over one argument only (in_axes=(0, None))."""
    q = _inputs(BATCH_SHAPES[-1], seed=3)["q4"]
    r = _inputs((), seed=4)["q4"]
    v = _inputs((), seed=5)["v3"]
    got = jax.vmap(jaxrot.quat_multiply, in_axes=(0, None))(q, r)
    assert_close(got, jaxrot.quat_multiply(q, r), 1e-14, "vmap quat_multiply")
    got = jax.vmap(jaxrot.quat_rotate, in_axes=(0, None))(q, v)
    assert_close(got, jaxrot.quat_rotate(q, v), 1e-14, "vmap quat_rotate")


# case -> (the SPECS entry, {argument kind: its shape}); every case broadcasts to (3, 2).
BROADCAST = {
    "quat_multiply": ("quat_multiply", {"q4": (3, 1, 4), "q4b": (2, 4)}),
    "quat_rotate": ("quat_rotate", {"q4": (3, 1, 4), "v3": (2, 3)}),
    "quat_rotate_one_q": ("quat_rotate", {"q4": (4,), "v3": (3, 2, 3)}),
    "quat_distance": ("quat_distance", {"q4": (3, 1, 4), "q4b": (2, 4)}),
    "quat_slerp": ("quat_slerp", {"q4": (3, 1, 4), "q4b": (2, 4), "t": ()}),
    "quat_slerp_t": ("quat_slerp", {"q4": (3, 1, 4), "q4b": (4,), "t": (2,)}),
    "matrix_distance": ("matrix_distance", {"m33": (3, 1, 3, 3), "m33b": (2, 3, 3)}),
    "axis_angle_to_matrix": ("axis_angle_to_matrix", {"v3": (3, 1, 3), "ang": (2,)}),
    "axis_angle_to_quat": ("axis_angle_to_quat", {"v3": (3, 1, 3), "ang": (2,)}),
    "dyadic": ("dyadic", {"v3": (3, 1, 3), "v3b": (2, 3)}),
}
_TRAILING = {"q4": (4,), "q4b": (4,), "v3": (3,), "v3b": (3,), "m33": (3, 3), "m33b": (3, 3)}


def _broadcast_args():
    rng = np.random.default_rng(6)
    args = {}
    for case, (_, kinds) in BROADCAST.items():
        xs = {}
        for kind, shape in kinds.items():
            a = rng.normal(size=shape)
            if _TRAILING.get(kind) == (4,):
                a /= np.linalg.norm(a, axis=-1, keepdims=True)
            elif _TRAILING.get(kind) == (3, 3):
                a = np.linalg.qr(a)[0]
            elif kind == "t":
                a = rng.uniform(0, 1, size=shape)
            xs[kind] = a
        args[case] = xs
    return args


def _run_cases(args):
    out = {}
    for case, (spec, _) in BROADCAST.items():
        fn, order, _ = SPECS[spec]
        out[case] = fn(*(args[case][k] for k in order))
    return out


def test_broadcasting():
    """E.g. quat_multiply of (3, 1, 4) with (2, 4) gives (3, 2, 4), whose element [i, j] is
    the product of the broadcast elements. With and without jit."""
    args = _broadcast_args()
    got_jit = jax.jit(_run_cases)(args)
    got_eager = _run_cases(args)
    base = _inputs((), seed=8)
    for case, (spec, kinds) in BROADCAST.items():
        assert got_jit[case].shape[:2] == (3, 2), f"{case}: {got_jit[case].shape}"
        assert_close(got_eager[case], got_jit[case], 1e-14, f"{case}: eager vs jit")
        full = {k: np.broadcast_to(args[case][k], (3, 2) + _TRAILING.get(k, ())) for k in kinds}
        for i, j in np.ndindex(3, 2):
            # The unbatched composite (compiled once for shape ()) on the broadcast elements.
            single = _run_all_jit({**base, **{k: v[i, j] for k, v in full.items()}})
            assert_close(got_jit[case][i, j], single[spec][0], 1e-12, f"{case} [{i}, {j}]")


@pytest.mark.parametrize("in_dtype", [np.float32, np.float64, np.int32])
def test_dtypes(in_dtype):
    """float32 stays float32, float64 stays float64, integers promote to the default float.

    Uses `jax.eval_shape`, which traces without compiling.
    """
    x = _inputs((2,), seed=7, dtype=np.float64)
    if in_dtype == np.int32:
        x = {k: np.round(v).astype(np.int32) for k, v in x.items()}
        want = jnp.result_type(float)
    else:
        x = {k: v.astype(in_dtype) for k, v in x.items()}
        want = in_dtype
    out = jax.eval_shape(_run_all, x)
    for name, res in out.items():
        if name == "so2_from_complex" and in_dtype == np.int32:
            continue  # built from a complex number, not from the integers
        for r in res:
            if name in ("is_orthogonal", "is_rotation", "euler_is_gimbal_locked"):
                assert r.dtype == jnp.bool_, name
            else:
                assert r.dtype == want, f"{name}: {in_dtype.__name__} in, {r.dtype} out"
    # so2_to_complex keeps the precision: complex64 from float32, complex128 from float64.
    if in_dtype != np.int32:
        z = jax.eval_shape(jaxrot.so2_to_complex, x["m22"])
        assert z.dtype == (jnp.complex64 if in_dtype == np.float32 else jnp.complex128)


def test_mixed_dtypes_promote():
    q32 = np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    q64 = np.array([0.0, 1.0, 0.0, 0.0], np.float64)
    assert jaxrot.quat_multiply(q32, q32).dtype == jnp.float32
    assert jaxrot.quat_multiply(q32, q64).dtype == jnp.float64
    assert jaxrot.quat_rotate(q32, np.ones(3, np.float32)).dtype == jnp.float32
