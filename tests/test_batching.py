"""Batch shapes (), (1,), (3, 1, 2, 1), broadcasting, jit, vmap and dtypes, for every
public function of the registry (`tests/registry.py`) that takes batches.

To keep compilation cheap, all functions are run together: one jitted program per batch
shape, checked element by element against the unbatched (shape `()`) program.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

from . import registry
from .helpers import BATCH_SHAPES, assert_close, fast_jit

# case -> (registry entry, options beyond the entry's, number of arguments passed): every
# batched registry entry, and a few more option values and shorter argument lists.
CASES = {e.name: (e, {}, len(e.args)) for e in registry.ENTRIES if e.batch}
VARIANTS = {
    "rz_degrees": ("rz", {"degrees": True}, 1),
    "euler_to_matrix_XZX": ("euler_to_matrix", {"seq": "XZX"}, 1),
    "matrix_to_euler_XZX": ("matrix_to_euler", {"seq": "XZX"}, 1),
    "dyadic_self": ("dyadic", {}, 1),
    "quat_mean_unweighted": ("quat_mean", {}, 1),
}
CASES.update({k: (registry.REGISTRY[n], o, m) for k, (n, o, m) in VARIANTS.items()})

# Functions whose batch shape is their `shape` option: given by that of an angle.
SHAPE_OPTION = {
    "quat_identity": lambda a: jaxrot.quat_identity(a.shape, dtype=(a * 1.0).dtype),
}
# Random draws differ between batch shapes: checked for shape and dtype only.
RANDOM = {
    "quat_random": lambda a: jaxrot.quat_random(jax.random.key(0), a.shape, dtype=(a * 1.0).dtype),
}
assert set(SHAPE_OPTION) | set(RANDOM) <= set(registry.REGISTRY)


def _inputs(shape, seed=0, dtype=np.float64):
    """Valid arguments of every case for batch shape `shape`, and an angle of that shape
    for the `shape`-option functions."""
    x = {
        case: registry.example(entry, shape, seed=seed * 100 + i)[:n]
        for i, (case, (entry, _, n)) in enumerate(CASES.items())
    }
    x["_angle"] = (registry.sample("angle", shape, seed),)
    return jax.tree_util.tree_map(lambda a: _cast(a, dtype), x)


def _cast(a, dtype):
    """`a` in `dtype`; complex arguments in the complex type of that precision."""
    if np.iscomplexobj(a):
        return a.astype(np.complex64 if dtype == np.float32 else np.complex128)
    return np.asarray(a, dtype)


def _run_all(x, raw=False):
    """Every case on its arguments: a tuple of outputs per case (complex ones as their
    real and imaginary parts unless `raw`)."""
    out = {}
    for case, (entry, options, _) in CASES.items():
        res = entry(*x[case], **options)
        res = res if isinstance(res, tuple) else (res,)
        if entry.out == "complex" and not raw:
            res = tuple(p for r in res for p in (jnp.real(r), jnp.imag(r)))
        out[case] = res
    for name, fn in {**SHAPE_OPTION, **RANDOM}.items():
        out[name] = (fn(*x["_angle"]),)
    return out


# Every program here runs once on small inputs: compiled without backend optimisation.
_run_all_jit = fast_jit(_run_all)


def _trailing(case):
    entry = CASES[case][0] if case in CASES else registry.REGISTRY[case]
    if entry.out == "complex":
        return tuple(t for t in entry.outputs for _ in range(2))
    return entry.outputs


def _check_shapes(out, shape):
    for name, res in out.items():
        trailing = _trailing(name)
        assert len(res) == len(trailing), name
        for r, tr in zip(res, trailing, strict=True):
            assert r.shape == tuple(shape) + tr, f"{name}: shape {r.shape}, want {shape}+{tr}"


def _checked(out):
    """The deterministic outputs (not the random draws)."""
    return {k: v for k, v in out.items() if k not in RANDOM}


def _check_elementwise(out, x, shape):
    """Each batch element equals the unbatched result on that element."""
    for idx in np.ndindex(*shape):
        single = _run_all_jit(jax.tree_util.tree_map(lambda v, i=idx: v[i], x))
        for name, res in _checked(out).items():
            for r, ref in zip(res, single[name], strict=True):
                assert_close(np.asarray(r)[idx], ref, 1e-12, f"{name} element {idx}")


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
    for name, res in _checked(out).items():
        for r, rj in zip(res, ref[name], strict=True):
            assert_close(r, rj, 1e-12, f"{name} eager vs jit")


def test_vmap():
    """jit(vmap(f)) over the leading axis equals the batched call."""
    x = _inputs(BATCH_SHAPES[-1], seed=1)
    batched = _run_all_jit(x)
    vmapped = fast_jit(jax.vmap(_run_all))(x)
    for name, res in _checked(vmapped).items():
        if name in SHAPE_OPTION:
            continue  # its shape comes from the (unbatched) argument
        for r, ref in zip(res, batched[name], strict=True):
            assert_close(r, ref, 1e-12, f"{name} jit(vmap)")


def test_vmap_with_broadcast_argument():
    """vmap over one argument only (in_axes=(0, None))."""
    q = registry.sample("quat", BATCH_SHAPES[-1], 3)
    r = registry.sample("quat", (), 4)
    v = registry.sample("vector", (), 5)

    @fast_jit
    def both(q, r, v):
        return {
            "vmap quat_multiply": jax.vmap(jaxrot.quat_multiply, in_axes=(0, None))(q, r),
            "quat_multiply": jaxrot.quat_multiply(q, r),
            "vmap quat_rotate": jax.vmap(jaxrot.quat_rotate, in_axes=(0, None))(q, v),
            "quat_rotate": jaxrot.quat_rotate(q, v),
        }

    out = both(q, r, v)
    for name in ("quat_multiply", "quat_rotate"):
        assert_close(out["vmap " + name], out[name], 1e-14, "vmap " + name)


# case -> (registry entry, {argument: its batch shape}); every case broadcasts to (3, 2).
BROADCAST = {
    "quat_multiply": ("quat_multiply", {"q": (3, 1), "r": (2,)}),
    "quat_rotate": ("quat_rotate", {"q": (3, 1), "v": (2,)}),
    "quat_rotate_one_q": ("quat_rotate", {"q": (), "v": (3, 2)}),
    "quat_distance": ("quat_distance", {"q": (3, 1), "r": (2,)}),
    "quat_slerp": ("quat_slerp", {"q0": (3, 1), "q1": (2,), "t": ()}),
    "quat_slerp_t": ("quat_slerp", {"q0": (3, 1), "q1": (), "t": (2,)}),
    "matrix_distance": ("matrix_distance", {"R1": (3, 1), "R2": (2,)}),
    "axis_angle_to_matrix": ("axis_angle_to_matrix", {"axis": (3, 1), "angle": (2,)}),
    "axis_angle_to_quat": ("axis_angle_to_quat", {"axis": (3, 1), "angle": (2,)}),
    "dyadic": ("dyadic", {"x": (3, 1), "u": (2,)}),
    "davenport_to_quat": ("davenport_to_quat", {"axes": (3, 1), "angles": (2,)}),
    "quat_to_davenport": ("quat_to_davenport", {"q": (3, 1), "axes": (2,)}),
    "quat_shortest_arc": ("quat_shortest_arc", {"u": (3, 1), "v": (2,)}),
    "quat_mean": ("quat_mean", {"q": (3, 1), "weights": (2,)}),
}


def _broadcast_args():
    args = {}
    for i, (case, (name, shapes)) in enumerate(BROADCAST.items()):
        entry = registry.REGISTRY[name]
        assert [a.name for a in entry.args] == list(shapes), case
        args[case] = tuple(
            registry.sample(a.kind, shapes[a.name], 10 * i + j) for j, a in enumerate(entry.args)
        )
    return args


def _run_cases(args):
    return {case: registry.REGISTRY[name](*args[case]) for case, (name, _) in BROADCAST.items()}


def test_broadcasting():
    """E.g. quat_multiply of (3, 1, 4) with (2, 4) gives (3, 2, 4), whose element [i, j] is
    the product of the broadcast elements. With and without jit."""
    args = _broadcast_args()
    got_jit = fast_jit(_run_cases)(args)
    got_eager = _run_cases(args)
    base = _inputs((), seed=8)
    for case, (name, _) in BROADCAST.items():
        entry = registry.REGISTRY[name]
        assert got_jit[case].shape[:2] == (3, 2), f"{case}: {got_jit[case].shape}"
        assert_close(got_eager[case], got_jit[case], 1e-14, f"{case}: eager vs jit")
        full = [
            np.broadcast_to(a, (3, 2) + registry.KINDS[arg.kind].core)
            for a, arg in zip(args[case], entry.args, strict=True)
        ]
        for i, j in np.ndindex(3, 2):
            # The unbatched composite (compiled once for shape ()) on the broadcast elements.
            single = _run_all_jit({**base, name: tuple(a[i, j] for a in full)})
            assert_close(got_jit[case][i, j], single[name][0], 1e-12, f"{case} [{i}, {j}]")


@pytest.mark.parametrize("in_dtype", [np.float32, np.float64, np.int32])
def test_dtypes(in_dtype):
    """float32 stays float32, float64 stays float64, integers promote to the default float.

    Uses `jax.eval_shape`, which traces without compiling.
    """
    x = _inputs((2,), seed=7, dtype=np.float64)
    if in_dtype == np.int32:
        x = jax.tree_util.tree_map(
            lambda v: v if np.iscomplexobj(v) else np.round(v).astype(np.int32), x
        )
        want = jnp.result_type(float)
    else:
        x = jax.tree_util.tree_map(lambda v: _cast(v, in_dtype), x)
        want = in_dtype
    out = jax.eval_shape(lambda x: _run_all(x, raw=True), x)
    for name, res in out.items():
        kind = (CASES[name][0] if name in CASES else registry.REGISTRY[name]).out
        if name == "so2_from_complex" and in_dtype == np.int32:
            continue  # built from a complex number, not from the integers
        for r in res:
            if kind == "bool":
                assert r.dtype == jnp.bool_, name
            elif kind == "int":
                assert jnp.issubdtype(r.dtype, jnp.integer), name
            elif kind == "complex":
                # so2_to_complex keeps the precision: complex64 from float32, complex128
                # from float64.
                assert r.dtype == jnp.result_type(want, jnp.complex64), f"{name}: {r.dtype}"
            else:
                assert r.dtype == want, f"{name}: {in_dtype.__name__} in, {r.dtype} out"


def test_mixed_dtypes_promote():
    q32 = np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    q64 = np.array([0.0, 1.0, 0.0, 0.0], np.float64)
    out = jax.eval_shape(
        lambda: (
            jaxrot.quat_multiply(q32, q32),
            jaxrot.quat_multiply(q32, q64),
            jaxrot.quat_rotate(q32, np.ones(3, np.float32)),
        )
    )
    assert out[0].dtype == jnp.float32
    assert out[1].dtype == jnp.float64
    assert out[2].dtype == jnp.float32
