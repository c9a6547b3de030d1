"""Numerical helpers shared by every representation.

Everything that keeps values and gradients finite lives here, so that the rest of
the library never writes its own `where` trick or Taylor threshold.

Why the double-`where`: `jnp.where(c, f(x), g(x))` differentiates *both* branches,
and `0 * nan = nan`, so a branch that is merely unused (say `sin(t) / t` at `t = 0`)
still poisons the gradient. The fix is to feed the unsafe branch a harmless input
where it is not selected: `jnp.where(c, f(jnp.where(c, x, safe)), g(x))`.
"""

from __future__ import annotations

import math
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
    """The default switch of `series_or_exact`: below this squared angle, a series.

    eps^(1/3) suits a series truncated after its u^3 term whose exact form does not
    cancel (such as `log1p_over_x`): the series' error is O(u^4) < eps there. The
    trigonometric helpers further down cancel, and switch at u of order one instead.
    """
    return float(jnp.finfo(dtype).eps) ** (1.0 / 3.0)


# --------------------------------------------------------------------------------------
# Vectorised sin, cos and atan2
# --------------------------------------------------------------------------------------
# XLA:CPU evaluates `sin`, `cos` and `atan2` with a scalar call per element (4-13 ns,
# against 0.4 ns for a multiply; see benchmarks/RESULTS.md), which made them the cost of
# every conversion that uses them. Written as polynomials of adds, multiplies and
# selects they vectorise (atan2 fuses with its neighbours; sincos is one loop per output
# behind the cond that picks its reduction). On other platforms the native
# functions are fast and these ops memory-bound, so `lax.platform_dependent` keeps
# `jnp.sin`/`jnp.cos`/`jnp.arctan2` there. Coefficients: minimax (Remez) fits of the
# relative error by tools/fit_polynomials.py; measured errors in tests/test_numerics.py.
#
# Every step is written so that XLA's contraction of a multiply and an add into an FMA
# (which XLA:CPU does) cannot change it: products that must be exact are exact by the
# number of bits of their factors, and error terms come from additions only.

_POLY = {
    # sin r = r + r^3 S(r^2), cos r = 1 - r^2/2 + r^4 C(r^2) on |r| <= pi/4 (1 + 2^-8),
    # atan t = t + t^3 A(t^2) on |t| <= tan(pi/8) (1 + 2^-8).
    np.dtype(np.float32): {
        "sin": (-0.166666543225927, 0.008332142289435728, -0.00019512735291124097),
        "cos": (0.04166664517729543, -0.001388729119256817, 2.443024633613214e-05),
        "atan": (
            -0.33333314528342506,
            0.19998427975107894,
            -0.1424265957691495,
            0.105870135266347,
            -0.06060207064334426,
        ),
    },
    np.dtype(np.float64): {
        "sin": (
            -0.1666666666666663,
            0.00833333333332167,
            -0.00019841269829218378,
            2.7557313488515954e-06,
            -2.5050726360905475e-08,
            1.5894957154309052e-10,
        ),
        "cos": (
            0.04166666666666659,
            -0.0013888888888872418,
            2.4801587288443105e-05,
            -2.7557314058582353e-07,
            2.08756840892497e-09,
            -1.1357652197151882e-11,
        ),
        "atan": (
            -0.33333333333333187,
            0.199999999999498,
            -0.1428571427980322,
            0.11111110763298723,
            -0.09090897165649978,
            0.0769204948894555,
            -0.06662980139557907,
            0.058469745175425365,
            -0.05035128204060164,
            0.037957167489170954,
            -0.017788302238256504,
        ),
    },
}


