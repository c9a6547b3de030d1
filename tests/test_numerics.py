"""The vectorised sin, cos and atan2 of `jaxrot._numerics` against NumPy in long double.

These replace `jnp.sin`, `jnp.cos` and `jnp.arctan2` everywhere in the library, so they
are held to the reference here: at most 2 ulp, the same special values (signed zeros,
infinities, NaN), the same derivatives, and the scalar fallback for large arguments.
"""

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrot import _numerics as nm

ROOT = Path(__file__).resolve().parents[1]
LD = np.longdouble


def _ulp_error_abs(got, exact, dtype):
    """Absolute error in units of eps (|sin|, |cos| <= 1)."""
    return float(np.max(np.abs(np.asarray(got, LD) - exact)) / LD(np.finfo(dtype).eps))


def _ulp_error_rel(got, exact, dtype):
    exact = np.asarray(exact, LD)
    scale = np.maximum(np.abs(exact), LD(np.finfo(dtype).tiny))
    return float(np.max(np.abs(np.asarray(got, LD) - exact) / scale) / LD(np.finfo(dtype).eps))


@pytest.mark.parametrize("limit", [1.0, 10.0, 1e3, 5e4])
def test_sincos_accuracy(dtype, limit):
    x = np.random.default_rng(0).uniform(-limit, limit, 100_000).astype(dtype)
    s, c = jax.jit(nm.sincos)(jnp.asarray(x))
    assert s.dtype == c.dtype == dtype
    assert _ulp_error_abs(s, np.sin(x.astype(LD)), dtype) <= 2.0
    assert _ulp_error_abs(c, np.cos(x.astype(LD)), dtype) <= 2.0


def test_sincos_relative_accuracy_small_arguments(dtype):
    # Near 0, sin x ~ x: the error must be small relative to x, not only to 1.
    x = (np.geomspace(1e-30, np.pi / 4, 20_000) * np.array([1, -1])[:, None]).ravel()
    x = x.astype(dtype)
    s, _ = nm.sincos(jnp.asarray(x))
    assert _ulp_error_rel(s, np.sin(x.astype(LD)), dtype) <= 2.0


def test_sincos_near_multiples_of_half_pi(dtype):
    # The quadrant boundaries: k pi/2 rounded to the dtype, and the neighbours.
    k = np.arange(-2000, 2001)
    x = (k * (np.pi / 2)).astype(dtype)
    x = np.concatenate([x, np.nextafter(x, np.inf), np.nextafter(x, -np.inf)])
    s, c = nm.sincos(jnp.asarray(x))
    assert _ulp_error_abs(s, np.sin(x.astype(LD)), dtype) <= 2.0
    assert _ulp_error_abs(c, np.cos(x.astype(LD)), dtype) <= 2.0


def test_sincos_large_arguments_fall_back(dtype):
    # One element beyond the exact-reduction bound sends the whole array to jnp.sin/cos.
    x = np.array([0.3, 1e6, 1e30, -7e8, 2.0], dtype)
    s, c = jax.jit(nm.sincos)(jnp.asarray(x))
    np.testing.assert_array_equal(np.asarray(s), np.asarray(jnp.sin(jnp.asarray(x))))
    np.testing.assert_array_equal(np.asarray(c), np.asarray(jnp.cos(jnp.asarray(x))))


def test_sincos_special_values(dtype):
    x = jnp.asarray([0.0, -0.0, np.inf, -np.inf, np.nan], dtype)
    s, c = nm.sincos(x)
    s, c = np.asarray(s), np.asarray(c)
    assert s[0] == 0 and not np.signbit(s[0])
    assert s[1] == 0 and np.signbit(s[1])
    np.testing.assert_array_equal(c[:2], [1.0, 1.0])
    assert np.isnan(s[2:]).all() and np.isnan(c[2:]).all()
    # NaN alone keeps the fast path, and stays NaN.
    s, c = nm.sincos(jnp.asarray([np.nan, 1.0], dtype))
    assert np.isnan(s[0]) and np.isnan(c[0]) and s[1] == pytest.approx(np.sin(1.0), rel=1e-6)


def test_sincos_fast_path_keeps_signed_zeros(dtype):
    # Without an infinity or a large value in the array, so that the polynomial path runs.
    x = jnp.asarray([-0.0, 0.0, 1.0], dtype)
    s, c = jax.jit(nm.sincos)(x)
    assert np.signbit(np.asarray(s[0])) and not np.signbit(np.asarray(s[1]))
    np.testing.assert_array_equal(np.asarray(c[:2]), [1.0, 1.0])


def test_integer_arguments_differentiate():
    # An integer argument has a float0 tangent; the functions promote before their JVPs.
    np.testing.assert_allclose(jax.grad(lambda x: nm.atan2(1, x))(2.0), -0.2, rtol=1e-6)
    np.testing.assert_allclose(jax.grad(lambda y: nm.atan2(y, 2))(1.0), 0.4, rtol=1e-6)
    np.testing.assert_allclose(nm.sincos(3)[0], np.sin(3.0), rtol=1e-6)


