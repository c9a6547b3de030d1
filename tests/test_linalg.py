"""skew, vee, dyadic, is_orthogonal, is_rotation, project_to_rotation."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

from .helpers import (
    N_REF,
    assert_close,
    assert_rotation_matrices,
    random_unit_vectors,
    random_vectors,
    rounded,
    sample_matrices,
    tol,
)


def _notes_skew(x):
    """The notes' S_x written out by hand."""
    X, Y, Z = x[..., 0], x[..., 1], x[..., 2]
    o = np.zeros_like(X)
    return np.stack(
        [np.stack([o, -Z, Y], -1), np.stack([Z, o, -X], -1), np.stack([-Y, X, o], -1)], -2
    )


def test_skew_matches_notes_matrix(dtype):
    x = random_vectors(seed=10).astype(dtype)
    S = jaxrot.skew(x)
    assert S.dtype == dtype and S.shape == (len(x), 3, 3)
    assert_close(S, _notes_skew(rounded(x, dtype)), tol(dtype), "skew")


def test_skew_is_cross_product(dtype):
    x = random_vectors(seed=11).astype(dtype)
    u = random_vectors(seed=12).astype(dtype)
    cross = np.cross(rounded(x, dtype), rounded(u, dtype))
    Sx, Su = jaxrot.skew(x), jaxrot.skew(u)
    t = 10 * tol(dtype)
    assert_close(Sx @ u[..., None], cross[..., None], t, "S_x u = x × u")
    assert_close(-(Su @ x[..., None]), cross[..., None], t, "x × u = -S_u x")
    assert_close(jnp.swapaxes(Su, -1, -2) @ x[..., None], cross[..., None], t, "x × u = S_uᵀ x")
    # u × x = -x × u
    assert_close(Su @ x[..., None], -cross[..., None], t, "u × x = -(x × u)")


def test_vee_inverts_skew(dtype):
    x = random_vectors(seed=13).astype(dtype)
    assert_close(jaxrot.vee(jaxrot.skew(x)), rounded(x, dtype), tol(dtype), "vee(skew(x))")
    v = jaxrot.vee(jaxrot.skew(x))
    assert v.dtype == dtype


def test_vee_takes_antisymmetric_part():
    M = np.random.default_rng(14).normal(size=(N_REF, 3, 3))
    A = 0.5 * (M - np.swapaxes(M, -1, -2))
    expected = np.stack([A[:, 2, 1], A[:, 0, 2], A[:, 1, 0]], -1)
    assert_close(jaxrot.vee(M), expected, 1e-14, "vee of a general matrix")
    # A symmetric matrix has no antisymmetric part.
    assert_close(jaxrot.vee(M + np.swapaxes(M, -1, -2)), np.zeros((N_REF, 3)), 1e-14, "vee(sym)")


def test_dyadic_outer_product(dtype):
    rng = np.random.default_rng(15)
    for n in (2, 3, 4):
        x = rng.normal(size=(N_REF, n)).astype(dtype)
        u = rng.normal(size=(N_REF, n)).astype(dtype)
        D = jaxrot.dyadic(x, u)
        assert D.dtype == dtype and D.shape == (N_REF, n, n)
        expected = np.einsum("bi,bj->bij", rounded(x, dtype), rounded(u, dtype))
        assert_close(D, expected, 10 * tol(dtype), f"dyadic n={n}")
        assert_close(
            jaxrot.dyadic(x),
            np.einsum("bi,bj->bij", rounded(x, dtype), rounded(x, dtype)),
            10 * tol(dtype),
            "D_x",
        )


def test_dyadic_notes_layout():
    """D = x uᵀ = [[xu, xv, xw], [yu, yv, yw], [zu, zv, zw]]."""
    x, y, z, u, v, w = 2.0, 3.0, 5.0, 7.0, 11.0, 13.0
    D = jaxrot.dyadic(jnp.array([x, y, z]), jnp.array([u, v, w]))
    expected = [[x * u, x * v, x * w], [y * u, y * v, y * w], [z * u, z * v, z * w]]
    assert_close(D, np.array(expected), 0.0, "dyadic layout")


def test_skew_dyadic_properties(dtype):
    """D_xᵀ = D_x, S_xᵀ = -S_x; for |x| = 1: D_x² = D_x, S_x² = D_x - I."""
    x = random_vectors(seed=16, scale=2.0).astype(dtype)
    S, D = jaxrot.skew(x), jaxrot.dyadic(x)
    t = 10 * tol(dtype)
    assert_close(jnp.swapaxes(D, -1, -2), D, 0.0, "D_xᵀ = D_x")
    assert_close(jnp.swapaxes(S, -1, -2), -S, 0.0, "S_xᵀ = -S_x")
    r = random_unit_vectors(seed=17).astype(dtype)
    S, D = jaxrot.skew(r), jaxrot.dyadic(r)
    assert_close(D @ D, D, t, "D_x² = D_x")
    assert_close(S @ S, np64(D) - np.eye(3), t, "S_x² = D_x - I")
    # Non-unit x: S_x² = D_x - |x|² I (the unit case is the identity above).
    S, D = jaxrot.skew(x), jaxrot.dyadic(x)
    n2 = np.sum(rounded(x, dtype) ** 2, -1)[:, None, None]
    assert_close(S @ S, np64(D) - n2 * np.eye(3), 100 * tol(dtype), "S_x² = D_x - |x|² I")