def _pi_fixed(bits: int) -> int:
    """floor(pi 2^bits) (to within a unit), by Machin's formula (1706) in integers."""
    one = 1 << (bits + 32)

    def atan_inv(n):
        total, power, j = 0, one // n, 0
        while power:
            total += -(power // (2 * j + 1)) if j & 1 else power // (2 * j + 1)
            power //= n * n
            j += 1
        return total

    return (16 * atan_inv(5) - 4 * atan_inv(239)) >> 32


_PI_BITS = 200
_PI_INT = _pi_fixed(_PI_BITS)
_HALF_PI = Fraction(_PI_INT, 2 ** (_PI_BITS + 1))


class _Trig:
    """Per-dtype constants of the reduction and of `_rescale`.

    Cody & Waite (1980): x - k pi/2 with pi/2 split into `cw_exact` pieces of
    `cw_bits` bits (so that k c is exact for |k| < 2^cw_k) and a last full-precision
    piece; valid for |x| <= `bound`. The first `cw_plain` subtractions are exact
    because the pieces' ulps are no finer than x's; the others carry their rounding
    error (TwoSum), so that r comes out as hi + lo to about 2^-(2 p) relative. The
    pieces reach 2^-(cw_exact cw_bits + p) (72 bits in float32, 161 in float64): k times
    the rest stays below 2^-28 of |r| at the worst case within the bound, |x 2/pi - k| =
    2^-28.5 (float32, x = 16573937 2^-16, by an exhaustive search over all float32), and
    below 2^-70 of it for float64, whose worst case over all floats is 2^-61.5 (Muller,
    "Elementary Functions", 2016, table 11.1).
    """

    def __init__(self, dtype, uint, cw_k, cw_bits, cw_exact, cw_plain, atan_up, atan_down):
        fi = np.finfo(dtype)
        self.dtype, self.uint = np.dtype(dtype), uint
        self.mant = fi.nmant + 1
        self.bias = fi.maxexp - 1 + fi.nmant  # x = m 2^(E - bias), m the integer significand
        self.bound = float(2.0 ** (cw_k - 1) * (np.pi / 2))
        self.cw_plain = cw_plain
        self.atan_up, self.atan_down = atan_up, atan_down  # the exponents of `_rescale`
        self.pieces = self._split(cw_bits, cw_exact)

    def _split(self, bits, pieces):
        # Piece i holds the bits of pi/2 (in [1, 2)) of weights 2^-(i bits) .. 2^-((i + 1)
        # bits - 1): at most `bits` bits on a fixed grid, which the exactness of the plain
        # subtractions relies on.
        out, head = [], Fraction(0)
        for i in range(1, pieces + 1):
            scale = 2 ** (i * bits - 1)
            nxt = Fraction(math.floor(_HALF_PI * scale), scale)
            out.append(float(nxt - head))
            head = nxt
        out.append(float(self.dtype.type(float(_HALF_PI - head))))
        return tuple(out)


_TRIG = {
    np.dtype(np.float32): _Trig(np.float32, np.uint32, 16, 8, 6, 3, 64, 32),
    np.dtype(np.float64): _Trig(np.float64, np.uint64, 26, 27, 4, 2, 600, 256),
}


def _horner(coefficients, u):
    acc = jnp.asarray(coefficients[-1], u.dtype)
    for c in reversed(coefficients[:-1]):
        acc = acc * u + c
    return acc


def _two_sum(a, b):
    """s + e = a + b exactly (Knuth's TwoSum: additions only)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _fast_two_sum(a, b):
    """s + e = a + b exactly, for |a| >= |b| (Dekker 1971)."""
    s = a + b
    return s, b - (s - a)


def _halves(a):
    """a = hi + lo with hi the top half of a's significand, by masking its bits (an
    arithmetic split would be at the mercy of FMA contraction)."""
    t = _TRIG[a.dtype]
    keep = ~np.array((1 << (t.mant - t.mant // 2)) - 1, t.uint)
    hi = lax.bitcast_convert_type(lax.bitcast_convert_type(a, t.uint) & keep, a.dtype)
    return hi, a - hi


def _reduce_cw(x):
    """k, r_hi, r_lo with x = k pi/2 + r_hi + r_lo and |r| <~ pi/4, for |x| <= bound."""
    t = _TRIG[x.dtype]
    k = jnp.round(x * (2.0 / np.pi))
    r = x
    pieces = t.pieces
    for c in pieces[: t.cw_plain]:
        r = r - k * c
    lo = jnp.zeros_like(x)
    for c in pieces[t.cw_plain : -1]:
        r, e = _two_sum(r, -(k * c))
        lo = lo + e
    lo = lo - k * pieces[-1]
    r, lo = _fast_two_sum(r, lo)
    return k.astype(jnp.int32), r, lo


def _sincos_from(x):
    dt = x.dtype
    k, rh, rl = _reduce_cw(x)
    r2 = rh * rh
    # sin(rh + rl) = sin rh + rl cos rh; cos(rh + rl) = cos rh - rl sin rh.
    s = rh + (rh * r2 * _horner(_POLY[dt]["sin"], r2) + rl * (1.0 - 0.5 * r2))
    # 1 - r^2/2 as w plus its exact rounding error (Kahan's trick in fdlibm's kernel_cos).
    hz = 0.5 * r2
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + (r2 * r2 * _horner(_POLY[dt]["cos"], r2) - rh * rl))
    # The quadrant k mod 4 decides which of +-s, +-c is sin x and which is cos x.
    q = k & 3
    odd = (q & 1) == 1
    sin_x = jnp.where(odd, c, s)
    cos_x = jnp.where(odd, s, c)
    # The signs as divisions by +-1 (exact): XLA counts a division as expensive, so the
    # results are stored once rather than recomputed inside each consumer's loop.
    sin_x = sin_x / jnp.where(q >= 2, -1.0, 1.0).astype(dt)
    cos_x = cos_x / jnp.where((q == 1) | (q == 2), -1.0, 1.0).astype(dt)
    # sin x rounds to x below 2^-(p/2): selecting x keeps -0 and subnormals exactly,
    # which any arithmetic (the division above included) flushes to zero on XLA:CPU.
    sin_x = jnp.where(_tiny(x), x, sin_x)
    return sin_x, cos_x


def _tiny(x):
    """|x| < 2^-(p/2), where sin x rounds to x."""
    return jnp.abs(x) < 2.0 ** -(_TRIG[x.dtype].mant // 2)


def _sincos_libm(x):
    # sin x = x selected for tiny x, as on the polynomial path (XLA:CPU flushes subnormals).
    return jnp.where(_tiny(x), x, jnp.sin(x)), jnp.cos(x)


@jax.custom_batching.custom_vmap
def _sincos_cpu(x):
    # One element beyond the Cody-Waite bound (or an infinity) sends the array to
    # jnp.sin/jnp.cos. NaN compares False and stays on the fast path, which returns NaN
    # for it. (A branch-free Payne-Hanek reduction exact for all x was tried instead:
    # computed for every element it made the common case 3-4 times slower, behind the
    # cond it doubled the compile time of every op that uses sincos.)
    big = jnp.any(jnp.abs(x) > _TRIG[x.dtype].bound)
    return lax.cond(big, _sincos_libm, _sincos_from, x)


@_sincos_cpu.def_vmap
def _sincos_cpu_vmap(axis_size, in_batched, x):
    # Element-wise, so the batched function is the function itself: the cond's predicate
    # stays one scalar for the whole batch instead of becoming a select of both paths.
    return _sincos_cpu(x), (in_batched[0], in_batched[0])


def _sincos_native(x):
    return jnp.sin(x), jnp.cos(x)


@jax.custom_jvp
def _sincos(x):
    if x.dtype not in _POLY:
        return _sincos_native(x)
    return lax.platform_dependent(x, cpu=_sincos_cpu, default=_sincos_native)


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
    """`(sin x, cos x)`, vectorised.

    On CPU, for |x| <= 2^15 pi/2 (float32) or 2^25 pi/2 (float64): a Cody-Waite reduction
    to a double-length remainder and minimax polynomials, within 0.9 ulp of the exact
    values, so also relative to the value near the zeros of sin and cos
    (tests/test_numerics.py measures against mpmath on random arguments, floats next to
    k pi/2, the worst case of the reduction, the bound, tiny and subnormal arguments). On
    10^6 samples in each of four magnitude ranges up to the bound the largest error was
    0.81 ulp, in float32 and float64.

    One element beyond the bound (or an infinity) sends the array to `jnp.sin`/`jnp.cos`
    (a `lax.cond` on the whole array; `jax.vmap(sincos)` is `sincos` of the batch, so the
    cond stays one branch for the whole batch, and the results are the same). Other
    platforms, and other dtypes, use `jnp.sin`/`jnp.cos`. On CPU signed zeros and
    subnormal arguments are kept exactly (sin(-0) = -0, sin x = x for tiny x); sin and
    cos of +-inf and NaN are NaN. The derivatives are exactly `cos x` and `-sin x`.
    """
    return _sincos(as_float(x))


def sin(x):
    return sincos(x)[0]


def cos(x):
    return sincos(x)[1]


def _rescale(ax, ay):
    """(ax, ay) 2^s for one s per element: large where both are small, negative where
    the larger is huge, else 0.

    XLA:CPU treats subnormal operands as zero (and flushes subnormal results), which
    made atan2(1e-310, 0) = 0; and num + den overflows near the largest float. Scaling
    both by the same power of two is exact (a subnormal through its integer significand)
    and keeps their ratio. Whatever stays subnormal after it belongs to a ratio below the
    smallest normal number, which is flushed to zero in any case.
    """
    t = _TRIG[ax.dtype]
    up, down = t.atan_up, t.atan_down
    big = jnp.maximum(ax, ay)
    # A subnormal compares as zero: still small.
    small = big < 2.0 ** (up // 2)
    huge = big >= 2.0 ** (2 * down)

    def scale(a):
        bits = lax.bitcast_convert_type(a, t.uint)
        sub = (bits >> t.uint(t.mant - 1)) == 0
        significand = (bits & t.uint((1 << (t.mant - 1)) - 1)).astype(a.dtype)
        scaled_up = jnp.where(sub, significand * 2.0 ** (up + 1 - t.bias), a * 2.0**up)
        return jnp.where(small, scaled_up, jnp.where(huge, a * 2.0**-down, a))

    return scale(ax), scale(ay)


def _poly_atan2(y, x):
    dt = x.dtype
    ax, ay = _rescale(jnp.abs(x), jnp.abs(y))
    swap = ay > ax
    num = jnp.where(swap, ax, ay)
    den = jnp.where(swap, ay, ax)
    # 0/0 (both zero) and inf/inf (both infinite) are the two ratios IEEE leaves open.
    ok = (den > 0) & (den < np.inf)
    both_inf = jnp.isinf(ax) & jnp.isinf(ay)
    num_s = jnp.where(ok, num, 0.0)
    den_s = jnp.where(ok, den, 1.0)
    # atan t = pi/4 + atan((t - 1)/(t + 1)) brings t = num/den in [0, 1] to
    # |u| <= tan(pi/8); u as a hi + lo pair from exact residuals (Dekker 1971).
    big = num_s > 0.41421356237309503 * den_s
    n_hi, n_lo = _two_sum(num_s, jnp.where(big, -den_s, 0.0))
    d_hi, d_lo = _two_sum(jnp.where(big, num_s, 0.0), den_s)
    # Each division feeds one select: XLA stores a division with several users in a
    # loop of its own (it counts divisions as expensive), which would split the fusion.
    # Not ok: NaN stays NaN; den == 0 means num == 0 (or NaN: `num * 0` keeps it), num/inf
    # is 0, inf/inf is 1.
    u_bad = jnp.where(both_inf, 0.0, jnp.where(jnp.isnan(den), den, num * 0.0))
    u = jnp.where(ok, n_hi / d_hi, u_bad)
    # The residual n - u d from exact partial products (u and d_hi split in halves), to
    # about 2^-(p/2) of itself, which is all u_lo needs. Not Dekker's n - p - (u d - p):
    # XLA may contract n - p into an FMA, which makes p two different numbers.
    uh, ul = _halves(u)
    dh, dl = _halves(d_hi)
    res = ((((n_hi - uh * dh) - uh * dl) - ul * dh) - ul * dl) + (n_lo - u * d_lo)
    # Below 2^-(p-7), u^3/3 is under 2^-9 ulp and the division's correct rounding is all
    # that counts; there the partial products could fall below the normal range (after
    # `_rescale`, d >= 2^-85 in float32) and be flushed.
    with_lo = ok & (jnp.abs(u) >= 2.0 ** -(_TRIG[dt].mant - 7))
    u_lo = jnp.where(with_lo, res / d_hi, 0.0)
    big = jnp.where(ok, big, both_inf)
    u2 = u * u
    # atan(u + u_lo) = atan u + u_lo / (1 + u^2).
    a_lo = u * u2 * _horner(_POLY[dt]["atan"], u2) + u_lo * (1.0 - u2)
    # atan2 = j pi/4 + sigma atan(u): j in 0..4 from the octant, sigma = +-1.
    neg = jnp.signbit(x)
    sigma = jnp.where(swap ^ neg, -1.0, 1.0).astype(dt)
    j = jnp.where(swap, 2.0, jnp.where(neg, 4.0, 0.0)) + sigma * jnp.where(big, 1.0, 0.0)
    # pi/4 as a head of (p - 3) bits, so that j * head is exact, and a tail.
    t = _TRIG[dt]
    q_head = Fraction(math.floor(_HALF_PI / 2 * 2 ** (t.mant - 3))) / 2 ** (t.mant - 3)
    q_tail = float(_HALF_PI / 2 - q_head)
    s, e = _two_sum(j * float(q_head), sigma * u)
    a = s + (e + (sigma * a_lo + j * q_tail))
    # The sign as a division by +-1 (exact; see _sincos_from).
    return a / jnp.where(jnp.signbit(y), -1.0, 1.0).astype(dt)


@jax.custom_jvp
def _atan2(y, x):
    if x.dtype not in _POLY:
        return jnp.arctan2(y, x)
    return lax.platform_dependent(y, x, cpu=_poly_atan2, default=jnp.arctan2)


@_atan2.defjvp
def _atan2_jvp(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    # d atan2 = (x dy - y dx) / (x^2 + y^2), as for jnp.arctan2 (NaN at the origin).
    return _atan2(y, x), (x * dy - y * dx) / (x * x + y * y)


@jax.jit
def atan2(y, x):
    """`jnp.arctan2(y, x)`, vectorised, with the same signed-zero and infinity cases.

    Within 0.75 ulp of the exact value wherever that is a normal number, for float32 and
    float64 (tests/test_numerics.py measures against mpmath in all quadrants, on ratios
    from 1 to below the smallest normal number and at the switches of the computation,
    and on magnitudes from the smallest subnormal to the largest float). On 2 10^6
    samples the largest error was 0.66 ulp (float32) and 0.68 ulp (float64). Tiny and
    subnormal arguments are rescaled first, so that atan2(1e-310, 0) = pi/2 and
    atan2(1e-310, -1e-310) = 3pi/4; a result below the smallest normal number is that
    number or a zero of its sign (XLA:CPU flushes subnormal results to zero). Other
    platforms, and other dtypes, use `jnp.arctan2`. The arguments are promoted to one
    float dtype and broadcast before the custom JVP, `(x dy - y dx) / (x^2 + y^2)`.
    """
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


# Scaling before squaring: |x|^2 over- or underflows long before x does (float32: |x| above
# 1.8e19 or below 1.1e-19), and a squared norm of inf or 0 turns a good direction into NaN,
# 0 or a wrong rotation. One test on |x|^2, which the common case passes, and outside it a
# multiply by a power of two: exact, and cheap enough for the hot conversions (measured on
# quat_to_matrix: a scale read off the exponent bits of max |x_i| cost 6-35%, and handling
# subnormal components exactly through their bits, which XLA:CPU reads as 0, 50-70%).


def _square_window(dtype):
    """(W, p_big, p_small): |x|^2 is used as it is in [2^-2W, 2^2W]; above, x is scaled by
    p_big, below by p_small, which land every finite |x| (down to the smallest subnormal)
    back inside. W = 50 (float32) or 498 (float64)."""
    fi = jnp.finfo(dtype)
    w = (int(fi.maxexp) - 1) // 2 - 13
    return w, 2.0 ** (w - int(fi.maxexp) - 1), 2.0 ** (-w - int(fi.minexp) + int(fi.nmant))


def _sum_sq(xs):
    # Written out: XLA:CPU runs jnp.sum over a length-3 or 4 axis as a separate, slow kernel.
    acc = xs[0] * xs[0]
    for x in xs[1:]:
        acc = acc + x * x
    return acc


def scale_for_squares(x, *, small: bool = True):
    """The components of rows `x` (last axis) times a power of two `p` per row, so that
    |p x|^2 neither over- nor underflows.

    Returns `(u, n2, p, p_inv)`: `u`, a tuple of the components of `p * x` (exact),
    `n2 = |u|^2`, `p` and `1/p`. `p = 1` where |x|^2 lies in [2^-2W, 2^2W] (2^±100 in
    float32, 2^±996 in float64), and elsewhere |u| lands in that range, for every finite
    x from the largest down to the smallest normal numbers (and subnormal ones, where the
    backend does not read them as 0 as XLA:CPU does). With `small=False` only rows above
    the range are scaled. Float16 and bfloat16 are computed (and returned) in float32,
    where their squares always fit. Rows without a direction have `n2` 0 (all zero, as a
    row of subnormals is on XLA:CPU), inf (an infinite component) or NaN: see
    `nan_without_direction`.
    """
    x = x.astype(compute_dtype(x.dtype))
    dt = x.dtype
    w, p_big, p_small = _square_window(dt)
    xs = tuple(x[..., i] for i in range(x.shape[-1]))
    n2 = _sum_sq(xs)
    big = n2 > 2.0 ** (2 * w)
    p, p_inv = (jnp.where(big, c, 1.0) for c in (p_big, 1.0 / p_big))
    if small:
        tiny = n2 < 2.0 ** (-2 * w)
        p, p_inv = jnp.where(tiny, p_small, p), jnp.where(tiny, 1.0 / p_small, p_inv)
    p, p_inv = p.astype(dt), p_inv.astype(dt)
    u = tuple(a * p for a in xs)
    return u, _sum_sq(u), p, p_inv


def nan_without_direction(n2, value):
    """`value` (a function of n2 = |u|^2 from `scale_for_squares`), NaN where a component
    is infinite (n2 = inf), which the formulas would otherwise turn into zeros and finite
    values. A zero row (n2 = 0) needs no test: 0/0 and inf * 0 make it NaN wherever n2 is
    divided by (callers rely on this, and tests check it; XLA:CPU repeats such a test in
    every element of a stacked output). Applied to the function of n2, not to n2, so that
    XLA:CPU fuses it into one loop with the rest."""
    return jnp.where(n2 == jnp.inf, jnp.nan, value)


def half_angle_terms_wide(v):
    """`half_angle_terms` for rotation vectors `v` (last axis 3) of any finite size.

    Returns `(cos(θ/2), k, u)` with θ = |v|: `u` the components of v, times a power of two
    where θ² would overflow (`scale_for_squares(v, small=False)`), and `k u` the vector
    part sin(θ/2) v/θ of exp on S^3. Where v is not scaled, `(cos(θ/2), k)` is
    `half_angle_terms(θ²)`, value for value (the same series, switch and sincos; a test
    checks it). A θ² that underflows needs no scaling: the series takes it.
    """
    v = v.astype(compute_dtype(v.dtype))
    dt = v.dtype
    w, p_big, _ = _square_window(dt)
    xs = tuple(v[..., i] for i in range(v.shape[-1]))
    t2 = _sum_sq(xs)
    big = t2 > 2.0 ** (2 * w)
    c_cos, switch = _series("cos_half", dt)
    c_sinc, _ = _series("sinc_half", dt)
    small = t2 < switch
    below, above = _clip_to_sides(t2, switch)
    scaled = tuple(a * jnp.asarray(p_big, dt) for a in xs)
    # r = |u|: θ itself where v is not scaled. Selects between expressions of v, rather
    # than of the selected u, keep XLA:CPU from storing intermediates.
    r = jnp.sqrt(jnp.where(big, _sum_sq(scaled), above))
    # θ/2 directly: θ itself overflows for the largest v.
    s, c = sincos(r * jnp.where(big, jnp.asarray(0.5 / p_big, dt), jnp.asarray(0.5, dt)))
    cos_h = jnp.where(small, _horner(c_cos, below), c)
    k = jnp.where(small, _horner(c_sinc, below), s / r)
    u = tuple(jnp.where(big, a, b) for a, b in zip(scaled, xs, strict=True))
    return cos_h, k, u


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
    vector and second derivatives at 0 stay finite. `exact` never sees
    `theta2 < threshold / 2` (default threshold `taylor_threshold`) and `series` never
    `theta2 > 2 threshold`: there each gets `threshold` instead, so that the branch not
    selected stays finite (a long series overflows at large `theta2`) and so does its
    gradient. Near the threshold itself both see `theta2`: where XLA evaluates
    `theta2 < threshold` twice with different roundings (FMA contraction in one loop,
    not in another), a substitute there would give the selected branch a wrong value
    or gradient.
    """
    if threshold is None:
        threshold = taylor_threshold(theta2.dtype)
    small = theta2 < threshold
    below, above = _clip_to_sides(theta2, threshold)
    return jnp.where(small, series(below), exact(above))