def test_sincos_vmap_and_grad(dtype):
    x = jnp.asarray(np.linspace(-7, 7, 31), dtype)
    # Under vmap both paths run (the cond becomes a select); XLA may contract the
    # polynomial into FMAs differently there, so allow an ulp.
    s, c = jax.vmap(nm.sincos)(x)
    s0, c0 = nm.sincos(x)
    ulp = np.finfo(dtype).eps
    np.testing.assert_allclose(s, s0, rtol=0, atol=ulp)
    np.testing.assert_allclose(c, c0, rtol=0, atol=ulp)
    ds = jax.vmap(jax.grad(nm.sin))(x)
    dc = jax.vmap(jax.grad(nm.cos))(x)
    d2s = jax.vmap(jax.grad(jax.grad(nm.sin)))(x)
    rtol = 1e-6 if dtype == np.float32 else 1e-14
    np.testing.assert_allclose(ds, np.cos(np.asarray(x)), rtol=rtol, atol=rtol)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(x)), rtol=rtol, atol=rtol)
    np.testing.assert_allclose(d2s, -np.sin(np.asarray(x)), rtol=rtol, atol=rtol)


def test_other_dtypes_use_jnp():
    x = jnp.asarray([0.1, 1.0, 3.0], jnp.float16)
    s, c = nm.sincos(x)
    assert s.dtype == jnp.float16
    np.testing.assert_array_equal(np.asarray(s), np.asarray(jnp.sin(x)))
    np.testing.assert_array_equal(np.asarray(nm.atan2(x, x)), np.asarray(jnp.arctan2(x, x)))


def test_atan2_accuracy(dtype):
    rng = np.random.default_rng(1)
    n = 100_000
    lim = 30 if dtype == np.float32 else 200
    y = (rng.standard_normal(n) * np.exp(rng.uniform(-lim, lim, n))).astype(dtype)
    x = (rng.standard_normal(n) * np.exp(rng.uniform(-lim, lim, n))).astype(dtype)
    a = jax.jit(nm.atan2)(jnp.asarray(y), jnp.asarray(x))
    assert a.dtype == dtype
    assert _ulp_error_rel(a, np.arctan2(y.astype(LD), x.astype(LD)), dtype) <= 2.0


def test_atan2_special_values(dtype):
    v = np.array([0.0, -0.0, 1.0, -1.0, 1e-30, -3e20, np.inf, -np.inf, np.nan], dtype)
    Y, X = (g.ravel() for g in np.meshgrid(v, v))
    got = np.asarray(nm.atan2(jnp.asarray(Y), jnp.asarray(X)))
    ref = np.arctan2(Y, X)
    both_nan = np.isnan(got) & np.isnan(ref)
    close = np.abs(got.astype(LD) - ref) <= 2 * np.finfo(dtype).eps * np.abs(ref.astype(LD))
    assert np.all(both_nan | (close & (np.signbit(got) == np.signbit(ref)))), (Y, X, got, ref)


def test_atan2_broadcasts_and_differentiates(dtype):
    y = jnp.asarray(np.linspace(-2, 2, 5), dtype)[:, None]
    x = jnp.asarray([-1.5, 0.5, 3.0], dtype)
    a = nm.atan2(y, x)
    assert a.shape == (5, 3)
    ref = np.arctan2(np.asarray(y), np.asarray(x))
    np.testing.assert_allclose(a, ref, rtol=4 * np.finfo(dtype).eps)
    gy, gx = jax.grad(lambda y, x: nm.atan2(y, x).sum(), argnums=(0, 1))(y, x)
    ry, rx = jax.grad(lambda y, x: jnp.arctan2(y, x).sum(), argnums=(0, 1))(y, x)
    rtol = 1e-6 if dtype == np.float32 else 1e-14
    np.testing.assert_allclose(gy, ry, rtol=rtol)
    np.testing.assert_allclose(gx, rx, rtol=rtol)
    jac = jax.jacfwd(nm.atan2, argnums=(0, 1))(y[:, 0], jnp.ones(5, dtype))
    rjac = jax.jacfwd(jnp.arctan2, argnums=(0, 1))(y[:, 0], jnp.ones(5, dtype))
    np.testing.assert_allclose(jac[0], rjac[0], rtol=rtol)
    np.testing.assert_allclose(jac[1], rjac[1], rtol=rtol)


def test_coefficients_come_from_the_fitting_script():
    spec = importlib.util.spec_from_file_location("fit", ROOT / "tools" / "fit_polynomials.py")
    fit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fit)
    for dtype, fits in fit.fit_all().items():
        for name, (coef, err) in fits.items():
            assert err < 0.5, (dtype, name, err)
            assert nm._POLY[np.dtype(dtype)][name] == coef, (dtype, name)


def test_reduction_constants_sum_to_half_pi():
    for dtype, pieces in nm._HALF_PI_PIECES.items():
        bits = nm._REDUCTION_BITS[dtype][1]
        for p in pieces[:-1]:
            mantissa, _ = np.frexp(p)
            # A short mantissa, so that k * p is exact for the k the fast path allows.
            assert float(mantissa * 2**bits).is_integer(), (dtype, p)
        total = sum(nm.Fraction(p) for p in pieces)
        assert abs(float(total - nm._HALF_PI)) < 2.0 ** -(2 * np.finfo(dtype).nmant)
