"""Finite and correct derivatives of every public conversion, at the special points.

For each function `f` (written as a map from one flat input vector to one flat output
vector) and each dtype, `vmap(jacfwd(f))` and `vmap(jacrev(f))` are evaluated over a
grid of special points: the identity, angles of 1e-12 ... 1e-3, exactly π and π − 1e-7
about the coordinate axes and random axes, quaternions with w = 0 and non-unit ones, all
24 rotations of the cube (every tie between Shepperd's four branches), and Euler angles
at and within 1e-9 of gimbal lock for all 24 conventions. Both must be finite and agree.
At random points, in float64, both must also agree with central finite differences.

The Euler Jacobians are evaluated eagerly (no `jit`): every grid has the same shape for
all 24 conventions, so each primitive is compiled once and reused, which on CPU is much
cheaper than compiling one XLA program per convention and mode. The other cases are all
different and compile as one XLA program each.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxrot

from ._memory import free_compiled_programs
from .helpers import (
    EULER_SEQS,
    FAST_COMPILE,
    assert_close,
    fast_jit,
    gimbal_euler,
    is_proper,
    random_euler,
    random_quats,
    random_unit_vectors,
    special_quats,
)

DTYPES = (np.float32, np.float64)
DTYPE_IDS = ("float32", "float64")

# --------------------------------------------------------------------------------------
# The special-point grid (float64 NumPy; cast to the dtype under test)
# --------------------------------------------------------------------------------------

SMALL = (1e-12, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3)
ANGLES = (0.0,) + SMALL + (0.5, np.pi / 2, np.pi - 1e-3, np.pi - 1e-7, np.pi)


def _axes():
    return np.concatenate([np.eye(3), -np.eye(3), random_unit_vectors(3, seed=100)], 0)


def rotvec_grid():
    """Axes times ANGLES: (9 * 12, 3)."""
    a = np.asarray(ANGLES)
    return (_axes()[:, None, :] * a[None, :, None]).reshape(-1, 3)


def axis_angle_grid():
    """(axis, angle) pairs as rows (axis, angle), including negative angles and long axes."""
    ax = np.repeat(_axes(), len(ANGLES), 0)
    ang = np.tile(np.asarray(ANGLES), len(_axes()))
    ang = np.where(np.arange(ang.size) % 3 == 0, -ang, ang)
    ax = ax * np.where(np.arange(ang.size) % 4 == 0, 3.0, 1.0)[:, None]
    return np.concatenate([ax, ang[:, None]], -1)


def _quat_from_rotvec(v):
    t = np.linalg.norm(v, axis=-1, keepdims=True)
    axis = np.where(t > 0, v / np.where(t > 0, t, 1.0), np.array([1.0, 0, 0]))
    return np.concatenate([np.cos(t / 2), np.sin(t / 2) * axis], -1)


def quat_grid():
    """Unit (both signs), w = 0 and non-unit quaternions."""
    q = _quat_from_rotvec(rotvec_grid())
    w0 = special_quats()[-11:]  # w = 0 half-turns, and ±1
    return np.concatenate([q, -q[::7], w0, 1e-3 * q[::9], 1e3 * q[1::9], 5.0 * w0], 0)


def _quat_to_matrix_np(q):
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def cube_rotations():
    """The 24 signed permutation matrices with det +1, exact: identity, quarter and half
    turns about the axes, thirds of a turn about the diagonals (four-way Shepperd ties)
    and half turns about the face diagonals (two-way ties)."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            M = np.zeros((3, 3))
            M[np.arange(3), perm] = signs
            if np.linalg.det(M) > 0:
                out.append(M)
    return np.array(out)


def matrix_grid():
    cube = cube_rotations()
    # Just off every tie: cube rotations times a 1e-9 (and 1e-6) rotation.
    tiny = np.concatenate([1e-9 * random_unit_vectors(24, seed=101)])
    near = cube @ np.asarray(jaxrot.rotvec_to_matrix(tiny))
    near6 = cube @ np.asarray(jaxrot.rotvec_to_matrix(1e-6 * random_unit_vectors(24, seed=102)))
    # Slightly non-orthogonal inputs: the functions are defined off the manifold too.
    off = _quat_to_matrix_np(random_quats(6, seed=103)) + 1e-3 * np.random.default_rng(104).normal(
        size=(6, 3, 3)
    )
    return np.concatenate([_quat_to_matrix_np(quat_grid()[:120]), cube, near, near6, off], 0)


def euler_grid(seq):
    """Identity, tiny and π angles, and the lock: exact, ±1e-9, ±1e-6, 1e-4 away."""
    rng = np.random.default_rng(105)
    base = [np.zeros(3), *(np.full(3, s) for s in SMALL), np.full(3, np.pi)]
    base += [np.full(3, np.pi - 1e-7), np.array([np.pi, 0.0, -np.pi])]
    lock = [gimbal_euler(seq, 0.0, seed=106, n=3)]
    for off in (1e-9, -1e-9, 1e-6, 1e-4):
        lock.append(gimbal_euler(seq, off, seed=107, n=2))
    # Lock with the outer angles at 0 or ±π as well.
    mid = (0.0, np.pi) if is_proper(seq) else (np.pi / 2, -np.pi / 2)
    edge = [np.array([o, m, t]) for m in mid for o, t in ((0.0, 0.0), (np.pi, -np.pi))]
    rand = rng.uniform(-np.pi, np.pi, size=(4, 3))
    return np.concatenate([np.array(base), *lock, np.array(edge), rand], 0)


