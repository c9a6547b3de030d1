"""Euler angles in all 24 conventions, against SciPy (float64 reference)."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot

from .helpers import (
    AXIS_SEQS,
    EULER_SEQS,
    N_REF,
    assert_angles_close,
    assert_close,
    assert_quat_canonical,
    assert_quat_close,
    euler_ranges_ok,
    gimbal_euler,
    is_proper,
    lock_distance,
    random_euler,
    rounded,
    sample_matrices,
    sample_quats,
    sp_as_quat,
    sp_from_quat,
    tol,
)


def _elem(axis, a):
    """R1, R2, R3 by hand (NumPy)."""
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    rows = {
        "x": [[o, z, z], [z, c, -s], [z, s, c]],
        "y": [[c, z, s], [z, o, z], [-s, z, c]],
        "z": [[c, -s, z], [s, c, z], [z, z, o]],
    }[axis]
    return np.stack([np.stack(r, -1) for r in rows], -2)


def _compose(angles, seq):
    """The contract's definition: extrinsic R_k R_j R_i, intrinsic R_i R_j R_k."""
    axes = seq.lower()
    Ri, Rj, Rk = (_elem(axes[n], angles[..., n]) for n in range(3))
    return Ri @ Rj @ Rk if seq.isupper() else Rk @ Rj @ Ri


def _sp_euler(R_or_rot, seq):
    rot = R_or_rot if isinstance(R_or_rot, Rotation) else Rotation.from_matrix(R_or_rot)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return rot.as_euler(seq, suppress_warnings=True)


def _special_euler(seq):
    """Identity, pi about each slot, 1e-9 and pi - 1e-9, and gimbal lock (at and +-1e-9)."""
    p, e = np.pi, 1e-9
    base = np.array(
        [
            [0.0, 0.0, 0.0],
            [p, 0.0, 0.0],
            [0.0, p, 0.0],
            [0.0, 0.0, p],
            [-p, 0.0, 0.0],
            [p, p, p],
            [e, e, e],
            [-e, e, -e],
            [p - e, 0.3, -(p - e)],
            [0.2, p - e, 0.1],
            [p - e, p - e, p - e],
            [0.5, -e, 2.0],
        ]
    )
    lock = [gimbal_euler(seq, off, seed=7, n=3) for off in (0.0, 1e-9, -1e-9)]
    return np.concatenate([base, *lock], axis=0)


def _euler_inputs(seq, seed):
    special = _special_euler(seq)
    wide = np.random.default_rng(seed).uniform(
        -2 * np.pi, 2 * np.pi, size=(N_REF - len(special), 3)
    )
    return np.concatenate([special, wide], axis=0)


# --------------------------------------------------------------------------------------
# Angles -> rotation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_to_matrix_vs_scipy(seq, dtype):
    a = _euler_inputs(seq, 70)
    R = jaxrot.euler_to_matrix(a.astype(dtype), seq)
    assert R.dtype == dtype and R.shape == (len(a), 3, 3)
    a64 = rounded(a, dtype)
    assert_close(R, Rotation.from_euler(seq, a64).as_matrix(), tol(dtype), f"{seq} vs SciPy")
    assert_close(R, _compose(a64, seq), tol(dtype), f"{seq} vs elementary product")


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_to_quat_vs_scipy(seq, dtype):
    a = _euler_inputs(seq, 71)
    q = jaxrot.euler_to_quat(a.astype(dtype), seq)
    assert q.dtype == dtype and q.shape == (len(a), 4)
    ref = sp_as_quat(Rotation.from_euler(seq, rounded(a, dtype)))
    assert_quat_close(q, ref, tol(dtype), f"{seq} vs SciPy")
    assert_quat_canonical(q, f"euler_to_quat {seq}")
    assert_close(
        jaxrot.quat_to_matrix(q),
        jaxrot.euler_to_matrix(a.astype(dtype), seq),
        10 * tol(dtype),
        "quat_to_matrix(euler_to_quat) = euler_to_matrix",
    )


