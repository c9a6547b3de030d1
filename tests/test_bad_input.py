"""Structural errors (ValueError at trace time) and NaN propagation."""

import inspect
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

from . import registry
from .helpers import INVALID_SEQS, raise_type_error, without_hook

V3 = np.zeros(3)
V4 = np.array([1.0, 0.0, 0.0, 0.0])
M3 = np.eye(3)
M2 = np.eye(2)

BAD = {  # expected trailing shape -> (a wrong input, the shape string it must report)
    "(..., 3)": (np.zeros((5, 4)), "(5, 4)"),
    "(..., 4)": (np.zeros(3), "(3,)"),
    "(..., 3, 3)": (np.zeros((2, 3, 4)), "(2, 3, 4)"),
    "(..., 2, 2)": (np.zeros((3, 3)), "(3, 3)"),
    "(..., n, n)": (np.zeros((3, 2)), "(3, 2)"),
    "(..., N, 4)": (np.zeros(3), "(3,)"),
    "(..., 6)": (np.zeros((2, 3)), "(2, 3)"),
    "(..., 4, 4)": (np.zeros((3, 3)), "(3, 3)"),
    "(..., 7)": (np.zeros((2, 6)), "(2, 6)"),
    "(..., T, 3)": (np.zeros(3), "(3,)"),
}

# Every array argument of the registry with a trailing shape: (function, its valid example
# arguments, the index of the argument to break, the expected trailing shape).
SHAPE_CASES = [
    pytest.param(entry.name, registry.example(entry), i, arg.expects, id=f"{entry.name}-arg{i}")
    for entry in registry.ENTRIES
    for i, arg in registry.array_args(entry)
    if arg.expects is not None
]


@pytest.mark.parametrize("name,args,i,expected", SHAPE_CASES)
def test_wrong_trailing_shape(name, args, i, expected):
    fn = getattr(jaxrot, name)
    # The valid call works: it traces (where it can be traced; shape errors are raised
    # while tracing), else it runs.
    if registry.REGISTRY[name].jit:
        jax.eval_shape(lambda *a: registry.call(fn, name, a), *args)
    else:
        registry.call(fn, name, args)
    arg_name = registry.REGISTRY[name].args[i].name
    bad, got = BAD[expected]
    args = list(args)
    args[i] = bad
    with pytest.raises(ValueError) as info:
        registry.call(fn, name, args)
    msg = str(info.value)
    assert name in msg, f"message does not name the function: {msg!r}"
    assert re.search(rf"\b{re.escape(arg_name)}\b", msg), f"no argument `{arg_name}`: {msg!r}"
    if name == "quat_mean":
        assert "4)" in msg, f"no expected shape: {msg!r}"
    else:
        assert expected in msg, f"no expected shape {expected}: {msg!r}"
    assert got in msg, f"no got shape {got}: {msg!r}"


@pytest.mark.parametrize("name", ["quat_to_matrix", "matrix_to_euler", "quat_rotate"])
def test_shape_error_at_trace_time(name):
    """Raised while tracing under jit, before anything runs."""
    fn = getattr(jaxrot, name)
    bad = {
        "quat_to_matrix": (np.zeros(3),),
        "matrix_to_euler": (np.zeros((3, 4)),),
        "quat_rotate": (V4, np.zeros(4)),
    }[name]
    with pytest.raises(ValueError, match=name):
        jax.jit(fn)(*bad)
    with pytest.raises(ValueError, match=name):
        jax.eval_shape(fn, *bad)


def test_contract_example_message():
    with pytest.raises(ValueError) as info:
        jaxrot.quat_to_matrix(np.zeros(3))
    assert str(info.value) == "quat_to_matrix: argument `q` must have shape (..., 4), got (3,)"


