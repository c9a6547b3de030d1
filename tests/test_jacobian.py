"""Jacobian tools: Euler rate matrices and gimbal lock, quaternion and rotation-vector
tangent Jacobians, numerical rank, and the closed-form SO(3) Jacobians.

Every check is batched over a whole grid, to keep the number of compilations small: in
one jitted call per dtype, or, for the loops over the 24 Euler conventions, eagerly
(the conventions share their shapes, so each primitive compiles once).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot
from jaxrot._analysis._jacobian import (
    euler_jacobian,
    euler_rate_matrix,
    gimbal_lock_margin,
    numerical_rank,
    quat_jacobian,
    quat_rate_matrix,
    rotvec_jacobian,
    rotvec_rate_matrix,
    singular_values,
)
from jaxrot._lie._so3 import (
    so3_left_jacobian,
    so3_left_jacobian_inv,
    so3_right_jacobian,
    so3_right_jacobian_inv,
)

from .helpers import (
    EULER_SEQS,
    INVALID_SEQS,
    assert_close,
    fast_jit,
    gimbal_euler,
    is_proper,
    random_euler,
    random_quats,
    random_unit_vectors,
    random_vectors,
    special_quats,
    without_hook,
)

# Its tests share few compiled programs: free them after each (conftest.py).
FREE_PROGRAMS_AFTER_EACH_TEST = True

PUBLIC = (
    "euler_jacobian",
    "euler_rate_matrix",
    "gimbal_lock_margin",
    "numerical_rank",
    "quat_jacobian",
    "quat_rate_matrix",
    "rotvec_jacobian",
    "rotvec_rate_matrix",
    "singular_values",
    "so3_left_jacobian",
    "so3_left_jacobian_inv",
    "so3_right_jacobian",
    "so3_right_jacobian_inv",
)


def test_public_names_exported():
    missing = [n for n in PUBLIC if not hasattr(jaxrot, n)]
    assert not missing, f"not exported from jaxrot: {missing}"


def _lock_mid(seq):
    return (0.0, np.pi) if is_proper(seq) else (np.pi / 2, -np.pi / 2)


def _away_from_lock(seq, n=16, seed=0):
    """Random angles whose middle angle is at least 0.2 rad from the lock."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, size=(n, 3))
    lo, hi = (0.2, np.pi - 0.2) if is_proper(seq) else (-np.pi / 2 + 0.2, np.pi / 2 - 0.2)
    a[:, 1] = rng.uniform(lo, hi, size=n)
    return a


# --------------------------------------------------------------------------------------
# Rank of the Euler parameterisation: 3 away from lock, exactly 2 at lock
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=[np.float32, np.float64], ids=["float32", "float64"])
def euler_ranks(request):
    """Ranks of E and of ∂vec(R)/∂θ for all 24 conventions, away from and at the lock."""
    dtype = request.param
    n_away = 16
    grids = {
        s: np.concatenate([_away_from_lock(s, n=n_away, seed=i), gimbal_euler(s, 0.0, seed=i)])
        for i, s in enumerate(EULER_SEQS)
    }

    # Eagerly: every convention has the same shapes, so after the first one the
    # primitives come from JAX's compilation cache (cheaper than one program for all 24).
    out = {}
    for s, a in grids.items():
        a = jnp.asarray(a, dtype)
        r = np.stack(
            [
                np.asarray(numerical_rank(euler_rate_matrix(a, s))),
                np.asarray(numerical_rank(euler_jacobian(a, s))),
            ]
        )
        out[s] = (r[:, :n_away], r[:, n_away:])
    return out


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_rank_3_away_2_at_lock(euler_ranks, seq):
    away, lock = euler_ranks[seq]
    assert np.all(away == 3), f"{seq}: rank away from lock {away}"
    assert np.all(lock == 2), f"{seq}: rank at lock {lock}"


def test_euler_jacobian_shape_and_vec_order():
    a = jnp.asarray(random_euler("zyx", n=6).reshape(2, 3, 3))
    J = euler_jacobian(a, "zyx")
    assert J.shape == (2, 3, 9, 3)
    # Row-major vec: J[..., 3 i + j, k] = ∂R_ij/∂θ_k, checked against a jvp.
    t = jnp.array([0.3, -0.2, 0.7])
    _, dR = jax.jvp(
        lambda x: jaxrot.euler_to_matrix(x, "zyx"), (a,), (jnp.broadcast_to(t, a.shape),)
    )
    assert_close(J @ t, dR.reshape(2, 3, 9), 1e-12, "J t vs jvp")


# --------------------------------------------------------------------------------------
# Rate matrices against closed forms
# --------------------------------------------------------------------------------------


