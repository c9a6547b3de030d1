"""Scale invariance and the half-turn conventions, on the returned floats.

Every function that normalises a quaternion or a vector gives for `s * x` what it gives
for `x`, for `s = ±2^k` over the whole exponent range of each dtype (float16, bfloat16,
float32, float64), the subnormal numbers and the largest finite ones included: the inputs
are small integers over 8, so that `s * x` is exact in every dtype, and each result is
compared with the library's own result for `x` in the same dtype, bit for bit (a scaling
by a power of two commutes with every rounding). One exception is the platform's: a
backend that reads subnormal operands as 0 (XLA:CPU, for float32, float64 and bfloat16)
sees a subnormal component as 0, so there the expected result is that of `x` with those
components zeroed, and NaN where nothing is left (as for the zero quaternion).

All cases of one dtype run as one batch through one compiled program.
"""

import functools
from fractions import Fraction

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot._numerics._safe import half_angle_terms, half_angle_terms_wide

from .helpers import fast_jit, sp_quat_to_matrix

DTYPES = (np.float16, jnp.bfloat16, np.float32, np.float64)
DTYPE_IDS = ("float16", "bfloat16", "float32", "float64")

# Integer components over 8: exact in every dtype (bfloat16 holds 8 significant bits), from
# the same size to 96 times apart, so that a scale puts some components below the normal
# range while others stay above it.
BASE_Q = (
    np.array(
        [
            [8, 0, 0, 0],
            [0, 8, 0, 0],
            [0, 0, 0, -8],
            [3, -4, 12, 5],
            [1, 1, 1, 1],
            [-2, 3, -5, 7],
            [0, 6, -1, 2],
            [7, 0, 0, -7],
            [96, -1, 3, 0],
            [1, 96, 0, -2],
        ],
        dtype=np.float64,
    )
    / 8
)
BASE_V = np.array([[3, -4, 12], [1, 1, 1], [0, 0, -8], [96, -1, 3], [0, 5, 2]], np.float64) / 8


@functools.cache
def _flushes(dtype) -> bool:
    """Whether jaxrot's arithmetic reads subnormal numbers of `dtype` as 0 here: half
    precision is computed in float32, which holds every float16 subnormal as a normal
    number but not a bfloat16 one."""
    compute = jnp.float32 if jnp.dtype(dtype).itemsize < 4 else dtype
    tiny = jnp.asarray(jnp.finfo(dtype).smallest_subnormal, dtype)
    return bool(jax.jit(lambda x: x.astype(compute) * 2 == 0)(tiny))


def _exponents(dtype, base):
    """Every k for which 2^k * base is exact and finite: from where the smallest component
    is the smallest subnormal to where the largest is in the top binade."""
    fi = jnp.finfo(dtype)
    nz = np.abs(base[base != 0])
    lo = int(fi.minexp) - int(fi.nmant) - int(np.floor(np.log2(nz.min())))
    hi = int(fi.maxexp) - 1 - int(np.floor(np.log2(nz.max())))
    return np.arange(lo, hi + 1)


def _scaled_rows(dtype, base):
    """(x, base rows, k, sign): x = sign 2^k base for every k and base row, plus rows of
    the largest finite numbers and of the smallest subnormal."""
    ks = _exponents(dtype, base)
    k, j = (a.ravel() for a in np.meshgrid(ks, np.arange(len(base)), indexing="ij"))
    sign = np.where(k % 2 == 0, 1.0, -1.0)
    b = base[j]
    x = sign[:, None] * np.ldexp(b, k[:, None])
    fi = jnp.finfo(dtype)
    big, sub = float(fi.max), float(fi.smallest_subnormal)
    n = base.shape[1]
    extreme = np.zeros((4, n))
    extreme[0, 0] = big
    extreme[1, :2] = [big, -big]
    extreme[2, 0] = sub
    extreme[3, :2] = [-sub, sub]
    x = np.concatenate([x, extreme])
    # Their "base": the same rows scaled (exactly) to the middle of the range.
    top, bottom = int(fi.maxexp) - 1, int(fi.minexp) - int(fi.nmant)
    ext_k = np.array([top, top, bottom, bottom])
    b = np.concatenate([b, np.ldexp(np.abs(extreme), -ext_k[:, None]) * np.sign(extreme)])
    k = np.concatenate([k, ext_k])
    sign = np.concatenate([sign, np.ones(4)])
    assert np.all(np.asarray(x.astype(dtype), np.float64) == x), "inputs must be exact"
    return x, b, k, sign


