"""One registry of the public API: per public function, valid example arguments with
their shapes, which arguments batch (and broadcast), which are differentiable, the
trailing shapes and kind of the outputs.

Used by `test_batching` (batch shapes, broadcasting, jit, vmap, dtypes), `test_bad_input`
(wrong shapes and kinds of input) and `test_float32_lane` (the users' default, x64 off);
`test_registry` checks that it covers every callable in `jaxrot.__all__`.

This module imports only NumPy and jaxrot, and leaves `jax_enable_x64` alone (the float32
lane imports it in a process with x64 off).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import jaxrot

# --------------------------------------------------------------------------------------
# Kinds of argument: trailing (core) shape and a sampler of valid float64 values
# --------------------------------------------------------------------------------------


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def _quat_to_matrix(q):
    """Rotation matrices of unit quaternions (scalar-first), in NumPy."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _davenport_axes(rng, shape):
    """Rows n1, n2, n3 with n2 orthogonal to n1 and n3 (n1, n3 otherwise random), of
    lengths 0.5 to 2 (any finite non-zero length is valid)."""
    n2 = _unit(rng.normal(size=shape + (3,)))

    def perpendicular():
        a = rng.normal(size=shape + (3,))
        return _unit(a - np.sum(a * n2, -1, keepdims=True) * n2)

    axes = np.stack([perpendicular(), n2, perpendicular()], -2)
    return axes * rng.uniform(0.5, 2.0, size=shape + (3, 1))


def _transform(rng, shape):
    """4x4 homogeneous rigid transforms [[R, t], [0, 0, 0, 1]]."""
    R = _quat_to_matrix(_unit(rng.normal(size=shape + (4,))))
    top = np.concatenate([R, rng.normal(size=shape + (3, 1))], -1)
    return np.concatenate([top, np.broadcast_to([[0.0, 0.0, 0.0, 1.0]], shape + (1, 4))], -2)


def _sim3(rng, shape):
    """4x4 similarities [[s R, t], [0, 0, 0, 1]], s in [0.5, 2]."""
    T = _transform(rng, shape)
    T[..., :3, :3] *= rng.uniform(0.5, 2.0, size=shape + (1, 1))
    return T


def _se2(rng, shape):
    """3x3 rigid motions of the plane [[R, t], [0, 0, 1]]."""
    top = np.concatenate(
        [_so2(rng.uniform(-3, 3, size=shape)), rng.normal(size=shape + (2, 1))], -1
    )
    return np.concatenate([top, np.broadcast_to([[0.0, 0.0, 1.0]], shape + (1, 3))], -2)


def _so2(a):
    c, s = np.cos(a), np.sin(a)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _points_and_rotated(rng, shape):
    src = rng.normal(size=shape + (5, 3))
    R = _quat_to_matrix(_unit(rng.normal(size=shape + (4,))))
    return src, np.einsum("...ij,...nj->...ni", R, src) + 0.01 * rng.normal(size=src.shape)


@dataclass(frozen=True)
class Kind:
    """A kind of array argument: its trailing shape and a sampler of valid values."""

    core: tuple[int, ...]
    sample: Any  # (rng, batch shape) -> float64 (or complex128) NumPy array
    complex: bool = False