def np64(a):
    return np.asarray(a, dtype=np.float64)


def test_is_orthogonal_and_is_rotation(dtype):
    R = sample_matrices().astype(dtype)
    assert bool(jnp.all(jaxrot.is_orthogonal(R)))
    assert bool(jnp.all(jaxrot.is_rotation(R)))
    reflect = R * np.array([1.0, 1.0, -1.0], dtype)  # flips a column: det -1
    assert bool(jnp.all(jaxrot.is_orthogonal(reflect)))
    assert not bool(jnp.any(jaxrot.is_rotation(reflect)))
    assert not bool(jnp.any(jaxrot.is_orthogonal(2 * R)))
    assert not bool(jnp.any(jaxrot.is_rotation(2 * R)))
    # A perturbation far above the tolerance is rejected, one far below accepted.
    big = 1e-3 if dtype == np.float64 else 1e-2
    small = 1e-13 if dtype == np.float64 else 1e-7
    E = np.zeros((3, 3), dtype)
    E[0, 1] = 1
    assert not bool(jnp.any(jaxrot.is_rotation(R + big * E)))
    assert bool(jnp.all(jaxrot.is_rotation(R + small * E)))
    # The explicit atol overrides the default.
    assert bool(jnp.all(jaxrot.is_rotation(R + big * E, atol=0.1)))
    assert jaxrot.is_rotation(R).shape == (len(R),)
    assert jaxrot.is_rotation(R).dtype == jnp.bool_


def test_is_rotation_other_sizes():
    assert bool(jaxrot.is_rotation(jaxrot.so2_matrix(0.3)))
    assert not bool(jaxrot.is_rotation(jaxrot.so2_reflection(0.3)))
    assert bool(jaxrot.is_orthogonal(jaxrot.so2_reflection(0.3)))
    P = np.eye(4)[[1, 0, 2, 3]]  # odd permutation: det -1
    assert bool(jaxrot.is_orthogonal(P)) and not bool(jaxrot.is_rotation(P))
    P = np.eye(4)[[1, 2, 0, 3]]  # even permutation: a rotation
    assert bool(jaxrot.is_rotation(P))


def test_is_rotation_nan_is_false():
    R = np.full((3, 3), np.nan)
    assert not bool(jaxrot.is_rotation(R))
    assert not bool(jaxrot.is_orthogonal(R))


def _np_project(M):
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    U = U.copy()
    U[..., :, -1] *= d[..., None]
    return U @ Vt


@pytest.mark.parametrize("n", [2, 3, 4])
def test_project_to_rotation(dtype, n):
    rng = np.random.default_rng(18 + n)
    M = rng.normal(size=(N_REF, n, n))  # about half of them have det < 0
    assert np.any(np.linalg.det(M) < 0)
    P = jaxrot.project_to_rotation(M.astype(dtype))
    assert P.dtype == dtype and P.shape == M.shape
    assert_rotation_matrices(P, 100 * tol(dtype), "project_to_rotation")
    assert_close(P, _np_project(rounded(M, dtype)), 1e3 * tol(dtype), "vs NumPy SVD")
    # Optimality: no random rotation is closer in the Frobenius norm.
    dist = np.linalg.norm(np64(P) - M, axis=(-2, -1))
    Q = _np_project(rng.normal(size=(N_REF, n, n)))
    assert np.all(dist <= np.linalg.norm(Q - M, axis=(-2, -1)) + 1e-4)


def test_project_to_rotation_fixes_rotations(dtype):
    R = sample_matrices().astype(dtype)
    assert_close(jaxrot.project_to_rotation(R), rounded(R, dtype), 10 * tol(dtype), "P(R) = R")
    # A slightly perturbed rotation projects back near it.
    noisy = rounded(R, dtype) + 1e-4 * np.random.default_rng(19).normal(size=R.shape)
    P = jaxrot.project_to_rotation(noisy.astype(dtype))
    assert_rotation_matrices(P, 100 * tol(dtype), "P(noisy)")
    assert_close(P, rounded(R, dtype), 1e-3, "P(noisy) near R")


def _with_singular_values(rng, s, det_sign):
    """Random Q1 diag(s) Q2 with the sign of its determinant set to `det_sign`."""
    n = s.shape[-1]
    Q1 = np.linalg.qr(rng.normal(size=s.shape[:-1] + (n, n)))[0]
    Q2 = np.linalg.qr(rng.normal(size=s.shape[:-1] + (n, n)))[0]
    M = np.einsum("...ij,...j,...kj->...ik", Q1, s, Q2)
    flip = np.sign(np.linalg.det(M)) != det_sign
    M[flip, :, 0] *= -1  # a column sign change keeps the singular values
    return M