def _reference_input(x, b, sign, dtype):
    """sign * b with the components zeroed that the backend reads as 0 in x."""
    ref = sign[:, None] * b
    if _flushes(dtype):
        ref = np.where(np.abs(x) < float(jnp.finfo(dtype).tiny), 0.0, ref)
    return ref


def _compute(dtype):
    return np.float32 if jnp.dtype(dtype).itemsize < 4 else dtype


def _round_like_backend(y, dtype):
    """float64 values as the backend leaves them in `dtype`: rounded, subnormal results
    flushed to 0 where it flushes."""
    out = np.asarray(np.asarray(y, np.float64).astype(dtype), np.float64)
    if _flushes(dtype):
        out = np.where(np.abs(out) < float(jnp.finfo(dtype).tiny), 0.0 * out, out)
    return out


# Functions of the rotation alone, which -q leaves alone too (the others are compared with
# their value at sign(s) q).
SIGN_BLIND = (
    "quat_to_matrix",
    "quat_rotate",
    "quat_distance",
    "quat_to_rotvec",
    "quat_to_axis_angle.axis",
    "quat_to_axis_angle.angle",
    "quat_norm",
)


def _quat_functions(q, r, v, t, angle, q_pos):
    """Every function of a quaternion whose value must not depend on its scale; `q_pos`
    is q with the sign of the scale dropped (slerp's promise is for positive scales)."""
    axis, ang = jaxrot.quat_to_axis_angle(q)
    return {
        "quat_to_matrix": jaxrot.quat_to_matrix(q),
        "quat_normalize": jaxrot.quat_normalize(q),
        "quat_rotate": jaxrot.quat_rotate(q, v),
        "quat_slerp(q, r)": jaxrot.quat_slerp(q_pos, r, t),
        "quat_slerp(r, q)": jaxrot.quat_slerp(r, q_pos, t),
        "quat_distance": jaxrot.quat_distance(q, r),
        "quat_to_rotvec": jaxrot.quat_to_rotvec(q),
        "quat_to_axis_angle.axis": axis,
        "quat_to_axis_angle.angle": ang,
        "quat_to_euler": jaxrot.quat_to_euler(q, "xyz"),
        "axis_angle_to_matrix": jaxrot.axis_angle_to_matrix(q[..., 1:], angle),
        "axis_angle_to_quat": jaxrot.axis_angle_to_quat(q[..., 1:], angle),
        # Not invariant, but scaled exactly: compared against the scaled reference.
        "quat_inverse": jaxrot.quat_inverse(q),
        "quat_norm": jaxrot.quat_norm(q),
    }


# Rows without a direction: zero, infinite and NaN components (and their partners).
INF, NAN = np.inf, np.nan
NO_DIRECTION_Q = np.array(
    [[0, 0, 0, 0], [INF, 0, 0, 0], [1, -INF, 0, 0], [INF, INF, INF, INF], [NAN, 1, 0, 0]]
)


_quat_functions_jit = fast_jit(_quat_functions)


def _padded_call(f, n, *arrays):
    """f of `arrays` (batch axis first) repeated cyclically to `n` rows, cut back: the
    rows are computed alone, so this is f of `arrays`, from a program already compiled
    for `n` rows (and the repeated rows take no path that the rows did not). More than
    `n` rows go in chunks of `n`."""
    m = len(arrays[0])
    if m > n:
        parts = [_padded_call(f, n, *(a[i : i + n] for a in arrays)) for i in range(0, m, n)]
        return jax.tree_util.tree_map(lambda *ys: np.concatenate(ys), *parts)
    out = f(*(np.resize(a, (n, *a.shape[1:])) for a in arrays))
    return jax.tree_util.tree_map(lambda y: np.asarray(y)[:m], out)


@functools.cache
def _n_rows(dtype, which):
    return len(_scaled_rows(dtype, BASE_Q if which == "q" else BASE_V)[0])