def euler_matrices(seq):
    return np.asarray(jaxrot.euler_to_matrix(euler_grid(seq), seq))


def euler_quats(seq):
    return np.asarray(jaxrot.euler_to_quat(euler_grid(seq), seq))


# --------------------------------------------------------------------------------------
# The functions, each as a map from one flat vector to one flat vector
# --------------------------------------------------------------------------------------


def _m(x):
    return x.reshape(x.shape[:-1] + (3, 3))


def _pairs(a, b):
    """Rows (a_i, b_i) for every i, with b a shuffled copy of a, plus a_i == b_i rows."""
    n = min(len(a), len(b))
    perm = np.random.default_rng(108).permutation(n)
    return np.concatenate(
        [np.concatenate([a[:n], b[perm]], -1), np.concatenate([a[:n:5], b[:n:5]], -1)], 0
    )


def _quat_pair_grid():
    q = quat_grid()
    w0 = special_quats()[-11:]
    same = np.concatenate([q[:40], q[:40]], -1)
    opposite = np.concatenate([q[:40], -q[:40]], -1)
    # Half a turn apart (q·r = 0 as 4-vectors).
    unit = q[:40] / np.linalg.norm(q[:40], axis=-1)[:, None]
    half = np.concatenate([q[:40], np.asarray(jaxrot.quat_multiply(unit, w0[1]))], -1)
    return np.concatenate([_pairs(q, q), same, opposite, half], 0)


def _matrix_pair_grid():
    R = matrix_grid()[:150]
    n = len(R)
    flip = R @ np.asarray(jaxrot.rotvec_to_matrix(np.pi * random_unit_vectors(n, seed=109)))
    near = R @ np.asarray(jaxrot.rotvec_to_matrix(1e-9 * random_unit_vectors(n, seed=110)))
    flat = lambda M: M.reshape(len(M), 9)
    return np.concatenate(
        [np.concatenate([flat(R), flat(M)], -1) for M in (R, flip, near)],
        0,
    )


def _slerp_grid():
    pairs = _quat_pair_grid()
    t = np.array([0.0, 0.5, 1.0, 0.25])[np.arange(len(pairs)) % 4]
    return np.concatenate([pairs, t[:, None]], -1)


def _rotate_grid():
    q = quat_grid()
    v = np.random.default_rng(111).normal(size=(len(q), 3))
    v[::5] = 0.0
    return np.concatenate([q, v], -1)


def _random_rotvecs(n, seed):
    return random_unit_vectors(n, seed) * np.random.default_rng(seed).uniform(0.1, 3.0, (n, 1))


def _random_quats_nonunit(n, seed):
    q = random_quats(n, seed)
    return q * np.random.default_rng(seed).uniform(0.5, 2.0, (n, 1))


def _random_matrices(n, seed):
    return _quat_to_matrix_np(random_quats(n, seed)).reshape(n, 9)


def _scalar_grid():
    return np.asarray(ANGLES + (-np.pi, -1e-9, 2.0))[:, None]


N_RANDOM_FD = 6

