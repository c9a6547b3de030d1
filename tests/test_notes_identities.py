"""Every identity of the lecture notes (shared/seed), one test each, in the notes' order.

The formulas on the right-hand sides are written out by hand here, from the notes, and
never taken from the library's output.
"""

import jax.numpy as jnp
import numpy as np

import jaxrot

from .helpers import (
    N_REF,
    assert_close,
    assert_rotation_matrices,
    random_quats,
    random_unit_vectors,
    random_vectors,
)

T = lambda M: np.swapaxes(np.asarray(M), -1, -2)  # noqa: E731


def _angles(seed, scale=np.pi):
    return np.random.default_rng(seed).uniform(-scale, scale, size=N_REF)


def _quats_nonunit(seed):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(N_REF, 4)) * rng.uniform(0.2, 5.0, size=(N_REF, 1))


def _qmul_vector_form(q, r):
    """q·r = [q0 r0 - qᵀr, r0 q + q0 r + q × r] (the notes' vector form)."""
    q0, qv, r0, rv = q[..., 0], q[..., 1:], r[..., 0], r[..., 1:]
    scalar = q0 * r0 - np.sum(qv * rv, -1)
    vec = r0[..., None] * qv + q0[..., None] * rv + np.cross(qv, rv)
    return np.concatenate([scalar[..., None], vec], -1)


# --------------------------------------------------------------------------------------
# Skew-symmetric and dyadic matrices
# --------------------------------------------------------------------------------------


def test_skew_product_is_cross_product():
    """S_x u = [yw - zv, zu - xw, xv - yu] = x × u = -S_u x = S_uᵀ x."""
    x, u = random_vectors(seed=200), random_vectors(seed=201)
    X, Y, Z = x.T
    U, V, W = u.T
    by_hand = np.stack([Y * W - Z * V, Z * U - X * W, X * V - Y * U], -1)
    Sx, Su = jaxrot.skew(x), jaxrot.skew(u)
    assert_close((Sx @ u[..., None])[..., 0], by_hand, 1e-14, "S_x u")
    assert_close(np.cross(x, u), by_hand, 1e-14, "x × u")
    assert_close(-(Su @ x[..., None])[..., 0], by_hand, 1e-14, "-S_u x")
    assert_close((T(Su) @ x[..., None])[..., 0], by_hand, 1e-14, "S_uᵀ x")
    # The notes' 3 x 3 example: S = [[0, a, b], [-a, 0, c], [-b, -c, 0]], Sᵀ = -S.
    assert_close(T(Sx), -np.asarray(Sx), 0.0, "Sᵀ = -S")


def test_skew_and_dyadic_squares():
    """D_xᵀ = D_x, S_xᵀ = -S_x; |x| = 1: D_x² = D_x, S_x² = D_x - I."""
    x = random_unit_vectors(seed=202)
    S, D = np.asarray(jaxrot.skew(x)), np.asarray(jaxrot.dyadic(x))
    assert_close(D, np.einsum("bi,bj->bij", x, x), 0.0, "D_x = x xᵀ")
    assert_close(T(D), D, 0.0, "D_xᵀ = D_x")
    assert_close(T(S), -S, 0.0, "S_xᵀ = -S_x")
    assert_close(D @ D, D, 1e-14, "D_x² = D_x")
    assert_close(S @ S, D - np.eye(3), 1e-14, "S_x² = D_x - I")


# --------------------------------------------------------------------------------------
# SO(2)
# --------------------------------------------------------------------------------------


def test_so2_orthogonal_det_one_and_reflection():
    """R_αᵀ R_α = I, det R_α = 1; T_αᵀ T_α = I but det T_α = -1."""
    a = _angles(203)
    R, Tm = np.asarray(jaxrot.so2_matrix(a)), np.asarray(jaxrot.so2_reflection(a))
    I2 = np.broadcast_to(np.eye(2), R.shape)
    assert_close(T(R) @ R, I2, 1e-14, "R_αᵀ R_α = I")
    assert_close(np.linalg.det(R), np.ones(N_REF), 1e-14, "det R_α = 1")
    assert_close(T(Tm) @ Tm, I2, 1e-14, "T_αᵀ T_α = I")
    assert_close(np.linalg.det(Tm), -np.ones(N_REF), 1e-14, "det T_α = -cos² - sin² = -1")
    c, s = np.cos(a), np.sin(a)
    assert_close(Tm, np.stack([np.stack([c, s], -1), np.stack([s, -c], -1)], -2), 1e-14, "T_α")


