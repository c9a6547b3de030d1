"""The vectorised sin, cos and atan2 and the series helpers of `jaxrot._numerics`, against
mpmath.

sincos and atan2 replace `jnp.sin`, `jnp.cos` and `jnp.arctan2` everywhere in the library,
so they are held to the exact values: true ulp errors (the error divided by the spacing of
floats at the exact value) on random, hard (near multiples of pi/2, the worst case of the
reduction, the Cody-Waite bound) and extreme (tiny, subnormal) arguments, the IEEE special
values, and their derivatives. Beyond the Cody-Waite bound sincos is jnp.sin/jnp.cos.
The series helpers are checked in value and first and second derivatives just below and
just above their switch.
"""

import functools
import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

from jaxrot._numerics import _safe, _trig

from .helpers import fast_jit

ROOT = Path(__file__).resolve().parents[1]
MP = mpmath.mp.clone()
MP.prec = 320

# The bounds stated in the docstrings of `sincos` and `atan2`.
SINCOS_ULP = 0.9
ATAN2_ULP = 0.75


def _ulp(value, dtype):
    """The spacing of `dtype` floats at the exact `value` (subnormal spacing below)."""
    fi = np.finfo(dtype)
    if value == 0:
        return MP.mpf(2) ** (fi.minexp - fi.nmant)
    _, e = MP.frexp(value)  # |value| in [2^(e-1), 2^e)
    return MP.mpf(2) ** max(int(e) - 1 - fi.nmant, fi.minexp - fi.nmant)


def _ulp_errors(got, exact, dtype):
    return np.array(
        [float(abs(MP.mpf(float(g)) - v) / _ulp(v, dtype)) for g, v in zip(got, exact, strict=True)]
    )


# Worst cases of |x 2/pi - k| over all finite floats: float32 by an exhaustive search over
# all float32 (the first is the global worst case, the third the worst below the
# Cody-Waite bound), float64 from Muller, "Elementary Functions" (2016), table 11.1. Those
# beyond the bound check the fallback to jnp.sin/jnp.cos.
HARD = {
    np.float32: [
        16367173 * 2.0**72,
        10741887 * 2.0**11,
        16573937 * 2.0**-16,
        10057457 * 2.0**62,
        11617958 * 2.0**17,
        9012376 * 2.0**53,
        14173733 * 2.0**88,
    ],
    np.float64: [6381956970095103 * 2.0**797],
}


@functools.cache
def _sincos_sample(dtype):
    """(in_range, beyond): arguments within the Cody-Waite bound, and beyond it."""
    dtype = np.dtype(dtype).type
    rng = np.random.default_rng(7)
    bound = _trig._TRIG[np.dtype(dtype)].bound
    fi = np.finfo(dtype)
    # Floats next to k pi/2: the zeros of sin (k even) and cos (k odd).
    ks = np.concatenate([np.arange(1, 200), rng.integers(200, int(bound / 1.6), 150)])
    near = np.array([float(MP.mpf(int(k)) * MP.pi / 2) for k in ks]).astype(dtype)
    near = np.concatenate([near, np.nextafter(near, dtype(np.inf)), np.nextafter(near, dtype(0))])
    tiny = np.array([2.0**-12, 2.0**-13, 2.0**-26, 2.0**-27, 1e-30, 1e-38], dtype)
    subnormal = (fi.smallest_subnormal * np.array([1, 3, 1000, 2**20])).astype(dtype)
    edge = np.array([bound, np.nextafter(dtype(bound), dtype(0)), np.pi / 4, 0.7853982], dtype)
    hard = np.array(HARD[dtype], dtype)
    in_range = np.concatenate(
        [rng.uniform(-10, 10, 200), rng.uniform(-bound, bound, 100), near, tiny, subnormal, edge]
        + [hard[hard <= bound]]
    ).astype(dtype)
    in_range = np.concatenate([in_range, -in_range])
    in_range = in_range[np.abs(in_range) <= bound]
    big_k = np.exp(rng.uniform(np.log(bound), np.log(float(fi.max)) - 1, 150))
    far = np.array([float(MP.mpf(float(k)) * MP.pi / 2) for k in big_k]).astype(dtype)
    huge = np.exp(rng.uniform(np.log(bound), np.log(float(fi.max)), 150)).astype(dtype)
    edge = np.array([fi.max, bound * 2, np.nextafter(dtype(bound), dtype(np.inf))], dtype)
    beyond = np.concatenate([far, np.nextafter(far, dtype(0)), huge, edge, hard[hard > bound]])
    beyond = np.concatenate([beyond, -beyond])
    return in_range, beyond


