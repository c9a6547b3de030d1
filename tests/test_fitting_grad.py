"""Derivatives of the fits against central finite differences (float64).

`fit_rotation` is differentiated implicitly (optimistix's ImplicitAdjoint); the closed forms
through custom JVPs that stay finite where singular values repeat.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot import fit_rotation, horn, kabsch, umeyama
from jaxrot._fitting._losses import g_squared, rho

jax.config.update("jax_enable_x64", True)


def directional_fd_check(value_and_grad, args, h, rtol, atol, seed=0, n_dirs=2, rows=None):
    """Compare grad . v with (f(x + h v) - f(x - h v)) / 2h for random v, per argument.

    `value_and_grad` returns a scalar and its gradients, or a vector of K values and their
    Jacobians (K leading rows; `rows` picks the ones checked), so that several functions
    share one compiled program."""
    rng = np.random.default_rng(seed)

    def as_rows(value, grads):
        value = np.atleast_1d(np.asarray(value))
        grads = [
            np.asarray(g).reshape((len(value),) + np.shape(x))
            for g, x in zip(grads, args, strict=True)
        ]
        keep = list(range(len(value))) if rows is None else list(rows)
        return value[keep], [g[keep] for g in grads]

    _, grads = as_rows(*value_and_grad(*args))
    for i, (x, g) in enumerate(zip(args, grads, strict=True)):
        assert np.all(np.isfinite(g)), f"argument {i}: non-finite gradient"
        for _ in range(n_dirs):
            v = rng.normal(size=np.shape(x))
            plus = list(args)
            minus = list(args)
            plus[i] = x + h * v
            minus[i] = x - h * v
            f_plus = as_rows(*value_and_grad(*plus))[0]
            f_minus = as_rows(*value_and_grad(*minus))[0]
            fd = (f_plus - f_minus) / (2 * h)
            ad = np.tensordot(g, v, axes=np.ndim(v))
            assert np.all(np.abs(ad - fd) <= atol + rtol * np.abs(fd)), (
                f"argument {i}: AD {ad} vs FD {fd}"
            )


def problem(seed, n=20, outliers=4):
    rng = np.random.default_rng(seed)
    src = rng.normal(size=(n, 3)) * np.array([1.0, 0.7, 0.4])
    rot = Rotation.random(random_state=seed).as_matrix()
    dst = 1.7 * src @ rot.T + 0.3 + 0.05 * rng.normal(size=(n, 3))
    dst[:outliers] += rng.normal(size=(outliers, 3))
    w = rng.uniform(0.5, 1.5, size=n)
    return src, dst, w, rot


def test_closed_form_gradients_match_fd():
    src, dst, w, _ = problem(0)
    rng = np.random.default_rng(1)
    p_mat, p_vec = rng.normal(size=(3, 3)), rng.normal(size=3)

    def f_all(s, d, w):
        """kabsch, horn and umeyama (similarity), each projected to a scalar."""
        f_kabsch = jnp.sum(kabsch(s, d, weights=w) * p_mat)
        f_horn = jnp.sum(jaxrot.quat_to_matrix(horn(s, d, weights=w)) * p_mat)
        r, t, sc = umeyama(s, d, weights=w, with_translation=True, with_scale=True)
        f_umeyama = jnp.sum(r * p_mat) + t @ p_vec + sc
        return jnp.stack([f_kabsch, f_horn, f_umeyama])

    # one compiled program per shape: the values and the Jacobian of all three
    vg = jax.jit(lambda *a: (f_all(*a), jax.jacrev(f_all, argnums=(0, 1, 2))(*a)))
    directional_fd_check(vg, (src, dst, w), h=1e-6, rtol=1e-6, atol=1e-8)

    # Repeated singular values (an isotropic cloud): jnp.linalg.svd's own derivative is
    # NaN here, the rotation is smooth, and so is ours (kabsch and horn).
    iso = np.concatenate([np.eye(3), -np.eye(3)])
    rot = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    iso_dst = iso @ rot.T
    ones = np.ones(6)
    directional_fd_check(vg, (iso, iso_dst, ones), h=1e-6, rtol=1e-6, atol=1e-8, rows=(0, 1))
    naive = jax.grad(lambda d: jnp.sum(jnp.linalg.svd(iso.T @ d)[0] * p_mat))(iso_dst)
    assert not np.all(np.isfinite(np.asarray(naive)))  # the problem we work around


def test_fit_rotation_gradients_match_fd():
    """One compiled function holds two fits (L2 rotation-only; Cauchy with translation and
    scale), so that a single compilation covers both."""
    src, dst, w, rot = problem(2)
    rng = np.random.default_rng(3)
    p_mat, p_vec = rng.normal(size=(2, 3, 3)), rng.normal(size=(2, 3))
    tight = dict(rtol=1e-12, atol=1e-12)

    def f(s, d, w):
        fits = [
            fit_rotation(s, d, weights=w, **tight),
            fit_rotation(
                s,
                d,
                weights=w,
                loss="cauchy",
                loss_scale=0.1,
                with_translation=True,
                with_scale=True,
                **tight,
            ),
        ]
        out = 0.0
        for k, r in enumerate(fits):
            out = out + jnp.sum(r.matrix * p_mat[k]) + r.translation @ p_vec[k] + r.scale
        return out

    vg = jax.jit(jax.value_and_grad(f, argnums=(0, 1, 2)))
    # With outliers the solver resolves the minimum only to ~1e-10 (its step acceptance
    # compares cost values: noise ~1e-10 / h), and the truncation error is ~1e-5 at
    # h = 1e-4 (measured); h = 3e-5 balances the two (measured errors <= 1e-5).
    directional_fd_check(vg, (src, dst, w), h=3e-5, rtol=5e-5, atol=1e-7)

    # zero residual (noise-free, no outliers, no translation or scale, so that both fits
    # are exact): the robust residuals sqrt(2 rho)/r e are smooth at e = 0, so the
    # gradients are finite there, and the solver is precise, so h can be small
    exact = src @ rot.T
    _, grads = vg(src, exact, w)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))
    directional_fd_check(vg, (src, exact, w), h=1e-5, rtol=1e-5, atol=1e-7, n_dirs=1)


def test_robust_residual_weights():
    """g^2 = 2 rho(r)/r^2 for both robust losses, on both sides of the series threshold and
    of Huber's kink, with finite derivatives at 0."""
    x = np.concatenate([[0.0, 1e-12, 1e-7, 5e-6, 7e-6, 1e-3], np.linspace(0.01, 50, 200)])
    xj = jnp.asarray(x)
    cauchy = np.where(x > 0, np.log1p(x) / np.where(x > 0, x, 1.0), 1.0)
    np.testing.assert_allclose(np.asarray(g_squared("cauchy", xj)), cauchy, rtol=1e-14)
    huber = np.where(x > 1, (2 * np.sqrt(x) - 1) / np.where(x > 1, x, 1.0), 1.0)
    np.testing.assert_allclose(np.asarray(g_squared("huber", xj)), huber, rtol=1e-14)
    c = 0.7
    r = np.sqrt(x) * c
    rho_huber = np.where(r <= c, 0.5 * r * r, c * (r - 0.5 * c))
    np.testing.assert_allclose(
        np.asarray(rho("huber", jnp.asarray(r * r), c)), rho_huber, rtol=1e-13, atol=1e-300
    )
    rho_cauchy = 0.5 * c * c * np.log1p(r * r / (c * c))
    np.testing.assert_allclose(
        np.asarray(rho("cauchy", jnp.asarray(r * r), c)), rho_cauchy, rtol=1e-13, atol=1e-300
    )
    for loss, slope0 in (("cauchy", -0.5), ("huber", 0.0)):
        d0 = jax.grad(functools.partial(g_squared, loss))(0.0)
        assert float(d0) == slope0