def test_so2_inverse_transpose_negative_angle():
    """(R_α)⁻¹ = R_αᵀ = [[cos α, sin α], [-sin α, cos α]] = R_-α."""
    a = _angles(204)
    R = np.asarray(jaxrot.so2_matrix(a))
    c, s = np.cos(a), np.sin(a)
    by_hand = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)
    assert_close(np.linalg.inv(R), by_hand, 1e-14, "R_α⁻¹")
    assert_close(T(R), by_hand, 1e-14, "R_αᵀ")
    assert_close(jaxrot.so2_matrix(-a), by_hand, 1e-14, "R_-α")


def test_so2_r90():
    """R_90° = [[0, -1], [1, 0]]: [1, 0] -> [0, 1] and [0, 1] -> [-1, 0]."""
    R = jaxrot.so2_matrix(90.0 * np.pi / 180.0)
    assert_close(R, np.array([[0.0, -1.0], [1.0, 0.0]]), 1e-15, "R_90")
    assert_close(R @ np.array([1.0, 0.0]), np.array([0.0, 1.0]), 1e-15, "[1, 0] -> [0, 1]")
    assert_close(R @ np.array([0.0, 1.0]), np.array([-1.0, 0.0]), 1e-15, "[0, 1] -> [-1, 0]")


# --------------------------------------------------------------------------------------
# Elementary rotations and Euler angles
# --------------------------------------------------------------------------------------


def test_expanded_r3_r2_r1():
    """R3(κ) R2(φ) R1(ω), fully expanded as in the notes."""
    w, p, k = _angles(205), _angles(206), _angles(207)
    cw, sw, cp, sp, ck, sk = np.cos(w), np.sin(w), np.cos(p), np.sin(p), np.cos(k), np.sin(k)
    by_hand = np.stack(
        [
            np.stack([cp * ck, sw * sp * ck - cw * sk, cw * sp * ck + sw * sk], -1),
            np.stack([cp * sk, sw * sp * sk + cw * ck, cw * sp * sk - sw * ck], -1),
            np.stack([-sp, sw * cp, cw * cp], -1),
        ],
        -2,
    )
    angles = np.stack([w, p, k], -1)
    assert_close(jaxrot.euler_to_matrix(angles, "xyz"), by_hand, 1e-14, "euler_to_matrix xyz")
    assert_close(jaxrot.rz(k) @ jaxrot.ry(p) @ jaxrot.rx(w), by_hand, 1e-14, "rz ry rx")
    # Rotating axes: R1(ω) R2(φ) R3(κ) is the intrinsic "XYZ".
    assert_close(
        jaxrot.euler_to_matrix(angles, "XYZ"),
        jaxrot.rx(w) @ jaxrot.ry(p) @ jaxrot.rz(k),
        1e-14,
        "XYZ = R1 R2 R3",
    )


def test_elementary_transpose_is_negative_angle():
    """R_iᵀ(α) = R_i(-α) for i = 1, 2, 3."""
    a = _angles(208)
    for fn in (jaxrot.rx, jaxrot.ry, jaxrot.rz):
        assert_close(T(fn(a)), fn(-a), 0.0, f"{fn.__name__}ᵀ(α) = {fn.__name__}(-α)")