def _clip_to_sides(u, threshold):
    """(u for the series, u for the exact branch): see `series_or_exact`."""
    below = jnp.where(u > 2 * threshold, threshold, u)
    above = jnp.where(u < 0.5 * threshold, threshold, u)
    return below, above


# The series helpers below switch at a fixed u = theta^2 of order one, not at a power of
# eps: the exact forms lose about eps/u (values), eps/u^2 (first) and eps/u^3 (second
# derivatives) to cancellation, so near eps^(1/3) their derivatives were wrong in most
# digits. Each Taylor series has as many terms as it needs to be exact to eps/8 in value
# and both derivatives at its switch (checked against mpmath by tests/test_numerics.py).


def _bernoulli(n: int) -> list[Fraction]:
    """B_0 .. B_n (B_1 = -1/2), from sum_{k<=m} C(m+1, k) B_k = 0."""
    b = [Fraction(1)]
    for m in range(1, n + 1):
        b.append(-sum(math.comb(m + 1, k) * b[k] for k in range(m)) / (m + 1))
    return b


_B = _bernoulli(54)
_F = math.factorial

# name: (k-th Taylor coefficient in u, switch u0, terms for float32 and float64)
_SERIES = {
    # cos(t/2) and sin(t/2)/t
    "cos_half": (lambda k: Fraction((-1) ** k, 4**k * _F(2 * k)), 4.0, (7, 11)),
    "sinc_half": (lambda k: Fraction((-1) ** k, 2 * 4**k * _F(2 * k + 1)), 4.0, (7, 11)),
    # (1 - cos t)/t^2 and (t - sin t)/t^3
    "one_minus_cos": (lambda k: Fraction((-1) ** k, _F(2 * k + 2)), 4.0, (9, 13)),
    "theta_minus_sin": (lambda k: Fraction((-1) ** k, _F(2 * k + 3)), 9.0, (10, 14)),
    # (1 - (t/2) cot(t/2))/t^2 = sum_k |B_{2k+2}| u^k / (2k+2)!  (x cot x's Bernoulli series)
    "half_cot": (lambda k: abs(_B[2 * k + 2]) / _F(2 * k + 2), 6.25, (15, 26)),
    # atan(x)/x in u = x^2
    "atan": (lambda k: Fraction((-1) ** k, 2 * k + 1), 0.2, (16, 28)),
}