def test_rms_gradient_with_respect_to_weights():
    """rms is invariant to scaling the weights, so its gradient is orthogonal to them
    (Euler's theorem) for every loss, and it matches finite differences (the issue's
    example: component 0 once differed from them by a factor of 6)."""
    rng = np.random.default_rng(0)
    src = rng.normal(size=(8, 3))
    dst = src[:, [1, 0, 2]] + 0.1 * rng.normal(size=(8, 3))
    tight = dict(rtol=1e-12, atol=1e-12)

    def rms(w):
        fits = [
            fit_rotation(src, dst, weights=w, **tight),
            fit_rotation(src, dst, weights=w, loss="huber", loss_scale=0.1, **tight),
            fit_rotation(src, dst, weights=w, loss="cauchy", loss_scale=0.1, **tight),
        ]
        return jnp.stack([f.rms for f in fits])

    # one compiled program gives both the Jacobian and the values
    jacobian = jax.jit(jax.jacrev(lambda w: (rms(w), rms(w)), has_aux=True))

    def rms_jit(w):
        return jacobian(w)[1]

    zero = rng.uniform(0.3, 2.0, size=8)
    zero[2] = 0.0  # a zero weight: the derivative there is one-sided, and finite
    for w in (np.ones(8), rng.uniform(0.3, 2.0, size=8), zero):
        jac = np.asarray(jacobian(w)[0])  # (loss, weight)
        assert np.all(np.isfinite(jac))
        assert np.all(np.abs(jac @ w) <= 1e-12 * np.abs(jac).sum(-1) + 1e-14), jac @ w
        h = 1e-5
        directions = [np.eye(8)[0], rng.normal(size=8), rng.normal(size=8)]
        if w[2] == 0:
            directions = [v * (np.arange(8) != 2) for v in directions[1:]]
            one_sided = (np.asarray(rms_jit(w + 1e-7 * np.eye(8)[2])) - rms_jit(w)) / 1e-7
            np.testing.assert_allclose(jac[:, 2], one_sided, rtol=1e-5, atol=1e-8)
        for v in directions:
            fd = (np.asarray(rms_jit(w + h * v)) - np.asarray(rms_jit(w - h * v))) / (2 * h)
            np.testing.assert_allclose(jac @ v, fd, rtol=1e-6, atol=1e-9)
