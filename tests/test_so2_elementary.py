"""SO(2) (so2_*) and the elementary rotations rx, ry, rz (the notes' R1, R2, R3)."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot

from .helpers import (
    N_REF,
    assert_angles_close,
    assert_close,
    assert_rotation_matrices,
    rounded,
    tol,
)


def _angles(seed=30):
    special = [0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 2, 1e-9, -1e-9, np.pi - 1e-9, 2 * np.pi]
    a = np.random.default_rng(seed).uniform(-2 * np.pi, 2 * np.pi, size=N_REF - len(special))
    return np.concatenate([special, a])


# --------------------------------------------------------------------------------------
# SO(2)
# --------------------------------------------------------------------------------------


def test_so2_matrix_formula_and_orthogonality(dtype):
    a = _angles().astype(dtype)
    R = jaxrot.so2_matrix(a)
    assert R.dtype == dtype and R.shape == (len(a), 2, 2)
    c, s = np.cos(rounded(a, dtype)), np.sin(rounded(a, dtype))
    expected = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    assert_close(R, expected, tol(dtype), "R_alpha")
    assert_rotation_matrices(R, 10 * tol(dtype), "so2_matrix")
    assert bool(jnp.all(jaxrot.is_rotation(R)))


def test_so2_inverse_is_transpose_is_negative_angle(dtype):
    a = _angles(31).astype(dtype)
    R = jaxrot.so2_matrix(a)
    Rt = jnp.swapaxes(R, -1, -2)
    assert_close(Rt, jaxrot.so2_matrix(-a), tol(dtype), "R_alphaᵀ = R_-alpha")
    assert_close(np.linalg.inv(np.asarray(R, np.float64)), Rt, 10 * tol(dtype), "R⁻¹ = Rᵀ")


def test_so2_r90_example():
    R = jaxrot.so2_matrix(np.pi / 2)
    assert_close(R, np.array([[0.0, -1.0], [1.0, 0.0]]), 1e-14, "R_90")
    assert_close(R @ jnp.array([1.0, 0.0]), np.array([0.0, 1.0]), 1e-14, "e1 -> e2")
    assert_close(R @ jnp.array([0.0, 1.0]), np.array([-1.0, 0.0]), 1e-14, "e2 -> -e1")


def test_so2_composition_adds_angles():
    a, b = _angles(32), _angles(33)
    assert_close(
        jaxrot.so2_matrix(a) @ jaxrot.so2_matrix(b), jaxrot.so2_matrix(a + b), 1e-13, "R_a R_b"
    )


def test_so2_angle(dtype):
    a = np.random.default_rng(34).uniform(-np.pi, np.pi, N_REF)
    a[:6] = [0.0, np.pi, np.pi / 2, -np.pi / 2, 1e-9, -(np.pi - 1e-9)]
    a = a.astype(dtype)
    got = jaxrot.so2_angle(jaxrot.so2_matrix(a))
    assert got.dtype == dtype and got.shape == a.shape
    # (float32 rounds pi up, past pi: compare modulo 2 pi.)
    assert_angles_close(got, rounded(a, dtype), 10 * tol(dtype), "so2_angle(so2_matrix(a))")
    half_turn = np.array([[-1.0, 0.0], [0.0, -1.0]])
    assert float(jaxrot.so2_angle(half_turn)) == np.pi
    wide = np.random.default_rng(35).uniform(-20, 20, N_REF)
    got = np.asarray(jaxrot.so2_angle(jaxrot.so2_matrix(wide)))
    assert np.all((got > -np.pi) & (got <= np.pi))
    assert_close(np.cos(got - wide), np.ones_like(wide), 1e-12, "wrapped angle")


def test_so2_angle_half_turn_signed_zero():
    """The half-turn maps to +pi, inside (-pi, pi], however its zeros are signed."""
    got = float(jaxrot.so2_angle(-np.eye(2)))  # R[1, 0] = -0.0
    assert got == np.pi, f"so2_angle(-I) = {got!r}: must be +pi (range (-pi, pi]), not -pi"


def test_so2_angle_derivative_is_continuous_through_the_wrap(dtype):
    """d/da so2_angle(so2_matrix(a)) = 1 for every a, at +-pi, their neighbouring floats
    and far around the circle (the wrap to (-pi, pi] shifts the value, not the slope);
    the second derivative is 0. With respect to the matrix the gradient at the
    half-turn is the same however its zeros are signed."""
    import jax

    pi = dtype(np.pi)
    near = [pi, -pi, dtype(-np.pi + 1e-12), dtype(np.pi - 1e-12)]
    for p in (pi, -pi):
        near += [np.nextafter(p, dtype(0)), np.nextafter(p, 2 * p)]
    a = np.concatenate([near, np.random.default_rng(37).uniform(-20, 20, 200)]).astype(dtype)

    def f(t):
        return jaxrot.so2_angle(jaxrot.so2_matrix(t))

    g, h = jax.jit(jax.vmap(lambda t: (jax.grad(f)(t), jax.grad(jax.grad(f))(t))))(a)
    assert g.dtype == dtype
    # 1 up to the rounding of cos^2 + sin^2 (before the fix, 0 at -pi).
    err = np.abs(np.asarray(g) - 1.0)
    assert np.all(err <= 4 * np.finfo(dtype).eps), a[err > 4 * np.finfo(dtype).eps]
    assert np.all(np.abs(np.asarray(h)) <= 10 * tol(dtype))
    for zero in (0.0, -0.0):
        R = np.array([[-1.0, -zero], [zero, -1.0]], dtype)
        assert_close(jax.grad(jaxrot.so2_angle)(R), [[0.0, 0.0], [-1.0, 0.0]], 0.0)


def test_so2_to_complex_half_precision():
    """float16 and bfloat16 matrices give complex64 (no half-precision complex type)."""
    a = np.linspace(-np.pi, np.pi, 17)
    for half in (jnp.float16, jnp.bfloat16):
        R = jaxrot.so2_matrix(jnp.asarray(a, half))
        z = jaxrot.so2_to_complex(R)
        assert z.dtype == jnp.complex64 and z.shape == a.shape
        expected = np.asarray(R[..., 0, 0], np.float32) + 1j * np.asarray(R[..., 1, 0], np.float32)
        assert np.array_equal(np.asarray(z), expected)


def test_so2_reflection(dtype):
    a = _angles(36).astype(dtype)
    T = jaxrot.so2_reflection(a)
    assert T.dtype == dtype
    c, s = np.cos(rounded(a, dtype)), np.sin(rounded(a, dtype))
    expected = np.stack([np.stack([c, s], -1), np.stack([s, -c], -1)], -2)
    assert_close(T, expected, tol(dtype), "T_alpha")
    Tt = jnp.swapaxes(T, -1, -2)
    eye = np.broadcast_to(np.eye(2), T.shape)
    assert_close(Tt @ T, eye, 10 * tol(dtype), "T_alphaᵀ T_alpha = I")
    assert_close(
        np.linalg.det(np.asarray(T, np.float64)),
        -np.ones(len(a)),
        10 * tol(dtype),
        "det T_alpha = -1",
    )
    assert bool(jnp.all(jaxrot.is_orthogonal(T)))
    assert not bool(jnp.any(jaxrot.is_rotation(T)))
    assert_close(T @ T, eye, 10 * tol(dtype), "T_alpha² = I")


def test_so2_complex_multiplication(dtype):
    """(a + ib)(c + id) <-> (aI + S_b) [c, d]."""
    cdtype = np.complex64 if dtype == np.float32 else np.complex128
    rng = np.random.default_rng(37)
    x = (rng.normal(size=N_REF) + 1j * rng.normal(size=N_REF)).astype(cdtype)
    y = (rng.normal(size=N_REF) + 1j * rng.normal(size=N_REF)).astype(cdtype)
    M = jaxrot.so2_from_complex(x)
    assert M.dtype == dtype and M.shape == (N_REF, 2, 2)
    a, b = x.real.astype(np.float64), x.imag.astype(np.float64)
    expected = np.stack([np.stack([a, -b], -1), np.stack([b, a], -1)], -2)
    assert_close(M, expected, 0.0, "aI + S_b")
    cd = np.stack([y.real, y.imag], -1).astype(dtype)
    prod = x.astype(np.complex128) * y.astype(np.complex128)
    assert_close(
        M @ cd[..., None],
        np.stack([prod.real, prod.imag], -1)[..., None],
        10 * tol(dtype),
        "complex product",
    )
    z = jaxrot.so2_to_complex(M)
    assert z.dtype == cdtype
    assert_close(np.abs(np.asarray(z) - x), np.zeros(N_REF), 0.0, "so2_to_complex inverts")
    # A unit complex number is the rotation by its argument.
    t = rng.uniform(-np.pi, np.pi, N_REF)
    assert_close(jaxrot.so2_from_complex(np.exp(1j * t)), jaxrot.so2_matrix(t), 1e-14, "e^(it)")
    assert_close(
        np.abs(np.asarray(jaxrot.so2_to_complex(jaxrot.so2_matrix(t))) - np.exp(1j * t)),
        np.zeros(N_REF),
        1e-14,
        "so2_to_complex(R_t) = e^(it)",
    )


def test_so2_from_real_input():
    assert_close(jaxrot.so2_from_complex(2.0), 2.0 * np.eye(2), 0.0, "real z")


# --------------------------------------------------------------------------------------
# Elementary rotations
# --------------------------------------------------------------------------------------


def _notes_r1(w):
    c, s, o, z = np.cos(w), np.sin(w), np.ones_like(w), np.zeros_like(w)
    return np.stack([np.stack(r, -1) for r in [[o, z, z], [z, c, -s], [z, s, c]]], -2)


def _notes_r2(p):
    c, s, o, z = np.cos(p), np.sin(p), np.ones_like(p), np.zeros_like(p)
    return np.stack([np.stack(r, -1) for r in [[c, z, s], [z, o, z], [-s, z, c]]], -2)


def _notes_r3(k):
    c, s, o, z = np.cos(k), np.sin(k), np.ones_like(k), np.zeros_like(k)
    return np.stack([np.stack(r, -1) for r in [[c, -s, z], [s, c, z], [z, z, o]]], -2)


ELEMENTARY = [("x", jaxrot.rx, _notes_r1), ("y", jaxrot.ry, _notes_r2), ("z", jaxrot.rz, _notes_r3)]


@pytest.mark.parametrize("axis,fn,notes", ELEMENTARY, ids=["rx", "ry", "rz"])
def test_elementary_matches_notes_and_scipy(dtype, axis, fn, notes):
    a = _angles(38).astype(dtype)
    R = fn(a)
    assert R.dtype == dtype and R.shape == (len(a), 3, 3)
    a64 = rounded(a, dtype)
    assert_close(R, notes(a64), tol(dtype), f"r{axis} vs notes")
    assert_close(
        R, Rotation.from_euler(axis, a64[:, None]).as_matrix(), tol(dtype), f"r{axis} vs SciPy"
    )
    assert_rotation_matrices(R, 10 * tol(dtype), f"r{axis}")
    # Transposed = inverse = negative angle.
    assert_close(jnp.swapaxes(R, -1, -2), fn(-a), tol(dtype), f"r{axis}ᵀ(a) = r{axis}(-a)")
    # The rotation axis is fixed.
    e = np.eye(3)["xyz".index(axis)]
    assert_close(R @ e, np.broadcast_to(e, (len(a), 3)), tol(dtype), f"r{axis} fixes its axis")


@pytest.mark.parametrize("fn", [jaxrot.rx, jaxrot.ry, jaxrot.rz], ids=["rx", "ry", "rz"])
def test_elementary_degrees(fn):
    deg = np.rad2deg(_angles(40))
    deg[:6] = [0.0, 30.0, 90.0, -45.0, 180.0, 720.5]
    assert_close(fn(deg, degrees=True), fn(np.deg2rad(deg)), 1e-14, "degrees=True")


def test_elementary_rotation_direction():
    """Counter-clockwise (mathematically positive) about each axis: x->y, y->z, z->x."""
    e = np.eye(3)
    assert_close(jaxrot.rz(np.pi / 2) @ e[0], e[1], 1e-14, "rz: x -> y")
    assert_close(jaxrot.rx(np.pi / 2) @ e[1], e[2], 1e-14, "rx: y -> z")
    assert_close(jaxrot.ry(np.pi / 2) @ e[2], e[0], 1e-14, "ry: z -> x")


def test_rz_is_so2_block():
    """R3(kappa): the z coordinate does not change, the xy plane turns by R_kappa."""
    k = _angles(39)
    R = np.asarray(jaxrot.rz(k))
    assert_close(R[:, :2, :2], jaxrot.so2_matrix(k), 1e-14, "xy block")
    assert_close(R[:, 2, :], np.broadcast_to([0.0, 0.0, 1.0], (len(k), 3)), 0.0, "z row")
    assert_close(R[:, :, 2], np.broadcast_to([0.0, 0.0, 1.0], (len(k), 3)), 0.0, "z column")


def test_elementary_int_input_promotes():
    R = jaxrot.rx(1)
    assert R.dtype == jnp.result_type(float)
    assert_close(R, _notes_r1(np.array(1.0)), 1e-14, "int angle")


def test_so2_degrees_option():
    """so2_matrix/so2_reflection(a, degrees=True) == f(a * pi / 180); so2_angle(R,
    degrees=True) == so2_angle(R) * 180 / pi, in (-180, 180]."""
    a = np.array([-179.0, -90.0, 0.0, 30.0, 90.0, 180.0])
    for fn in (jaxrot.so2_matrix, jaxrot.so2_reflection):
        assert_close(fn(a, degrees=True), fn(np.deg2rad(a)), 1e-15, fn.__name__)
    R = jaxrot.so2_matrix(a, degrees=True)
    assert_close(jaxrot.so2_angle(R, degrees=True), a, 1e-12, "round trip in degrees")
    assert_close(
        jaxrot.so2_angle(R, degrees=True), np.rad2deg(np.asarray(jaxrot.so2_angle(R))), 1e-12
    )
