"""Numerical helpers shared by every representation.

Everything that keeps values and gradients finite lives here, so that the rest of
the library never writes its own `where` trick or Taylor threshold.

Why the double-`where`: `jnp.where(c, f(x), g(x))` differentiates *both* branches,
and `0 * nan = nan`, so a branch that is merely unused (say `sin(t) / t` at `t = 0`)
still poisons the gradient. The fix is to feed the unsafe branch a harmless input
where it is not selected: `jnp.where(c, f(jnp.where(c, x, safe)), g(x))`.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# --------------------------------------------------------------------------------------
# Input handling
# --------------------------------------------------------------------------------------


def as_float(x, name: str = "x"):
    """Convert to a JAX float array: floats keep their dtype, ints and bools promote
    to the default float dtype (float32, or float64 under `jax_enable_x64`)."""
    x = jnp.asarray(x)
    if jnp.issubdtype(x.dtype, jnp.complexfloating):
        raise TypeError(f"argument `{name}` must be real, got dtype {x.dtype}")
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    return x


def common_float(*xs):
    """Promote several arrays to one float dtype (as_float, then jnp.result_type)."""
    xs = [as_float(x) for x in xs]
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
    x = as_float(x, name)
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


# --------------------------------------------------------------------------------------
# Per-dtype tolerances
# --------------------------------------------------------------------------------------


def eps(dtype) -> float:
    return float(jnp.finfo(dtype).eps)


def default_atol(dtype) -> float:
    """Tolerance for structural checks (orthogonality, gimbal lock, ...).

    About 100 ulp: loose enough for matrices that went through a few products,
    tight enough to reject anything that is visibly not a rotation.
    """
    return 1e-10 if jnp.dtype(dtype) == jnp.float64 else 1e-5


def taylor_threshold(dtype) -> float:
    """Below this squared angle we switch to a Taylor series.

    The series used here are truncated after the theta^4 term, so their error is
    O(theta^6); the threshold theta^2 < eps^(1/3) keeps that error under one ulp,
    while the exact branch above it still loses at most a few ulp to cancellation.
    """
    return float(jnp.finfo(dtype).eps) ** (1.0 / 3.0)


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
    return jnp.where(zero, 0.0, jnp.arctan2(jnp.where(zero, 0.0, y), jnp.where(zero, 1.0, x)))


def guarded(cond, f, x, otherwise, *, safe=1.0):
    """`where(cond, f(x), otherwise)`, with `f` only ever seeing `x` where `cond` holds
    (elsewhere it sees `safe`), so that its gradient cannot turn into NaN there."""
    return jnp.where(cond, f(jnp.where(cond, x, safe)), otherwise)


def masked_atan2(y, x, mask):
    """atan2(y, x), but 0 with zero gradient where `mask` (e.g. where (x, y) is known to be
    at or next to (0, 0), and the value is not used)."""
    return jnp.arctan2(jnp.where(mask, 0.0, y), jnp.where(mask, 1.0, x))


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


def sinc_half(theta2):
    """sin(theta/2)/theta as a function of theta^2 (used by exp on S^3)."""

    def series(t2):
        return 0.5 - t2 / 48.0 + t2 * t2 / 3840.0

    def exact(t2):
        t = jnp.sqrt(t2)
        return jnp.sin(0.5 * t) / t

    return series_or_exact(theta2, series, exact)


def cos_half(theta2):
    """cos(theta/2) as a function of theta^2, smooth at 0."""

    def series(t2):
        return 1.0 - t2 / 8.0 + t2 * t2 / 384.0

    def exact(t2):
        return jnp.cos(0.5 * jnp.sqrt(t2))

    return series_or_exact(theta2, series, exact)


def sinc(theta2):
    """sin(theta)/theta as a function of theta^2."""

    def series(t2):
        return 1.0 - t2 / 6.0 + t2 * t2 / 120.0

    def exact(t2):
        t = jnp.sqrt(t2)
        return jnp.sin(t) / t

    return series_or_exact(theta2, series, exact)


def one_minus_cos_over_sq(theta2):
    """(1 - cos theta)/theta^2 as a function of theta^2."""

    def series(t2):
        return 0.5 - t2 / 24.0 + t2 * t2 / 720.0

    def exact(t2):
        t = jnp.sqrt(t2)
        # 2 sin^2(t/2) avoids the cancellation in 1 - cos t.
        s = jnp.sin(0.5 * t)
        return 2.0 * s * s / t2

    return series_or_exact(theta2, series, exact)


def theta_minus_sin_over_cube(theta2):
    """(theta - sin theta)/theta^3 as a function of theta^2."""

    def series(t2):
        return 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0

    def exact(t2):
        t = jnp.sqrt(t2)
        return (t - jnp.sin(t)) / (t2 * t)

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
    exact = 2.0 * jnp.arctan2(s, w) / s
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
        return (1.0 - h * jnp.cos(h) / jnp.sin(h)) / t2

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


def nan_like(x):
    return jnp.full_like(x, jnp.nan)