KINDS = {
    "quat": Kind((4,), lambda rng, s: _unit(rng.normal(size=s + (4,)))),
    "vector": Kind((3,), lambda rng, s: rng.normal(size=s + (3,))),
    "angles": Kind((3,), lambda rng, s: rng.uniform(-3, 3, size=s + (3,))),
    "angle": Kind((), lambda rng, s: rng.uniform(-3, 3, size=s)),
    "fraction": Kind((), lambda rng, s: rng.uniform(0, 1, size=s)),
    "rotation": Kind((3, 3), lambda rng, s: _quat_to_matrix(_unit(rng.normal(size=s + (4,))))),
    "matrix": Kind((3, 3), lambda rng, s: rng.normal(size=s + (3, 3))),
    "so2": Kind((2, 2), lambda rng, s: _so2(rng.uniform(-3, 3, size=s))),
    "complex": Kind((), lambda rng, s: np.exp(1j * rng.uniform(-3, 3, size=s)), complex=True),
    "quats": Kind((5, 4), lambda rng, s: _unit(rng.normal(size=s + (5, 4)))),
    "weights": Kind((5,), lambda rng, s: rng.uniform(0.1, 1.0, size=s + (5,))),
    "points": Kind((5, 3), lambda rng, s: _points_and_rotated(rng, s)[0]),
    # `dst` of a fit: the `points` of the same seed, rotated (plus noise).
    "rotated_points": Kind((5, 3), lambda rng, s: _points_and_rotated(rng, s)[1]),
    "jacobian": Kind((9, 3), lambda rng, s: rng.normal(size=s + (9, 3))),
    # SE(3): tangent vectors (rho, phi), rotation angles below pi, and 4x4 transforms.
    "tangent": Kind((6,), lambda rng, s: rng.uniform(-1.5, 1.5, size=s + (6,))),
    "transform": Kind((4, 4), _transform),
    # Sim(3): tangent vectors (rho, phi, sigma) and 4x4 similarities; SE(2): 3x3 transforms.
    "sim3_tangent": Kind((7,), lambda rng, s: rng.uniform(-1.5, 1.5, size=s + (7,))),
    "similarity": Kind((4, 4), _sim3),
    "se2_transform": Kind((3, 3), _se2),
    # A time series of angular velocities, one per step (T = 5).
    "omegas": Kind((5, 3), lambda rng, s: rng.normal(size=s + (5, 3))),
    # Davenport axes (rows): consecutive ones orthogonal.
    "axes": Kind((3, 3), _davenport_axes),
}


@dataclass(frozen=True)
class Arg:
    """A positional argument of a public function.

    - `name`: the parameter's name (as in the signature).
    - `kind`: a key of `KINDS` (arrays), or "key", "scipy", "jaxlie",
      "rotations" (a `Rotation` of shape (5,)), "edges" (a graph's `(E, 2)` node
      indices), "relative" (a `Rotation` per edge), "relative_poses" (a `RigidTransform` per
      edge) (objects).
    - `batch`: takes leading batch axes and broadcasts them against the other batched
      arguments.
    - `diff`: differentiable (the gradient tests' inputs).
    - `expects`: the trailing shape its ValueError names, e.g. "(..., 3)"; None where
      no trailing-shape error is raised (any shape is a batch of scalars), or where the
      function's own test checks it (dyadic: the shapes of x and u must agree).
    - `optional`: may be None (weights, dyadic's `u`).
    """

    name: str
    kind: str
    batch: bool = True
    diff: bool = True
    expects: str | None = None
    optional: bool = False

    @property
    def array(self) -> bool:
        return self.kind in KINDS


@dataclass(frozen=True)
class Entry:
    """A public function: its arguments, options and outputs.

    - `options`: keyword options of the example call (e.g. `seq`).
    - `outputs`: the trailing shape of each output array (one per output); None where the
      result is an object (`FitResult`, a SciPy Rotation, ...).
    - `out`: the kind of the outputs: "float" (the input's float dtype), "bool", "int",
      "complex" (the complex type of the input's precision) or "object".
    - `jit`: whether it traces under `jax.jit` (the interop and table-building functions
      do not).
    - `batch`: whether `test_batching` runs it on every batch shape (the others say why
      in `note`).
    """

    name: str
    args: tuple[Arg, ...]
    outputs: tuple[tuple[int, ...], ...] | None
    options: dict = field(default_factory=dict)
    out: str = "float"
    jit: bool = True
    batch: bool = True
    note: str = ""

    @property
    def fn(self):
        return getattr(jaxrot, self.name)

    def split(self, args):
        """`args` (in the order of `self.args`) as (positional, keyword) arguments: the
        ones that the signature makes keyword-only (`weights`) go by name."""
        params = inspect.signature(self.fn).parameters
        positional, named = [], {}
        for arg, value in zip(self.args, args, strict=False):
            if params[arg.name].kind is inspect.Parameter.KEYWORD_ONLY:
                named[arg.name] = value
            else:
                positional.append(value)
        return [*positional, *args[len(self.args) :]], named

    def __call__(self, *args, **options):
        """The function on `args` with this entry's options (overridden by `options`)."""
        positional, named = self.split(args)
        return self.fn(*positional, **{**named, **self.options, **options})


