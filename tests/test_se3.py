"""`se3_exp` and `se3_log` (src/jaxrot/_lie/_se3.py): the identities of their docstrings,
agreement with the matrix exponential of the twist (scipy.linalg.expm) and with SciPy's
RigidTransform exponential coordinates, the round trip to 1e-14 in float64, finite
jacfwd/jacrev at 0, 1e-8, pi - 1e-6 and pi (float32 and float64), batches, jit, vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import RigidTransform as SciPyRigidTransform

import jaxrot

from .helpers import BATCH_SHAPES, assert_close, fast_jit


def _tangents(seed=0, n=400):
    """(rho, phi): random directions, angles spread over (0, pi - 1e-9] plus small and
    near-pi angles, translations of scale 0.01 to 100."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    special = [1e-12, 1e-8, 1e-4, 1e-2, 1.0, 2.0, 3.0, np.pi - 1e-6, np.pi - 1e-9]
    angles = np.concatenate([special, rng.uniform(1e-3, np.pi - 1e-9, n - len(special))])
    rho = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-2, 2, size=(n, 1))
    return np.concatenate([rho, angles[:, None] * u], -1)


def _twist(xi):
    """The 4x4 twist matrix [[S_phi, rho], [0, 0]] (NumPy)."""
    rho, phi = xi[:3], xi[3:]
    m = np.zeros((4, 4))
    m[:3, :3] = [[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]]
    m[:3, 3] = rho
    return m


def test_identities_round_trip_and_references():
    xi = _tangents()

    @fast_jit
    def run(xi):
        T = jaxrot.se3_exp(xi)
        log = jaxrot.se3_log(T)
        return {
            "T": T,
            "log": log,
            "exp_log": jaxrot.se3_exp(log),
            "R": jaxrot.rotvec_to_matrix(xi[:, 3:]),
            "V_rho": jnp.einsum("nij,nj->ni", jaxrot.so3_left_jacobian(xi[:, 3:]), xi[:, :3]),
            "rotvec": jaxrot.matrix_to_rotvec(T[:, :3, :3]),
            "zero": jaxrot.se3_exp(jnp.zeros(6)),
            "pure_t": jaxrot.se3_exp(jnp.concatenate([xi[:, :3], jnp.zeros_like(xi[:, :3])], -1)),
        }

    out = jax.device_get(run(jnp.asarray(xi)))
    T = out["T"]
    assert_close(T[:, :3, :3], out["R"], 0.0, "rotation block == rotvec_to_matrix(phi)")
    scale = np.maximum(1.0, np.linalg.norm(xi[:, :3], axis=-1, keepdims=True))
    assert_close(T[:, :3, 3] / scale, out["V_rho"] / scale, 1e-14, "t == J_l(phi) rho")
    assert_close(T[:, 3, :], np.tile([0.0, 0, 0, 1], (len(xi), 1)), 0.0, "last row")
    assert_close(out["zero"], np.eye(4), 0.0, "se3_exp(0) == I")
    assert_close(out["pure_t"][:, :3, 3], xi[:, :3], 0.0, "pure translation: t == rho")
    # The round trip, relative to |xi|, for angles in (0, pi - 1e-9].
    rel = np.linalg.norm(out["log"] - xi, axis=-1) / np.linalg.norm(xi, axis=-1)
    assert rel.max() <= 1e-14, f"log(exp(xi)) relative error {rel.max():.2e} at {rel.argmax()}"
    assert_close(out["log"][:, 3:], out["rotvec"], 0.0, "log's phi == matrix_to_rotvec(R)")
    assert_close(out["exp_log"] / scale[..., None], T / scale[..., None], 1e-14, "exp(log(T))")
    # References: the matrix exponential of the twist, and SciPy's exponential coordinates
    # (rotation vector first).
    expm = np.stack([scipy.linalg.expm(_twist(x)) for x in xi[::8]])
    assert_close(T[::8] / scale[::8, None], expm / scale[::8, None], 1e-12, "vs expm")
    sp = SciPyRigidTransform.from_exp_coords(np.concatenate([xi[:, 3:], xi[:, :3]], -1))
    assert_close(T / scale[..., None], sp.as_matrix() / scale[..., None], 1e-12, "vs SciPy exp")
    sp_log = SciPyRigidTransform.from_matrix(T).as_exp_coords()
    assert_close(out["log"] / scale, np.roll(sp_log, 3, -1) / scale, 1e-10, "vs SciPy log")