@pytest.mark.parametrize("n", [2, 3, 4])
def test_project_to_rotation_nan_where_not_unique(dtype, n):
    """NaN exactly where s_{n-1} + sign(det) s_n vanishes; a rotation everywhere else,
    near the boundary included (1e-3 relative above the tolerance)."""
    rng = np.random.default_rng(40 + n)
    k = 300
    scale = 10.0 ** rng.uniform(-15, 15, (k, 1))
    s = np.sort(rng.uniform(0.5, 2.0, (k, n)), axis=-1)[:, ::-1] * scale
    tied = s.copy()
    tied[:, -1] = tied[:, -2]  # reflections whose smallest singular value is shared
    low = s.copy()
    low[:, -2:] = 0.0  # rank n - 2
    zero = np.zeros((1, n, n))
    bad = np.concatenate(
        [_with_singular_values(rng, tied, -1), _with_singular_values(rng, low, 1), zero]
    )
    gap = s.copy()
    gap[:, -1] = s[:, -2] * (1 - 1e-3)  # det < 0 with a simple smallest value
    rank1 = s.copy()
    rank1[:, -1] = 0.0  # rank n - 1: unique
    good = np.concatenate(
        [
            _with_singular_values(rng, gap, -1),
            _with_singular_values(rng, rank1, 1),
            _with_singular_values(rng, tied, 1),  # det > 0: ties do not matter
        ]
    )
    P = jaxrot.project_to_rotation(np.concatenate([bad, good]).astype(dtype))
    Pbad, P = np64(P[: len(bad)]), P[len(bad) :]
    assert np.all(np.isnan(Pbad)), np.flatnonzero(~np.all(np.isnan(Pbad), axis=(-2, -1)))
    assert_rotation_matrices(P, 100 * tol(dtype), "unique nearest rotations")
    assert_close(P, _np_project(rounded(good, dtype)), 1e3 * tol(dtype), "vs NumPy SVD")


def test_project_to_rotation_half_precision():
    rng = np.random.default_rng(47)
    M = rng.normal(size=(50, 3, 3))
    for half in (jnp.float16, jnp.bfloat16):
        Mh = jnp.asarray(M, half)
        P = jaxrot.project_to_rotation(Mh)
        assert P.dtype == half
        ref = _np_project(np.asarray(Mh.astype(jnp.float32), np.float64))
        assert_close(np.asarray(P.astype(jnp.float32)), ref, 8 * float(jnp.finfo(half).eps))
        assert np.all(np.isnan(np.asarray(jaxrot.project_to_rotation(jnp.zeros((3, 3), half)))))


def test_project_to_rotation_derivatives():
    """Forward and reverse mode agree with central differences, at rotations (all
    singular values equal) and at generic matrices (second derivatives: in
    tests/test_second_derivatives.py)."""
    import jax

    rng = np.random.default_rng(48)
    pts = np.concatenate([sample_matrices()[:20], rng.normal(size=(10, 3, 3))])
    pts[0] = np.eye(3)
    C = rng.normal(size=(3, 3))
    E = rng.normal(size=(3, 3))

    def f(M):
        return jnp.sum(C * jaxrot.project_to_rotation(M))

    @jax.jit
    @jax.vmap
    def check(M):
        g = jax.grad(f)(M)
        h = 1e-5
        fd = (f(M + h * E) - f(M - h * E)) / (2 * h)
        return jnp.sum(g * E) - jax.jvp(f, (M,), (E,))[1], jnp.sum(g * E) - fd

    rev_fwd, err = check(jnp.asarray(pts))
    assert np.max(np.abs(np64(rev_fwd))) < 1e-12, "jacrev = jacfwd"
    assert np.max(np.abs(np64(err))) < 1e-8


def test_project_to_rotation_derivative_where_not_unique_is_zero():
    """Where the result is NaN (no unique nearest rotation), the derivative is 0 in both
    modes: no NaN leaks into a gradient taken through a `where` that discards it."""
    import jax

    C = np.arange(9.0).reshape(3, 3)
    Ms = np.stack([np.zeros((3, 3)), np.diag([1.0, 1, -1]), np.outer([1, 2, 3], [0, 1, 0])])
    Ms = jnp.asarray(Ms)

    def f(M):
        P = jaxrot.project_to_rotation(M)
        return jnp.sum(jnp.where(jnp.isnan(P), 0.0, C * P))

    g, gf = jax.jit(jax.vmap(lambda M: (jax.grad(f)(M), jax.jacfwd(f)(M))))(Ms)
    assert np.array_equal(np64(g), np.zeros((3, 3, 3)))
    assert np.array_equal(np64(gf), np.zeros((3, 3, 3)))
