"""Numerical helpers shared by every representation.

Everything that keeps values and gradients finite lives here, so that the rest of
the library never writes its own `where` trick or Taylor threshold.

Why the double-`where`: `jnp.where(c, f(x), g(x))` differentiates *both* branches,
and `0 * nan = nan`, so a branch that is merely unused (say `sin(t) / t` at `t = 0`)
still poisons the gradient. The fix is to feed the unsafe branch a harmless input
where it is not selected: `jnp.where(c, f(jnp.where(c, x, safe)), g(x))`.
"""

from __future__ import annotations

import numbers
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

# --------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------


def _where(fn: str | None) -> str:
    return f"{fn}: " if fn else ""


def as_float(x, name: str = "x", *, fn: str | None = None):
    """Convert to a JAX float array: floats keep their dtype, ints and bools promote
    to the default float dtype (float32, or float64 under `jax_enable_x64`).

    Complex, string and object inputs raise a `TypeError` naming the argument and, when
    `fn` is given, the function."""
    try:
        if x is None:
            raise TypeError("None")
        x = jnp.asarray(x)
    except (TypeError, ValueError) as err:
        # Strings, objects, None (TypeError), ragged nested lists (ValueError): say whose
        # argument it was and what it got.
        got = "None" if x is None else type(x).__name__
        if hasattr(x, "dtype"):
            got += f" of dtype {x.dtype}"
        elif isinstance(err, ValueError):
            got += f" ({str(err).splitlines()[0][:80]})"
        raise type(err)(f"{_where(fn)}argument `{name}` must be a real array, got {got}") from None
    if jnp.issubdtype(x.dtype, jnp.complexfloating):
        raise TypeError(f"{_where(fn)}argument `{name}` must be real, got dtype {x.dtype}")
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    return x


def common_float(*xs, names: tuple[str, ...] | None = None, fn: str | None = None):
    """Promote several arrays to one float dtype (as_float, then jnp.result_type)."""
    names = names or tuple(f"x{i}" for i in range(len(xs)))
    xs = [as_float(x, n, fn=fn) for x, n in zip(xs, names, strict=True)]
    dtype = jnp.result_type(*xs)
    return [x.astype(dtype) for x in xs]


def _fmt_shape(shape: tuple) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def check_shape(fn: str, name: str, x, trailing: tuple[int, ...]):
    """Raise a trace-time `ValueError` unless `x.shape` ends with `trailing`.

    The message names the function, the argument, the expected shape and the shape
    it got, e.g. ``quat_to_matrix: argument `q` must have shape (..., 4), got (3,)``.
    """
    shape = tuple(np.shape(x))
    n = len(trailing)
    if len(shape) < n or shape[len(shape) - n :] != tuple(trailing):
        expected = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        raise ValueError(
            f"{fn}: argument `{name}` must have shape {expected}, got {_fmt_shape(shape)}"
        )


def float_input(fn: str, name: str, x, trailing: tuple[int, ...] = ()):
    """`as_float` followed by `check_shape`: the usual first line of a public function."""
    x = as_float(x, name, fn=fn)
    if trailing:
        check_shape(fn, name, x, trailing)
    return x


def check_broadcast(fn: str, names: tuple[str, ...], *batch_shapes):
    """Raise a `ValueError` naming the arguments when batch shapes do not broadcast."""
    try:
        return np.broadcast_shapes(*batch_shapes)
    except ValueError:
        got = ", ".join(
            f"`{n}` batch {_fmt_shape(tuple(s))}" for n, s in zip(names, batch_shapes, strict=True)
        )
        raise ValueError(f"{fn}: batch shapes do not broadcast: {got}") from None