def _series(name, dtype):
    """(Taylor coefficients, switch) of one helper's series for `dtype`; half precision
    uses the float32 series."""
    term, switch, (n32, n64) = _SERIES[name]
    n = n64 if jnp.dtype(dtype) == jnp.float64 else n32
    return tuple(float(term(k)) for k in range(n)), switch


def half_angle_terms(theta2):
    r"""`(cos(θ/2), sin(θ/2)/θ)` as functions of θ², smooth at 0: the scalar part and the
    vector factor of exp on S³, from one `sincos`.

    Taylor series below θ² = 4, `sincos(θ/2)` above. Measured against mpmath on both sides
    of the switch (tests/test_numerics.py): values within 4 eps (cos(θ/2) loses a few eps
    to its own condition as θ nears π), first derivatives within 4 eps, second
    derivatives within 64 eps (relative, float32 and float64).
    """
    c_cos, switch = _series("cos_half", theta2.dtype)
    c_sinc, _ = _series("sinc_half", theta2.dtype)
    small = theta2 < switch
    # Each branch kept away from the other side of the switch (see series_or_exact).
    u, above = _clip_to_sides(theta2, switch)
    t = jnp.sqrt(above)
    s, c = sincos(0.5 * t)
    cos_h = jnp.where(small, _horner(c_cos, u), c)
    sinc_h = jnp.where(small, _horner(c_sinc, u), s / t)
    return cos_h, sinc_h