@functools.cache
def _sincos_exact(dtype):
    in_range, _ = _sincos_sample(dtype)
    return [MP.sin(MP.mpf(float(x))) for x in in_range], [
        MP.cos(MP.mpf(float(x))) for x in in_range
    ]


def test_sincos_ulp_error(dtype):
    in_range, _ = _sincos_sample(dtype)
    es, ec = _sincos_exact(dtype)
    s, c = jax.jit(_trig.sincos)(jnp.asarray(in_range))
    assert s.dtype == c.dtype == dtype
    worst = {
        "sin": _ulp_errors(np.asarray(s), es, dtype).max(),
        "cos": _ulp_errors(np.asarray(c), ec, dtype).max(),
    }
    assert max(worst.values()) <= SINCOS_ULP, worst


def test_sincos_beyond_the_bound_is_jnp(dtype):
    # One element beyond the Cody-Waite bound sends the whole array to jnp.sin/jnp.cos
    # (with sin x = x kept for tiny x, as on the polynomial path).
    in_range, beyond = _sincos_sample(dtype)
    x = jnp.asarray(np.concatenate([in_range, beyond]))
    s, c = jax.jit(_trig.sincos)(x)
    tiny = np.abs(np.asarray(x)) < 2.0 ** -(np.finfo(dtype).nmant // 2 + 1)
    np.testing.assert_array_equal(np.asarray(s), np.where(tiny, x, jnp.sin(x)))
    np.testing.assert_array_equal(np.asarray(c), np.asarray(jnp.cos(x)))


def test_sincos_relative_error_near_zeros(dtype):
    # Near k pi/2 the result is small, and the error must be small relative to it: an
    # absolute error of one eps would be 2^28 ulp at the worst float32 case.
    eps = float(np.finfo(dtype).eps)
    in_range, _ = _sincos_sample(dtype)
    es, ec = _sincos_exact(dtype)
    s, c = jax.jit(_trig.sincos)(jnp.asarray(in_range))
    for got, exact in ((s, es), (c, ec)):
        got = np.asarray(got)
        small = [i for i in range(len(got)) if abs(exact[i]) < 1e-3]
        assert len(small) > 100
        rel = [float(abs(MP.mpf(float(got[i])) - exact[i]) / abs(exact[i])) for i in small]
        assert max(rel) <= SINCOS_ULP * eps, max(rel) / eps


@jax.jit
def _sincos_many(*xs):
    return [_trig.sincos(x) for x in xs]


def test_sincos_special_values(dtype):
    sub = float(np.finfo(dtype).smallest_subnormal)
    x = jnp.asarray([0.0, -0.0, sub * 3, -sub, 1e-30, np.nan, np.inf, -np.inf], dtype)
    nan_one = jnp.asarray([np.nan, 1.0], dtype)
    *both, (s_nan, c_nan) = _sincos_many(x[:6], x, nan_one)
    # Without the infinities the Cody-Waite path runs, with them jnp.sin/jnp.cos.
    for s, c in both:
        s, c = np.asarray(s), np.asarray(c)
        assert s[0] == 0 and not np.signbit(s[0])
        assert s[1] == 0 and np.signbit(s[1])
        # Subnormal and tiny arguments: sin x = x, kept exactly (also the subnormals).
        np.testing.assert_array_equal(s[2:5], np.asarray(x[2:5]))
        np.testing.assert_array_equal(c[:5], np.ones(5))
        assert np.isnan(s[5:]).all() and np.isnan(c[5:]).all()
    # NaN alone keeps the fast path, and stays NaN.
    s, c = np.asarray(s_nan), np.asarray(c_nan)
    assert np.isnan(s[0]) and np.isnan(c[0]) and s[1] == pytest.approx(np.sin(1.0), rel=1e-6)


SHAPES = [(), (1,), (3, 1, 2, 1), (0,), (2, 0)]


@fast_jit
def _sincos_atan2_shapes(xs):
    return [(*_trig.sincos(x), _trig.atan2(x, 0.5 * x + 1)) for x in xs]


def test_sincos_atan2_shapes(dtype):
    xs = [jnp.asarray(np.random.default_rng(0).uniform(-4, 4, sh), dtype) for sh in SHAPES]
    for shape, (s, c, a) in zip(SHAPES, _sincos_atan2_shapes(xs), strict=True):
        assert s.shape == c.shape == a.shape == shape
        assert s.dtype == c.dtype == a.dtype == dtype


def test_integer_arguments_differentiate():
    # An integer argument has a float0 tangent; the functions promote before their JVPs.
    @fast_jit
    def calls(two, one, three):
        return (
            jax.grad(lambda x: _trig.atan2(1, x))(two),
            jax.grad(lambda y: _trig.atan2(y, 2))(one),
            _trig.sincos(three)[0],
        )

    dx, dy, s3 = calls(2.0, 1.0, 3)  # 3: a (weakly typed) integer argument
    np.testing.assert_allclose(dx, -0.2, rtol=1e-6)
    np.testing.assert_allclose(dy, 0.4, rtol=1e-6)
    np.testing.assert_allclose(s3, np.sin(3.0), rtol=1e-6)


def test_sincos_vmap_and_derivatives(dtype):
    x = jnp.asarray(np.linspace(-7, 7, 31), dtype)
    big = x.at[3].set(1e9)  # one element beyond the Cody-Waite bound

    # Identities within one program: compiled without backend optimisation.
    @fast_jit
    def transforms(x, big):
        return {
            "vmap": jax.vmap(_trig.sincos)(x),
            "vmap big": jax.vmap(_trig.sincos)(big),
            "vmap vmap": jax.vmap(jax.vmap(_trig.sincos))(big.reshape(31, 1)),
            "grad sin": jax.vmap(jax.grad(_trig.sin))(x),
            "grad cos": jax.vmap(jax.grad(_trig.cos))(x),
            "hessian sin": jax.vmap(jax.hessian(_trig.sin))(x),
            "grad grad cos": jax.vmap(jax.grad(jax.grad(_trig.cos)))(x),
            "jacfwd sin": jax.jacfwd(_trig.sin)(x),
            "jacrev cos": jax.jacrev(_trig.cos)(x),
            "plain": _trig.sincos(x),
            "plain big": _trig.sincos(big),
        }

    out = transforms(x, big)
    # The batched function is the function itself (custom_vmap): identical results, also
    # with an element beyond the Cody-Waite bound in the batch.
    s, c = out["plain"]
    np.testing.assert_array_equal(out["vmap"][0], s)
    np.testing.assert_array_equal(out["vmap big"][1], out["plain big"][1])
    np.testing.assert_array_equal(out["vmap vmap"][0][:, 0], out["plain big"][0])
    # The derivatives are exactly cos and -sin (the custom JVP), through every transform.
    np.testing.assert_array_equal(out["grad sin"], c)
    np.testing.assert_array_equal(out["grad cos"], -s)
    np.testing.assert_array_equal(out["hessian sin"], -s)
    np.testing.assert_array_equal(out["grad grad cos"], -c)
    np.testing.assert_array_equal(np.diag(out["jacfwd sin"]), c)
    np.testing.assert_array_equal(np.diag(out["jacrev cos"]), -s)


@fast_jit
def _half_precision_calls(xs):
    return [
        (*_trig.sincos(x), jnp.sin(x), jnp.cos(x), _trig.atan2(x, x), jnp.arctan2(x, x)) for x in xs
    ]


def test_other_dtypes_use_jnp():
    dts = (jnp.float16, jnp.bfloat16)
    xs = [jnp.asarray([0.1, 1.0, 3.0], dt) for dt in dts]
    for dt, (s, c, sin, cos, a, arctan2) in zip(dts, _half_precision_calls(xs), strict=True):
        assert s.dtype == c.dtype == dt
        np.testing.assert_array_equal(np.asarray(s), np.asarray(sin))
        np.testing.assert_array_equal(np.asarray(c), np.asarray(cos))
        np.testing.assert_array_equal(np.asarray(a), np.asarray(arctan2))


def test_other_platforms_use_native_functions():
    # Lowered for a GPU (no GPU needed): the native ops, none of the CPU polynomial.
    x = jnp.zeros(8, jnp.float32)
    for plat in ("cuda", "rocm", "tpu"):
        text = jax.jit(_trig.sincos).trace(x).lower(lowering_platforms=(plat,)).as_text()
        assert "stablehlo.sine" in text and "stablehlo.cosine" in text
        text2 = jax.jit(_trig.atan2).trace(x, x).lower(lowering_platforms=(plat,)).as_text()
        assert "stablehlo.atan2" in text2
        for t in (text, text2):
            assert "bitcast_convert" not in t and "stablehlo.multiply" not in t
    # On CPU the polynomial (and, behind the cond, the jnp.sin fallback beyond the bound).
    cpu = jax.jit(_trig.sincos).trace(x).lower(lowering_platforms=("cpu",)).as_text()
    assert "stablehlo.multiply" in cpu and "stablehlo.round_nearest_even" in cpu
    cpu2 = jax.jit(_trig.atan2).trace(x, x).lower(lowering_platforms=("cpu",)).as_text()
    assert "stablehlo.atan2" not in cpu2 and "bitcast_convert" in cpu2


@functools.cache
def _atan2_sample(dtype):
    dtype = np.dtype(dtype).type
    fi = np.finfo(dtype)
    rng = np.random.default_rng(3)
    n = 600
    lim = np.log(float(fi.max)) - 1
    mag = np.exp(rng.uniform(-lim, lim, (2, n)))
    y, x = (mag * rng.choice([-1, 1], (2, n))).astype(dtype)
    # Ratios near tan(pi/8) and 1 (the switches of the reduction), in all quadrants.
    t = np.concatenate([np.linspace(0.40, 0.43, 60), np.linspace(0.98, 1.02, 40), [0.41421356]])
    s = rng.choice([-1, 1], (2, len(t)))
    y2, x2 = (s[0] * t).astype(dtype), (s[1] * np.ones_like(t)).astype(dtype)
    # Ratios from 1 down to below the smallest normal number (the result is about the
    # ratio: the switches of its computation are powers of two).
    # Also just below 2^-(p/2), where atan t = t - t^3/3 differs from t by a third of
    # an ulp (so that t alone, correctly rounded, is not enough), and around 2^-(p-7).
    p = fi.nmant + 1
    ratio = np.exp2(
        -np.concatenate(
            [
                rng.uniform(0, -fi.minexp + 10, 300),
                p / 2 + rng.uniform(0, 0.4, 200),
                p - 7 + rng.uniform(-0.5, 0.5, 100),
            ]
        )
    ) * rng.choice([-1, 1], 600)
    x3 = np.exp(rng.uniform(-lim / 4, lim / 4, 600)) * rng.choice([-1, 1], 600)
    y2, x2 = np.concatenate([y2, ratio * np.abs(x3)]), np.concatenate([x2, x3])
    # Tiny and subnormal pairs (their ratio is ordinary), zeros, and the largest floats.
    sub = fi.smallest_subnormal
    tiny = np.array(
        [
            (sub * 7, 0.0),
            (sub * 7, -0.0),
            (-sub * 3, sub * 5),
            (sub * 2**20, -sub * 3),
            (fi.tiny, sub),
            (sub, fi.tiny * 0.75),
            (1e-30, 3e-31),
            (0.0, sub),
            (fi.max, fi.max),
            (-fi.max, fi.max / 3),
            (fi.max * 0.5, -fi.max),
            (1.0, 1e-30),
            (1e-30, 1.0),
        ],
        dtype,
    ).T
    y = np.concatenate([y, y2, x2 * 0.7, tiny[0], -tiny[0]]).astype(dtype)
    x = np.concatenate([x, x2, y2 * 1.3, tiny[1], tiny[1]]).astype(dtype)
    assert len(y) == len(x)
    # mpmath has no signed zero: atan2(-0, x) = -atan2(+0, x).
    exact = [
        (-1 if np.signbit(a) and a == 0 else 1) * MP.atan2(MP.mpf(float(a)), MP.mpf(float(b)))
        for a, b in zip(y, x, strict=True)
    ]
    return y, x, exact


def test_atan2_ulp_error(dtype):
    y, x, exact = _atan2_sample(dtype)
    got = np.asarray(jax.jit(_trig.atan2)(jnp.asarray(y), jnp.asarray(x)))
    assert got.dtype == dtype
    tiny = float(np.finfo(dtype).tiny)
    normal = np.array([abs(v) >= tiny for v in exact])
    err = _ulp_errors(got[normal], [v for v, ok in zip(exact, normal, strict=True) if ok], dtype)
    assert err.max() <= ATAN2_ULP, (err.max(), y[normal][err.argmax()], x[normal][err.argmax()])
    # A result below the smallest normal number is flushed to a zero of its sign.
    tiny_exact = [v for v, ok in zip(exact, normal, strict=True) if not ok]
    for g, v in zip(got[~normal], tiny_exact, strict=True):
        assert g == 0 or abs(MP.mpf(float(g)) - v) <= _ulp(v, dtype)
        assert np.signbit(g) == (v < 0) or v == 0


def test_atan2_subnormal_arguments(dtype):
    # XLA:CPU reads subnormal operands as zero; the ratio of two of them is ordinary.
    sub = float(np.finfo(dtype).smallest_subnormal)
    y = jnp.asarray([sub * 9, sub * 9, -sub * 9, sub, sub * 5], dtype)
    x = jnp.asarray([0.0, -0.0, sub * 9, -sub, sub * 5], dtype)
    got = np.asarray(_trig.atan2(y, x))
    want = np.array([np.pi / 2, np.pi / 2, -np.pi / 4, 3 * np.pi / 4, np.pi / 4], dtype)
    np.testing.assert_array_equal(got, want)


def test_atan2_special_values(dtype):
    v = np.array([0.0, -0.0, 1.0, -1.0, 1e-30, -3e20, np.inf, -np.inf, np.nan], dtype)
    Y, X = (g.ravel() for g in np.meshgrid(v, v))
    got = np.asarray(_trig.atan2(jnp.asarray(Y), jnp.asarray(X)))
    ref = np.arctan2(Y, X)
    both_nan = np.isnan(got) & np.isnan(ref)
    close = np.abs(got.astype(np.float64) - ref) <= np.finfo(dtype).eps * np.abs(ref)
    assert np.all(both_nan | (close & (np.signbit(got) == np.signbit(ref)))), (Y, X, got, ref)


@fast_jit
def _atan2_transforms(y, x):
    """atan2 broadcast, its gradients, vmap, jacfwd and jnp.arctan2's jacrev: one program."""
    ones = jnp.ones_like(y[:, 0])
    return {
        "a": _trig.atan2(y, x),
        "grad": jax.grad(lambda y, x: _trig.atan2(y, x).sum(), argnums=(0, 1))(y, x),
        "vmap": jax.vmap(_trig.atan2)(y[:, 0], y[:, 0] + 3),
        "plain": _trig.atan2(y, y + 3)[:, 0],
        "jac": jax.jacfwd(_trig.atan2, argnums=(0, 1))(y[:, 0], ones),
        "rjac": jax.jacrev(jnp.arctan2, argnums=(0, 1))(y[:, 0], ones),
    }


def test_atan2_broadcasts_and_differentiates(dtype):
    y = jnp.asarray(np.linspace(-2, 2, 5), dtype)[:, None]
    x = jnp.asarray([-1.5, 0.5, 3.0], dtype)
    out = _atan2_transforms(y, x)
    assert out["a"].shape == (5, 3)
    # The derivative is the formula (x dy - y dx) / (x^2 + y^2), as jnp.arctan2's.
    gy, gx = out["grad"]
    y, x = np.asarray(y), np.asarray(x)  # the reference in NumPy, in `dtype`
    r2 = x * x + y * y
    eps = np.finfo(dtype).eps
    np.testing.assert_allclose(gy, (x / r2).sum(axis=1, keepdims=True), rtol=4 * eps)
    np.testing.assert_allclose(gx, (-y / r2).sum(axis=0), rtol=4 * eps)
    np.testing.assert_array_equal(out["vmap"], out["plain"])
    jac, rjac = out["jac"], out["rjac"]
    rtol = 1e-6 if dtype == np.float32 else 1e-14
    np.testing.assert_allclose(jac[0], rjac[0], rtol=rtol)
    np.testing.assert_allclose(jac[1], rjac[1], rtol=rtol)


def test_coefficients_come_from_the_fitting_script():
    spec = importlib.util.spec_from_file_location("fit", ROOT / "tools" / "fit_polynomials.py")
    fit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fit)
    for dtype, fits in fit.fit_all().items():
        for name, (coef, err) in fits.items():
            # The approximation error leaves most of an ulp to the evaluation's rounding.
            assert err < 0.05, (dtype, name, err)
            assert _trig._POLY[np.dtype(dtype)][name] == coef, (dtype, name)