# A "case" evaluates several public functions of the same input in one Jacobian:
# name -> ([(label, f(x))], special grid, random grid). `x` is one flat input vector.
CASES = {
    "rx_ry_rz_so2_matrix": (
        [
            ("rx", lambda x: jaxrot.rx(x[0])),
            ("ry", lambda x: jaxrot.ry(x[0])),
            ("rz", lambda x: jaxrot.rz(x[0])),
            ("so2_matrix", lambda x: jaxrot.so2_matrix(x[0])),
        ],
        _scalar_grid,
        lambda: np.random.default_rng(120).uniform(-3, 3, (N_RANDOM_FD, 1)),
    ),
    "so2_angle": (
        [("so2_angle", lambda x: jaxrot.so2_angle(x.reshape(2, 2)))],
        lambda: np.asarray(jaxrot.so2_matrix(_scalar_grid()[:, 0])).reshape(-1, 4),
        lambda: np.asarray(
            jaxrot.so2_matrix(np.random.default_rng(131).uniform(-3, 3, N_RANDOM_FD))
        ).reshape(N_RANDOM_FD, 4),
    ),
    "rotvec": (
        [
            ("rotvec_to_matrix", jaxrot.rotvec_to_matrix),
            ("rotvec_to_quat", jaxrot.rotvec_to_quat),
            ("skew", jaxrot.skew),
            ("small_angle_matrix", jaxrot.small_angle_matrix),
        ],
        rotvec_grid,
        lambda: _random_rotvecs(N_RANDOM_FD, 121),
    ),
    "axis_angle": (
        [
            ("axis_angle_to_matrix", lambda x: jaxrot.axis_angle_to_matrix(x[:3], x[3])),
            ("axis_angle_to_quat", lambda x: jaxrot.axis_angle_to_quat(x[:3], x[3])),
        ],
        axis_angle_grid,
        lambda: np.concatenate(
            [_random_rotvecs(N_RANDOM_FD, 130), np.linspace(-3, 3, N_RANDOM_FD)[:, None]], -1
        ),
    ),
    "quat": (
        [
            ("quat_to_matrix", jaxrot.quat_to_matrix),
            ("quat_to_rotvec", jaxrot.quat_to_rotvec),
            ("quat_to_axis_angle.axis", lambda q: jaxrot.quat_to_axis_angle(q)[0]),
            ("quat_to_axis_angle.angle", lambda q: jaxrot.quat_to_axis_angle(q)[1]),
            ("quat_normalize", jaxrot.quat_normalize),
            ("quat_canonicalize", jaxrot.quat_canonicalize),
            ("quat_conjugate", jaxrot.quat_conjugate),
            ("quat_inverse", jaxrot.quat_inverse),
            ("quat_norm", jaxrot.quat_norm),
            ("quat_to_xyzw", jaxrot.quat_to_xyzw),
            ("quat_from_xyzw", jaxrot.quat_from_xyzw),
            ("quat_left_matrix", jaxrot.quat_left_matrix),
            ("quat_right_matrix", jaxrot.quat_right_matrix),
            ("quat_to_mrp", jaxrot.quat_to_mrp),
        ],
        quat_grid,
        lambda: _random_quats_nonunit(N_RANDOM_FD, 122),
    ),
    "matrix": (
        [
            ("matrix_to_quat", lambda x: jaxrot.matrix_to_quat(_m(x))),
            ("matrix_to_rotvec", lambda x: jaxrot.matrix_to_rotvec(_m(x))),
            ("matrix_to_axis_angle.axis", lambda x: jaxrot.matrix_to_axis_angle(_m(x))[0]),
            ("matrix_to_axis_angle.angle", lambda x: jaxrot.matrix_to_axis_angle(_m(x))[1]),
            ("vee", lambda x: jaxrot.vee(_m(x))),
            ("matrix_to_mrp", lambda x: jaxrot.matrix_to_mrp(_m(x))),
        ],
        lambda: matrix_grid().reshape(-1, 9),
        lambda: _random_matrices(N_RANDOM_FD, 127),
    ),
    "quat_pair": (
        [
            ("quat_multiply", lambda x: jaxrot.quat_multiply(x[:4], x[4:])),
            ("quat_distance", lambda x: jaxrot.quat_distance(x[:4], x[4:])),
        ],
        _quat_pair_grid,
        lambda: np.concatenate(
            [_random_quats_nonunit(N_RANDOM_FD, 125), _random_quats_nonunit(N_RANDOM_FD, 126)], -1
        ),
    ),
    "quat_slerp": (
        [("quat_slerp", lambda x: jaxrot.quat_slerp(x[:4], x[4:8], x[8]))],
        _slerp_grid,
        lambda: np.concatenate(
            [
                _random_quats_nonunit(N_RANDOM_FD, 132),
                _random_quats_nonunit(N_RANDOM_FD, 133),
                np.linspace(0.1, 0.9, N_RANDOM_FD)[:, None],
            ],
            -1,
        ),
    ),
    "quat_rotate": (
        [("quat_rotate", lambda x: jaxrot.quat_rotate(x[:4], x[4:]))],
        _rotate_grid,
        lambda: np.concatenate(
            [_random_quats_nonunit(N_RANDOM_FD, 123), _random_rotvecs(N_RANDOM_FD, 124)], -1
        ),
    ),
    "matrix_distance": (
        [("matrix_distance", lambda x: jaxrot.matrix_distance(_m(x[:9]), _m(x[9:])))],
        _matrix_pair_grid,
        lambda: np.concatenate(
            [_random_matrices(N_RANDOM_FD, 128), _random_matrices(N_RANDOM_FD, 129)], -1
        ),
    ),
    "euler_variants": (
        [
            ("euler_variants.xyz", lambda x: jaxrot.euler_variants(x, "xyz")),
            ("euler_variants.zxz", lambda x: jaxrot.euler_variants(x, "zxz")),
        ],
        lambda: np.concatenate([euler_grid("xyz"), euler_grid("zxz")]),
        lambda: random_euler("xyz", N_RANDOM_FD, 144),
    ),
}


# Davenport axes (rows) that are not coordinate axes: n2 orthogonal to n1 and n3, and
# n1 . n3 neither 0 nor 1 (lambda neither 0 nor pi/2 in either order).
DAVENPORT_AXES = np.array(
    [[2.0 / 3, 2.0 / 3, 1.0 / 3], [-2.0 / 3, 1.0 / 3, 2.0 / 3], [0.6, 0.0, 0.8]]
)
DAVENPORT_AXES[2] -= (DAVENPORT_AXES[2] @ DAVENPORT_AXES[1]) * DAVENPORT_AXES[1]