def _closed_form_rate(angles, seq, frame):
    """Rate matrices of "xyz" and "zxz" written out (R = R_z(c) R_y(b) R_x(a), R_z R_x R_z)."""
    a, b, c = (angles[..., i] for i in range(3))
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    o, z = np.ones_like(a), np.zeros_like(a)
    if seq == "xyz" and frame == "space":
        rows = [[cb * cc, -sc, z], [cb * sc, cc, z], [-sb, z, o]]
    elif seq == "xyz" and frame == "body":
        rows = [[o, z, -sb], [z, ca, sa * cb], [z, -sa, ca * cb]]
    elif seq == "zxz" and frame == "space":
        rows = [[sb * sc, cc, z], [-sb * cc, sc, z], [cb, z, o]]
    elif seq == "zxz" and frame == "body":
        rows = [[z, ca, sa * sb], [z, -sa, ca * sb], [o, z, cb]]
    else:
        raise AssertionError(seq)
    return np.stack([np.stack(r, -1) for r in rows], -2)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_rate_matrix_closed_forms(dtype):
    atol = 1e-12 if dtype == np.float64 else 1e-5
    angles = {s: random_euler(s, n=64, seed=7) for s in ("xyz", "zxz")}
    angles["xyz"][:4, 1] = [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-9, 0.0]
    angles["zxz"][:4, 1] = [0.0, np.pi, 1e-9, np.pi / 2]

    @fast_jit
    def rates(angles):
        return {
            (s, f): euler_rate_matrix(angles[s], s, frame=f)
            for s in ("xyz", "zxz")
            for f in ("space", "body")
        }

    got = rates({k: jnp.asarray(v, dtype) for k, v in angles.items()})
    for (s, f), E in got.items():
        a = angles[s].astype(dtype).astype(np.float64)
        assert E.dtype == dtype
        assert_close(E, _closed_form_rate(a, s, f), atol, f"E {s} {f}")


def test_rate_matrix_defines_angular_velocity():
    """ω = E θ̇ reproduces Ṙ Rᵀ (space) and Rᵀ Ṙ (body) along a path (both cases, both
    kinds of sequence; the rank test covers all 24)."""
    theta_dot = jnp.array([0.4, -1.1, 0.7])

    @fast_jit
    def errors(angles):
        out = []
        for s in ("xyz", "zyx", "yzx", "zxz", "XYZ", "ZYX", "ZXZ", "YXY"):
            R, Rdot = jax.jvp(
                lambda x, s=s: jaxrot.euler_to_matrix(x, s),
                (angles,),
                (jnp.broadcast_to(theta_dot, angles.shape),),
            )
            w_space = jaxrot.vee(Rdot @ jnp.swapaxes(R, -1, -2))
            w_body = jaxrot.vee(jnp.swapaxes(R, -1, -2) @ Rdot)
            Es = euler_rate_matrix(angles, s, frame="space")
            Eb = euler_rate_matrix(angles, s, frame="body")
            out.append(jnp.max(jnp.abs(Es @ theta_dot - w_space)))
            out.append(jnp.max(jnp.abs(Eb @ theta_dot - w_body)))
            # E_body = Rᵀ E_space
            out.append(jnp.max(jnp.abs(jnp.swapaxes(R, -1, -2) @ Es - Eb)))
        return jnp.stack(out)

    err = errors(jnp.asarray(random_euler("xyz", n=32, seed=11)))
    assert float(err.max()) < 1e-12


def test_intrinsic_rate_matrix_is_reversed_extrinsic():
    """Intrinsic "XYZ"(a, b, c) is "zyx"(c, b, a): E has the same columns, reversed."""
    a = random_euler("xyz", n=32, seed=12)
    got = {}
    for s in ("xyz", "zxz", "yzx"):
        for f in ("space", "body"):
            E_in = euler_rate_matrix(a, s.upper(), frame=f)
            E_ex = euler_rate_matrix(a[:, ::-1], s[::-1], frame=f)
            got[s, f] = (E_in, E_ex[..., ::-1])
    for k, (x, y) in got.items():
        assert_close(x, y, 1e-12, f"{k}")