@functools.cache
def _quat_batch(dtype):
    """The scale-invariance test's inputs and `_quat_functions` of them for one dtype,
    and of `NO_DIRECTION_Q`: every call on one compiled program per dtype."""
    x, b, k, sign = _scaled_rows(dtype, BASE_Q)
    n = len(x)
    rng = np.random.default_rng(7)
    # Fixed partners: a unit-scale quaternion r, a vector v, t and an angle per row.
    r = BASE_Q[rng.integers(0, len(BASE_Q), n)][:, ::-1]
    v = BASE_V[rng.integers(0, len(BASE_V), n)]
    t = rng.choice([0.0, 0.25, 0.5, 1.0], n)
    angle = rng.choice([0.5, -2.0, 3.0], n)
    ref_signed = _reference_input(x, b, sign, dtype)
    ref_in = _reference_input(x, b, np.ones_like(sign), dtype)
    f = _quat_functions_jit
    args = [jnp.asarray(a, dtype) for a in (r, v, t, angle)]
    got = f(jnp.asarray(x, dtype), *args, jnp.asarray(sign[:, None] * x, dtype))
    assert all(val.dtype == dtype and val.shape[0] == n for val in got.values())
    want = f(jnp.asarray(ref_signed, dtype), *args, jnp.asarray(ref_in, dtype))
    blind = f(jnp.asarray(ref_in, dtype), *args, jnp.asarray(ref_in, dtype))
    # The unit-scale values in the compute dtype (float32 for half precision: on the
    # program compiled for the float32 rows).
    c = _compute(dtype)
    unit_args = [np.asarray(a, c) for a in (ref_signed, r, v, t, angle, ref_in)]
    unit = _padded_call(f, _n_rows(c, "q"), *unit_args)
    # Zero, infinite and NaN components, with partners (1, 0, 0, 0), (1, 1, 1), 0.5, 0.5.
    m = len(NO_DIRECTION_Q)
    nodir = _padded_call(
        f,
        n,
        *(
            np.asarray(a, dtype)
            for a in (
                NO_DIRECTION_Q,
                np.tile([1.0, 0, 0, 0], (m, 1)),
                np.ones((m, 3)),
                np.full(m, 0.5),
                np.full(m, 0.5),
                NO_DIRECTION_Q,
            )
        ),
    )
    as64 = functools.partial(jax.tree_util.tree_map, lambda y: np.asarray(y, np.float64))
    return (x, k, ref_in), as64(got), as64(want), as64(blind), as64(unit), as64(nodir)


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_quaternion_functions_are_scale_invariant(dtype):
    (x, k, ref_in), got, want, blind, unit, _ = _quat_batch(dtype)
    n = len(x)
    want = {key: blind[key] if key in SIGN_BLIND else val for key, val in want.items()}
    # The exactly scaled ones, q^-1 / s and |s| |q|: from the unit-scale values in the
    # compute dtype, scaled, and rounded once to `dtype` as the backend rounds them.
    inv, norm = unit["quat_inverse"], unit["quat_norm"]
    want["quat_inverse"] = _round_like_backend(np.ldexp(inv, -k[:, None]), dtype)
    want["quat_norm"] = _round_like_backend(np.ldexp(norm, k), dtype)
    nothing_left = np.all(ref_in == 0, axis=-1)
    for key in got:
        np.testing.assert_array_equal(got[key], want[key], err_msg=f"{key}: f(s q) != f(q)")
        if key in ("quat_norm",):
            continue
        # Nothing but rows that are (or that the backend reads as) zero may be NaN.
        rows_nan = np.isnan(got[key]).reshape(n, -1).any(-1)
        axis_zero = np.all(ref_in[:, 1:] == 0, axis=-1)
        allowed = nothing_left | (axis_zero if key.startswith("axis_angle") else False)
        assert not np.any(rows_nan & ~allowed), f"{key}: NaN for a valid input"
    # The subnormal and top-binade rows are really there, and (on a flushing backend)
    # some rows really have components flushed next to normal ones.
    assert np.any(np.abs(x).max(-1) >= float(jnp.finfo(dtype).max) / 2)
    assert np.any((np.abs(x) < float(jnp.finfo(dtype).tiny)) & (x != 0))
    if not _flushes(dtype):
        assert not np.any(nothing_left), "only a flushing backend loses components"