def test_scalar_inputs_rejected():
    for fn in (jaxrot.skew, jaxrot.rotvec_to_matrix, jaxrot.euler_to_matrix):
        with pytest.raises(ValueError, match=r"got \(\)"):
            fn(1.0)
    with pytest.raises(ValueError, match="quat_to_matrix"):
        jaxrot.quat_to_matrix(1.0)


def test_dyadic_errors():
    with pytest.raises(ValueError, match="dyadic") as info:
        jaxrot.dyadic(np.zeros(3), np.zeros(4))
    assert "`u`" in str(info.value)
    with pytest.raises(ValueError, match="dyadic"):
        jaxrot.dyadic(1.0)


def test_quat_mean_errors():
    with pytest.raises(ValueError, match="quat_mean"):
        jaxrot.quat_mean(V4)  # no N axis
    with pytest.raises(ValueError, match="quat_mean") as info:
        jaxrot.quat_mean(np.zeros((5, 4)) + V4, weights=np.ones(3))
    assert "weights" in str(info.value)


@pytest.mark.parametrize(
    "name,args",
    [
        ("quat_multiply", (np.zeros((3, 4)), np.zeros((2, 4)))),
        ("quat_rotate", (np.zeros((3, 4)), np.zeros((2, 3)))),
        ("quat_distance", (np.zeros((3, 4)), np.zeros((2, 4)))),
        ("matrix_distance", (np.zeros((3, 3, 3)), np.zeros((2, 3, 3)))),
        ("axis_angle_to_matrix", (np.ones((3, 3)), np.zeros(2))),
        ("quat_slerp", (np.zeros((3, 4)), np.zeros((3, 4)), np.zeros(2))),
        ("davenport_to_quat", (np.zeros((3, 3, 3)), np.zeros((2, 3)))),
        ("quat_to_davenport", (np.zeros((3, 4)), np.zeros((2, 3, 3)))),
        ("quat_shortest_arc", (np.zeros((3, 3)), np.zeros((2, 3)))),
    ],
)
def test_batch_shapes_that_do_not_broadcast(name, args):
    with pytest.raises(ValueError, match=name):
        getattr(jaxrot, name)(*args)


SEQ_FUNCTIONS = [
    ("euler_to_matrix", V3),
    ("matrix_to_euler", M3),
    ("euler_to_quat", V3),
    ("quat_to_euler", V4),
    ("euler_variants", V3),
    ("euler_is_gimbal_locked", V3),
]


@pytest.mark.parametrize("name,x", SEQ_FUNCTIONS, ids=[n for n, _ in SEQ_FUNCTIONS])
@pytest.mark.parametrize("seq", INVALID_SEQS)
def test_unknown_seq(name, x, seq):
    fn = getattr(jaxrot, name)
    with pytest.raises(ValueError) as info:
        fn(x, seq)
    msg = str(info.value)
    assert name in msg, msg
    assert "seq" in msg, msg
    assert repr(seq) in msg, f"the bad seq is not quoted: {msg!r}"
    for valid in ("xyz", "zyx", "xyx", "zyz"):
        assert valid in msg, f"the valid sequences are not listed: {msg!r}"
    # Also as a keyword, and under jit (trace time).
    with pytest.raises(ValueError):
        fn(x, seq=seq)


def test_unknown_seq_not_a_string():
    # `seq: str`: under the hook a list is a TypeError of the annotation check; without
    # it, our ValueError lists the valid sequences.
    with pytest.raises(TypeError, match="parameter 'seq'"):
        jaxrot.euler_to_matrix(V3, ["x", "y", "z"])
    with pytest.raises(ValueError, match="euler_to_matrix"):
        without_hook(jaxrot.euler_to_matrix)(V3, ["x", "y", "z"])


# --------------------------------------------------------------------------------------
# The zero quaternion and NaN input give NaN, never a plausible rotation
# --------------------------------------------------------------------------------------


def _all_nan(out):
    leaves = jax.tree_util.tree_leaves(out)
    return all(bool(jnp.all(jnp.isnan(x))) for x in leaves)