def _davenport_lambda(axes, order):
    n1, n2, n3 = axes if order == "extrinsic" else axes[::-1]
    return np.arctan2(n3 @ np.cross(n1, n2), n3 @ n1)


def davenport_angle_grid(order):
    """Identity, tiny and pi angles, and the lock of DAVENPORT_AXES in `order` (the middle
    angle at an end of its range): exact, +-1e-9, 1e-6 away."""
    lam = _davenport_lambda(DAVENPORT_AXES, order)
    sgn = 1.0 if lam >= 0 else -1.0
    rng = np.random.default_rng(150)
    rows = [np.zeros(3), *(np.full(3, s) for s in SMALL), np.full(3, np.pi)]
    for end in (0.0, np.pi):
        for off in (0.0, 1e-9, -1e-9, 1e-6):
            outer = rng.uniform(-3, 3, size=2)
            rows.append(np.array([outer[0], sgn * (end - abs(lam)) + off, outer[1]]))
    return np.array(rows)


def _davenport_inverse_grid():
    quats = [
        np.asarray(jaxrot.davenport_to_quat(DAVENPORT_AXES, davenport_angle_grid(o), order=o))
        for o in ("extrinsic", "intrinsic")
    ]
    return np.concatenate([*quats, special_quats(), 2.0 * quats[0][:5]])


def _arc_grid():
    """(u, v) rows: parallel, near parallel (1e-9, 1e-6), antiparallel (exact and 1e-9
    off), quarter turns, and coordinate directions."""
    u = random_unit_vectors(6, seed=151)
    d = random_unit_vectors(6, seed=152)
    e = np.eye(3)
    pairs = [
        (u, u),
        (u, 3.0 * u),
        (u, u + 1e-9 * d),
        (u, u + 1e-6 * d),
        (u, -u),
        (u, -2.0 * u),
        (u, -u + 1e-9 * d),
        (u, np.cross(u, d)),
        (e, e),
        (e, -e),
        (e, np.roll(e, 1, 0)),
    ]
    return np.concatenate([np.concatenate([a, b], -1) for a, b in pairs])


def _mrp_grid():
    """0, tiny, |p| = 1 (half-turns) and just off it, beyond 1 (angles above pi), large."""
    axes = _axes()
    size = np.array([0.0, *SMALL, 0.5, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 2.0, 1e3])
    return (axes[:, None, :] * size[None, :, None]).reshape(-1, 3)


CASES.update(
    {
        "mrp": (
            [("mrp_to_quat", jaxrot.mrp_to_quat), ("mrp_to_matrix", jaxrot.mrp_to_matrix)],
            _mrp_grid,
            lambda: 2.0 * _random_rotvecs(N_RANDOM_FD, 153) / 3.0,
        ),
        "davenport_forward": (
            [
                # The angles only: a finite-difference step in an axis would break the
                # orthogonality of consecutive axes (NaN by design).
                (
                    f"davenport_to_quat.{o}",
                    lambda x, o=o: jaxrot.davenport_to_quat(1.5 * DAVENPORT_AXES, x, order=o),
                )
                for o in ("extrinsic", "intrinsic")
            ],
            lambda: np.concatenate(
                [davenport_angle_grid("extrinsic"), davenport_angle_grid("intrinsic")]
            ),
            lambda: random_euler("xyz", N_RANDOM_FD, 154),
        ),
        "davenport_inverse": (
            [
                (
                    f"quat_to_davenport.{o}",
                    lambda q, o=o: jaxrot.quat_to_davenport(q, DAVENPORT_AXES, order=o),
                )
                for o in ("extrinsic", "intrinsic")
            ],
            _davenport_inverse_grid,
            lambda: _random_quats_nonunit(N_RANDOM_FD, 155),
        ),
        "quat_shortest_arc": (
            [("quat_shortest_arc", lambda x: jaxrot.quat_shortest_arc(x[:3], x[3:]))],
            _arc_grid,
            lambda: np.concatenate(
                [_random_rotvecs(N_RANDOM_FD, 156), _random_rotvecs(N_RANDOM_FD, 157)], -1
            ),
        ),
    }
)