_quat_rotate_jit = fast_jit(jaxrot.quat_rotate)


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_quat_rotate_of_large_vectors(dtype):
    """quat_rotate(s q, v) == quat_rotate(q, v) for |v| up to 2^27 and every s (the terms
    are |u|^2 |v| with |u| <= 2^50 or 2^498); any finite v for q of unit norm."""
    x, b, k, sign = _scaled_rows(dtype, BASE_Q)
    big = min(2.0**23, float(jnp.finfo(dtype).max) / 16)  # |v| <= 12.1 big < 2^27
    v = BASE_V[np.arange(len(x)) % len(BASE_V)] * big
    ref_in = _reference_input(x, b, np.ones_like(sign), dtype)
    f = _quat_rotate_jit
    got = np.asarray(f(jnp.asarray(x, dtype), jnp.asarray(v, dtype)), np.float64)
    want = np.asarray(f(jnp.asarray(ref_in, dtype), jnp.asarray(v, dtype)), np.float64)
    np.testing.assert_array_equal(got, want)
    assert np.all(np.isfinite(got[~np.all(ref_in == 0, axis=-1)]))
    # Unit q: v up to a quarter of the largest finite number.
    qu = BASE_Q / np.linalg.norm(BASE_Q, axis=-1, keepdims=True)
    vu = BASE_V[np.arange(len(qu)) % len(BASE_V)]
    vu = vu / np.abs(vu).max(-1, keepdims=True) * float(jnp.finfo(dtype).max) / 4
    got = np.asarray(_padded_call(f, len(x), qu.astype(dtype), vu.astype(dtype)), np.float64)
    ref = np.einsum("nij,nj->ni", sp_quat_to_matrix(qu), vu.astype(dtype))
    e = _eps(dtype)
    assert np.all(np.abs(got - ref) <= 16 * e * np.abs(vu).max(-1, keepdims=True))


def _near_identity_functions(q):
    axis, angle = jaxrot.quat_to_axis_angle(q)
    return axis, angle, jaxrot.quat_to_rotvec(q)


_near_identity_jit = fast_jit(_near_identity_functions)


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_axis_and_log_near_the_identity(dtype):
    """q = (1, v) with |v| from 1/2 down to the smallest subnormal: the axis is v/|v| (its
    |v|^2 underflows long before v does), the angle 2 atan|v| (2|v| for tiny v) and the
    log that angle times the axis, to rounding;
    where the backend reads all of v as 0, the identity (axis (1, 0, 0), angle 0)."""
    _, b, k, _ = _scaled_rows(dtype, BASE_V)
    keep = k < -4
    b, k = b[keep], k[keep]
    v = np.ldexp(b, k[:, None])
    q = np.concatenate([np.ones((len(v), 1)), v], -1)
    axis, angle, rotvec = (
        np.asarray(a, np.float64) for a in _near_identity_jit(jnp.asarray(q, dtype))
    )
    e, tiny = _eps(dtype), float(jnp.finfo(dtype).tiny)
    seen = np.where(np.abs(v) < tiny, 0.0, v) if _flushes(dtype) else v
    gone = np.all(seen == 0, axis=-1)
    m = np.where(gone, 1.0, np.abs(seen).max(-1))
    n = m * np.linalg.norm(seen / m[:, None], axis=-1)  # NumPy's |v|^2 underflows too
    want_axis = np.where(gone[:, None], [1.0, 0.0, 0.0], seen / np.where(gone, 1, n)[:, None])
    np.testing.assert_allclose(axis, want_axis, rtol=0, atol=4 * e)
    # The angle 2 atan|v| (2|v| for the tiny ones) and 2 atan|v| v/|v| where they are normal
    # numbers; below, rounding to the subnormal grid (or 0 on a flushing backend).
    floor = tiny if _flushes(dtype) else float(jnp.finfo(dtype).smallest_subnormal)
    ang = 2 * np.arctan(n)
    np.testing.assert_allclose(angle, ang, rtol=4 * e, atol=floor)
    np.testing.assert_allclose(rotvec, want_axis * ang[:, None], rtol=4 * e, atol=floor)
    assert np.any(n < 1e-3 * tiny) and np.any(~gone & (n < 4 * tiny))


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_no_direction_gives_nan(dtype):
    """Zero, infinite and NaN components: NaN, never a plausible rotation."""
    inf, nan = np.inf, np.nan
    # `_quat_functions` of NO_DIRECTION_Q (partners (1, 0, 0, 0), (1, 1, 1), 0.5, 0.5):
    # the last rows of the scale-invariance batch.
    out = _quat_batch(dtype)[-1]
    for key, val in out.items():
        val = np.asarray(val, np.float64).reshape(5, -1)
        if key == "quat_norm":
            np.testing.assert_array_equal(val[:, 0], [0, inf, inf, inf, nan])
        elif key.startswith("axis_angle"):  # the axis is the vector part: row 4 has one
            assert np.all(np.isnan(val[:4])) and np.all(np.isfinite(val[4])), key
        else:
            assert np.all(np.isnan(val)), f"{key}: {val}"
    # Rotation vectors: zero is the identity, inf and NaN are NaN.
    R, q = (np.asarray(a, np.float64) for a in _rotvec_outputs(dtype)[-1])
    np.testing.assert_array_equal(R[0], np.eye(3))
    assert np.all(np.isnan(R[1:]))
    assert np.all(np.isnan(q[1:]))