def test_four_variants():
    """R(ω,φ,κ), R(-ω,-φ,-κ), Rᵀ(ω,φ,κ) = R1(-ω)R2(-φ)R3(-κ), Rᵀ(-ω,-φ,-κ) = R1(ω)R2(φ)R3(κ)."""
    w, p, k = _angles(209), _angles(210), _angles(211)
    V = np.asarray(jaxrot.euler_variants(np.stack([w, p, k], -1), "xyz"))
    rx, ry, rz = jaxrot.rx, jaxrot.ry, jaxrot.rz
    assert_close(V[:, 0], rz(k) @ ry(p) @ rx(w), 1e-14, "R(ω,φ,κ) = R3(κ)R2(φ)R1(ω)")
    assert_close(V[:, 1], rz(-k) @ ry(-p) @ rx(-w), 1e-14, "R(-ω,-φ,-κ)")
    assert_close(V[:, 1], T(rz(k)) @ T(ry(p)) @ T(rx(w)), 1e-14, "R3ᵀ(κ)R2ᵀ(φ)R1ᵀ(ω)")
    assert_close(V[:, 2], rx(-w) @ ry(-p) @ rz(-k), 1e-14, "Rᵀ(ω,φ,κ) = R1(-ω)R2(-φ)R3(-κ)")
    assert_close(V[:, 2], T(V[:, 0]), 0.0, "[2] = [0]ᵀ")
    assert_close(V[:, 3], rx(w) @ ry(p) @ rz(k), 1e-14, "Rᵀ(-ω,-φ,-κ) = R1(ω)R2(φ)R3(κ)")
    assert_close(V[:, 3], T(rx(-w)) @ T(ry(-p)) @ T(rz(-k)), 1e-14, "R1ᵀ(-ω)R2ᵀ(-φ)R3ᵀ(-κ)")


def test_proper_euler_conventions_of_the_notes():
    """R3(γ) R1(β) R3(α) and R3(γ) R2(β) R3(α)."""
    a, b, g = _angles(212), _angles(213), _angles(214)
    angles = np.stack([a, b, g], -1)
    assert_close(
        jaxrot.euler_to_matrix(angles, "zxz"),
        jaxrot.rz(g) @ jaxrot.rx(b) @ jaxrot.rz(a),
        1e-14,
        "R3(γ)R1(β)R3(α)",
    )
    assert_close(
        jaxrot.euler_to_matrix(angles, "zyz"),
        jaxrot.rz(g) @ jaxrot.ry(b) @ jaxrot.rz(a),
        1e-14,
        "R3(γ)R2(β)R3(α)",
    )


def test_no_simple_concatenation():
    """R(ω',φ',κ') R(ω,φ,κ) ≠ R(ω'+ω, φ'+φ, κ'+κ) in general."""
    a = np.stack([_angles(215, 1.0), _angles(216, 1.0), _angles(217, 1.0)], -1)
    b = np.stack([_angles(218, 1.0), _angles(219, 1.0), _angles(220, 1.0)], -1)
    lhs = jaxrot.euler_to_matrix(b, "xyz") @ jaxrot.euler_to_matrix(a, "xyz")
    rhs = jaxrot.euler_to_matrix(a + b, "xyz")
    diff = np.abs(np.asarray(lhs - rhs)).max(axis=(-2, -1))
    generic = (np.abs(a[:, :2]).min(-1) > 0.1) & (np.abs(b[:, :2]).min(-1) > 0.1)
    assert np.all(diff[generic] > 1e-3), "composition is not addition of angles"
    # ... but rotations about one common axis do add up.
    only_k = a * np.array([0.0, 0.0, 1.0]), b * np.array([0.0, 0.0, 1.0])
    assert_close(
        jaxrot.euler_to_matrix(only_k[1], "xyz") @ jaxrot.euler_to_matrix(only_k[0], "xyz"),
        jaxrot.euler_to_matrix(only_k[0] + only_k[1], "xyz"),
        1e-14,
        "same axis",
    )


def test_small_angle_matrix_second_order():
    """R ≈ [[1, -κ, φ], [κ, 1, -ω], [-φ, ω, 1]] = I + S_(ω,φ,κ), error O(angle²)."""
    d = np.random.default_rng(221).normal(size=(N_REF, 3))
    for eps in (1e-2, 1e-4):
        a = eps * d
        w, p, k = a.T
        o = np.ones_like(w)
        by_hand = np.stack(
            [np.stack([o, -k, p], -1), np.stack([k, o, -w], -1), np.stack([-p, w, o], -1)], -2
        )
        M = jaxrot.small_angle_matrix(a)
        assert_close(M, by_hand, 0.0, "I + S_(ω,φ,κ)")
        err = np.abs(np.asarray(jaxrot.euler_to_matrix(a, "xyz")) - by_hand).max(axis=(-2, -1))
        bound = 2 * np.abs(a).max(-1) ** 2
        assert np.all(err <= bound), f"not second order at eps={eps}"
    # e.g. [1 0 0] maps to [1, Δκ, -Δφ] to first order.
    a = 1e-5 * d
    v = np.asarray(jaxrot.euler_to_matrix(a, "xyz"))[:, :, 0]
    assert_close(v, np.stack([np.ones(N_REF), a[:, 2], -a[:, 1]], -1), 1e-9, "R e1")