# --------------------------------------------------------------------------------------
# Gimbal-lock margin against the closed forms
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_gimbal_lock_margin_closed_form(dtype):
    atol = 1e-10 if dtype == np.float64 else 2e-6
    angles = {}
    for i, s in enumerate(EULER_SEQS):
        a = random_euler(s, n=48, seed=20 + i)
        a[:4, 1] = _lock_mid(s) + tuple(m + (0.05 if m <= 0 else -0.05) for m in _lock_mid(s))
        angles[s] = a

    # Eagerly, as in `euler_ranks`: the 24 conventions share their shapes.
    for s, a in angles.items():
        a = jnp.asarray(a, dtype)
        m = gimbal_lock_margin(a, s)
        det = np.abs(np.linalg.det(np.asarray(euler_rate_matrix(a, s), np.float64)))
        mid = angles[s].astype(dtype).astype(np.float64)[:, 1]
        if is_proper(s):
            want, want_det = np.sqrt(1 - np.abs(np.cos(mid))), np.abs(np.sin(mid))
        else:
            want, want_det = np.sqrt(1 - np.abs(np.sin(mid))), np.abs(np.cos(mid))
        assert m.dtype == dtype and m.shape == (48,)
        # The closed form itself loses accuracy in the square root right at the lock.
        assert_close(m[2:], want[2:], atol, f"margin {s}")
        assert np.all(np.asarray(m[:2]) < (1e-7 if dtype == np.float64 else 1e-3)), s
        assert_close(det, want_det, 10 * atol, f"|det E| {s}")


def test_gimbal_lock_margin_gradient():
    """d/db √(1 − sin b) = −cos b / (2 √(1 − sin b)) for "xyz", 0 < b < π/2."""
    b = jnp.array([0.1, 0.5, 1.2])
    a = jnp.stack([0.3 * jnp.ones(3), b, -0.7 * jnp.ones(3)], -1)
    g = fast_jit(jax.vmap(jax.grad(lambda x: gimbal_lock_margin(x, "xyz"))))(a)
    want = -np.cos(b) / (2 * np.sqrt(1 - np.sin(b)))
    assert_close(g[:, 1], want, 1e-10, "d margin / db")
    assert_close(g[:, [0, 2]], np.zeros((3, 2)), 1e-10, "d margin / da, dc")


# --------------------------------------------------------------------------------------
# Quaternion and rotation-vector parameterisations: no lock
# --------------------------------------------------------------------------------------


def _quat_grid():
    q = np.concatenate([random_quats(64, seed=30), special_quats()], 0)
    # Non-unit quaternions: tiny, huge, and w = 0 ones scaled.
    scaled = np.concatenate([1e-3 * q[:8], 1e3 * q[8:16], 7.0 * special_quats()[-11:]], 0)
    return q, scaled


def _G_closed(q, frame):
    q0, v = q[..., 0], q[..., 1:]
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    S = np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)
    sign = 1.0 if frame == "space" else -1.0
    blk = q0[..., None, None] * np.eye(3) + sign * S
    return 2.0 * np.concatenate([-v[..., :, None], blk], -1)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_quat_tangent_jacobian_rank_3_everywhere(dtype):
    unit, scaled = _quat_grid()

    @fast_jit
    def go(unit, scaled):
        out = {}
        for name, q in (("unit", unit), ("scaled", scaled)):
            Gs = quat_rate_matrix(q, frame="space")
            Gb = quat_rate_matrix(q, frame="body")
            J = quat_jacobian(q)
            out[name] = (
                Gs,
                Gb,
                jnp.stack([numerical_rank(Gs), numerical_rank(Gb), numerical_rank(J)]),
                singular_values(Gs),
            )
        return out

    got = go(jnp.asarray(unit, dtype), jnp.asarray(scaled, dtype))
    atol = 1e-12 if dtype == np.float64 else 2e-6
    for name, q in (("unit", unit), ("scaled", scaled)):
        Gs, Gb, ranks, sv = got[name]
        q = q.astype(dtype).astype(np.float64)
        nq = np.linalg.norm(q, axis=-1)
        assert np.all(ranks == 3), f"{name}: ranks {ranks}"
        # G(q) = G(q/|q|)/|q|, three equal singular values 2/|q|.
        qh = q / nq[:, None]
        assert_close(Gs * nq[:, None, None], _G_closed(qh, "space"), atol, f"G space {name}")
        assert_close(Gb * nq[:, None, None], _G_closed(qh, "body"), atol, f"G body {name}")
        assert_close(sv * nq[:, None] / 2, np.ones_like(sv), 10 * atol, f"sv {name}")


def _rotvec_grid(max_angle):
    u = random_unit_vectors(24, seed=31)
    axes = np.concatenate([np.eye(3), -np.eye(3), u], 0)
    angles = np.array([0.0, 1e-12, 1e-9, 1e-5, 1e-3, 0.5, 2.0, np.pi - 1e-7, np.pi, 4.0, 5.5])
    angles = np.concatenate([angles, [max_angle]])
    v = (axes[:, None, :] * angles[None, :, None]).reshape(-1, 3)
    return v


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_rotvec_jacobian_rank_3_below_2pi(dtype):
    v = _rotvec_grid(2 * np.pi - 0.05)
    v_2pi = random_unit_vectors(8, seed=32) * 2 * np.pi

    @fast_jit
    def go(v, v_2pi):
        return (
            jnp.stack([numerical_rank(rotvec_rate_matrix(v)), numerical_rank(rotvec_jacobian(v))]),
            numerical_rank(rotvec_rate_matrix(v_2pi), rtol=1e-3),
        )

    ranks, ranks_2pi = go(jnp.asarray(v, dtype), jnp.asarray(v_2pi, dtype))
    assert np.all(ranks == 3), np.asarray(v)[np.nonzero(np.asarray(ranks).min(0) != 3)[0]]
    # At |v| = 2π every direction orthogonal to v is lost: rank 1.
    assert np.all(ranks_2pi == 1), ranks_2pi