POINTS = (0.0, 1e-8, np.pi - 1e-6, np.pi)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_jacobians_finite_at_special_angles(dtype):
    rng = np.random.default_rng(1)
    u = np.array([0.48, -0.6, 0.64])
    xi = np.stack([np.concatenate([rng.normal(size=3), a * u]) for a in POINTS]).astype(dtype)
    T = np.asarray(jaxrot.se3_exp(xi.astype(np.float64))).astype(dtype)

    @fast_jit
    def run(xi, T):
        def per_point(f, x):
            return jax.vmap(jax.jacfwd(f))(x), jax.vmap(jax.jacrev(f))(x)

        return {
            "exp": per_point(jaxrot.se3_exp, xi),
            "log": per_point(jaxrot.se3_log, T),
            "round": (jax.vmap(jax.jacfwd(lambda x: jaxrot.se3_log(jaxrot.se3_exp(x))))(xi),) * 2,
        }

    out = jax.device_get(run(jnp.asarray(xi), jnp.asarray(T)))
    tol = 1e-10 if dtype == np.float64 else 5e-3
    for name, (fwd, rev) in out.items():
        assert fwd.dtype == dtype, name
        assert np.all(np.isfinite(fwd)) and np.all(np.isfinite(rev)), f"{name}: not finite"
        assert_close(fwd, rev, tol * max(1.0, np.abs(fwd).max()), f"{name}: jacfwd == jacrev")
    # At the identity: d exp / d rho_i is the translation generator, d exp / d phi_i the
    # rotation generator S_{e_i}; the round trip's Jacobian is I below pi.
    J = out["exp"][0][0]  # (4, 4, 6)
    gen = np.zeros((4, 4, 6))
    gen[:3, 3, :3] = np.eye(3)
    for i in range(3):
        e = np.eye(3)[i]
        gen[:3, :3, 3 + i] = np.cross(e, np.eye(3), axisb=0).T
    rho = xi[0, :3].astype(np.float64)
    # d t / d phi at phi = 0 is S_phi-derivative of J_l(phi) rho: (1/2) e_i x rho.
    for i in range(3):
        gen[:3, 3, 3 + i] = 0.5 * np.cross(np.eye(3)[i], rho)
    assert_close(J, gen, 10 * tol, "d exp at 0")
    for k in range(3):  # 0, 1e-8 and pi - 1e-6
        eye = np.eye(6)
        round_tol = 1e-6 if dtype == np.float64 else 0.05
        if k == 2 and dtype == np.float32:
            continue  # pi - 1e-6 is pi in float32
        assert_close(out["round"][0][k], eye, round_tol, f"d log(exp) == I at point {k}")


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_second_derivatives_finite_at_special_angles(dtype):
    """Hessians of se3_exp and se3_log (a fixed weighting of their entries), and of
    RigidTransform's exp coordinates, at angles 0, 1e-8, pi - 1e-6 and pi: finite, and
    symmetric; in float64 they agree with central differences of the gradient."""
    rng = np.random.default_rng(5)
    u = np.array([0.48, -0.6, 0.64])
    xi = np.stack([np.concatenate([rng.normal(size=3), a * u]) for a in POINTS])
    T = np.asarray(jaxrot.se3_exp(xi))
    w4, w6 = rng.normal(size=(4, 4)), rng.normal(size=6)

    def f_exp(x):
        return jnp.sum(w4.astype(x.dtype) * jaxrot.se3_exp(x))

    def f_log(m):
        return jnp.sum(w6.astype(m.dtype) * jaxrot.se3_log(m.reshape(4, 4)))

    def f_obj(x):
        c = jaxrot.RigidTransform.from_exp_coords(x).as_matrix()
        return jnp.sum(w4.astype(x.dtype) * c)

    out = jax.device_get(
        fast_jit(
            lambda xi, T: {
                "exp": jax.vmap(jax.hessian(f_exp))(xi),
                "log": jax.vmap(jax.hessian(f_log))(T.reshape(-1, 16)),
                "object": jax.vmap(jax.hessian(f_obj))(xi),
            }
        )(jnp.asarray(xi, dtype), jnp.asarray(T, dtype))
    )
    for name, H in out.items():
        assert H.dtype == dtype, name
        assert np.all(np.isfinite(H)), f"{name}: Hessian not finite"
        scale = max(1.0, np.abs(H).max())
        tol = 1e-9 if dtype == np.float64 else 1e-3
        assert_close(H, np.swapaxes(H, -1, -2), tol * scale, f"{name}: Hessian symmetric")
    if dtype == np.float64:
        g = jax.jit(jax.vmap(jax.grad(f_exp)))
        h = 1e-6
        fd = np.stack([(g(xi + h * e) - g(xi - h * e)) / (2 * h) for e in np.eye(6)], axis=-1)
        # exp is smooth at every angle, pi included.
        assert_close(out["exp"], fd, 1e-6, "exp: Hessian == differences of the gradient")