def _a(name, kind, expects=None, **kw):
    return Arg(name, kind, expects=expects, **kw)


Q = lambda name="q": _a(name, "quat", "(..., 4)")  # noqa: E731
V = lambda name="v": _a(name, "vector", "(..., 3)")  # noqa: E731
E = lambda: _a("angles", "angles", "(..., 3)")  # noqa: E731
R33 = lambda name="R": _a(name, "rotation", "(..., 3, 3)")  # noqa: E731
ANGLE = lambda name="angle": _a(name, "angle")  # noqa: E731
SQUARE = lambda name="M", kind="rotation": _a(name, kind, "(..., n, n)")  # noqa: E731
SO2 = lambda: _a("R", "so2", "(..., 2, 2)")  # noqa: E731
SRC_DST = (_a("src", "points"), _a("dst", "rotated_points"))
WEIGHTS = _a("weights", "weights", optional=True)
F33, F3, F4, F = (3, 3), (3,), (4,), ()
# Kept out of test_batching (each function there adds to the compile time of its five
# programs); their batch shapes, jit and vmap are tested here:
JACOBIAN_BATCHES = "batches: test_jacobian::test_batch_shapes_jit_vmap_and_dtypes"
FIT_BATCHES = "batches: test_fitting_classes::test_batch_shapes"
SE3 = "batches: test_se3::test_batches_jit_vmap_and_float32"
LIE = "batches: test_lie_groups::test_batches_jit_vmap_and_float32"
KINEMATICS_BATCHES = "batches: test_kinematics::test_integrator_gradients_batches_and_bad_values"