def _short_repr(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_flag(fn: str, name: str, value) -> bool:
    """A boolean option (`degrees`, `center`, `with_scale`, ...) as a Python `bool`.

    Only `True`/`False` and NumPy booleans are accepted: a string such as `"no"` is
    truthy and `1`/`0` are easily a misplaced positional argument, so anything else raises
    a `TypeError` naming the function and the option. Options steer the trace, so a
    traced value is rejected too.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(
        f"{fn}: option `{name}` must be True or False, got {_short_repr(value)} "
        f"(type {type(value).__name__})"
    )


def check_tolerance(fn: str, name: str, value, *, optional: bool = True):
    """A scalar tolerance (`atol`, `rtol`, ...): a finite number >= 0, as a Python `float`.

    `None` passes through when `optional` (the caller picks its default). A traced value
    passes through unchanged (it cannot be inspected at trace time). A bool, a string or
    a non-scalar array raises a `TypeError`; a negative, NaN or infinite value raises a
    `ValueError`, both naming the function and the argument.
    """
    if value is None and optional:
        return None
    if isinstance(value, jax.core.Tracer):
        return value
    ok_type = not isinstance(value, (bool, np.bool_)) and (
        isinstance(value, (numbers.Real, np.integer, np.floating))
        or (
            hasattr(value, "dtype")
            and np.ndim(value) == 0
            and (
                jnp.issubdtype(value.dtype, jnp.floating)
                or jnp.issubdtype(value.dtype, jnp.integer)
            )
        )
    )
    if not ok_type:
        raise TypeError(
            f"{fn}: argument `{name}` must be a real number, got {_short_repr(value)} "
            f"(type {type(value).__name__})"
        )
    out = float(value)
    if not (np.isfinite(out) and out >= 0):
        raise ValueError(f"{fn}: argument `{name}` must be a finite number >= 0, got {out!r}")
    return out


# --------------------------------------------------------------------------------------
# Per-dtype tolerances
# --------------------------------------------------------------------------------------


def eps(dtype) -> float:
    return float(jnp.finfo(dtype).eps)


def is_half(dtype) -> bool:
    """float16 or bfloat16: accepted everywhere, but computed in float32 where a routine
    (SVD, eigh, an optimistix solve) has no half-precision kernel."""
    return jnp.dtype(dtype).itemsize < 4


def compute_dtype(dtype):
    """The dtype a computation runs in: float32 for half-precision inputs, else `dtype`."""
    return jnp.dtype(jnp.float32) if is_half(dtype) else jnp.dtype(dtype)


def default_atol(dtype) -> float:
    """Tolerance for structural checks (orthogonality, gimbal lock, ...).

    About 100 ulp in float32 and 1e6 ulp in float64 (`1e-5`, `1e-10`): loose enough for
    matrices that went through a few products, tight enough to reject anything that is
    visibly not a rotation. Half precision has too few bits for that margin: 8 ulp
    (float16 7.8e-3, bfloat16 6.3e-2).
    """
    dt = jnp.dtype(dtype)
    if dt == jnp.float64:
        return 1e-10
    if is_half(dt):
        return 8.0 * eps(dt)
    return 1e-5


def taylor_threshold(dtype) -> float:
    """Below this squared angle we switch to a Taylor series.

    The series used here are truncated after the theta^4 term, so their error is
    O(theta^6); the threshold theta^2 < eps^(1/3) keeps that error under one ulp,
    while the exact branch above it still loses at most a few ulp to cancellation.
    """
    return float(jnp.finfo(dtype).eps) ** (1.0 / 3.0)


# --------------------------------------------------------------------------------------
# Vectorised sin, cos and atan2
# --------------------------------------------------------------------------------------
# XLA:CPU evaluates `sin`, `cos` and `atan2` with a scalar call per element (4-13 ns,
# against 0.4 ns for a multiply; see benchmarks/RESULTS.md), which made them the cost of
# every conversion that uses them. Written as polynomials of adds, multiplies and
# selects they vectorise and fuse with their neighbours. Coefficients: least-squares fits
# on Chebyshev nodes by tools/fit_polynomials.py (approximation error under 0.35 half-ulp);
# measured error against NumPy is in tests/test_numerics.py (at most 2 ulp).

_PI_DIGITS = "3.14159265358979323846264338327950288419716939937510582097494459230781640628620899"

_POLY = {
    # sin r = r + r^3 S(r^2), cos r = 1 - r^2/2 + r^4 C(r^2) on |r| <= pi/4,
    # atan t = t + t^3 A(t^2) on |t| <= tan(pi/8).
    np.dtype(np.float32): {
        "sin": (-0.1666665467846207, 0.008332165757588515, -0.00019515952804974128),
        "cos": (0.041666646236693014, -0.0013887341486531633, 2.4435851735571577e-05),
        "atan": (
            -0.3333331457963144,
            0.19998442085465307,
            -0.14243064163698085,
            0.10590773287375513,
            -0.060713041107171635,
        ),
    },
    np.dtype(np.float64): {
        "sin": (
            -0.1666666666666663,
            0.008333333333322219,
            -0.00019841269829682216,
            2.7557313655329285e-06,
            -2.5050753161004457e-08,
            1.5896542207786722e-10,
        ),
        "cos": (
            0.041666666666666595,
            -0.001388888888887362,
            2.4801587289206567e-05,
            -2.7557314281167143e-07,
            2.0875714493184434e-09,
            -1.135923037716418e-11,
        ),
        "atan": (
            -0.3333333333333001,
            0.19999999999062132,
            -0.14285714193373011,
            0.11111106585838057,
            -0.0909078100448785,
            0.07690050350453657,
            -0.06640978676645641,
            0.05691851840917154,
            -0.04357253738852811,
            0.02123880364848641,
        ),
    },
}


def _split(value: Fraction, bits: int, pieces: int, dtype) -> tuple[float, ...]:
    """Cody & Waite (1980) range-reduction constants: `pieces` numbers of `bits`
    significant bits each, then one full-precision number, summing to `value`."""
    out = []
    rest = value
    for _ in range(pieces):
        if rest == 0:
            break
        exponent = rest.numerator.bit_length() - rest.denominator.bit_length()
        scale = Fraction(2) ** (bits - 1 - exponent)
        head = Fraction(round(rest * scale)) / scale
        out.append(float(head))
        rest -= head
    out.append(float(dtype.type(float(rest))))
    return tuple(out)


# k * c exact for |k| < 2^K and c of (mantissa - K) bits: K = 16 for float32, 26 for
# float64. Beyond |x| = 2^(K-1) pi/2 the library's scalar routine takes over (see sincos).
_REDUCTION_BITS = {np.dtype(np.float32): (16, 8, 4), np.dtype(np.float64): (26, 27, 3)}
_HALF_PI = Fraction(_PI_DIGITS.replace(".", "")) / (2 * 10 ** (len(_PI_DIGITS) - 2))
_HALF_PI_PIECES = {
    dt: _split(_HALF_PI, bits, pieces, dt) for dt, (_, bits, pieces) in _REDUCTION_BITS.items()
}


def _horner(coefficients, u):
    acc = jnp.asarray(coefficients[-1], u.dtype)
    for c in reversed(coefficients[:-1]):
        acc = acc * u + c
    return acc


def _poly_sincos(x):
    dt = x.dtype
    k = jnp.round(x * (2.0 / np.pi))
    r = x
    for c in _HALF_PI_PIECES[dt]:
        r = r - k * c
    r2 = r * r
    s = r + r * r2 * _horner(_POLY[dt]["sin"], r2)
    c = 1.0 - 0.5 * r2 + r2 * r2 * _horner(_POLY[dt]["cos"], r2)
    # The quadrant k mod 4 decides which of +-s, +-c is sin x and which is cos x.
    q = k.astype(jnp.int32) & 3
    odd = (q & 1) == 1
    sin_x = jnp.where(odd, c, s)
    cos_x = jnp.where(odd, s, c)
    # sin(-0) = -0, which the reduction loses (-0 - 0 k = +0).
    sin_x = jnp.where(x == 0, x, sin_x)
    # The signs as divisions by +-1 (exact): XLA counts a division as expensive, so the
    # results are stored once rather than recomputed inside each consumer's loop.
    sin_x = sin_x / jnp.where(q >= 2, -1.0, 1.0)
    cos_x = cos_x / jnp.where((q == 1) | (q == 2), -1.0, 1.0)
    return sin_x, cos_x


def _libm_sincos(x):
    return jnp.sin(x), jnp.cos(x)


@jax.custom_jvp
def _sincos(x):
    dt = x.dtype
    if dt not in _POLY:
        return _libm_sincos(x)
    bound = 2.0 ** (_REDUCTION_BITS[dt][0] - 1) * (np.pi / 2)
    # NaN compares False, so it stays on the fast path and comes out NaN.
    fits = ~jnp.any(jnp.abs(x) > bound)
    return lax.cond(fits, _poly_sincos, _libm_sincos, x)


@_sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = _sincos(x)
    return (s, c), (c * dx, -s * dx)


# jit: an eager caller gets one compiled kernel (not forty dispatched primitives), and the
# cond's branches are traced once; inside another jit this is inlined. The promotion to a
# float comes before the custom JVP, which so never sees an integer's float0 tangent.
@jax.jit
def sincos(x):
    """`(sin x, cos x)`, vectorised; values within 2 ulp of NumPy's.

    Where |x| <= 2^15 pi/2 (float32) or 2^25 pi/2 (float64), an exact Cody-Waite reduction
    and a polynomial. One larger element sends the whole array to `jnp.sin`/`jnp.cos` (a
    `lax.cond` on the array, so under `vmap` both run). Other dtypes always use
    `jnp.sin`/`jnp.cos`. Signed zeros are kept (sin(-0) = -0); XLA:CPU flushes subnormal
    arguments to zero, so their sine is a zero of the same sign.
    """
    return _sincos(as_float(x))


def sin(x):
    return sincos(x)[0]


def cos(x):
    return sincos(x)[1]


def _poly_atan2(y, x):
    dt = x.dtype
    ax, ay = jnp.abs(x), jnp.abs(y)
    swap = ay > ax
    num = jnp.where(swap, ax, ay)
    den = jnp.where(swap, ay, ax)
    # 0/0 (both zero) and inf/inf (both infinite) are the two ratios IEEE leaves open.
    # den == 0 means num is 0 or NaN; `num * 0` keeps the NaN.
    t = jnp.where(den == 0, num * 0.0, num / jnp.where(den == 0, 1.0, den))
    t = jnp.where(jnp.isinf(ax) & jnp.isinf(ay), 1.0, t)
    # atan t = pi/4 + atan((t - 1)/(t + 1)) brings t in [0, 1] to |u| <= tan(pi/8).
    big = t > 0.41421356237309503
    u = jnp.where(big, (t - 1.0) / (t + 1.0), t)
    u2 = u * u
    a = u + u * u2 * _horner(_POLY[dt]["atan"], u2)
    a = jnp.where(big, a + np.pi / 4, a)
    # Quadrant: atan2 = offset ± a with offset 0, pi/2 or pi; the offset is a rounded head
    # plus a tail added last, so that the sum keeps its last bit.
    neg = jnp.signbit(x)
    half_pi = float(dt.type(np.pi / 2))
    tail = float(_HALF_PI - Fraction(half_pi))
    head = jnp.where(swap, half_pi, jnp.where(neg, 2 * half_pi, 0.0))
    tail = jnp.where(swap, tail, jnp.where(neg, 2 * tail, 0.0))
    a = (head + jnp.where(swap ^ neg, -a, a)) + tail
    # The sign as a division by +-1 (exact; see _poly_sincos).
    return a / jnp.where(jnp.signbit(y), -1.0, 1.0)


@jax.custom_jvp
def _atan2(y, x):
    if x.dtype not in _POLY:
        return jnp.arctan2(y, x)
    return _poly_atan2(y, x)


@_atan2.defjvp
def _atan2_jvp(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    # d atan2 = (x dy - y dx) / (x^2 + y^2), as for jnp.arctan2 (NaN at the origin).
    return _atan2(y, x), (x * dy - y * dx) / (x * x + y * y)


@jax.jit
def atan2(y, x):
    """`jnp.arctan2(y, x)`, vectorised, with the same signed-zero and infinity cases;
    values within 2 ulp of NumPy's. Dtypes other than float32/float64 use `jnp.arctan2`.
    The arguments are promoted to one float dtype and broadcast before the custom JVP."""
    return _atan2(*jnp.broadcast_arrays(*common_float(y, x)))


# --------------------------------------------------------------------------------------
# Safe elementary functions (the double-`where` trick, in one place)
# --------------------------------------------------------------------------------------


def safe_norm(x, axis: int = -1, keepdims: bool = False):
    """Euclidean norm whose gradient at 0 is 0 instead of NaN; NaN stays NaN."""
    sq = jnp.sum(x * x, axis=axis, keepdims=keepdims)
    pos = sq > 0
    # `sq * 0` rather than `0`: zero at zero, but NaN in gives NaN out.
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), sq * 0)


def safe_sqrt(x):
    """sqrt with gradient 0 (not inf/NaN) at x <= 0; the value at x < 0 is 0, NaN stays NaN."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), x * 0)


def safe_atan2(y, x):
    """atan2 whose gradient at (0, 0) is 0 instead of NaN; atan2(0, 0) = 0."""
    zero = (x == 0) & (y == 0)
    return jnp.where(zero, 0.0, atan2(jnp.where(zero, 0.0, y), jnp.where(zero, 1.0, x)))


def guarded(cond, f, x, otherwise, *, safe=1.0):
    """`where(cond, f(x), otherwise)`, with `f` only ever seeing `x` where `cond` holds
    (elsewhere it sees `safe`), so that its gradient cannot turn into NaN there."""
    return jnp.where(cond, f(jnp.where(cond, x, safe)), otherwise)


def masked_atan2(y, x, mask):
    """atan2(y, x), but 0 with zero gradient where `mask` (e.g. where (x, y) is known to be
    at or next to (0, 0), and the value is not used)."""
    return atan2(jnp.where(mask, 0.0, y), jnp.where(mask, 1.0, x))


def log1p_over_x(x):
    """log(1 + x)/x for x >= 0, smooth at 0 (the Cauchy loss's weight)."""
    return series_or_exact(
        x, lambda t: 1.0 - t / 2.0 + t * t / 3.0 - t * t * t / 4.0, lambda t: jnp.log1p(t) / t
    )


def series_or_exact(theta2, series, exact, *, threshold=None):
    """Evaluate `exact(theta2)` or, for small `theta2`, `series(theta2)`.

    `theta2` is a squared angle, so both branches are smooth functions of the input
    vector and second derivatives at 0 stay finite. `exact` only ever sees
    `theta2 >= threshold`.
    """
    if threshold is None:
        threshold = taylor_threshold(theta2.dtype)
    small = theta2 < threshold
    safe = jnp.where(small, jnp.ones_like(theta2), theta2)
    return jnp.where(small, series(theta2), exact(safe))


def half_angle_terms(theta2):
    """`(cos(theta/2), sin(theta/2)/theta)` as functions of theta^2, smooth at 0: the
    scalar part and the vector factor of exp on S^3, from one `sincos`."""
    threshold = taylor_threshold(theta2.dtype)
    small = theta2 < threshold
    t = jnp.sqrt(jnp.where(small, jnp.ones_like(theta2), theta2))
    s, c = sincos(0.5 * t)
    t4 = theta2 * theta2
    cos_h = jnp.where(small, 1.0 - theta2 / 8.0 + t4 / 384.0, c)
    sinc_h = jnp.where(small, 0.5 - theta2 / 48.0 + t4 / 3840.0, s / t)
    return cos_h, sinc_h


def one_minus_cos_over_sq(theta2):
    """(1 - cos theta)/theta^2 as a function of theta^2."""

    def series(t2):
        return 0.5 - t2 / 24.0 + t2 * t2 / 720.0

    def exact(t2):
        t = jnp.sqrt(t2)
        # 2 sin^2(t/2) avoids the cancellation in 1 - cos t.
        s = sin(0.5 * t)
        return 2.0 * s * s / t2

    return series_or_exact(theta2, series, exact)


def theta_minus_sin_over_cube(theta2):
    """(theta - sin theta)/theta^3 as a function of theta^2."""

    def series(t2):
        return 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0

    def exact(t2):
        t = jnp.sqrt(t2)
        return (t - sin(t)) / (t2 * t)

    # The exact form cancels badly much further out than the others.
    return series_or_exact(theta2, series, exact, threshold=jnp.finfo(theta2.dtype).eps ** 0.25)


def atan_ratio(s2, w):
    """2 * atan2(s, w) / s for s = sqrt(s2) >= 0 and w >= 0, smooth at s = 0.

    This is the factor that turns the vector part of a unit quaternion with
    scalar part `w` into a rotation vector (log on S^3).
    """
    small = s2 < taylor_threshold(s2.dtype) * w * w
    w_safe = jnp.where(small, w, jnp.ones_like(w))
    s2_safe = jnp.where(small, jnp.ones_like(s2), s2)
    # 2 atan(x)/x * (1/w) with x = s/w: 2/w (1 - x^2/3 + x^4/5).
    x2 = s2 / (w_safe * w_safe)
    series = 2.0 / w_safe * (1.0 - x2 / 3.0 + x2 * x2 / 5.0)
    s = jnp.sqrt(s2_safe)
    exact = 2.0 * atan2(s, w) / s
    return jnp.where(small, series, exact)


def half_cot_term(theta2):
    r"""(1 - (θ/2) cot(θ/2)) / θ² = 1/θ² - (1 + cos θ) / (2 θ sin θ), as a function of θ².

    The θ² coefficient of the inverse SO(3) Jacobians. Series from the Bernoulli
    expansion x cot x = 1 - x²/3 - x⁴/45 - 2x⁶/945 - ... with x = θ/2. The exact branch
    has a pole at θ = 2π (sin(θ/2) = 0) and is finite everywhere on [0, 2π).
    """

    def series(t2):
        return 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0

    def exact(t2):
        h = 0.5 * jnp.sqrt(t2)
        s, c = sincos(h)
        return (1.0 - h * c / s) / t2

    return series_or_exact(theta2, series, exact)


def safe_reciprocal(m, scale):
    """1/m where |m| is well above rounding level relative to `scale`, else 0.

    Used for the spectral gaps in derivatives of SVD/eigen factors: where a gap closes the
    derivative is undefined, and the minimum-norm (pseudo-inverse) choice 0 replaces inf.
    """
    tiny = 64 * jnp.finfo(m.dtype).eps * scale
    ok = jnp.abs(m) > tiny
    return jnp.where(ok, 1.0 / jnp.where(ok, m, 1.0), 0.0)


def wrap_angle(x):
    """Wrap to (-pi, pi]."""
    two_pi = 2.0 * jnp.pi
    y = x - two_pi * jnp.ceil((x - jnp.pi) / two_pi)
    # The subtraction rounds, and can land an ulp outside the interval.
    y = jnp.where(y > jnp.pi, y - two_pi, y)
    return jnp.where(y <= -jnp.pi, y + two_pi, y)