def test_reduction_constants():
    for dtype, t in _trig._TRIG.items():
        bits = {np.dtype(np.float32): 8, np.dtype(np.float64): 27}[dtype]
        for i, p in enumerate(t.pieces[:-1]):
            # At most `bits` bits on a fixed grid: k * p is exact for |k| < 2^(p - bits).
            scaled = _trig.Fraction(p) * 2 ** ((i + 1) * bits - 1)
            assert scaled.denominator == 1 and scaled < 2**bits, (dtype, i, p)
        total = sum(_trig.Fraction(p) for p in t.pieces)
        assert abs(float(total - _trig._HALF_PI)) < 2.0 ** -(2 * np.finfo(dtype).nmant + 20)
    assert abs(float(_trig._HALF_PI) - np.pi / 2) < 1e-16


# --------------------------------------------------------------------------------------
# Series helpers: value, first and second derivative on both sides of the switch
# --------------------------------------------------------------------------------------

M = mpmath


def _half_cot(u):
    h = M.sqrt(u) / 2
    return (1 - h * M.cot(h)) / u


SERIES = {
    # name: (mpmath function of u, jaxrot function of u, switch, bounds in eps)
    "cos_half": (
        lambda u: M.cos(M.sqrt(u) / 2),
        lambda u: _safe.half_angle_terms(u)[0],
        4.0,
        (4, 4, 64),
    ),
    "sinc_half": (
        lambda u: M.sin(M.sqrt(u) / 2) / M.sqrt(u),
        lambda u: _safe.half_angle_terms(u)[1],
        4.0,
        (2, 4, 64),
    ),
    "one_minus_cos": (
        lambda u: (1 - M.cos(M.sqrt(u))) / u,
        _safe.one_minus_cos_over_sq,
        4.0,
        (2, 8, 64),
    ),
    "theta_minus_sin": (
        lambda u: (M.sqrt(u) - M.sin(M.sqrt(u))) / u**1.5,
        _safe.theta_minus_sin_over_cube,
        9.0,
        (2, 8, 64),
    ),
    "half_cot": (_half_cot, _safe.half_cot_term, 6.25, (2, 32, 128)),
    "cos_fourth": (
        lambda u: (u / 2 + M.cos(M.sqrt(u)) - 1) / u**2,
        _safe.cos_fourth_term,
        16.0,
        (4, 32, 128),
    ),
    "sin_fifth": (
        lambda u: (
            (2 * M.sqrt(u) - 3 * M.sin(M.sqrt(u)) + M.sqrt(u) * M.cos(M.sqrt(u))) / (2 * u**2.5)
        ),
        _safe.sin_fifth_term,
        16.0,
        (4, 32, 128),
    ),
    "atan_ratio": (
        lambda u: 2 * M.atan(M.sqrt(u)) / M.sqrt(u),
        lambda u: _safe.atan_ratio(u, jnp.ones_like(u)),
        0.2,
        (2, 32, 256),
    ),
}