ENTRIES = [
    # linalg
    Entry("skew", (V("x"),), (F33,)),
    Entry("vee", (R33("S"),), (F3,)),
    Entry("dyadic", (_a("x", "vector"), _a("u", "vector", optional=True)), (F33,)),
    Entry("is_orthogonal", (SQUARE(),), (F,), out="bool"),
    Entry("is_rotation", (SQUARE(),), (F,), out="bool"),
    Entry("project_to_rotation", (SQUARE(kind="matrix"),), (F33,)),
    # SO(2) and the elementary rotations
    Entry("so2_matrix", (ANGLE("alpha"),), ((2, 2),)),
    Entry("so2_reflection", (ANGLE("alpha"),), ((2, 2),)),
    Entry("so2_angle", (SO2(),), (F,)),
    Entry("so2_to_complex", (SO2(),), (F,), out="complex"),
    Entry("so2_from_complex", (_a("z", "complex", diff=False),), ((2, 2),)),
    Entry("rx", (ANGLE(),), (F33,)),
    Entry("ry", (ANGLE(),), (F33,)),
    Entry("rz", (ANGLE(),), (F33,)),
    # Euler angles
    Entry("euler_to_matrix", (E(),), (F33,), {"seq": "zyx"}),
    Entry("matrix_to_euler", (R33(),), (F3,), {"seq": "zyx"}),
    Entry("euler_to_quat", (E(),), (F4,), {"seq": "yxz"}),
    Entry("quat_to_euler", (Q(),), (F3,), {"seq": "ZYZ"}),
    Entry("euler_variants", (E(),), ((4, 3, 3),)),
    Entry("small_angle_matrix", (E(),), (F33,)),
    Entry("euler_is_gimbal_locked", (E(),), (F,), out="bool"),
    # Davenport angles
    Entry("davenport_to_quat", (_a("axes", "axes", "(..., 3, 3)"), E()), (F4,), {"order": "i"}),
    Entry("quat_to_davenport", (Q(), _a("axes", "axes", "(..., 3, 3)")), (F3,)),
    # axis-angle and rotation vectors
    Entry("axis_angle_to_matrix", (V("axis"), ANGLE()), (F33,)),
    Entry("axis_angle_to_quat", (V("axis"), ANGLE()), (F4,)),
    Entry("matrix_to_axis_angle", (R33(),), (F3, F)),
    Entry("quat_to_axis_angle", (Q(),), (F3, F)),
    Entry("rotvec_to_matrix", (V(),), (F33,)),
    Entry("matrix_to_rotvec", (R33(),), (F3,)),
    Entry("rotvec_to_quat", (V(),), (F4,)),
    Entry("quat_to_rotvec", (Q(),), (F3,)),
    # modified Rodrigues parameters, rotations between directions
    Entry("mrp_to_quat", (V("p"),), (F4,)),
    Entry("mrp_to_matrix", (V("p"),), (F33,)),
    Entry("quat_to_mrp", (Q(),), (F3,)),
    Entry("matrix_to_mrp", (R33(),), (F3,)),
    Entry("quat_shortest_arc", (V("u"), V("v")), (F4,)),
    # quaternions
    Entry("quat_multiply", (Q(), Q("r")), (F4,)),
    Entry("quat_conjugate", (Q(),), (F4,)),
    Entry("quat_inverse", (Q(),), (F4,)),
    Entry("quat_norm", (Q(),), (F,)),
    Entry("quat_normalize", (Q(),), (F4,)),
    Entry("quat_left_matrix", (Q(),), ((4, 4),)),
    Entry("quat_right_matrix", (Q("r"),), ((4, 4),)),
    Entry("quat_rotate", (Q(), V()), (F3,)),
    Entry("quat_to_matrix", (Q(),), (F33,)),
    Entry("matrix_to_quat", (R33(),), (F4,)),
    Entry("quat_canonicalize", (Q(),), (F4,)),
    Entry("quat_to_xyzw", (Q(),), (F4,)),
    Entry("quat_from_xyzw", (Q(),), (F4,)),
    Entry("quat_slerp", (Q("q0"), Q("q1"), _a("t", "fraction")), (F4,)),
    Entry("quat_distance", (Q(), Q("r")), (F,)),
    Entry("matrix_distance", (R33("R1"), R33("R2")), (F,)),
    Entry("quat_mean", (_a("q", "quats", "(..., N, 4)"), WEIGHTS), (F4,)),
    Entry(
        "average_rotations",
        (_a("rotations", "rotations", batch=False, diff=False),),
        (F4,),
        options={"method": "median"},
        batch=False,
        note="takes a Rotation; batches, weights, gradients, bad values: test_averaging",
    ),
    Entry(
        "synchronize_rotations",
        (
            _a("edges", "edges", batch=False, diff=False),
            _a("relative", "relative", batch=False, diff=False),
        ),
        ((4, 4),),
        options={"num_nodes": 4, "iterations": 2},
        batch=False,
        note="takes a graph; jit, vmap, gradients, bad values: test_synchronization",
    ),
    Entry(
        "synchronize_poses",
        (
            _a("edges", "edges", batch=False, diff=False),
            _a("relative", "relative_poses", batch=False, diff=False),
        ),
        ((4, 4), (4, 3)),
        options={"num_nodes": 4, "iterations": 2},
        batch=False,
        note="takes a graph: test_synchronization",
    ),
    Entry(
        "synchronization_residuals",
        (
            _a("edges", "edges", batch=False, diff=False),
            _a("relative", "relative", batch=False, diff=False),
            _a("rotations", "rotations", batch=False, diff=False),
        ),
        ((5,),),
        batch=False,
        note="takes a graph: test_synchronization",
    ),
    Entry(
        "quat_identity",
        (),
        (F4,),
        {"shape": (2,)},
        batch=False,
        note="no array argument: its batch shape is its `shape` option",
    ),
    Entry(
        "quat_random",
        (_a("key", "key", batch=False, diff=False),),
        (F4,),
        {"shape": (2,)},
        batch=False,
        note="its batch shape is its `shape` option",
    ),
    # rotation groups
    Entry(
        "quat_group",
        (),
        ((12, 4),),
        {"group": "T"},
        batch=False,
        note="no array argument: its shape is the group's order",
    ),
    Entry(
        "quat_reduce",
        (
            Q(),
            _a("left", "quats", batch=False, diff=False, optional=True),
            _a("right", "quats", batch=False, diff=False, optional=True),
        ),
        (F4,),
        batch=False,
        note="batches: test_groups::test_reduce_batches_jit_vmap (left, right are unbatched)",
    ),
    # Jacobians and rate matrices
    Entry("euler_jacobian", (E(),), ((9, 3),), batch=False, note=JACOBIAN_BATCHES),
    Entry("euler_rate_matrix", (E(),), (F33,), batch=False, note=JACOBIAN_BATCHES),
    Entry("gimbal_lock_margin", (E(),), (F,), batch=False, note=JACOBIAN_BATCHES),
    Entry("quat_jacobian", (Q(),), ((9, 4),), batch=False, note=JACOBIAN_BATCHES),
    Entry("quat_rate_matrix", (Q(),), ((3, 4),), batch=False, note=JACOBIAN_BATCHES),
    Entry("rotvec_jacobian", (V(),), ((9, 3),), batch=False, note=JACOBIAN_BATCHES),
    Entry("rotvec_rate_matrix", (V(),), (F33,), batch=False, note=JACOBIAN_BATCHES),
    Entry("so3_left_jacobian", (V(),), (F33,), batch=False, note=JACOBIAN_BATCHES),
    Entry("so3_left_jacobian_inv", (V(),), (F33,), batch=False, note=JACOBIAN_BATCHES),
    Entry("so3_right_jacobian", (V(),), (F33,), batch=False, note=JACOBIAN_BATCHES),
    Entry("so3_right_jacobian_inv", (V(),), (F33,), batch=False, note=JACOBIAN_BATCHES),
    # kinematics
    Entry("quat_kinematics_matrix", (V("omega"),), ((4, 4),)),
    Entry("quat_derivative", (Q(), V("omega")), (F4,)),
    Entry(
        "integrate_angular_velocity",
        (Q("q0"), _a("omega", "omegas", "(..., T, 3)"), _a("dt", "fraction", batch=False)),
        ((5, 4),),
        batch=False,
        note=KINEMATICS_BATCHES,
    ),
    Entry("euler_rates", (E(), V("omega")), (F3,), batch=False, note=KINEMATICS_BATCHES),
    Entry("euler_near_gimbal_lock", (E(),), (F,), out="bool", batch=False, note=KINEMATICS_BATCHES),
    Entry("se3_exp", (_a("tangent", "tangent", "(..., 6)"),), ((4, 4),), batch=False, note=SE3),
    Entry("se3_log", (_a("T", "transform", "(..., 4, 4)"),), ((6,),), batch=False, note=SE3),
    # Lie groups
    *(
        Entry(name, args, outputs, batch=False, note=LIE)
        for name, args, outputs in (
            ("so3_exp", (V(),), (F33,)),
            ("so3_log", (R33(),), (F3,)),
            ("so3_hat", (V(),), (F33,)),
            ("so3_vee", (R33("S"),), (F3,)),
            ("so3_adjoint", (R33(),), (F33,)),
            ("se3_hat", (_a("tangent", "tangent", "(..., 6)"),), ((4, 4),)),
            ("se3_vee", (_a("X", "transform", "(..., 4, 4)"),), ((6,),)),
            ("se3_adjoint", (_a("T", "transform", "(..., 4, 4)"),), ((6, 6),)),
            ("se3_ad", (_a("tangent", "tangent", "(..., 6)"),), ((6, 6),)),
            *(
                (f"se3_{side}_jacobian{inv}", (_a("tangent", "tangent", "(..., 6)"),), ((6, 6),))
                for side in ("left", "right")
                for inv in ("", "_inv")
            ),
            ("sim3_exp", (_a("tangent", "sim3_tangent", "(..., 7)"),), ((4, 4),)),
            ("sim3_log", (_a("T", "similarity", "(..., 4, 4)"),), ((7,),)),
            ("sim3_hat", (_a("tangent", "sim3_tangent", "(..., 7)"),), ((4, 4),)),
            ("sim3_vee", (_a("X", "similarity", "(..., 4, 4)"),), ((7,),)),
            ("sim3_adjoint", (_a("T", "similarity", "(..., 4, 4)"),), ((7, 7),)),
            *(
                (
                    f"sim3_{side}_jacobian{inv}",
                    (_a("tangent", "sim3_tangent", "(..., 7)"),),
                    ((7, 7),),
                )
                for side in ("left", "right")
                for inv in ("", "_inv")
            ),
            ("so2_exp", (ANGLE("theta"),), ((2, 2),)),
            ("so2_log", (SO2(),), (F,)),
            ("so2_hat", (ANGLE("theta"),), ((2, 2),)),
            ("so2_vee", (_a("X", "so2", "(..., 2, 2)"),), (F,)),
            ("so2_adjoint", (SO2(),), (F,)),
            *(
                (f"so2_{side}_jacobian{inv}", (ANGLE("theta"),), (F,))
                for side in ("left", "right")
                for inv in ("", "_inv")
            ),
            ("se2_exp", (_a("tangent", "angles", "(..., 3)"),), (F33,)),
            ("se2_log", (_a("T", "se2_transform", "(..., 3, 3)"),), (F3,)),
            ("se2_hat", (_a("tangent", "angles", "(..., 3)"),), (F33,)),
            ("se2_vee", (_a("X", "se2_transform", "(..., 3, 3)"),), (F3,)),
            ("se2_adjoint", (_a("T", "se2_transform", "(..., 3, 3)"),), (F33,)),
            *(
                (f"se2_{side}_jacobian{inv}", (_a("tangent", "angles", "(..., 3)"),), (F33,))
                for side in ("left", "right")
                for inv in ("", "_inv")
            ),
        )
    ),
    Entry("singular_values", (_a("J", "jacobian"),), (F3,), batch=False, note=JACOBIAN_BATCHES),
    Entry(
        "numerical_rank",
        (_a("J", "jacobian", diff=False),),
        (F,),
        out="int",
        batch=False,
        note=JACOBIAN_BATCHES,
    ),
    # fitting
    Entry("kabsch", (*SRC_DST, WEIGHTS), (F33,), batch=False, note=FIT_BATCHES),
    Entry("horn", (*SRC_DST, WEIGHTS), (F4,), batch=False, note=FIT_BATCHES),
    Entry("umeyama", (*SRC_DST, WEIGHTS), (F33, F3, F), batch=False, note=FIT_BATCHES),
    Entry(
        "fit_is_degenerate", (*SRC_DST, WEIGHTS), (F,), out="bool", batch=False, note=FIT_BATCHES
    ),
    Entry(
        "align_vectors",
        (_a("a", "points"), _a("b", "points"), WEIGHTS),
        (F4, F),
        batch=False,
        note="batches: test_align_vectors::test_batch_shapes",
    ),
    Entry(
        "fit_rotation",
        SRC_DST,
        None,
        out="object",
        batch=False,
        note="an iterative solver: its batch shapes are tested in test_fitting",
    ),
    # tools and interop
    Entry(
        "identify_euler_convention",
        (R33(), _a("angles", "angles", diff=False)),
        None,
        out="object",
        jit=False,
        batch=False,
        note="builds a table in Python: not traceable",
    ),
    Entry("to_scipy", (Q(),), None, out="object", jit=False, batch=False, note="SciPy object"),
    Entry(
        "from_scipy",
        (_a("rotation", "scipy", batch=False, diff=False),),
        (F4,),
        jit=False,
        batch=False,
        note="takes a SciPy object",
    ),
    Entry("to_jaxlie", (Q(),), None, out="object", batch=False, note="jaxlie object"),
    Entry(
        "from_jaxlie",
        (_a("so3", "jaxlie", batch=False, diff=False),),
        (F4,),
        batch=False,
        note="takes a jaxlie object",
    ),
]
REGISTRY = {e.name: e for e in ENTRIES}
assert len(REGISTRY) == len(ENTRIES), "one entry per function"

