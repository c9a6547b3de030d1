"""Safe-gradient helpers and Taylor series, in one place, so that the rest of the
library never writes its own `where` trick or Taylor threshold.

Why the double-`where`: `jnp.where(c, f(x), g(x))` differentiates *both* branches,
and `0 * nan = nan`, so a branch that is merely unused (say `sin(t) / t` at `t = 0`)
still poisons the gradient. The fix is to feed the unsafe branch a harmless input
where it is not selected: `jnp.where(c, f(jnp.where(c, x, safe)), g(x))`.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp

from ._tolerances import compute_dtype, taylor_threshold
from ._trig import _horner, atan2, sin, sincos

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
    # (t^2/2 + cos t - 1)/t^4 and (2t - 3 sin t + t cos t)/(2 t^5): the coefficients of
    # Barfoot's Q block (SE(3) Jacobians). Their exact forms cancel like 12/u and 180/u^2
    # (relative), so they switch late, at u = 16.
    "cos_fourth": (lambda k: Fraction((-1) ** k, _F(2 * k + 4)), 16.0, (12, 17)),
    "sin_fifth": (lambda k: Fraction((-1) ** k * (k + 1), _F(2 * k + 5)), 16.0, (12, 17)),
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


def cos_fourth_term(theta2):
    r"""(θ²/2 + cos θ - 1)/θ⁴ as a function of θ²: the second coefficient of Barfoot's Q
    block of the SE(3) Jacobians (Barfoot 2017, eq. 7.86).

    Taylor series 1/24 - θ²/720 + ... below θ² = 16, (θ²/2 - 2 sin²(θ/2))/θ⁴ above.
    """
    coefficients, switch = _series("cos_fourth", theta2.dtype)

    def exact(t2):
        s = sin(0.5 * jnp.sqrt(t2))
        # Divided by t2 twice: t2 * t2 overflows float32 from t2 = 2e19.
        return (0.5 - 2.0 * s * s / t2) / t2

    return series_or_exact(theta2, lambda t2: _horner(coefficients, t2), exact, threshold=switch)


def sin_fifth_term(theta2):
    r"""(2θ - 3 sin θ + θ cos θ)/(2θ⁵) as a function of θ²: the third coefficient of
    Barfoot's Q block of the SE(3) Jacobians (Barfoot 2017, eq. 7.86).

    Taylor series 1/120 - θ²/2520 + ... below θ² = 16, the exact form above.
    """
    coefficients, switch = _series("sin_fifth", theta2.dtype)

    def exact(t2):
        t = jnp.sqrt(t2)
        s, c = sincos(t)
        return (2.0 - 3.0 * s / t + c) / t2 / (2.0 * t2)

    return series_or_exact(theta2, lambda t2: _horner(coefficients, t2), exact, threshold=switch)


# phi_1(M) = sum_k M^k / (k + 1)! by Taylor series and scaling and squaring, unrolled: no
# while loop, no cond and no LAPACK call. jax.scipy.linalg.expm (a scan over conds after a
# solve) hung XLA:CPU now and then in large programs compiled with the suite's options.
_PHI1_TERMS = 14  # |X| <= 1/2 after scaling: the first term left out, 2^-15 / 16!, < 2e-18
_PHI1_DOUBLINGS = 9  # up to |X| = 256 before scaling


def phi1_and_exp(M, size):
    """`(phi_1(M), exp(M))` for square matrices `M`, with phi_1(M) = sum_k M^k/(k+1)! =
    int_0^1 exp(u M) du, loop-free and smooth.

    `size` (shape `M.shape[:-2]`) bounds the part of |M| that the series has to converge
    for: |M| itself, or less where M = D + N with N nilpotent and only the terms linear
    in N matter (the rho blocks of the Sim(3) adjoint, whose series converge with D's).
    M is scaled by 2^-s to |X| <= 1/2, where a Taylor series of 15 terms is exact to
    rounding, and doubled back s times by phi_1(2X) = phi_1(X) (exp(X) + I) / 2,
    exp(2X) = exp(X)^2 (Higham 2008, "Functions of Matrices", sec. 10.7; Skaflestad and
    Wright 2009, "The scaling and modified squaring method for matrix functions related
    to the exponential"). Accurate for `size` up to 256 (beyond, fewer digits: exp(256)
    is 1e111, and the Sim(3) scales it serves are far inside).
    """
    n = M.shape[-1]
    eye = jnp.broadcast_to(jnp.eye(n, dtype=M.dtype), M.shape)
    # The number of doublings is piecewise constant: no derivative, and none through |M|
    # (whose own derivative at 0 is NaN).
    size = jax.lax.stop_gradient(size)
    s = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(size, 1e-30) * 2.0)), 0, _PHI1_DOUBLINGS)
    X = M * jnp.exp2(-s)[..., None, None]
    P = eye / float(math.factorial(_PHI1_TERMS + 1))
    for k in range(_PHI1_TERMS - 1, -1, -1):
        P = eye / float(math.factorial(k + 1)) + X @ P
    E = eye + X @ P
    for i in range(_PHI1_DOUBLINGS):
        more = (i < s)[..., None, None]
        P, E = jnp.where(more, 0.5 * P @ (E + eye), P), jnp.where(more, E @ E, E)
    return P, E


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