AT_ZERO = {
    "cos_half": (1, -1 / 8, 1 / 384),
    "sinc_half": (1 / 2, -1 / 48, 1 / 3840),
    "one_minus_cos": (1 / 2, -1 / 24, 1 / 720),
    "theta_minus_sin": (1 / 6, -1 / 120, 1 / 5040),
    "half_cot": (1 / 12, 1 / 720, 1 / 30240),
    "cos_fourth": (1 / 24, -1 / 720, 1 / 40320),
    "sin_fifth": (1 / 120, -2 / 5040, 3 / 362880),
    "atan_ratio": (2, -2 / 3, 2 / 5),
}


@functools.cache
def _series_points(dtype):
    """Per helper: 8 floats just below the switch (the last the float next to it), the
    switch and 7 floats above."""
    out = []
    for _, _, u0, _ in SERIES.values():
        below = np.geomspace(0.6 * u0, u0, 8).astype(dtype)
        below[-1] = np.nextafter(dtype(u0), dtype(0))
        above = np.geomspace(u0, 1.6 * u0, 8).astype(dtype)
        out.append(np.concatenate([below, above]))
    return np.stack(out)


@functools.cache
def _series_exact(dtype):
    """[helper][order][point]: f, f', f'' from mpmath's Taylor expansion."""
    pts = _series_points(dtype)
    out = []
    with M.workdps(30):
        for row, (ref, _, _, _) in zip(pts, SERIES.values(), strict=True):
            t = [M.taylor(ref, M.mpf(float(u)), 2) for u in row]
            out.append([[c[d] * (2 if d == 2 else 1) for c in t] for d in range(3)])
    return out