#: Public names that are classes, not functions: results, not part of the registry.
CLASSES = (
    "ConventionMatch",
    "EulerIdentification",
    "FitResult",
    "FitStatus",
    "RigidTransform",
    "Rotation",
    "RotationSpline",
    "Slerp",
)


def sample(kind: str, shape=(), seed=0):
    """A valid value of an array `kind` with batch shape `shape` (float64 NumPy)."""
    return KINDS[kind].sample(np.random.default_rng(seed), tuple(shape))


def example(entry: Entry | str, shape=(), seed=0):
    """Valid arguments of `entry` with batch shape `shape` on the batched arrays: NumPy
    float64 (complex128) arrays, and the objects the non-array arguments take."""
    entry = REGISTRY[entry] if isinstance(entry, str) else entry
    out = []
    for i, arg in enumerate(entry.args):
        # The seed of an argument: the same kind in two places gets two values, except
        # a fit's src and dst, which go together.
        s = seed * 1000 + (i if arg.kind != "rotated_points" else i - 1)
        batch = shape if arg.batch else ()
        out.append(_object(arg.kind, s) if not arg.array else sample(arg.kind, batch, s))
    return tuple(out)


EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (0, 2))


def _object(kind, seed):
    if kind == "key":
        import jax

        return jax.random.key(seed)
    if kind == "rotations":
        return jaxrot.Rotation.from_quat(sample("quats", (), seed), scalar_first=True)
    if kind == "edges":  # a 4-cycle and a chord; a tuple, as int indices stay ints
        return EDGES
    if kind == "relative":  # R_j R_i^{-1} of 4 rotations on EDGES (no noise)
        r = jaxrot.Rotation.from_quat(sample("quats", (), 7)[:4], scalar_first=True)
        i, j = np.array(EDGES).T
        return r[j] * r[i].inv()
    if kind == "relative_poses":  # T_j T_i^{-1} of 4 poses on EDGES (no noise)
        r = jaxrot.Rotation.from_quat(sample("quats", (), 7)[:4], scalar_first=True)
        t = jaxrot.RigidTransform.from_components(sample("omegas", (), 8)[:4], r)
        i, j = np.array(EDGES).T
        return t[j] * t[i].inv()
    q = sample("quat", (), seed)
    if kind == "scipy":
        from scipy.spatial.transform import Rotation

        return Rotation.from_quat(np.roll(q, -1))
    if kind == "jaxlie":
        return jaxrot.to_jaxlie(q)
    raise ValueError(kind)