ZERO_Q = np.zeros(4)
ZERO_CASES = {
    "quat_to_matrix": lambda q: jaxrot.quat_to_matrix(q),
    "quat_rotate": lambda q: jaxrot.quat_rotate(q, np.array([1.0, 2.0, 3.0])),
    "quat_to_euler_xyz": lambda q: jaxrot.quat_to_euler(q, "xyz"),
    "quat_to_euler_ZXZ": lambda q: jaxrot.quat_to_euler(q, "ZXZ"),
    "quat_to_rotvec": lambda q: jaxrot.quat_to_rotvec(q),
    "quat_to_axis_angle": lambda q: jaxrot.quat_to_axis_angle(q),
    "quat_normalize": lambda q: jaxrot.quat_normalize(q),
    "quat_inverse": lambda q: jaxrot.quat_inverse(q),
    "quat_distance": lambda q: jaxrot.quat_distance(q, np.array([1.0, 0.0, 0.0, 0.0])),
    "quat_to_mrp": lambda q: jaxrot.quat_to_mrp(q),
    "quat_to_davenport": lambda q: jaxrot.quat_to_davenport(q, np.eye(3)),
}


@pytest.mark.parametrize("name", list(ZERO_CASES))
def test_zero_quaternion_gives_nan(name):
    fn = ZERO_CASES[name]
    out = fn(ZERO_Q)
    assert _all_nan(out), f"{name}(0) = {out}: must be NaN, never a finite rotation"
    # Also in a batch next to valid quaternions, and under jit.
    batch = np.stack([np.array([1.0, 0.0, 0.0, 0.0]), ZERO_Q, np.array([0.0, 0.0, 1.0, 0.0])])
    out = jax.jit(fn)(batch)
    for leaf in jax.tree_util.tree_leaves(out):
        assert bool(jnp.all(jnp.isnan(leaf[1]))), f"{name}: zero quaternion in a batch"
        assert bool(jnp.all(jnp.isfinite(leaf[0]))) and bool(jnp.all(jnp.isfinite(leaf[2])))