# Far from the switch: the long series must not overflow in the branch not selected.
FAR = (0.0, 1e-30, 50.0, 1e4, 1e10, 1e30)


def _value_and_derivatives(f):
    """u -> (f, f', f'') elementwise: forward over reverse, as `jax.hessian`."""

    def one(u):
        (v, d1), (_, d2) = jax.jvp(jax.value_and_grad(f), (u,), (jnp.ones_like(u),))
        return v, d1, d2

    return jax.vmap(one)


@functools.cache
def _series_values(dtype):
    """[helper] -> (f, f', f'') at the switch points, then u = 0, then `FAR`: one program
    per helper and dtype (XLA compiles six small programs faster than one big one),
    shared by the tests below."""
    pts = _series_points(dtype)
    fns = [f for _, f, _, _ in SERIES.values()]
    return [
        tuple(
            np.asarray(a)
            for a in jax.jit(_value_and_derivatives(f))(
                jnp.asarray(np.concatenate([row, [0.0], FAR]).astype(dtype))
            )
        )
        for f, row in zip(fns, pts, strict=True)
    ]


def test_series_helpers_both_sides_of_switch(dtype):
    n = _series_points(dtype).shape[1]
    got = [tuple(a[: n + 1] for a in g) for g in _series_values(dtype)]
    eps = float(np.finfo(dtype).eps)
    exact = _series_exact(dtype)
    for name, g, ex in zip(SERIES, got, exact, strict=True):
        bounds = SERIES[name][3]
        for d in range(3):
            vals = np.asarray(g[d])[:-1]
            rel = np.array(
                [
                    float(abs(M.mpf(float(v)) - e) / abs(e)) / eps
                    for v, e in zip(vals, ex[d], strict=True)
                ]
            )
            # Below and above the switch, each within its bound; and so continuous
            # across it (the jump from the last float below to the switch is within both).
            assert rel[:8].max() <= bounds[d], (name, "below", d, rel[:8].max())
            assert rel[8:].max() <= bounds[d], (name, "above", d, rel[8:].max())
            jump = abs(float(vals[8]) - float(vals[7])) / abs(float(ex[d][8])) / eps
            assert jump <= 2 * bounds[d] + 2, (name, "jump", d, jump)
        # At 0 the series gives the Taylor coefficients f(0), f'(0), f''(0)/2.
        vals0 = [float(g[0][-1]), float(g[1][-1]), float(g[2][-1]) / 2]
        np.testing.assert_allclose(vals0, [float(c) for c in AT_ZERO[name]], rtol=2 * eps)