def test_euler_contract_examples():
    a, b, c = 0.3, -1.1, 2.5
    assert_close(
        jaxrot.euler_to_matrix([a, b, c], "xyz"),
        jaxrot.rz(c) @ jaxrot.ry(b) @ jaxrot.rx(a),
        1e-14,
        "xyz = rz ry rx",
    )
    assert_close(
        jaxrot.euler_to_matrix([a, b, c], "XYZ"),
        jaxrot.rx(a) @ jaxrot.ry(b) @ jaxrot.rz(c),
        1e-14,
        "XYZ = rx ry rz",
    )
    # Intrinsic = extrinsic with reversed letters and angles.
    for seq in AXIS_SEQS:
        assert_close(
            jaxrot.euler_to_matrix([a, b, c], seq.upper()),
            jaxrot.euler_to_matrix([c, b, a], seq[::-1]),
            1e-14,
            f"{seq.upper()}",
        )


@pytest.mark.parametrize("seq", ["xyz", "ZXZ", "yzy", "ZYX"])
def test_degrees(seq):
    a = random_euler(seq, N_REF, 72)
    d = np.rad2deg(a)
    assert_close(
        jaxrot.euler_to_matrix(d, seq, degrees=True),
        jaxrot.euler_to_matrix(a, seq),
        1e-14,
        "euler_to_matrix degrees",
    )
    assert_close(
        jaxrot.euler_to_quat(d, seq, degrees=True),
        jaxrot.euler_to_quat(a, seq),
        1e-14,
        "euler_to_quat degrees",
    )
    R = jaxrot.euler_to_matrix(a, seq)
    assert_close(
        jaxrot.matrix_to_euler(R, seq, degrees=True),
        np.rad2deg(np.asarray(jaxrot.matrix_to_euler(R, seq))),
        1e-11,
        "matrix_to_euler",
    )
    q = jaxrot.euler_to_quat(a, seq)
    assert_close(
        jaxrot.quat_to_euler(q, seq, degrees=True),
        np.rad2deg(np.asarray(jaxrot.quat_to_euler(q, seq))),
        1e-11,
        "quat_to_euler",
    )
    assert_angles_close(
        np.deg2rad(np.asarray(jaxrot.matrix_to_euler(R, seq, degrees=True))),
        _sp_euler(np.asarray(R), seq),
        1e-12,
        "degrees vs SciPy",
    )


# --------------------------------------------------------------------------------------
# Rotation -> angles
# --------------------------------------------------------------------------------------