def one_minus_cos_over_sq(theta2):
    r"""(1 - cos θ)/θ² as a function of θ².

    Taylor series below θ² = 4, 2 sin²(θ/2)/θ² above (no cancellation in the value).
    Measured against mpmath on both sides of the switch: values within 2 eps, first
    derivatives within 8 eps, second derivatives within 64 eps (relative).
    """
    coefficients, switch = _series("one_minus_cos", theta2.dtype)

    def exact(t2):
        s = sin(0.5 * jnp.sqrt(t2))
        return 2.0 * s * s / t2

    return series_or_exact(theta2, lambda t2: _horner(coefficients, t2), exact, threshold=switch)


def theta_minus_sin_over_cube(theta2):
    r"""(θ - sin θ)/θ³ as a function of θ².

    Taylor series below θ² = 9, where the exact form has cancelled to a few ulp.
    Measured against mpmath on both sides of the switch: values within 2 eps, first
    derivatives within 8 eps, second derivatives within 64 eps (relative).
    """
    coefficients, switch = _series("theta_minus_sin", theta2.dtype)

    def exact(t2):
        t = jnp.sqrt(t2)
        return (t - sin(t)) / (t2 * t)

    return series_or_exact(theta2, lambda t2: _horner(coefficients, t2), exact, threshold=switch)