def test_gimbal_lock_first_order_matrix():
    """R(Δω, π/2 + Δφ, Δκ) = [[-Δφ, -(Δκ-Δω), 1], [0, 1, Δκ-Δω], [-1, 0, -Δφ]] + h.o.t."""
    d = np.random.default_rng(222).normal(size=(N_REF, 3))
    for eps in (1e-3, 1e-5):
        dw, dp, dk = (eps * d).T
        o, z = np.ones_like(dw), np.zeros_like(dw)
        m = dk - dw
        first_order = np.stack(
            [np.stack([-dp, -m, o], -1), np.stack([z, o, m], -1), np.stack([-o, z, -dp], -1)], -2
        )
        R = np.asarray(jaxrot.euler_to_matrix(np.stack([dw, np.pi / 2 + dp, dk], -1), "xyz"))
        err = np.abs(R - first_order).max(axis=(-2, -1))
        assert np.all(err <= 4 * (eps * np.abs(d).max(-1)) ** 2 + 1e-14), f"eps={eps}"
        # [1 0 0] -> [-Δφ, 0, -1]: no first-order y component, whatever the angles.
        assert np.all(np.abs(R[:, 1, 0]) <= 2 * (eps * np.abs(d).max(-1)) ** 2)
    # Exactly at the lock only Δκ - Δω matters: shifting both by t changes nothing.
    a = np.stack([_angles(223), np.full(N_REF, np.pi / 2), _angles(224)], -1)
    t = _angles(225)
    shifted = a + np.stack([t, np.zeros(N_REF), t], -1)
    assert_close(
        jaxrot.euler_to_matrix(shifted, "xyz"),
        jaxrot.euler_to_matrix(a, "xyz"),
        1e-14,
        "R(ω+t, π/2, κ+t) = R(ω, π/2, κ)",
    )
    assert bool(jnp.all(jaxrot.euler_is_gimbal_locked(a, "xyz")))


# --------------------------------------------------------------------------------------
# Axis and angle
# --------------------------------------------------------------------------------------


def _rodrigues_by_hand(r, a):
    """cos α I + (1 - cos α) D_r + sin α S_r, expanded as in the notes."""
    rx, ry, rz = r.T
    c, s = np.cos(a), np.sin(a)
    k = 1 - c
    return np.stack(
        [
            np.stack([c + k * rx * rx, k * rx * ry - s * rz, k * rx * rz + s * ry], -1),
            np.stack([k * rx * ry + s * rz, c + k * ry * ry, k * ry * rz - s * rx], -1),
            np.stack([k * rx * rz - s * ry, k * ry * rz + s * rx, c + k * rz * rz], -1),
        ],
        -2,
    )


def test_axis_angle_formula_and_orthogonality():
    r, a = random_unit_vectors(seed=226), _angles(227)
    R = jaxrot.axis_angle_to_matrix(r, a)
    assert_close(R, _rodrigues_by_hand(r, a), 1e-14, "R(r, α) expanded")
    S, D = np.asarray(jaxrot.skew(r)), np.asarray(jaxrot.dyadic(r))
    c, s = np.cos(a)[:, None, None], np.sin(a)[:, None, None]
    assert_close(
        R, c * np.eye(3) + (1 - c) * D + s * S, 1e-14, "cos α I + (1-cos α) D_r + sin α S_r"
    )
    assert_rotation_matrices(R, 1e-14, "R(r, α)")


def test_axis_angle_fixes_axis_and_rotates_perpendicular_part():
    """R r = r; R(p + s) = p + cos α s + sin α (r × s) for p ∥ r, s ⊥ r."""
    r, a = random_unit_vectors(seed=228), _angles(229)
    R = np.asarray(jaxrot.axis_angle_to_matrix(r, a))
    assert_close((R @ r[..., None])[..., 0], r, 1e-14, "R(r, α) r = r")
    q = random_vectors(seed=230, scale=2.0)
    p = np.sum(q * r, -1, keepdims=True) * r
    s = q - p
    expected = p + np.cos(a)[:, None] * s + np.sin(a)[:, None] * np.cross(r, s)
    assert_close((R @ q[..., None])[..., 0], expected, 1e-14, "p + cos α s + sin α r × s")


