"""Vectorised sin, cos and atan2 (polynomials on XLA:CPU, native functions elsewhere)."""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ._checks import as_float, common_float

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