# --------------------------------------------------------------------------------------
# numerical_rank and singular_values
# --------------------------------------------------------------------------------------


def test_numerical_rank_and_singular_values_batched():
    rng = np.random.default_rng(40)
    U = np.linalg.qr(rng.normal(size=(2, 3, 5, 5)))[0]
    V = np.linalg.qr(rng.normal(size=(2, 3, 4, 4)))[0]
    s = np.array([3.0, 1.0, 1e-3, 0.0])
    J = U[..., :, :4] * s @ np.swapaxes(V, -1, -2)
    sv = singular_values(J)
    assert sv.shape == (2, 3, 4)
    assert_close(sv, np.broadcast_to(s, (2, 3, 4)), 1e-12, "singular values")
    r = numerical_rank(J)
    assert r.shape == (2, 3) and r.dtype == jnp.int32
    assert np.all(np.asarray(r) == 3)
    assert np.all(np.asarray(numerical_rank(J, rtol=1e-2)) == 2)
    assert np.all(np.asarray(numerical_rank(jnp.zeros((3, 4)))) == 0)
    assert int(numerical_rank(np.eye(3, dtype=np.float32))) == 3


def _tied_matrices(rng, k=12):
    """Square 3×3 matrices with known groups of tied singular values: rotations (one
    group of 3), Q1 diag(2, 1, 1) Q2 and Q1 diag(3, 3, 1) Q2 (a pair), and generic ones.
    Returns the matrices and, per matrix, the group label of each singular value."""
    Q1 = np.linalg.qr(rng.normal(size=(4 * k, 3, 3)))[0]
    Q2 = np.linalg.qr(rng.normal(size=(4 * k, 3, 3)))[0]
    s = np.repeat([[1.0, 1, 1], [2, 1, 1], [3, 3, 1], [3, 2, 1]], k, axis=0)
    labels = np.repeat([[0, 0, 0], [0, 1, 1], [0, 0, 1], [0, 1, 2]], k, axis=0)
    J = np.einsum("bij,bj,bkj->bik", Q1, s, Q2)
    J[0] = np.asarray(jaxrot.rx(0.3))
    return J, labels


def _group_mean(x, labels):
    same = labels[..., :, None] == labels[..., None, :]
    return np.einsum("...ij,...j->...i", same / same.sum(-1, keepdims=True), x)


def test_singular_values_derivative_at_ties():
    """Where singular values tie, each member's derivative is the mean of the group's
    one-sided derivatives (forward and reverse mode alike); simple ones are u_iᵀ dJ v_i.
    rx(0.3) with dJ = e_0 e_1ᵀ: one-sided (0.5, 0, -0.5), returned (0, 0, 0)."""
    rng = np.random.default_rng(41)
    J, labels = _tied_matrices(rng)
    E = rng.normal(size=J.shape)
    E[0] = np.eye(3)[:, [1]] * np.eye(3)[[0], :]  # e_0 e_1ᵀ

    @fast_jit
    @jax.vmap
    def derivatives(J, E):
        fwd = jax.jvp(singular_values, (J,), (E,))[1]
        rev = jnp.einsum("kij,ij->k", jax.jacrev(singular_values)(J), E)
        return fwd, rev

    fwd, rev = derivatives(jnp.asarray(J), jnp.asarray(E))
    h = 1e-7
    sv = functools.partial(np.linalg.svd, compute_uv=False)
    one_sided = (sv(J + h * E) - sv(J)) / h
    assert_close(one_sided[0], [0.5, 0.0, -0.5], 1e-6, "rx(0.3), e_0 e_1ᵀ one-sided")
    assert_close(fwd[0], [0.0, 0.0, 0.0], 1e-12, "rx(0.3), e_0 e_1ᵀ returned")
    assert_close(fwd, _group_mean(one_sided, labels), 1e-5, "jvp = group mean of one-sided")
    assert_close(rev, fwd, 1e-12, "jacrev = jacfwd")
    # Forward-mode on a rectangular batch (9×3 with a tied pair, 3×5 transposed).
    U = np.linalg.qr(rng.normal(size=(9, 3)))[0]
    A = U * [2.0, 0.5, 0.5] @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
    for M in (A, A.T):
        dM = rng.normal(size=M.shape)
        d = jax.jvp(singular_values, (jnp.asarray(M),), (jnp.asarray(dM),))[1]
        fd = (sv(M + h * dM) - [2.0, 0.5, 0.5]) / h
        assert_close(d, _group_mean(fd, np.array([0, 1, 1])), 1e-5, f"shape {M.shape}")