# --------------------------------------------------------------------------------------
# Rotation vectors of every size
# --------------------------------------------------------------------------------------


def _rotvec_functions(v):
    return jaxrot.rotvec_to_matrix(v), jaxrot.rotvec_to_quat(v)


def _eps(dtype):
    return float(jnp.finfo(dtype).eps)


def _rotvec_to_matrix_f64(v):
    """The rotation by |v| about v, in float64 (SciPy)."""
    return Rotation.from_rotvec(np.asarray(v, np.float64)).as_matrix()


NO_DIRECTION_V = np.array([[0, 0, 0], [np.inf, 0, 0], [1, np.nan, 0]])


_rotvec_functions_jit = fast_jit(_rotvec_functions)


@functools.cache
def _rotvec_outputs(dtype):
    """((x, b, k), R, q), (R, q) of NO_DIRECTION_V: the scaled rows of BASE_V and
    `_rotvec_functions` of them, and of the rows without a direction (one program)."""
    x, b, k, _ = _scaled_rows(dtype, BASE_V)
    R, q = _rotvec_functions_jit(jnp.asarray(x, dtype))
    nodir = _padded_call(_rotvec_functions_jit, len(x), np.asarray(NO_DIRECTION_V, dtype))
    return (x, b, k), R, q, nodir


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_rotvecs_of_every_size_are_rotations(dtype):
    """Every finite v, from the smallest subnormal to the largest finite: a rotation about
    v, by |v| wherever that angle is known to better than 0.01 rad; tiny ones I + S_v."""
    (x, b, k), R, q, _ = _rotvec_outputs(dtype)
    assert R.dtype == q.dtype == dtype
    R, q = np.asarray(R, np.float64), np.asarray(q, np.float64)
    e, ec = _eps(dtype), _eps(_compute(dtype))
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(q))
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, eye, rtol=0, atol=8 * e)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=8 * e)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, rtol=0, atol=4 * e)
    # The axis is fixed: R a = a for a = v / |v|.
    a = b / np.linalg.norm(b, axis=-1, keepdims=True)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, a), a, rtol=0, atol=8 * e)
    # Where the angle is accurate: the rotation by |v| of the (exact) inputs, in float64.
    # The angle computed in the compute dtype is off by up to about eps |v|.
    theta = np.ldexp(np.linalg.norm(b, axis=-1), k)
    ok = theta * ec < 0.01
    ref = _rotvec_to_matrix_f64(x[ok])
    tol = 8 * (e + ec * theta[ok])[:, None, None]
    assert np.all(np.abs(R[ok] - ref) <= tol)
    # Tiny ones: I + S_v + O(|v|^2), to the rounding of v, except that a backend that
    # flushes subnormal numbers loses components below twice the smallest normal number
    # (the quaternion's vector part is v/2): an absolute error of 1e-38 (float32).
    tiny = theta < e
    assert tiny.sum() > 10
    off = np.stack([R[tiny][:, 2, 1], R[tiny][:, 0, 2], R[tiny][:, 1, 0]], -1)
    floor = 2 * float(jnp.finfo(dtype).tiny) if _flushes(dtype) else 0.0
    tol = 2 * e * np.abs(x[tiny]) + theta[tiny, None] ** 2 + floor
    assert np.all(np.abs(off - x[tiny]) <= tol)


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_wide_half_angle_terms_are_half_angle_terms(dtype):
    """Where v is not scaled, the exp of any size is the usual one, value for value (the
    same series, switch and sincos), so that it cannot drift from it."""
    rng = np.random.default_rng(3)
    v = rng.normal(size=(2000, 3)) * np.logspace(-20, 14, 2000)[:, None]
    v = jnp.asarray(v, dtype).astype(_compute(dtype))

    def both(v):
        t2 = v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2]
        return half_angle_terms(t2), half_angle_terms_wide(v)[:2]

    (c, k), (cw, kw) = fast_jit(both)(v)
    np.testing.assert_array_equal(np.asarray(cw), np.asarray(c))
    np.testing.assert_array_equal(np.asarray(kw), np.asarray(k))