def array_args(entry: Entry):
    """(index, Arg) of the array arguments."""
    return [(i, a) for i, a in enumerate(entry.args) if a.array]


def leaves(out):
    """The outputs of a call as a list of NumPy arrays (objects by their arrays)."""
    import jax

    if type(out).__name__ == "Rotation":
        return [np.asarray(out.as_quat())]
    if type(out).__name__ == "SO3":
        return [np.asarray(out.wxyz)]
    if type(out).__name__ == "EulerIdentification":
        best = out.nearest
        return [np.asarray(best.error), np.asarray(len(out.matches))]
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(out)]


def call(fn, name: str, args, **options):
    """`fn` (the public function `name`, or a wrapper of it) on the registry-ordered `args`."""
    positional, named = REGISTRY[name].split(list(args))
    return fn(*positional, **named, **options)


#: Traceable entries per compiled program where the suite runs them all (the float32
#: lane): XLA's compile time grows faster than the program, so a program per eight
#: entries compiled the whole registry in 31-34 against 43 CPU-s as one program, at
#: half the memory (132 entries, 2026-12-24).
CHUNK = 8


def chunks(entries, size: int = CHUNK):
    """`entries` in consecutive lists of at most `size`."""
    entries = list(entries)
    return [entries[i : i + size] for i in range(0, len(entries), size)]