def test_singular_values_second_derivatives():
    """Hessians are finite at ties; for f = Σ c_i σ_i with c constant on each tied group
    (smooth there) and at generic points they agree with differences of the gradient,
    for square and rectangular (9×3, 3×5, rank-deficient 9×3) matrices."""
    rng = np.random.default_rng(42)
    J, labels = _tied_matrices(rng, k=4)
    c = np.array([3.0, 2.0, 1.0])[labels]  # equal weights within a group
    E = rng.normal(size=J.shape)
    h = 1e-5

    def f(J, c):
        return jnp.sum(c * singular_values(J))

    @fast_jit
    @jax.vmap
    def check(J, c, E):
        H = jax.hessian(f)(J, c)
        gfd = (jax.grad(f)(J + h * E, c) - jax.grad(f)(J - h * E, c)) / (2 * h)
        return H, jnp.einsum("ijkl,kl->ij", H, E) - gfd

    # Also the Hessian of each value alone at rotations (all three tied): only finite.
    n = len(J)
    J = np.concatenate([J, np.repeat(J[:4], 3, 0)])
    c = np.concatenate([c, np.tile(np.eye(3), (4, 1))])
    E = np.concatenate([E, np.repeat(E[:4], 3, 0)])
    H, err = check(jnp.asarray(J), jnp.asarray(c), jnp.asarray(E))
    assert np.all(np.isfinite(np.asarray(H)))
    scale = 1 + np.max(np.abs(np.asarray(H[:n])))
    assert np.max(np.abs(np.asarray(err[:n]))) < 1e-6 * scale
    # 9×3: generic, and rank 2 (σ_3 = 0 is |.|-like: finite, nothing to compare with).
    low = rng.normal(size=(9, 2)) @ rng.normal(size=(2, 3))
    M = np.stack([rng.normal(size=(9, 3)), low])
    H, err = check(jnp.asarray(M), jnp.ones((2, 3)), jnp.asarray(rng.normal(size=M.shape)))
    assert np.all(np.isfinite(np.asarray(H)))
    assert np.max(np.abs(np.asarray(err[0]))) < 1e-6 * (1 + np.max(np.abs(np.asarray(H[0]))))


def test_half_precision_singular_values_rank_and_margin():
    """float16 and bfloat16 are computed in float32 and returned in the input dtype."""
    rng = np.random.default_rng(43)
    J = rng.normal(size=(20, 3, 3))
    a = random_euler("xyz", n=20, seed=44)
    halves = (jnp.float16, jnp.bfloat16)
    # One compiled program for both dtypes (the margin's Euler conversion is costly).
    margins = fast_jit(lambda xs: [gimbal_lock_margin(x, "xyz") for x in xs])
    margins = margins([jnp.asarray(a, half) for half in halves])
    for half, m in zip(halves, margins, strict=True):
        Jh = jnp.asarray(J, half)
        J32 = np.asarray(Jh.astype(jnp.float32), np.float64)
        sv = singular_values(Jh)
        assert sv.dtype == half
        eps = float(jnp.finfo(half).eps)
        want = np.linalg.svd(J32, compute_uv=False)
        assert_close(np.asarray(sv, np.float32), want, eps * np.max(want))
        r = numerical_rank(Jh)
        assert r.dtype == jnp.int32
        assert np.array_equal(np.asarray(r), np.sum(want > 3 * eps * want[:, :1], -1))
        ah = jnp.asarray(a, half)
        assert m.dtype == half and m.shape == (20,)
        mid = np.asarray(ah.astype(jnp.float32), np.float64)[:, 1]
        assert_close(np.asarray(m, np.float32), np.sqrt(1 - np.abs(np.sin(mid))), 4 * eps)


# --------------------------------------------------------------------------------------
# SO(3) Jacobians
# --------------------------------------------------------------------------------------


def _so3_grid():
    axes = np.concatenate([np.eye(3), -np.eye(3), random_unit_vectors(8, seed=50)], 0)
    angles = np.array(
        [0.0, 1e-12, 1e-9, 1e-6, 1e-5, 1e-4, 1e-3, 2e-3, 3e-3, 1e-2, 0.07, 0.3, 1.0, 2.0, 2.5]
        + [3.0, np.pi - 1e-7, np.pi]
    )
    return (axes[:, None, :] * angles[None, :, None]).reshape(-1, 3)