@pytest.mark.parametrize("dtype", DTYPES[1:], ids=DTYPE_IDS[1:])
def test_huge_rotvecs_rotate_by_their_norm(dtype):
    """Where an ulp of |v| is over a radian (so also where |v|^2 would overflow): the
    quaternion is (cos(h), sin(h) v/|v|) for h one of the floats (of the compute dtype)
    next to |v|/2, checked against mpmath. (Float16 has no such |v|: computed in
    float32, its largest angle is known to 0.01 rad.)"""
    x, b, k, _ = _scaled_rows(dtype, BASE_V)
    compute = _compute(dtype)
    fc = jnp.finfo(compute)
    theta = np.ldexp(np.linalg.norm(b, axis=-1), k)
    huge = theta * float(fc.eps) > 1.0
    rows = np.nonzero(huge)[0]
    rows = np.concatenate([rows[::7], rows[-4:]])  # a seventh and the top: mpmath is slow
    q = np.asarray(
        _padded_call(_rotvec_functions_jit, len(x), x[rows].astype(dtype))[1], np.float64
    )
    mpmath.mp.prec = int(fc.maxexp) + 100
    e = _eps(dtype)
    assert len(rows) > 10 and np.any(theta[rows] > float(fc.max) / 2)
    for row, qi in zip(x[rows], q, strict=True):
        norm = mpmath.sqrt(sum(mpmath.mpf(float(c)) ** 2 for c in row))
        axis = np.array([float(mpmath.mpf(float(c)) / norm) for c in row])
        # The half angle, which (unlike the angle) is finite for every finite v.
        cands = [np.asarray(float(norm / 2), compute)]
        for direction in (np.inf, -np.inf):
            c = cands[0]
            for _ in range(8):
                c = np.nextafter(c, np.asarray(direction, compute))
                cands.append(c)
        # Nearest candidates first; one within the bound is enough.
        best = np.inf
        for cand in sorted(cands, key=lambda c: abs(float(c) - float(cands[0]))):
            cos_h, sin_h = mpmath.mp.cos_sin(mpmath.mpf(float(cand)))
            ref = np.concatenate([[float(cos_h)], float(sin_h) * axis])
            ref = ref if ref[0] >= 0 else -ref  # canonical
            best = min(best, np.abs(qi - ref).max())
            if best <= 8 * e:
                break
        assert best <= 8 * e, (row, qi, best)


# --------------------------------------------------------------------------------------
# Half-turns: the axis convention and |v| <= π on the returned floats
# --------------------------------------------------------------------------------------


def _first_nonzero_positive(a):
    a = np.asarray(a, np.float64)
    nz = a != 0
    first = np.argmax(nz, axis=-1)
    val = np.take_along_axis(a, first[:, None], -1)[:, 0]
    return nz.any(-1) & (val > 0)