def atan_ratio(s2, w):
    """2 * atan2(s, w) / s for s = sqrt(s2) >= 0 and w >= 0, smooth at s = 0.

    This is the factor that turns the vector part of a unit quaternion with
    scalar part `w` into a rotation vector (log on S^3). Taylor series of
    2 atan(x)/(x w) in x² = s2/w² below x² = 0.2, `atan2` above. Measured against
    mpmath on both sides of the switch: values within 2 eps, first derivatives
    within 32 eps, second derivatives within 256 eps (relative; w.r.t. s2 and w).
    """
    coefficients, switch = _series("atan", s2.dtype)
    edge = switch * w * w
    small = s2 < edge
    # Each branch kept away from the other side of the switch (see series_or_exact):
    # well above it (and at w = 0) the series sees w = 1, so that its derivative in w
    # (-2 s2 / w^3) cannot overflow where it is not selected.
    w_safe = jnp.where(s2 < 4 * edge, w, jnp.ones_like(w))
    x2, _ = _clip_to_sides(s2 / (w_safe * w_safe), switch)
    series = 2.0 / w_safe * _horner(coefficients, x2)
    s = jnp.sqrt(jnp.where(s2 < 0.5 * edge, edge, s2))
    exact = 2.0 * atan2(s, w) / s
    return jnp.where(small, series, exact)


def half_cot_term(theta2):
    r"""(1 - (θ/2) cot(θ/2)) / θ² = 1/θ² - (1 + cos θ) / (2 θ sin θ), as a function of θ².

    The θ² coefficient of the inverse SO(3) Jacobians. Series from the Bernoulli
    expansion x cot x = 1 - x²/3 - x⁴/45 - 2x⁶/945 - ... with x = θ/2, below θ² = 6.25;
    the exact branch has a pole at θ = 2π (sin(θ/2) = 0) and is finite everywhere on
    [0, 2π). Measured against mpmath on both sides of the switch: values within 2 eps,
    first derivatives within 32 eps, second derivatives within 128 eps (relative).
    """
    coefficients, switch = _series("half_cot", theta2.dtype)

    def exact(t2):
        h = 0.5 * jnp.sqrt(t2)
        s, c = sincos(h)
        return (1.0 - h * c / s) / t2

    return series_or_exact(theta2, lambda t2: _horner(coefficients, t2), exact, threshold=switch)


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