# Around the switch s2 = 0.2 w^2, for several w; then rotations by about pi (w tiny or
# zero, s2 = 1), where the series is not selected.
ATAN_RATIO_SWITCH = [
    (x2 * w * w, w) for w in (0.6, 1.0, 1.7) for x2 in (0.15, 0.199, 0.2, 0.201, 0.25)
]
ATAN_RATIO_NEAR_PI = ([1.0, 1.0, 1.0, 0.5, 1.0], [6.123234e-17, 1e-30, 0.0, 1e-10, 1e-3])


@functools.cache
def _atan_ratio_values(dtype):
    """Value, gradient and hessian w.r.t. (s2, w) at the points above: one program."""
    s2 = [p[0] for p in ATAN_RATIO_SWITCH] + ATAN_RATIO_NEAR_PI[0]
    w = [p[1] for p in ATAN_RATIO_SWITCH] + ATAN_RATIO_NEAR_PI[1]
    s2, w = jnp.asarray(s2, dtype), jnp.asarray(w, dtype)
    f = _safe.atan_ratio

    def one(a, b):
        # Forward over reverse along both axes, as `jax.hessian`, with the value and the
        # gradient from the same pass.
        g = jax.value_and_grad(f, argnums=(0, 1))
        eye = jnp.eye(2, dtype=a.dtype)
        (v, (ga, gb)), (_, (ha, hb)) = jax.vmap(lambda ta, tb: jax.jvp(g, (a, b), (ta, tb)))(
            eye[0], eye[1]
        )
        return v[0], (ga[0], gb[0]), ((ha[0], ha[1]), (hb[0], hb[1]))

    all_orders = jax.jit(jax.vmap(one))
    return (np.asarray(s2), np.asarray(w)), jax.tree_util.tree_map(np.asarray, all_orders(s2, w))