def _exact_norms_at_most(v, bound):
    """|v| <= bound with |v| computed exactly (the sum of squares of the floats as a
    fraction), bound a float: the meaning of "|v| <= π" for the returned vectors."""
    v = np.asarray(v, np.float64)
    b2 = Fraction(float(bound)) ** 2
    out = np.linalg.norm(v, axis=-1) < float(bound) * (1 - 1e-6)
    for i in np.nonzero(~out)[0]:
        out[i] = sum(Fraction(float(c)) ** 2 for c in v[i]) <= b2
    return out


def _half_turn_functions(R, q):
    ax_m, ang_m = jaxrot.matrix_to_axis_angle(R)
    ax_q, ang_q = jaxrot.quat_to_axis_angle(q)
    ax_d, ang_d = jaxrot.quat_to_axis_angle(q, degrees=True)
    return {
        "matrix": (ax_m, ang_m, jaxrot.matrix_to_rotvec(R)),
        "quat": (ax_q, ang_q, jaxrot.quat_to_rotvec(q)),
        "degrees": (ax_d, ang_d),
    }


_half_turn_jit = fast_jit(_half_turn_functions)


def _half_turn_inputs(dtype, n=6000, seed=11):
    """Rotation matrices at and near half-turns, rounded to `dtype` (and computed in it),
    random ones; quaternions with w a few eps from 0, and random ones."""
    rng = np.random.default_rng(seed)
    e = _eps(dtype)
    a = rng.normal(size=(n, 3))
    a[np.arange(n // 4), rng.integers(0, 3, n // 4)] = 0.0  # a zero component
    a[n // 4 : n // 3, :2] = 0.0  # about a coordinate axis
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    sign = np.where(rng.uniform(size=(n, 1)) < 0.5, -1.0, 1.0)
    off = rng.choice([0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 100.0], size=(n, 1)) * e
    v = sign * (np.pi - off) * a
    R = np.concatenate(
        [
            _rotvec_to_matrix_f64(v[: n // 2]),  # float64, then rounded
            # In `dtype`, on the program of the scaled rows of that dtype.
            np.asarray(
                _padded_call(_rotvec_functions_jit, _n_rows(dtype, "v"), v[n // 2 :].astype(dtype))[
                    0
                ],
                np.float64,
            ),
        ]
    )
    R[-n // 10 :] = sp_quat_to_matrix(rng.normal(size=(n // 10, 4)))
    w = rng.uniform(0, 12, size=(n, 1)) * e
    q = np.concatenate([w, sign * a], -1)
    q[-n // 10 :] = rng.normal(size=(n // 10, 4))
    return R, q


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_half_turn_convention_and_rotvec_ball_on_the_returned_floats(dtype):
    R, q = _half_turn_inputs(dtype)
    out = _half_turn_jit(jnp.asarray(R, dtype), jnp.asarray(q, dtype))
    pi = float(np.asarray(np.pi, dtype))
    for name in ("matrix", "quat"):
        axis, angle, v = (np.asarray(a, np.float64) for a in out[name])
        assert axis.dtype == angle.dtype == v.dtype == np.float64
        assert np.all((angle >= 0) & (angle <= pi)), f"{name}: angle outside [0, π]"
        at_pi = angle == pi
        assert at_pi.sum() > 100, f"{name}: too few angles of exactly π to test"
        assert np.all(_first_nonzero_positive(axis[at_pi])), f"{name}: half-turn axis sign"
        assert np.all(_first_nonzero_positive(v[at_pi])), f"{name}: half-turn rotvec sign"
        assert np.all(_exact_norms_at_most(v, pi)), f"{name}: |v| > π"
        # The rotation vector is the angle times the axis (to rounding).
        e = _eps(dtype)
        np.testing.assert_allclose(v, axis * angle[:, None], rtol=0, atol=32 * e)
    # For the quaternions: the angle is π exactly where w <= 2 eps |v| (the half-turn band;
    # the normalisation moves the ratio by rounding, hence the margin).
    ratio = np.abs(q[:, 0]).astype(dtype).astype(np.float64)
    ratio /= np.linalg.norm(q[:, 1:].astype(dtype).astype(np.float64), axis=-1) * _eps(dtype)
    angle = np.asarray(out["quat"][1], np.float64)
    assert np.all(angle[ratio < 2 * (1 - 1e-3)] == pi)
    assert np.all(angle[ratio > 2 * (1 + 1e-3)] < pi)
    assert np.sum(ratio > 2 * (1 + 1e-3)) > 100
    ax_d, ang_d = (np.asarray(a, np.float64) for a in out["degrees"])
    np.testing.assert_array_equal(ax_d, np.asarray(out["quat"][0], np.float64))
    at_pi = np.asarray(out["quat"][1], np.float64) == pi
    assert np.all(ang_d[at_pi] == float(np.asarray(np.rad2deg(np.float32(pi)), dtype)))


# The reports' inputs; passed as arguments, so that XLA cannot fold the calls at compile
# time (its constant folder is not the backend).
ISSUE_INPUTS = {
    "v_1e20": np.array([1e20, 0, 0], np.float32),
    "v_1": np.array([1.0, 0, 0]),
    "v_1e160": np.array([1e160, 0.0, 0.0]),
    "v_1e-20": np.array([1e-20, 0.0, 0.0], np.float32),
    "q_1e-20": np.array([0.8e-20, 0.6e-20, 0, 0], np.float32),
    "q_1e-170": np.array([0.8e-170, 0.6e-170, 0, 0]),
    "q": np.array([0.8, 0.6, 0, 0]),
    "q_big": np.array([8e19, 6e19, 0, 0], np.float32),
    "q_small": np.array([8e-21, 6e-21, 0, 0], np.float32),
    "v_half_turn": -np.pi * np.array([0.6, 0.8, 0.0]),
}


@jax.jit
def _issue_examples(x):
    """The reports' calls, in one program."""
    return {
        "R_1e20": jaxrot.axis_angle_to_matrix(x["v_1e20"], 1.0),
        "R_1": jaxrot.axis_angle_to_matrix(x["v_1"], 1.0),
        "q_1e160": jaxrot.axis_angle_to_quat(x["v_1e160"], 1.0),
        "q_1e-20": jaxrot.axis_angle_to_quat(x["v_1e-20"], 1.0),
        "R_q_1e-20": jaxrot.quat_to_matrix(x["q_1e-20"]),
        "R_q_1e-170": jaxrot.quat_to_matrix(x["q_1e-170"]),
        "R_q": jaxrot.quat_to_matrix(x["q"]),
        "inv_big": jaxrot.quat_inverse(x["q_big"]),
        "inv_small": jaxrot.quat_inverse(x["q_small"]),
        "axis_angle": jaxrot.matrix_to_axis_angle(jaxrot.rotvec_to_matrix(x["v_half_turn"])),
    }


def test_issue_examples():
    """The reports, verbatim (in one jitted program)."""
    o = _issue_examples(ISSUE_INPUTS)
    np.testing.assert_allclose(o["R_1e20"], o["R_1"], 1e-6)
    np.testing.assert_allclose(o["q_1e160"], [np.cos(0.5), np.sin(0.5), 0, 0], atol=1e-15)
    np.testing.assert_allclose(o["q_1e-20"], [np.cos(0.5), np.sin(0.5), 0, 0], atol=1e-7)
    np.testing.assert_allclose(o["R_q_1e-20"], o["R_q"], atol=1e-6)
    np.testing.assert_allclose(o["R_q_1e-170"], o["R_q"], atol=1e-15)
    np.testing.assert_allclose(o["inv_big"], [8e-21, -6e-21, 0, 0], rtol=1e-6)
    np.testing.assert_allclose(o["inv_small"], [8e19, -6e19, 0, 0], rtol=1e-6)
    axis, angle = o["axis_angle"]
    assert float(angle) == np.pi
    np.testing.assert_allclose(axis, [0.6, 0.8, 0.0], atol=1e-15)


@fast_jit
def _empty_batch_functions(q, v, R, t):
    return [_quat_functions(q, q, v, t, t, q), _rotvec_functions(v), _half_turn_functions(R, q)]


@pytest.mark.parametrize("dtype", DTYPES, ids=DTYPE_IDS)
def test_empty_batches(dtype):
    q, v, R = (jnp.zeros(s, dtype) for s in ((0, 4), (0, 3), (0, 3, 3)))
    t = jnp.zeros((0,), dtype)
    out = jax.tree_util.tree_leaves(_empty_batch_functions(q, v, R, t))
    assert all(a.shape[0] == 0 and a.dtype == dtype for a in out)