NAN3, NAN4, NAN33 = np.full(3, np.nan), np.full(4, np.nan), np.full((3, 3), np.nan)
NAN_CASES = {
    "quat_to_matrix": lambda: jaxrot.quat_to_matrix(NAN4),
    "matrix_to_quat": lambda: jaxrot.matrix_to_quat(NAN33),
    "quat_to_euler": lambda: jaxrot.quat_to_euler(NAN4, "xyz"),
    "matrix_to_euler": lambda: jaxrot.matrix_to_euler(NAN33, "zxz"),
    "euler_to_matrix": lambda: jaxrot.euler_to_matrix(NAN3, "xyz"),
    "euler_to_quat": lambda: jaxrot.euler_to_quat(NAN3, "XYZ"),
    "axis_angle_to_matrix(axis)": lambda: jaxrot.axis_angle_to_matrix(NAN3, 0.3),
    "axis_angle_to_matrix(angle)": lambda: jaxrot.axis_angle_to_matrix(np.ones(3), np.nan),
    "axis_angle_to_quat": lambda: jaxrot.axis_angle_to_quat(np.ones(3), np.nan),
    "matrix_to_axis_angle": lambda: jaxrot.matrix_to_axis_angle(NAN33),
    "quat_to_axis_angle": lambda: jaxrot.quat_to_axis_angle(NAN4),
    "rotvec_to_matrix": lambda: jaxrot.rotvec_to_matrix(NAN3),
    "matrix_to_rotvec": lambda: jaxrot.matrix_to_rotvec(NAN33),
    "rotvec_to_quat": lambda: jaxrot.rotvec_to_quat(NAN3),
    "quat_to_rotvec": lambda: jaxrot.quat_to_rotvec(NAN4),
    "quat_rotate(q)": lambda: jaxrot.quat_rotate(NAN4, np.ones(3)),
    "quat_rotate(v)": lambda: jaxrot.quat_rotate(V4, NAN3),
    "quat_multiply": lambda: jaxrot.quat_multiply(NAN4, V4),
    "quat_normalize": lambda: jaxrot.quat_normalize(NAN4),
    "quat_inverse": lambda: jaxrot.quat_inverse(NAN4),
    "quat_canonicalize": lambda: jaxrot.quat_canonicalize(NAN4),
    "quat_slerp": lambda: jaxrot.quat_slerp(NAN4, V4, 0.5),
    "quat_distance": lambda: jaxrot.quat_distance(NAN4, V4),
    "matrix_distance": lambda: jaxrot.matrix_distance(NAN33, M3),
    "quat_mean": lambda: jaxrot.quat_mean(np.stack([NAN4, V4])),
    "project_to_rotation": lambda: jaxrot.project_to_rotation(NAN33),
    "so2_angle": lambda: jaxrot.so2_angle(np.full((2, 2), np.nan)),
    "mrp_to_quat": lambda: jaxrot.mrp_to_quat(NAN3),
    "mrp_to_matrix": lambda: jaxrot.mrp_to_matrix(NAN3),
    "quat_to_mrp": lambda: jaxrot.quat_to_mrp(NAN4),
    "matrix_to_mrp": lambda: jaxrot.matrix_to_mrp(NAN33),
    "davenport_to_quat(axes)": lambda: jaxrot.davenport_to_quat(NAN33, np.ones(3)),
    "davenport_to_quat(angles)": lambda: jaxrot.davenport_to_quat(M3, NAN3),
    "quat_to_davenport(q)": lambda: jaxrot.quat_to_davenport(NAN4, M3),
    "quat_to_davenport(axes)": lambda: jaxrot.quat_to_davenport(V4, NAN33),
    "quat_shortest_arc(u)": lambda: jaxrot.quat_shortest_arc(NAN3, np.ones(3)),
    "quat_shortest_arc(v)": lambda: jaxrot.quat_shortest_arc(np.ones(3), NAN3),
}


@pytest.mark.parametrize("name", list(NAN_CASES))
def test_nan_input_gives_nan(name):
    out = NAN_CASES[name]()
    assert _all_nan(out), f"{name} of NaN input = {out}: must be all NaN"


def test_nan_is_not_a_rotation():
    assert not bool(jaxrot.is_rotation(NAN33))
    assert not bool(jaxrot.is_orthogonal(NAN33))
    assert not bool(jaxrot.euler_is_gimbal_locked(NAN3))


# --------------------------------------------------------------------------------------
# Wrong kind of input: complex, strings, objects name the function and the argument
# --------------------------------------------------------------------------------------

P = np.random.default_rng(0).normal(size=(5, 3))
# _fitting reads its points with `as_float(x, name)` without `fn=`: the coordinator passes
# `fn=` there (see the cli helper's report); then these must pass and the marker goes.
FN_NOT_YET_NAMED: set[str] = set()

KIND_CASES = [
    pytest.param(
        name,
        args,
        i,
        id=f"{name}-arg{i}",
        marks=pytest.mark.xfail(strict=True, reason="fn= not passed in _fitting yet")
        if name in FN_NOT_YET_NAMED
        else (),
    )
    for entry in registry.ENTRIES
    for name, args in [(entry.name, registry.example(entry))]
    # Every real array argument (a complex one is valid complex).
    for i, arg in registry.array_args(entry)
    if not registry.KINDS[arg.kind].complex
]