def test_axis_angle_sign_symmetry():
    """R(r, α) = R(-r, -α)."""
    r, a = random_unit_vectors(seed=231), _angles(232)
    assert_close(
        jaxrot.axis_angle_to_matrix(-r, -a),
        jaxrot.axis_angle_to_matrix(r, a),
        1e-14,
        "R(-r, -α) = R(r, α)",
    )
    assert_close(
        jaxrot.rotvec_to_matrix(-r * (-a)[:, None]),
        jaxrot.axis_angle_to_matrix(r, a),
        1e-14,
        "as rotation vectors",
    )


# --------------------------------------------------------------------------------------
# Complex numbers and quaternions
# --------------------------------------------------------------------------------------


def test_complex_multiplication_as_matrix():
    """(a + ib)(c + id) = (ac - bd) + i(ad + bc) = (aI + S_b)[c, d]."""
    rng = np.random.default_rng(233)
    a, b, c, d = rng.normal(size=(4, N_REF))
    M = np.asarray(jaxrot.so2_from_complex(a + 1j * b))
    assert_close(M, np.stack([np.stack([a, -b], -1), np.stack([b, a], -1)], -2), 0.0, "aI + S_b")
    got = (M @ np.stack([c, d], -1)[..., None])[..., 0]
    assert_close(got, np.stack([a * c - b * d, a * d + b * c], -1), 1e-14, "product")


def test_ijk_table():
    one, i, j, k = np.eye(4)
    table = {
        (0, 0): -one, (0, 1): k, (0, 2): -j,
        (1, 0): -k, (1, 1): -one, (1, 2): i,
        (2, 0): j, (2, 1): -i, (2, 2): -one,
    }  # fmt: skip
    units = [i, j, k]
    lhs = np.array([units[a] for a, _ in table])
    rhs = np.array([units[b] for _, b in table])
    assert_close(
        jaxrot.quat_multiply(lhs, rhs),
        np.array(list(table.values())),
        0.0,
        "i·i = -1, i·j = k, i·k = -j, j·i = -k, j·j = -1, j·k = i, k·i = j, ...",
    )


def test_product_vector_form():
    q, r = _quats_nonunit(234), _quats_nonunit(235)
    assert_close(
        jaxrot.quat_multiply(q, r),
        _qmul_vector_form(q, r),
        1e-12,
        "[q0 r0 - qᵀr, r0 q + q0 r + q × r]",
    )


def test_left_and_right_matrices():
    """q·r = T_q r = T̂_r q, with the block forms of the notes."""
    q, r = _quats_nonunit(236), _quats_nonunit(237)
    Tq, Tr = np.asarray(jaxrot.quat_left_matrix(q)), np.asarray(jaxrot.quat_right_matrix(r))
    prod = np.asarray(jaxrot.quat_multiply(q, r))
    assert_close((Tq @ r[..., None])[..., 0], prod, 1e-12, "T_q r")
    assert_close((Tr @ q[..., None])[..., 0], prod, 1e-12, "T̂_r q")

    def block(x, sign):
        top = np.concatenate([x[:, :1], -x[:, 1:]], -1)[:, None, :]
        low = np.concatenate(
            [
                x[:, 1:, None],
                x[:, 0, None, None] * np.eye(3) + sign * np.asarray(jaxrot.skew(x[:, 1:])),
            ],
            -1,
        )
        return np.concatenate([top, low], -2)

    assert_close(Tq, block(q, +1.0), 0.0, "T_q = [[q0, -qᵀ], [q, q0 I + S_q]]")
    assert_close(Tr, block(r, -1.0), 0.0, "T̂_r = [[r0, -rᵀ], [r, r0 I - S_r]]")
    # The explicit 4 x 4 of the notes.
    q0, q1, q2, q3 = q.T
    explicit = np.stack(
        [
            np.stack(row, -1)
            for row in [
                [q0, -q1, -q2, -q3],
                [q1, q0, -q3, q2],
                [q2, q3, q0, -q1],
                [q3, -q2, q1, q0],
            ]
        ],
        -2,
    )
    assert_close(Tq, explicit, 0.0, "T_q explicit")