def test_atan_ratio_derivatives_in_both_arguments(dtype):
    eps = float(np.finfo(dtype).eps)
    pts = ATAN_RATIO_SWITCH
    (s2, w), (val, grad, hess) = _atan_ratio_values(dtype)

    def f(a, b):
        return 2 * M.atan2(M.sqrt(a), b) / M.sqrt(a)

    for i in range(len(pts)):
        a, b = (M.mpf(float(np.asarray(v)[i])) for v in (s2, w))
        got = {
            (0, 0): val[i],
            (1, 0): grad[0][i],
            (0, 1): grad[1][i],
            (2, 0): hess[0][0][i],
            (1, 1): hess[0][1][i],
            (0, 2): hess[1][1][i],
        }
        for order, g in got.items():
            with M.workdps(40):
                e = M.diff(f, (a, b), order)
            rel = float(abs(M.mpf(float(g)) - e) / abs(e)) / eps
            assert rel <= (2, 32, 256)[sum(order)], (pts[i], order, rel)


def test_series_helpers_stay_finite_far_from_the_switch(dtype):
    # The long series must not overflow in the branch that is not selected: values and
    # gradients stay finite for large squared angles (and at 0, on the series side).
    n = len(FAR)
    for name, (v, g, _) in zip(SERIES, _series_values(dtype), strict=True):
        assert np.isfinite(v[-n:]).all() and np.isfinite(g[-n:]).all(), name


def test_atan_ratio_finite_gradients_near_w_zero(dtype):
    # A rotation by about pi: w tiny or zero, s2 = 1. The series is not selected, and its
    # derivative in w (-2 s2 / w^3) must not overflow into the gradient.
    n = len(ATAN_RATIO_NEAR_PI[0])
    _, (val, g, _) = _atan_ratio_values(dtype)
    assert np.isfinite(g[0][-n:]).all() and np.isfinite(g[1][-n:]).all()
    # At w = 0, s2 = 1: the half-turn, pi.
    np.testing.assert_allclose(val[-n + 2], np.pi, rtol=2 * np.finfo(dtype).eps)