def _log_of(R):
    return jaxrot.matrix_to_rotvec(R)


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_so3_jacobians_against_autodiff_of_exp(dtype):
    v = _so3_grid()

    @fast_jit
    def go(v):
        return (
            so3_left_jacobian(v),
            so3_right_jacobian(v),
            rotvec_rate_matrix(v, frame="space"),
            rotvec_rate_matrix(v, frame="body"),
            so3_left_jacobian_inv(v),
            so3_right_jacobian_inv(v),
        )

    Jl, Jr, Es, Eb, Jli, Jri = go(jnp.asarray(v, dtype))
    atol = 1e-12 if dtype == np.float64 else 2e-6
    for x in (Jl, Jr, Jli, Jri):
        assert x.dtype == dtype
    assert_close(Jl, Es, atol, "J_l vs autodiff exp (space)")
    assert_close(Jr, Eb, atol, "J_r vs autodiff exp (body)")
    assert_close(Jr, np.swapaxes(np.asarray(Jl), -1, -2), atol, "J_r = J_lᵀ")
    eye = np.broadcast_to(np.eye(3), Jl.shape)
    assert_close(
        np.asarray(Jli, np.float64) @ np.asarray(Jl, np.float64), eye, 10 * atol, "J_l⁻¹ J_l"
    )
    assert_close(
        np.asarray(Jri, np.float64) @ np.asarray(Jr, np.float64), eye, 10 * atol, "J_r⁻¹ J_r"
    )


def test_so3_first_order_exp_identities():
    """exp(φ + δ) ≈ exp(J_l δ) exp(φ) ≈ exp(φ) exp(J_r δ) to second order in δ."""
    rng = np.random.default_rng(51)
    phi = random_vectors(16, seed=52, scale=1.2)
    delta = rng.normal(size=(16, 3))
    for eps in (1e-4, 1e-5):
        d = eps * delta
        lhs = np.asarray(jaxrot.rotvec_to_matrix(phi + d))
        R = np.asarray(jaxrot.rotvec_to_matrix(phi))
        Jl = np.asarray(so3_left_jacobian(phi))
        Jr = np.asarray(so3_right_jacobian(phi))
        left = np.asarray(jaxrot.rotvec_to_matrix(np.einsum("nij,nj->ni", Jl, d))) @ R
        right = R @ np.asarray(jaxrot.rotvec_to_matrix(np.einsum("nij,nj->ni", Jr, d)))
        assert_close(lhs, left, 20 * eps**2, "left")
        assert_close(lhs, right, 20 * eps**2, "right")


def test_so3_inverse_jacobians_against_autodiff_of_log():
    """∂/∂δ log(exp(δ) exp(φ)) = J_l⁻¹(φ), ∂/∂δ log(exp(φ) exp(δ)) = J_r⁻¹(φ) at δ = 0."""
    axes = random_unit_vectors(16, seed=53)
    angles = np.concatenate([[1e-9, 1e-4, 0.01], np.linspace(0.2, 3.0, 13)])
    phi = axes * angles[:, None]

    exp = jaxrot.rotvec_to_matrix

    def dlog_left(p):
        return jax.jacfwd(lambda d: _log_of(exp(d) @ exp(p)))(jnp.zeros(3))

    def dlog_right(p):
        return jax.jacfwd(lambda d: _log_of(exp(p) @ exp(d)))(jnp.zeros(3))

    got_l, got_r = fast_jit(lambda p: (jax.vmap(dlog_left)(p), jax.vmap(dlog_right)(p)))(phi)
    assert_close(so3_left_jacobian_inv(phi), got_l, 1e-9, "J_l⁻¹ vs autodiff log")
    assert_close(so3_right_jacobian_inv(phi), got_r, 1e-9, "J_r⁻¹ vs autodiff log")


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_so3_jacobians_finite_gradients_at_0_and_pi(dtype):
    v = _so3_grid()
    fns = (so3_left_jacobian, so3_right_jacobian, so3_left_jacobian_inv, so3_right_jacobian_inv)

    @fast_jit
    def go(v):
        out = []
        for f in fns:
            out.append(jax.vmap(jax.jacfwd(f))(v))
            out.append(jax.vmap(jax.jacrev(f))(v))
            out.append(jax.vmap(jax.hessian(f))(v[:3]))  # 0, 1e-12, 1e-9 about x
        return out

    res = go(jnp.asarray(v, dtype))
    for i, r in enumerate(res):
        assert np.all(np.isfinite(np.asarray(r))), f"non-finite derivative #{i}"
    # jacfwd == jacrev
    for i in range(len(fns)):
        assert_close(res[3 * i], res[3 * i + 1], 1e-12 if dtype == np.float64 else 1e-5, "fwd/rev")
    # At 0: ∂J_l/∂v_k = S_{e_k}/2, ∂J_l⁻¹/∂v_k = -S_{e_k}/2 (and the transposes for J_r).
    half_skew = 0.5 * np.stack([np.asarray(jaxrot.skew(e)) for e in np.eye(3)], -1)
    for i, sign in enumerate((1, -1, -1, 1)):
        assert_close(res[3 * i][0], sign * half_skew, 1e-7, f"d/dv at 0, #{i}")