def test_conjugate_and_inverse_of_products():
    """(rq)* = q* r*, (rq)⁻¹ = q⁻¹ r⁻¹, q q⁻¹ = q⁻¹ q = 1, q⁻¹ = q*/|q|²."""
    q, r = _quats_nonunit(238), _quats_nonunit(239)
    mul, conj, inv = jaxrot.quat_multiply, jaxrot.quat_conjugate, jaxrot.quat_inverse
    assert_close(conj(q), q * np.array([1, -1, -1, -1]), 0.0, "q* = [q0, -q]")
    assert_close(jaxrot.quat_norm(q) ** 2, np.sum(q * q, -1), 1e-12, "|q|²")
    assert_close(inv(q), conj(q) / np.sum(q * q, -1, keepdims=True), 1e-14, "q⁻¹ = q*/|q|²")
    assert_close(conj(mul(r, q)), mul(conj(q), conj(r)), 1e-12, "(rq)* = q* r*")
    assert_close(inv(mul(r, q)), mul(inv(q), inv(r)), 1e-10, "(rq)⁻¹ = q⁻¹ r⁻¹")
    one = np.broadcast_to([1.0, 0.0, 0.0, 0.0], q.shape)
    assert_close(mul(q, inv(q)), one, 1e-14, "q q⁻¹ = 1")
    assert_close(mul(inv(q), q), one, 1e-14, "q⁻¹ q = 1")


def test_sandwich_rotates_vector_part_keeps_scalar():
    """p' = q p q⁻¹: scalar part unchanged, vector part R(q) p."""
    q, p = _quats_nonunit(240), _quats_nonunit(241)
    mul, inv = jaxrot.quat_multiply, jaxrot.quat_inverse
    pp = np.asarray(mul(mul(q, p), inv(q)))
    assert_close(pp[:, 0], p[:, 0], 1e-12, "scalar part unchanged")
    Rq = np.asarray(jaxrot.quat_to_matrix(q))
    assert_close(pp[:, 1:], (Rq @ p[:, 1:, None])[..., 0], 1e-12, "vector part = R(q) p")
    assert_close(jaxrot.quat_rotate(q, p[:, 1:]), pp[:, 1:], 1e-12, "quat_rotate")
    # As a 4 x 4 matrix: (1/|q|²) T̂_{q*} T_q = diag(1, R(q)).
    M = (
        np.asarray(jaxrot.quat_right_matrix(jaxrot.quat_conjugate(q)))
        @ np.asarray(jaxrot.quat_left_matrix(q))
        / np.sum(q * q, -1)[:, None, None]
    )
    assert_close(M[:, 0, 0], np.ones(N_REF), 1e-14, "(1/|q|²) T̂_q* T_q: [0, 0] = 1")
    assert_close(M[:, 0, 1:], np.zeros((N_REF, 3)), 1e-14, "first row")
    assert_close(M[:, 1:, 0], np.zeros((N_REF, 3)), 1e-14, "first column")
    assert_close(M[:, 1:, 1:], Rq, 1e-14, "lower block = R(q)")


def test_quat_matrix_expanded_formula():
    """(1/|q|²){q qᵀ + (q0 I + S_q)²}, and its expanded 3 x 3 form."""
    q = _quats_nonunit(242)
    q0, q1, q2, q3 = q.T
    n2 = np.sum(q * q, -1)
    expanded = (
        np.stack(
            [
                np.stack(
                    [
                        q0**2 + q1**2 - q2**2 - q3**2,
                        2 * (q1 * q2 - q0 * q3),
                        2 * (q1 * q3 + q0 * q2),
                    ],
                    -1,
                ),
                np.stack(
                    [
                        2 * (q2 * q1 + q0 * q3),
                        q0**2 - q1**2 + q2**2 - q3**2,
                        2 * (q2 * q3 - q0 * q1),
                    ],
                    -1,
                ),
                np.stack(
                    [
                        2 * (q3 * q1 - q0 * q2),
                        2 * (q3 * q2 + q0 * q1),
                        q0**2 - q1**2 - q2**2 + q3**2,
                    ],
                    -1,
                ),
            ],
            -2,
        )
        / n2[:, None, None]
    )
    R = jaxrot.quat_to_matrix(q)
    assert_close(R, expanded, 1e-14, "expanded formula")
    A = q0[:, None, None] * np.eye(3) + np.asarray(jaxrot.skew(q[:, 1:]))
    block = (np.asarray(jaxrot.dyadic(q[:, 1:])) + A @ A) / n2[:, None, None]
    assert_close(R, block, 1e-14, "q qᵀ + (q0 I + S_q)²")
    assert_rotation_matrices(R, 1e-14, "orthogonal")