@pytest.mark.parametrize("name,args,i", KIND_CASES)
def test_wrong_kind_of_input_names_function_and_argument(name, args, i):
    fn = getattr(jaxrot, name)
    arg_name = registry.REGISTRY[name].args[i].name
    valid = np.asarray(args[i], dtype=np.float64)
    bads = [
        (valid + 0j, "complex128"),  # complex
        (valid.astype(str), str(valid.astype(str).dtype)),  # a string array
        (None, "None"),
    ]
    if registry.REGISTRY[name].args[i].optional:
        bads.pop()  # None is valid: the argument is optional
    for bad, what in bads:
        broken = list(args)
        broken[i] = bad
        positional, named = registry.REGISTRY[name].split(broken)
        msg = raise_type_error(fn, name, arg_name, *positional, **named)
        assert msg.startswith(f"{name}: "), f"message does not name the function: {msg!r}"
        assert f"`{arg_name}`" in msg, f"no argument `{arg_name}`: {msg!r}"
        assert what in msg, msg


def test_as_float_keeps_its_old_signature():
    from jaxrot._numerics._checks import as_float, common_float, float_input

    # Positional name, no function: the message still names the argument.
    with pytest.raises(TypeError, match=r"^argument `q` must be real, got dtype complex64$"):
        as_float(np.zeros(4, np.complex64), "q")
    with pytest.raises(TypeError, match=r"^quat_norm: argument `q` must be real"):
        as_float(np.zeros(4, np.complex64), "q", fn="quat_norm")
    with pytest.raises(TypeError, match=r"^f: argument `b` must be real"):
        common_float(np.zeros(3), 1j, names=("a", "b"), fn="f")
    with pytest.raises(ValueError, match=r"^f: argument `x` must be a real array"):
        float_input("f", "x", [[1.0, 2.0], [3.0]])  # ragged
    for dt in (jnp.float16, jnp.bfloat16, jnp.float32, jnp.float64):
        assert as_float(jnp.zeros(3, dt), "x").dtype == dt
    assert as_float(np.arange(3), "x").dtype == jnp.float64  # ints promote (x64 in tests)
    assert as_float(np.array([True]), "x").dtype == jnp.float64


# --------------------------------------------------------------------------------------
# Boolean options and tolerances
# --------------------------------------------------------------------------------------

NOT_BOOLS = ["no", "False", "", 1, 0, 1.0, None, [True], np.array([True, False])]


def test_check_flag():
    from jaxrot._numerics._checks import check_flag

    for ok in (True, False, np.bool_(True), np.bool_(False)):
        out = check_flag("f", "degrees", ok)
        assert type(out) is bool and out == bool(ok)
    for bad in [*NOT_BOOLS, jnp.asarray(True)]:
        with pytest.raises(TypeError) as info:
            check_flag("euler_to_matrix", "degrees", bad)
        msg = str(info.value)
        assert msg.startswith("euler_to_matrix: option `degrees` must be True or False"), msg
        assert type(bad).__name__ in msg, msg
    # A traced value is not a bool either (options steer the trace).
    with pytest.raises(TypeError, match="must be True or False"):
        jax.jit(lambda d: check_flag("f", "degrees", d))(True)


def test_check_tolerance():
    from jaxrot._numerics._checks import check_tolerance

    assert check_tolerance("f", "atol", None) is None
    for ok in (0, 0.0, 1e-300, 1e-3, 5, np.float32(1e-3), np.int64(2), jnp.asarray(1e-3)):
        out = check_tolerance("f", "atol", ok)
        assert type(out) is float and out == float(ok)
    for bad in (-1e-3, -1, -np.inf, np.inf, np.nan, np.float32(np.nan), -1e-300):
        with pytest.raises(ValueError) as info:
            check_tolerance("identify_euler_convention", "atol", bad)
        assert str(info.value).startswith(
            "identify_euler_convention: argument `atol` must be a finite number >= 0, got "
        )
    for bad in ("1e-3", True, np.bool_(False), [1e-3], np.array([1e-3, 2e-3]), 1j):
        with pytest.raises(TypeError, match=r"^f: argument `atol` must be a real number"):
            check_tolerance("f", "atol", bad)
    with pytest.raises(TypeError, match="must be a real number"):
        check_tolerance("f", "atol", None, optional=False)
    # Traced tolerances pass through untouched (they cannot be inspected).
    assert jax.jit(lambda t: check_tolerance("f", "atol", t) * 2)(1.5) == 3.0