def test_so3_jacobians_continuous_across_series_threshold():
    """Values on both sides of the Taylor switch agree with a float64 reference."""
    from jaxrot._numerics._tolerances import taylor_threshold

    for dtype in (np.float32, np.float64):
        t = np.sqrt(taylor_threshold(dtype))
        u = random_unit_vectors(4, seed=54)
        thetas = np.array([0.999 * t, 1.001 * t, 3 * t])
        v = (u[:, None, :] * thetas[None, :, None]).reshape(-1, 3).astype(dtype)
        v64 = v.astype(np.float64)
        th = np.linalg.norm(v64, axis=-1)[:, None, None]
        S = np.asarray(jaxrot.skew(v64))
        # Direct float64 formulas are accurate at these (not tiny) angles in float64.
        Jl = np.eye(3) + 2 * np.sin(th / 2) ** 2 / th**2 * S + (th - np.sin(th)) / th**3 * S @ S
        c = 1 / th**2 - (1 + np.cos(th)) / (2 * th * np.sin(th))
        Jli = np.eye(3) - 0.5 * S + c * S @ S
        atol = 1e-15 if dtype == np.float64 else 2e-7
        got_l, got_li = fast_jit(lambda v: (so3_left_jacobian(v), so3_left_jacobian_inv(v)))(v)
        assert_close(got_l, Jl, 10 * atol, f"J_l {dtype}")
        assert_close(got_li, Jli, 10 * atol, f"J_l⁻¹ {dtype}")


def test_so3_inverse_near_2pi_finite_and_growing():
    u = random_unit_vectors(4, seed=55)
    th = 2 * np.pi - np.array([1e-1, 1e-3, 1e-6])
    v = (u[:, None, :] * th[None, :, None]).reshape(-1, 3)
    Jli = np.asarray(so3_left_jacobian_inv(v))
    assert np.all(np.isfinite(Jli))
    # Documented growth: the S² coefficient behaves like 1/(θ (2π − θ)).
    norms = np.linalg.norm(Jli, axis=(-2, -1)).reshape(4, 3)
    assert np.all(np.diff(norms, axis=1) > 0)
    assert np.all(norms[:, -1] > 1e5)


# --------------------------------------------------------------------------------------
# Errors, shapes, transforms
# --------------------------------------------------------------------------------------


def test_errors():
    with pytest.raises(ValueError, match="euler_rate_matrix.*frame"):
        euler_rate_matrix(jnp.zeros(3), frame="world")
    with pytest.raises(ValueError, match="quat_rate_matrix.*frame"):
        quat_rate_matrix(jnp.array([1.0, 0, 0, 0]), frame="Space")
    with pytest.raises(ValueError, match="rotvec_rate_matrix.*frame"):
        without_hook(rotvec_rate_matrix)(jnp.zeros(3), frame=None)
    with pytest.raises(TypeError, match="parameter 'frame'"):  # `frame: str`, under the hook
        rotvec_rate_matrix(jnp.zeros(3), frame=None)
    for bad in INVALID_SEQS:
        for f in (euler_jacobian, euler_rate_matrix, gimbal_lock_margin):
            with pytest.raises(ValueError, match="seq"):
                f(jnp.zeros(3), bad)
    msg = r"euler_jacobian: argument `angles` must have shape \(\.\.\., 3\), got \(4,\)"
    with pytest.raises(ValueError, match=msg):
        euler_jacobian(jnp.zeros(4))
    with pytest.raises(ValueError, match=r"quat_jacobian: argument `q`.*\(\.\.\., 4\)"):
        quat_jacobian(jnp.zeros(3))
    with pytest.raises(ValueError, match=r"so3_left_jacobian: argument `v`"):
        so3_left_jacobian(jnp.zeros((2, 2)))
    with pytest.raises(ValueError, match="numerical_rank"):
        numerical_rank(jnp.zeros(3))
    with pytest.raises(ValueError, match="singular_values"):
        singular_values(jnp.zeros(3))