def test_unit_quaternion_is_axis_angle():
    """q = [cos α/2, sin α/2 r] gives cos α I + (1 - cos α) D_r + sin α S_r."""
    r, a = random_unit_vectors(seed=243), _angles(244)
    q = np.concatenate([np.cos(a / 2)[:, None], np.sin(a / 2)[:, None] * r], -1)
    assert_close(jaxrot.quat_to_matrix(q), _rodrigues_by_hand(r, a), 1e-14, "R(q) = R(r, α)")
    assert_close(
        jaxrot.axis_angle_to_quat(r, a) * np.sign(q[:, :1]),
        q,
        1e-14,
        "axis_angle_to_quat (up to the canonical sign)",
    )


def test_scale_invariance():
    """q ≅ s q for s ≠ 0."""
    q = random_quats(seed=245)
    s = np.random.default_rng(246).uniform(0.1, 10, size=(N_REF, 1)) * np.where(
        np.arange(N_REF)[:, None] % 2, -1, 1
    )
    assert_close(jaxrot.quat_to_matrix(s * q), jaxrot.quat_to_matrix(q), 1e-14, "R(s q) = R(q)")
    v = random_vectors(seed=247)
    assert_close(jaxrot.quat_rotate(s * q, v), jaxrot.quat_rotate(q, v), 1e-13, "rotate(s q)")


def test_composition():
    """r (q p q⁻¹) r⁻¹ = (rq) p (rq)⁻¹, i.e. R(rq) = R(r) R(q): "q first, then r"."""
    q, r, p = _quats_nonunit(248), _quats_nonunit(249), _quats_nonunit(250)
    mul, inv = jaxrot.quat_multiply, jaxrot.quat_inverse
    lhs = mul(mul(r, mul(mul(q, p), inv(q))), inv(r))
    rq = mul(r, q)
    rhs = mul(mul(rq, p), inv(rq))
    assert_close(lhs, rhs, 1e-11, "r(q p q⁻¹)r⁻¹ = (rq) p (rq)⁻¹")
    assert_close(mul(mul(rq, p), mul(inv(q), inv(r))), rhs, 1e-11, "(rq) p (q⁻¹ r⁻¹)")
    assert_close(
        jaxrot.quat_to_matrix(rq),
        jaxrot.quat_to_matrix(r) @ jaxrot.quat_to_matrix(q),
        1e-14,
        "R(rq) = R(r) R(q)",
    )


def test_worked_example_about_z():
    """q = [cos α/2, 0, 0, sin α/2] gives [[cos α, -sin α, 0], [sin α, cos α, 0], [0, 0, 1]]."""
    a = _angles(251)
    c, s = np.cos(a / 2), np.sin(a / 2)
    z = np.zeros_like(a)
    q = np.stack([c, z, z, s], -1)
    # The intermediate form with c, s, then the addition theorems.
    mid = np.stack(
        [
            np.stack([c**2 - s**2, -2 * c * s, z], -1),
            np.stack([2 * c * s, c**2 - s**2, z], -1),
            np.stack([z, z, c**2 + s**2], -1),
        ],
        -2,
    )
    final = np.stack(
        [
            np.stack([np.cos(a), -np.sin(a), z], -1),
            np.stack([np.sin(a), np.cos(a), z], -1),
            np.stack([z, z, np.ones_like(a)], -1),
        ],
        -2,
    )
    R = jaxrot.quat_to_matrix(q)
    assert_close(R, mid, 1e-14, "c, s form")
    assert_close(R, final, 1e-14, "rotation about z by α")
    assert_close(R, jaxrot.rz(a), 1e-14, "= R3(α)")
    assert_close(
        jaxrot.axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), a),
        final,
        1e-14,
        "axis-angle about z",
    )