def test_batches_jit_vmap_and_float32():
    rng = np.random.default_rng(2)
    for shape in BATCH_SHAPES:  # traced only: the shapes are known without compiling
        xi = jax.ShapeDtypeStruct(shape + (6,), np.float64)
        assert jax.eval_shape(jaxrot.se3_exp, xi).shape == shape + (4, 4)
        T = jax.ShapeDtypeStruct(shape + (4, 4), np.float64)
        assert jax.eval_shape(jaxrot.se3_log, T).shape == shape + (6,)
    xi = rng.uniform(-1.5, 1.5, size=(5, 6))

    @fast_jit
    def run(xi, xi32):
        return {
            "batched": jaxrot.se3_exp(xi),
            "vmapped": jax.vmap(jaxrot.se3_exp)(xi),
            "log_batched": jaxrot.se3_log(jaxrot.se3_exp(xi)),
            "log_vmapped": jax.vmap(lambda x: jaxrot.se3_log(jaxrot.se3_exp(x)))(xi),
            "f32": jaxrot.se3_exp(xi32),
            "f32_log": jaxrot.se3_log(jaxrot.se3_exp(xi32)),
            "nan": jaxrot.se3_exp(jnp.full(6, jnp.nan)),
            "nan_log": jaxrot.se3_log(jnp.full((4, 4), jnp.nan)),
        }

    out = jax.device_get(run(jnp.asarray(xi), jnp.asarray(xi, jnp.float32)))
    assert_close(out["vmapped"], out["batched"], 1e-15, "vmap")
    assert_close(out["log_vmapped"], out["log_batched"], 1e-14, "vmap log")
    assert out["f32"].dtype == np.float32 and out["f32_log"].dtype == np.float32
    assert_close(out["f32"], out["batched"], 1e-5, "float32 exp")
    assert_close(out["f32_log"], xi, 1e-5, "float32 round trip")
    assert np.all(np.isnan(out["nan"][:3])), "NaN tangent: NaN transform"
    assert np.all(np.isnan(out["nan_log"])), "NaN transform: NaN tangent"


def test_shape_errors():
    with pytest.raises(
        ValueError, match=r"se3_exp: argument `tangent` must have shape \(\.\.\., 6\), got \(3,\)"
    ):
        jaxrot.se3_exp(np.zeros(3))
    with pytest.raises(
        ValueError, match=r"se3_log: argument `T` must have shape \(\.\.\., 4, 4\), got \(3, 3\)"
    ):
        jaxrot.se3_log(np.eye(3))