def test_batch_shapes_jit_vmap_and_dtypes():
    a = random_euler("ZYZ", n=6).reshape(3, 2, 3)
    E = euler_rate_matrix(a, "ZYZ", frame="body")
    assert E.shape == (3, 2, 3, 3)
    assert_close(jax.jit(lambda x: euler_rate_matrix(x, "ZYZ", frame="body"))(a), E, 1e-14)
    assert_close(jax.vmap(lambda x: euler_rate_matrix(x, "ZYZ", frame="body"))(a), E, 1e-14)

    def shape(f, x):
        out = jax.eval_shape(f, x)
        return out.shape, out.dtype

    f32, f64 = jnp.float32, jnp.float64
    x3 = jax.ShapeDtypeStruct((3, 2, 3), f32)
    assert shape(lambda x: gimbal_lock_margin(x, "ZYZ"), x3) == ((3, 2), f32)
    assert shape(euler_jacobian, jax.ShapeDtypeStruct((3,), f64)) == ((9, 3), f64)
    assert shape(euler_rate_matrix, jax.ShapeDtypeStruct((3,), jnp.int32)) == ((3, 3), f64)
    assert shape(quat_rate_matrix, jax.ShapeDtypeStruct((5, 4), f32)) == ((5, 3, 4), f32)
    assert shape(quat_jacobian, jax.ShapeDtypeStruct((5, 4), f64)) == ((5, 9, 4), f64)
    assert shape(rotvec_jacobian, x3) == ((3, 2, 9, 3), f32)
    assert shape(rotvec_rate_matrix, x3) == ((3, 2, 3, 3), f32)
    assert shape(numerical_rank, jax.ShapeDtypeStruct((4, 9, 3), f32)) == ((4,), jnp.int32)
    assert shape(singular_values, jax.ShapeDtypeStruct((4, 9, 3), f32)) == ((4, 3), f32)
    for f in (so3_left_jacobian, so3_right_jacobian, so3_left_jacobian_inv, so3_right_jacobian_inv):
        assert shape(f, x3) == ((3, 2, 3, 3), f32)


# --------------------------------------------------------------------------------------
# degrees=True: angles, rates and ω in degrees
# --------------------------------------------------------------------------------------

PER_DEGREE = np.pi / 180
# Euler angles in degrees, one at gimbal lock of "xyz"; rotation vectors in degrees.
ANGLES_DEG = np.array([[30.0, 80.0, -120.0], [10.0, 90.0, 45.0], [0.0, 0.0, 0.0]])
ROTVECS_DEG = np.array([[30.0, -60.0, 100.0], [0.0, 0.0, 0.0], [179.0, 0.0, 1.0]])
# name -> (inputs in degrees, the factor: f(x, degrees=True) == f(x * pi / 180) * factor)
DEGREE_CASES = {
    "euler_jacobian": (ANGLES_DEG, PER_DEGREE),  # ∂vec(R)/∂θ per degree
    "euler_rate_matrix": (ANGLES_DEG, 1.0),  # θ̇ and ω both in degrees: E unchanged
    "gimbal_lock_margin": (ANGLES_DEG, 1.0),
    "rotvec_jacobian": (ROTVECS_DEG, PER_DEGREE),
    "rotvec_rate_matrix": (ROTVECS_DEG, 1.0),
    "so3_left_jacobian": (ROTVECS_DEG, 1.0),
    "so3_right_jacobian": (ROTVECS_DEG, 1.0),
    "so3_left_jacobian_inv": (ROTVECS_DEG, 1.0),
    "so3_right_jacobian_inv": (ROTVECS_DEG, 1.0),
}


@pytest.mark.parametrize("name", list(DEGREE_CASES))
def test_degrees_option(name):
    fn = getattr(jaxrot, name)
    x, factor = DEGREE_CASES[name]
    got = fn(x, degrees=True)
    assert_close(got, np.asarray(fn(np.deg2rad(x))) * factor, 1e-13, name)
    assert_close(fn(x, degrees=False), fn(x), 0.0, name)


def test_degrees_rate_matrices_give_omega_in_degrees():
    # ω = E θ̇ with θ̇ in deg/s is the angular velocity in deg/s: the finite difference of
    # R along θ(t) = θ0 + t θ̇, in degrees throughout.
    a, rate = ANGLES_DEG[0], np.array([3.0, -2.0, 5.0])  # deg, deg/s
    h = 1e-6
    R = lambda t: np.asarray(jaxrot.euler_to_matrix(a + t * rate, degrees=True))
    dR = (R(h) - R(-h)) / (2 * h)
    omega_rad = np.asarray(jaxrot.vee(dR @ R(0.0).T))  # rad/s
    E = np.asarray(jaxrot.euler_rate_matrix(a, degrees=True))
    assert_close(E @ rate, np.rad2deg(omega_rad), 1e-6, "ω in deg/s")
    # q̇ has no unit; ω = G q̇ in deg/s is the radian one times 180/π.
    q = np.array([0.9, 0.1, -0.3, 0.2])
    G = jaxrot.quat_rate_matrix(q, degrees=True, frame="body")
    assert_close(G, np.asarray(jaxrot.quat_rate_matrix(q, frame="body")) / PER_DEGREE, 1e-12)