# Every public function with a boolean option, with valid arguments. The ones not in the
# cli helper's modules get `check_flag` from the coordinator; until then they are
# expected failures (strict: once applied, remove them from FLAG_NOT_YET_APPLIED).
FLAG_CASES = [
    ("axis_angle_to_matrix", (V3 + 1, 0.5), "degrees"),
    ("axis_angle_to_quat", (V3 + 1, 0.5), "degrees"),
    ("quat_to_axis_angle", (V4,), "degrees"),
    ("matrix_to_axis_angle", (M3,), "degrees"),
    ("euler_to_matrix", (V3,), "degrees"),
    ("euler_to_quat", (V3,), "degrees"),
    ("quat_to_euler", (V4,), "degrees"),
    ("matrix_to_euler", (M3,), "degrees"),
    ("euler_variants", (V3,), "degrees"),
    ("small_angle_matrix", (V3,), "degrees"),
    ("euler_is_gimbal_locked", (V3,), "degrees"),
    ("davenport_to_quat", (M3, V3), "degrees"),
    ("quat_to_davenport", (V4, M3), "degrees"),
    ("rx", (0.3,), "degrees"),
    ("ry", (0.3,), "degrees"),
    ("rz", (0.3,), "degrees"),
    ("identify_euler_convention", (M3, V3), "degrees"),
    ("so2_matrix", (0.3,), "degrees"),
    ("so2_angle", (M2,), "degrees"),
    ("so2_reflection", (0.3,), "degrees"),
    ("quat_distance", (V4, V4), "degrees"),
    ("matrix_distance", (M3, M3), "degrees"),
    ("rotvec_to_matrix", (V3,), "degrees"),
    ("matrix_to_rotvec", (M3,), "degrees"),
    ("rotvec_to_quat", (V3,), "degrees"),
    ("quat_to_rotvec", (V4,), "degrees"),
    ("euler_jacobian", (V3,), "degrees"),
    ("euler_rate_matrix", (V3,), "degrees"),
    ("gimbal_lock_margin", (V3,), "degrees"),
    ("quat_rate_matrix", (V4,), "degrees"),
    ("rotvec_jacobian", (V3,), "degrees"),
    ("rotvec_rate_matrix", (V3,), "degrees"),
    ("so3_left_jacobian", (V3,), "degrees"),
    ("so3_right_jacobian", (V3,), "degrees"),
    ("so3_left_jacobian_inv", (V3,), "degrees"),
    ("so3_right_jacobian_inv", (V3,), "degrees"),
    ("so3_exp", (V3,), "degrees"),
    ("so3_log", (M3,), "degrees"),
    ("so2_exp", (0.3,), "degrees"),
    ("so2_log", (M2,), "degrees"),
    ("quat_kinematics_matrix", (V3,), "degrees"),
    ("quat_derivative", (V4, V3), "degrees"),
    ("integrate_angular_velocity", (V4, np.zeros((2, 3)), 0.1), "degrees"),
    ("euler_rates", (V3, V3), "degrees"),
    ("euler_near_gimbal_lock", (V3,), "degrees"),
    ("kabsch", (P, P), "with_translation"),
    ("horn", (P, P), "with_translation"),
    ("umeyama", (P, P), "with_translation"),
    ("umeyama", (P, P), "with_scale"),
    ("fit_is_degenerate", (P, P), "with_translation"),
    ("fit_rotation", (P, P), "with_translation"),
    ("fit_rotation", (P, P), "with_scale"),
    ("align_vectors", (P, P), "return_sensitivity"),
    ("quat_reduce", (V4,), "return_indices"),
]
FLAG_NOT_YET_APPLIED: set[str] = set()
# Functions whose annotations reject NumPy scalars (`np.bool_`, `np.float32`) that
# `check_flag` and `check_tolerance` accept, under the import hook: none (every module
# uses `Flag` and `Tolerance`).
FITTING_HOOK_REJECTS: set[str] = set()
_HOOK_XFAIL = pytest.mark.xfail(
    strict=True, reason="_fitting annotations reject NumPy scalars under the hook"
)