def _check_angles(got, R_ref, seq, dtype, what, ref_angles=None):
    """Ranges, round trip to the matrix, and (away from lock) the angles themselves."""
    got64 = np.asarray(got, np.float64)
    assert got.dtype == dtype and got.shape == R_ref.shape[:-2] + (3,)
    ok = euler_ranges_ok(np.asarray(got), seq)
    assert np.all(ok), f"{what} {seq}: out of range, e.g. {got64[~ok][:3]!r}"
    R_back = _compose(got64, seq)
    assert_close(R_back, R_ref, 10 * tol(dtype), f"{what} {seq}: round trip")
    if ref_angles is not None:
        margin = 1e-3 if dtype == np.float64 else 0.1
        far = lock_distance(ref_angles, seq) > margin
        assert far.sum() > 0.8 * len(far)
        assert_angles_close(
            got64[far], ref_angles[far], 10 * tol(dtype), f"{what} {seq}: angles vs SciPy"
        )


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_matrix_to_euler_vs_scipy(seq, dtype):
    R = np.concatenate(
        [
            sample_matrices(seed=74)[:200],
            Rotation.from_euler(seq, random_euler(seq, N_REF - 200, 73)).as_matrix(),
        ]
    )
    R_in = rounded(R, dtype)
    got = jaxrot.matrix_to_euler(R.astype(dtype), seq)
    # The reference orthogonalises the rounded matrix: compare with that rotation.
    rot = Rotation.from_matrix(R_in)
    _check_angles(got, rot.as_matrix(), seq, dtype, "matrix_to_euler", _sp_euler(rot, seq))


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_quat_to_euler_vs_scipy(seq, dtype):
    q = np.concatenate(
        [
            sample_quats(seed=76)[:200],
            sp_as_quat(Rotation.from_euler(seq, random_euler(seq, N_REF - 200, 75))),
        ]
    )
    q_in = rounded(q, dtype)
    got = jaxrot.quat_to_euler(q.astype(dtype), seq)
    rot = sp_from_quat(q_in)
    _check_angles(got, rot.as_matrix(), seq, dtype, "quat_to_euler", _sp_euler(rot, seq))
    # Scale and sign of the quaternion do not matter.
    got2 = np.asarray(jaxrot.quat_to_euler((-2.5 * q).astype(dtype), seq), np.float64)
    assert_close(_compose(got2, seq), rot.as_matrix(), 10 * tol(dtype), "quat_to_euler(-2.5 q)")


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_round_trip_in_range(seq, dtype):
    """Angles inside the documented ranges come back unchanged (away from lock)."""
    a = random_euler(seq, seed=77)
    far = lock_distance(a, seq) > (1e-3 if dtype == np.float64 else 0.1)
    a_in = a.astype(dtype)
    got = np.asarray(jaxrot.matrix_to_euler(jaxrot.euler_to_matrix(a_in, seq), seq))
    assert_angles_close(
        got[far], rounded(a, dtype)[far], 10 * tol(dtype), f"{seq} matrix round trip"
    )
    got = np.asarray(jaxrot.quat_to_euler(jaxrot.euler_to_quat(a_in, seq), seq))
    assert_angles_close(got[far], rounded(a, dtype)[far], 10 * tol(dtype), f"{seq} quat round trip")


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_gimbal_lock_round_trip(seq, dtype):
    """At and within 1e-9 of gimbal lock the matrix round-trips; at lock the third angle is 0."""
    t = tol(dtype)
    for offset in (0.0, 1e-9, -1e-9):
        a = gimbal_euler(seq, offset, seed=78, n=N_REF // 2)
        R = Rotation.from_euler(seq, a).as_matrix()
        R_in = rounded(R, dtype)
        for name, got in [
            ("matrix_to_euler", jaxrot.matrix_to_euler(R.astype(dtype), seq)),
            (
                "quat_to_euler",
                jaxrot.quat_to_euler(sp_as_quat(Rotation.from_euler(seq, a)).astype(dtype), seq),
            ),
        ]:
            got64 = np.asarray(got, np.float64)
            assert got.dtype == dtype
            ok = euler_ranges_ok(np.asarray(got), seq)
            assert np.all(ok), f"{name} {seq} offset {offset}: out of range {got64[~ok][:2]!r}"
            ref = R_in if name == "matrix_to_euler" else Rotation.from_euler(seq, a).as_matrix()
            assert_close(
                _compose(got64, seq),
                ref,
                10 * t,
                f"{name} {seq} offset {offset}: matrix round trip",
            )
            assert_close(
                jaxrot.euler_to_matrix(got, seq),
                ref,
                10 * t,
                f"{name} {seq} offset {offset}: euler_to_matrix round trip",
            )
            if offset == 0.0:
                assert_close(
                    got64[:, 2],
                    np.zeros(len(a)),
                    t,
                    f"{name} {seq}: third angle at gimbal lock must be 0",
                )


@pytest.mark.parametrize("seq", ["xyz", "XYZ", "zxz", "ZYZ", "yxz"])
def test_gimbal_lock_matches_scipy(seq):
    """At exact lock both set the third angle to 0, so the first angles agree too."""
    a = gimbal_euler(seq, 0.0, seed=79, n=N_REF // 2)
    R = Rotation.from_euler(seq, a)
    got = jaxrot.matrix_to_euler(R.as_matrix(), seq)
    assert_angles_close(got, _sp_euler(R, seq), 1e-12, f"{seq} at lock vs SciPy")


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_half_turn_matrices_in_range(seq):
    """Exact half-turns (entries with signed zeros) map into (-pi, pi] x range x (-pi, pi]."""
    mats = [
        np.diag([1.0, -1.0, -1.0]),
        np.diag([-1.0, 1.0, -1.0]),
        np.diag([-1.0, -1.0, 1.0]),
        -np.diag([-1.0, 1.0, 1.0]),
        -np.diag([1.0, -1.0, 1.0]),
        -np.diag([1.0, 1.0, -1.0]),
        np.eye(3),
    ]
    R = np.concatenate([np.array(mats), sample_matrices(seed=86)[: N_REF - len(mats)]])
    got = np.asarray(jaxrot.matrix_to_euler(R, seq))
    ok = euler_ranges_ok(got, seq)
    assert np.all(ok), f"{seq}: out of range {got[~ok]!r}"
    assert_close(_compose(got, seq), R, 1e-12, f"{seq} half-turn round trip")


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_outer_angles_near_pi_stay_in_range(seq, dtype):
    """First/third angles within a few ulp of ±pi (and 0) must still land in (-pi, pi]."""
    rng = np.random.default_rng(87)
    ulp = float(np.spacing(np.asarray(np.pi, dtype)))
    a = rng.choice([-np.pi, np.pi, 0.0], size=(N_REF, 3)) + rng.integers(-6, 7, (N_REF, 3)) * ulp
    a[:, 1] = (
        rng.uniform(0.1, np.pi - 0.1, N_REF) if is_proper(seq) else rng.uniform(-1.4, 1.4, N_REF)
    )
    rot = Rotation.from_euler(seq, a)
    for name, got in [
        ("matrix_to_euler", jaxrot.matrix_to_euler(rot.as_matrix().astype(dtype), seq)),
        ("quat_to_euler", jaxrot.quat_to_euler(sp_as_quat(rot).astype(dtype), seq)),
    ]:
        got = np.asarray(got)
        ok = euler_ranges_ok(got, seq)
        assert np.all(ok), (
            f"{name} {seq}: {np.sum(~ok)} of {N_REF} outputs outside (-pi, pi], e.g. "
            f"{got[~ok][0]!r} (first - pi = {got[~ok][0][0] - np.pi:.3g}, third - pi = "
            f"{got[~ok][0][2] - np.pi:.3g})"
        )


# --------------------------------------------------------------------------------------
# Variants, small angles, gimbal-lock test
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seq", AXIS_SEQS)
def test_euler_variants(seq):
    a = random_euler(seq, N_REF, 80)
    V = jaxrot.euler_variants(a, seq)
    assert V.shape == (N_REF, 4, 3, 3)
    R = _compose(a, seq)
    Rneg = _compose(-a, seq)
    T = lambda M: np.swapaxes(M, -1, -2)
    assert_close(V[:, 0], R, 1e-14, "[0] R(a): fixed axes, object")
    assert_close(V[:, 1], Rneg, 1e-14, "[1] R(-a): fixed axes, reference frame")
    assert_close(V[:, 2], T(R), 1e-14, "[2] R(a)ᵀ: rotating axes, reference frame")
    assert_close(V[:, 3], T(Rneg), 1e-14, "[3] R(-a)ᵀ: rotating axes, object")
    assert_close(V[:, 0], jaxrot.euler_to_matrix(a, seq), 1e-14, "[0] = euler_to_matrix(lower)")
    assert_close(
        V[:, 3], jaxrot.euler_to_matrix(a, seq.upper()), 1e-14, "[3] = euler_to_matrix(upper)"
    )
    assert_close(jaxrot.euler_variants(a, seq.upper()), V, 0.0, "case of seq is ignored")
    assert_close(jaxrot.euler_variants(np.rad2deg(a), seq, degrees=True), V, 1e-14, "degrees")
    # They are four different matrices in general.
    for i in range(4):
        for j in range(i + 1, 4):
            assert np.abs(np.asarray(V[:, i] - V[:, j])).max() > 0.1


def test_small_angle_matrix_formula():
    a = np.random.default_rng(81).normal(size=(N_REF, 3))
    w, p, k = a[:, 0], a[:, 1], a[:, 2]
    o = np.ones_like(w)
    expected = np.stack(
        [np.stack([o, -k, p], -1), np.stack([k, o, -w], -1), np.stack([-p, w, o], -1)], -2
    )
    M = jaxrot.small_angle_matrix(a)
    assert_close(M, expected, 0.0, "small_angle_matrix")
    assert_close(M, np.eye(3) + np.asarray(jaxrot.skew(a)), 0.0, "I + S_(w, p, k)")


@pytest.mark.parametrize("seq", ["xyz", "XYZ", "zyx"])
def test_small_angle_matrix_is_first_order(seq):
    """R(a) - (I + S_a) is second order: it shrinks 100x when the angles shrink 10x."""
    d = np.random.default_rng(82).normal(size=(N_REF, 3))
    errs = []
    for eps in (1e-2, 1e-3, 1e-4):
        a = eps * d
        err = np.abs(np.asarray(jaxrot.euler_to_matrix(a, seq) - jaxrot.small_angle_matrix(a, seq)))
        errs.append(err.max(axis=(-2, -1)))
        assert np.all(errs[-1] <= 2 * (eps * np.abs(d).max(-1)) ** 2)
    ratio = errs[0] / errs[1]
    assert np.all((ratio > 50) & (ratio < 200)), ratio
    ratio = errs[1] / errs[2]
    assert np.all((ratio > 50) & (ratio < 200)), ratio


@pytest.mark.parametrize("seq", EULER_SEQS)
def test_euler_is_gimbal_locked(seq, dtype):
    at = gimbal_euler(seq, 0.0, seed=83, n=N_REF // 2).astype(dtype)
    assert bool(jnp.all(jaxrot.euler_is_gimbal_locked(at, seq)))
    a = random_euler(seq, N_REF, 84)
    far = lock_distance(a, seq) > 1e-3
    locked = jaxrot.euler_is_gimbal_locked(a.astype(dtype), seq)
    assert locked.shape == a.shape[:-1] and locked.dtype == jnp.bool_
    assert not np.any(np.asarray(locked)[far])
    near = gimbal_euler(seq, 1e-3, seed=85, n=N_REF // 2).astype(dtype)
    assert not bool(jnp.any(jaxrot.euler_is_gimbal_locked(near, seq)))
    assert bool(jnp.all(jaxrot.euler_is_gimbal_locked(near, seq, atol=1e-2)))
    at_deg = np.rad2deg(np.asarray(at, np.float64)).astype(dtype)
    assert bool(jnp.all(jaxrot.euler_is_gimbal_locked(at_deg, seq, degrees=True)))


def test_small_angle_matrix_other_sequences():
    """For another seq the angle about each axis is summed: "zxz" gives I + S_(β, 0, α + γ)."""
    a = 1e-3 * np.random.default_rng(88).normal(size=(N_REF, 3))
    al, be, ga = a.T
    expected = np.eye(3) + np.asarray(jaxrot.skew(np.stack([be, np.zeros(N_REF), al + ga], -1)))
    for seq in ("zxz", "ZXZ"):
        M = jaxrot.small_angle_matrix(a, seq)
        assert_close(M, expected, 1e-14, f"small_angle_matrix {seq}")
        err = np.abs(np.asarray(jaxrot.euler_to_matrix(a, seq)) - expected).max(axis=(-2, -1))
        assert np.all(err <= 4 * np.abs(a).max(-1) ** 2), f"{seq}: not first order"
    perm = jaxrot.small_angle_matrix(a[:, [2, 0, 1]], "zxy")
    assert_close(perm, jaxrot.small_angle_matrix(a, "xyz"), 1e-14, "zxy = xyz permuted")