def _tile_to(x, n):
    return np.concatenate([x] * (-(-n // len(x))), 0)[:n]


def _euler_inverse_grid(seq):
    """Rows (R, q): matrices and quaternions at and near the lock of `seq`, cube rotations,
    w = 0 and non-unit quaternions."""
    R = np.concatenate([euler_matrices(seq), cube_rotations()]).reshape(-1, 9)
    q = np.concatenate([euler_quats(seq), special_quats(), 3 * euler_quats(seq)[:8]])
    n = max(len(R), len(q))
    return np.concatenate([_tile_to(R, n), _tile_to(q, n)], -1)


def euler_cases(seq):
    fwd = [
        ("euler_to_matrix", lambda x: jaxrot.euler_to_matrix(x, seq)),
        ("euler_to_quat", lambda x: jaxrot.euler_to_quat(x, seq)),
    ]
    inv = [
        ("matrix_to_euler", lambda x: jaxrot.matrix_to_euler(_m(x[:9]), seq)),
        ("quat_to_euler", lambda x: jaxrot.quat_to_euler(x[9:], seq)),
    ]
    rand_inv = np.concatenate(
        [_random_matrices(N_RANDOM_FD, 142), _random_quats_nonunit(N_RANDOM_FD, 143)], -1
    )
    return {
        f"{seq}.forward": (
            fwd,
            lambda: euler_grid(seq),
            lambda: random_euler(seq, N_RANDOM_FD, 140),
        ),
        f"{seq}.inverse": (inv, lambda: _euler_inverse_grid(seq), lambda: rand_inv),
    }


for _seq in EULER_SEQS:
    CASES.update(euler_cases(_seq))


def _half_turn_apart(X):
    """Rows (q, r) with q·r = 0: quat_distance = π, a kink (the angle is a maximum), and
    quat_slerp has two shortest paths."""
    q, r = X[:, :4], X[:, 4:8]
    cos = np.abs(np.sum(q * r, -1)) / (np.linalg.norm(q, axis=-1) * np.linalg.norm(r, axis=-1))
    return cos < 1e-6


# Points where the derivative does not exist and jacfwd, jacrev may legitimately pick
# different one-sided values (here: from the sign of a rounding residue). They are still
# checked for finiteness.
KINKS = {"quat_pair": _half_turn_apart, "quat_slerp": _half_turn_apart}

# --------------------------------------------------------------------------------------
# Machinery
# --------------------------------------------------------------------------------------

FD_STEP = 1e-5


def _joint(fns):
    return lambda x: jnp.concatenate([jnp.reshape(f(x), (-1,)) for _, f in fns])


@functools.cache
def _case_labels(name):
    return _labels(CASES[name][0], _special(name).shape[-1])


def _labels(fns, n_in):
    """Output-row label of the joint function, for error messages."""
    x = jax.ShapeDtypeStruct((n_in,), jnp.float64)
    out = []
    for label, f in fns:
        out += [label] * int(np.prod(jax.eval_shape(f, x).shape, dtype=int))
    return np.array(out)


def _case_jacobians(fns, X, Xr):
    """jacfwd and jacrev of the joint function at the rows of X; central FD at Xr."""
    g = _joint(fns)
    res = {"fwd": jax.vmap(jax.jacfwd(g))(X), "rev": jax.vmap(jax.jacrev(g))(X)}
    if Xr is not None:
        n = Xr.shape[-1]
        steps = FD_STEP * jnp.eye(n, dtype=Xr.dtype)[None]  # (1, n, n): explicit rank
        both = jnp.concatenate([(Xr[:, None, :] + steps), (Xr[:, None, :] - steps)])
        Y = jax.vmap(g)(both.reshape(-1, n)).reshape(2, len(Xr), n, -1)
        res["fd"] = jnp.swapaxes((Y[0] - Y[1]) / (2 * FD_STEP), -1, -2)
    return res


@functools.cache
def _special(name):
    return np.asarray(CASES[name][1](), np.float64)


@functools.cache
def _random(name):
    return np.asarray(CASES[name][2](), np.float64)


def _inputs(name, dtype):
    special = _special(name)
    if dtype != np.float64:
        return jnp.asarray(special, dtype), None
    # The random points ride along in the special grid (jacfwd == jacrev there too).
    return jnp.asarray(np.concatenate([special, _random(name)])), jnp.asarray(_random(name))


@functools.cache
def jacobians(dtype, name):
    """jacfwd, jacrev (and, in float64, central FD at the random points) of one case.

    The cases other than the Euler ones are all different: each runs as one XLA program
    (XLA's compile time grows faster than the program, so one program per case is
    cheaper than one for all of them). The 48 Euler cases run eagerly: their inputs and
    outputs have the same shapes for all 24 conventions, so after the first one nearly
    every primitive comes from JAX's compilation cache, which is far cheaper than
    compiling a program per convention.
    """
    if "." not in name:
        run = jax.jit(
            lambda inputs: _case_jacobians(CASES[name][0], *inputs),
            compiler_options=FAST_COMPILE,
        )
        return jax.device_get(run(_inputs(name, dtype)))
    return jax.device_get(_case_jacobians(CASES[name][0], *_inputs(name, dtype)))


def _check_case(name, dtype):
    res = jacobians(dtype, name)
    X = _special(name)
    labels = _case_labels(name)
    Jf, Jr = res["fwd"], res["rev"]
    for mode, J in (("jacfwd", Jf), ("jacrev", Jr)):
        bad = ~np.isfinite(J)
        if np.any(bad):
            pts, rows = np.nonzero(bad.any(-1))
            raise AssertionError(
                f"{name} {np.dtype(dtype).name}: non-finite {mode} of "
                f"{sorted(set(labels[rows]))} at {len(set(pts))} points, e.g. input "
                f"{X[pts[0]]!r}"
            )
    # jacfwd == jacrev, relative to each point's largest entry (near the lock the
    # derivatives are ~1e9).
    scale = np.maximum(1.0, np.abs(Jf).reshape(len(Jf), -1).max(-1))[:, None, None]
    err = np.abs(Jf - Jr) / scale
    if name in KINKS:
        X_all = np.concatenate([X, _random(name)]) if dtype == np.float64 else X
        err[KINKS[name](X_all)] = 0.0
    rtol = 1e-9 if dtype == np.float64 else 1e-3
    if not np.all(err <= rtol):
        p, r, _ = np.unravel_index(np.argmax(err), err.shape)
        raise AssertionError(
            f"{name}: jacfwd != jacrev ({err.max():.1e}) in {labels[r]} at row {p}"
        )
    if dtype == np.float64:
        n_rand = len(_random(name))
        fd = res["fd"]
        Jf_r, Jr_r = Jf[-n_rand:], Jr[-n_rand:]
        np.testing.assert_allclose(Jf_r, Jr_r, rtol=1e-10, atol=1e-12, err_msg=f"{name} fwd/rev")
        bad = ~np.isclose(Jf_r, fd, rtol=1e-6, atol=1e-8)
        if np.any(bad):
            p, r, c = (i[0] for i in np.nonzero(bad))
            raise AssertionError(
                f"{name}: jacfwd != central FD in {labels[r]}[{c}] at {_random(name)[p]!r}: "
                f"{Jf_r[p, r, c]!r} vs {fd[p, r, c]!r}"
            )


# --------------------------------------------------------------------------------------
# Every conversion: finite, jacfwd == jacrev, == FD
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize("name", [k for k in CASES if "." not in k])
def test_conversion_gradients(name, dtype):
    _check_case(name, dtype)


# Every other test's programs run once (the Jacobians are cached as values): freed after
# each (conftest.py). The Euler cases keep theirs within a group.
FREE_PROGRAMS_AFTER_EACH_TEST = True

_EULER_GROUP = [None]


@pytest.fixture
def _one_euler_group_in_memory(kind, dtype):
    """The eager Euler cases reuse JAX's compiled primitives within a group (one kind, one
    dtype: the same shapes for all 24 conventions), but hardly across groups; a group's
    primitives take 0.3-0.8 GB. Dropping them when the group changes keeps the worker
    to one group's worth."""
    group = (kind, np.dtype(dtype).name)
    if _EULER_GROUP[0] not in (None, group):
        free_compiled_programs()
    _EULER_GROUP[0] = group


# The last parameter here varies fastest: a group's 24 conventions run one after another.
@pytest.mark.parametrize("seq", EULER_SEQS)
@pytest.mark.parametrize("kind", ["forward", "inverse"])
@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
@pytest.mark.usefixtures("_one_euler_group_in_memory")
@pytest.mark.shares_compiled_programs
def test_euler_gradients(kind, seq, dtype):
    _check_case(f"{seq}.{kind}", dtype)


# --------------------------------------------------------------------------------------
# The values documented at non-differentiable points (docs/gradients.md)
# --------------------------------------------------------------------------------------


def test_documented_values_at_kinks():
    e = np.eye(3)
    q = jnp.array([0.9, 0.1, -0.3, 0.2])
    qi = jnp.array([1.0, 0.0, 0.0, 0.0])
    w0 = jnp.array([0.0, 0.6, 0.0, 0.8])

    @fast_jit
    def values(q, qi, w0):
        R = jaxrot.quat_to_matrix(q)
        return {
            "norm at 0": jax.grad(jaxrot.quat_norm)(jnp.zeros(4)),
            "distance q q": jax.grad(jaxrot.quat_distance, argnums=1)(q, q),
            "distance q -q": jax.grad(jaxrot.quat_distance, argnums=1)(q, -q),
            "matrix distance R R": jax.grad(jaxrot.matrix_distance, argnums=1)(R, R),
            "angle at identity": jax.grad(lambda q: jaxrot.quat_to_axis_angle(q)[1])(qi),
            "axis at identity": jax.jacfwd(lambda q: jaxrot.quat_to_axis_angle(q)[0])(qi),
            "log at identity": jax.jacfwd(jaxrot.quat_to_rotvec)(qi),
            "matrix log at I": jax.jacfwd(jaxrot.matrix_to_rotvec)(jnp.eye(3)),
            "canonicalize at w=0": jax.jacfwd(jaxrot.quat_canonicalize)(w0),
            "canonicalize at -w0": jax.jacfwd(jaxrot.quat_canonicalize)(-w0),
        }

    v = values(q, qi, w0)
    # Safe norms and the distances: gradient 0 at 0 (a kink: |x|).
    for k in ("norm at 0", "distance q q", "distance q -q", "matrix distance R R"):
        assert_close(v[k], np.zeros(np.shape(v[k])), 0.0, k)
    # Axis-angle at the identity: the angle's gradient is 0 (a kink) and the axis is
    # the constant (1, 0, 0).
    assert_close(v["angle at identity"], np.zeros(4), 0.0)
    assert_close(v["axis at identity"], np.zeros((3, 4)), 0.0)
    # The log is smooth at the identity: ∂v/∂q_vec = 2 I; ∂v/∂R · S_e = e.
    assert_close(v["log at identity"][:, 1:], 2 * e, 1e-15)
    for k in range(3):
        d = np.tensordot(v["matrix log at I"], np.asarray(jaxrot.skew(e[k])), 2)
        assert_close(d, e[k], 1e-15, "dlog at I")
    # Canonicalisation at w = 0: the sign of the first non-zero component is held fixed,
    # so the derivative is ±I (the derivative of q -> s q with s = ±1 constant).
    assert_close(v["canonicalize at w=0"], np.eye(4), 0.0)
    assert_close(v["canonicalize at -w0"], -np.eye(4), 0.0)


def test_matrix_to_euler_derivative_at_lock_is_the_third_zero_branch():
    """At exact lock, moving the first (= locked) angle moves only the first output
    angle; the third stays 0 and the middle angle's derivative vanishes."""
    seqs = ("xyz", "ZYX", "zxz", "YXY", "xzx", "YZX")

    @fast_jit
    def derivs(a):
        out = []
        for i, seq in enumerate(seqs):
            R = jaxrot.euler_to_matrix(a[i], seq)
            # The first rotation is the rightmost factor for extrinsic sequences and the
            # leftmost for intrinsic ones.
            S = jaxrot.skew(jnp.eye(3)["xyz".index(seq[0].lower())])
            dR = R @ S if seq.islower() else S @ R
            out.append(jax.jvp(lambda M, s=seq: jaxrot.matrix_to_euler(M, s), (R,), (dR,))[1])
        return jnp.stack(out)

    a = np.array([[0.4, 0.0 if is_proper(s) else np.pi / 2, 0.0] for s in seqs])
    d = np.asarray(derivs(jnp.asarray(a)))
    assert np.all(np.isfinite(d))
    assert np.all(d[:, 2] == 0.0), f"third angle moves at lock: {d}"
    assert np.all(np.abs(d[:, 1]) < 1e-12), f"middle-angle derivative at lock: {d}"
    assert_close(np.abs(d[:, 0]), np.ones(len(seqs)), 1e-12, "first angle rate")


# --------------------------------------------------------------------------------------
# Second derivatives at zero; check_grads
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_second_derivatives_at_zero(dtype):
    @fast_jit
    def hessians(v, one):
        # v = (0, 1e-12 (1, 1, 1)): one vmapped Hessian per map instead of two.
        return (
            jax.vmap(jax.hessian(jaxrot.rotvec_to_matrix))(v),
            jax.vmap(jax.hessian(jaxrot.rotvec_to_quat))(v),
            jax.hessian(jaxrot.quat_to_matrix)(one),
            jax.jacfwd(jax.jacfwd(jaxrot.quat_to_matrix))(one),
        )

    v = jnp.asarray(np.stack([np.zeros(3), np.full(3, 1e-12)]), dtype)
    H_Rv, H_qv, H_Q, H_Q_ff = hessians(v, jnp.array([1.0, 0.0, 0.0, 0.0], dtype))
    H_R, H_R_tiny = H_Rv
    H_q, H_q_tiny = H_qv
    for H in (H_R, H_q, H_Q, H_R_tiny, H_q_tiny):
        assert H.dtype == dtype and np.all(np.isfinite(np.asarray(H)))
    # ∂²exp/∂v_i∂v_j at 0 = (S_i S_j + S_j S_i)/2; ∂²q/∂v_i∂v_j at 0 = (-δ_ij/4, 0).
    S = [np.asarray(jaxrot.skew(e)) for e in np.eye(3)]
    want = np.stack(
        [np.stack([(S[i] @ S[j] + S[j] @ S[i]) / 2 for j in range(3)], -1) for i in range(3)], -2
    )
    atol = 1e-12 if dtype == np.float64 else 1e-6
    assert_close(H_R, want, atol, "hessian exp at 0")
    assert_close(H_R_tiny, want, atol + 1e-11, "hessian exp at 1e-12")  # O(|v|) apart
    want_q = np.zeros((4, 3, 3))
    want_q[0] = -np.eye(3) / 4
    assert_close(H_q, want_q, atol, "hessian rotvec_to_quat at 0")
    assert_close(H_q_tiny, want_q, atol + 1e-11, "hessian rotvec_to_quat at 1e-12")
    assert_close(H_Q, H_Q_ff, atol, "quat_to_matrix: fwd-over-rev == fwd-over-fwd")


def test_check_grads():
    """JAX's own numerical check of the derivatives (both modes; second order for the
    maps that Newton-type solvers differentiate twice)."""
    rng = np.random.default_rng(150)
    v = np.concatenate([rng.normal(size=(3, 3)), 1e-9 * rng.normal(size=(1, 3)), np.zeros((1, 3))])
    q = _random_quats_nonunit(4, 151)
    R = _quat_to_matrix_np(random_quats(4, 152))
    cases = [
        (jaxrot.rotvec_to_matrix, v, 2),
        (jaxrot.matrix_to_quat, R, 1),
        (lambda x: jaxrot.quat_to_euler(x, "xyz"), q, 1),
    ]
    for f, x, order in cases:
        check_grads(jax.jit(f), (jnp.asarray(x),), order=order, modes=("fwd", "rev"), eps=1e-5)


# --------------------------------------------------------------------------------------
# project_to_rotation and quat_mean: spectral derivatives where singular values repeat
# --------------------------------------------------------------------------------------


def test_project_to_rotation_gradient_at_a_rotation():
    """For M = R in SO(3) all singular values are 1, where the SVD's singular vectors
    have no derivative; the projection itself is smooth there: dP = R skew(Rᵀ dM)."""
    R = jaxrot.rotvec_to_matrix(jnp.array([0.3, 0.2, -0.1]))
    dM = jnp.asarray(np.random.default_rng(160).normal(size=(3, 3)))
    d = jax.jvp(jaxrot.project_to_rotation, (R,), (dM,))[1]
    A = np.asarray(R).T @ np.asarray(dM)
    assert np.all(np.isfinite(np.asarray(d))), "NaN derivative of project_to_rotation at R"
    assert_close(d, np.asarray(R) @ (A - A.T) / 2, 1e-10, "dP at a rotation")


def test_quat_mean_gradients():
    q = random_quats(3, seed=161)
    sets = np.stack(
        [
            q,
            np.stack([q[0]] * 3),  # identical
            np.stack([q[0], -q[0], q[0]]),  # same rotation, both signs
            np.concatenate([q[:1], q[:1] + 1e-9, q[1:2]]),
        ]
    )
    Jf, Jr = fast_jit(
        lambda Q: (
            jax.vmap(jax.jacfwd(jaxrot.quat_mean))(Q),
            jax.vmap(jax.jacrev(jaxrot.quat_mean))(Q),
        )
    )(jnp.asarray(sets))
    assert np.all(np.isfinite(np.asarray(Jf))) and np.all(np.isfinite(np.asarray(Jr)))


# --------------------------------------------------------------------------------------
# Gimbal lock: round trip, convention, detection
# --------------------------------------------------------------------------------------


def _lock_matrices(seq):
    a = gimbal_euler(seq, 0.0, seed=170, n=8)
    a[:4, 0] = [0.0, np.pi, -np.pi / 2, 1e-9]
    return np.asarray(jaxrot.euler_to_matrix(a, seq))


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_matrix_to_euler_round_trip_at_exact_lock(dtype):
    """Angles from a matrix at exact lock reproduce it, with the third angle 0."""
    atol = 1e-12 if dtype == np.float64 else 1e-5
    cube = cube_rotations()  # exact, several of them at lock
    lock = {s: _lock_matrices(s) for s in EULER_SEQS}
    n_lock = len(lock["xyz"])
    # One batch per convention, lock matrices then cube rotations: run eagerly, the 24
    # conventions share its shape, so the primitives compile once.
    mats = {s: jnp.asarray(np.concatenate([lock[s], cube]), dtype) for s in EULER_SEQS}
    for s in EULER_SEQS:
        a = jaxrot.matrix_to_euler(mats[s], s)
        R = np.asarray(jaxrot.euler_to_matrix(a, s))
        locked = np.asarray(jaxrot.euler_is_gimbal_locked(a, s))[:n_lock]
        M = mats[s]
        assert a.dtype == dtype
        assert_close(R[:n_lock], M[:n_lock], atol, f"round trip at lock {s}")
        assert_close(R[n_lock:], M[n_lock:], atol, f"round trip of the cube rotations {s}")
        # The documented convention: at lock the third angle is 0.
        a = np.asarray(a)[:n_lock]
        assert np.all(a[:, 2] == 0.0), f"{s}: third angle at lock {a[:, 2]}"
        assert np.all(locked), f"{s}: recovered angles not flagged as locked"


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_euler_is_gimbal_locked(dtype):
    atol = 1e-10 if dtype == np.float64 else 1e-5
    x = {}
    for s in EULER_SEQS:
        at = gimbal_euler(s, 0.0, seed=171, n=3)
        near = gimbal_euler(s, 0.1 * atol, seed=172, n=3)
        away = gimbal_euler(s, 1e3 * atol, seed=173, n=3)
        x[s] = jnp.asarray(np.concatenate([at, near, away]).reshape(3, 6, 3), dtype)

    @fast_jit
    def flags(x):
        return {
            s: (jaxrot.euler_is_gimbal_locked(a, s), jaxrot.euler_is_gimbal_locked(a, s, atol=1.0))
            for s, a in x.items()
        }

    for s, (got, wide) in flags(x).items():
        got = np.asarray(got)
        assert got.dtype == np.bool_ and got.shape == (3, 6)
        assert np.all(got[:2]), f"{s}: lock not detected"
        assert not np.any(got[2]), f"{s}: false lock"
        assert np.all(np.asarray(wide))