# Every public function with a tolerance option, with valid arguments.
TOLERANCE_CASES = [
    ("euler_is_gimbal_locked", (V3,), "atol"),
    ("is_orthogonal", (M3,), "atol"),
    ("is_rotation", (M3,), "atol"),
    ("numerical_rank", (M3,), "rtol"),
    ("fit_is_degenerate", (P, P), "rtol"),
    ("fit_rotation", (P, P), "rtol"),
    ("fit_rotation", (P, P), "atol"),
    ("identify_euler_convention", (M3, V3), "atol"),
]


def test_every_flag_option_is_registered():
    have = {
        (name, p.name)
        for name in jaxrot.__all__
        if callable(getattr(jaxrot, name)) and not isinstance(getattr(jaxrot, name), type)
        for p in inspect.signature(getattr(jaxrot, name)).parameters.values()
        if isinstance(p.default, bool)
    }
    assert have == {(n, o) for n, _, o in FLAG_CASES}


def test_every_tolerance_option_is_registered():
    have = {
        (name, p)
        for name in jaxrot.__all__
        if callable(getattr(jaxrot, name)) and not isinstance(getattr(jaxrot, name), type)
        for p in inspect.signature(getattr(jaxrot, name)).parameters
        if p in ("atol", "rtol")
    }
    assert have == {(n, o) for n, _, o in TOLERANCE_CASES}


def _valid_call(name, *args, **options):
    """A valid call works: it traces (options are checked while tracing; `jax.eval_shape`
    runs nothing, so fit_rotation's solver is not run), or runs where it cannot be
    traced."""
    fn = getattr(jaxrot, name)
    if registry.REGISTRY[name].jit:
        jax.eval_shape(lambda *a: fn(*a, **options), *args)
    else:
        fn(*args, **options)


@pytest.mark.parametrize("name,args,option", TOLERANCE_CASES, ids=lambda c: str(c))
def test_tolerance_options_take_only_finite_nonnegative_numbers(name, args, option):
    fn = getattr(jaxrot, name)
    _valid_call(name, *args, **{option: np.float32(1e-3)})
    for bad, err in (
        (-1e-3, ValueError),
        (np.nan, ValueError),
        (np.inf, ValueError),
        ("1e-3", TypeError),
        (True, TypeError),
    ):
        if err is TypeError:
            msg = raise_type_error(fn, name, option, *args, **{option: bad})
        else:
            with pytest.raises(err) as info:
                fn(*args, **{option: bad})
            msg = str(info.value)
        assert msg.startswith(f"{name}: argument `{option}`"), msg


@pytest.mark.parametrize(
    "name,args,option",
    [
        pytest.param(
            n,
            a,
            o,
            id=f"{n}-{o}",
            marks=pytest.mark.xfail(strict=True, reason="check_flag not applied yet")
            if n in FLAG_NOT_YET_APPLIED
            else _HOOK_XFAIL
            if n in FITTING_HOOK_REJECTS
            else (),
        )
        for n, a, o in FLAG_CASES
    ],
)
def test_boolean_options_take_only_bools(name, args, option):
    fn = getattr(jaxrot, name)
    assert option in inspect.signature(fn).parameters
    _valid_call(name, *args, **{option: np.bool_(True)})  # NumPy bools are fine
    for bad in ("no", 1, None):
        msg = raise_type_error(fn, name, option, *args, **{option: bad})
        assert name in msg and f"`{option}`" in msg, msg
