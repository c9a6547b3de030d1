"""The convention detective against SciPy and against matrices typed from textbooks."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot
from jaxrot._tools._detective import identify_euler_convention

from .helpers import raise_type_error

AXIS_SEQS = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
GENERIC = np.array([[0.3, -0.5, 1.1], [1.2, 0.4, -0.7], [-2.0, 0.9, 0.25]])


def found(result):
    return {(m.seq, m.active, m.negated) for m in result.matches}


def check_calls(result, R, angles):
    """Every `call` string must rebuild R when evaluated."""
    ns = {"jaxrot": jaxrot, "angles": jnp.asarray(angles)}
    for m in result.matches:
        rebuilt = eval(m.call, ns)  # noqa: S307 - our own expression strings
        np.testing.assert_allclose(np.asarray(rebuilt), R, atol=1e-12, err_msg=m.call)


def c(a):
    return math.cos(a)


def s(a):
    return math.sin(a)


# --------------------------------------------------------------------------------------
# Matrices built by SciPy
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("axes", AXIS_SEQS)
def test_scipy_active_and_passive(axes):
    # SciPy's lowercase/uppercase are extrinsic/intrinsic, as in jaxrot; .inv() is the
    # reference-frame reading. A batch of three generic rotations: one convention for all.
    for seq in (axes, axes.upper()):
        proper = axes[0] == axes[2]
        angles = GENERIC.copy()
        if proper:  # middle angle of a proper Euler sequence lives in [0, pi]
            angles[:, 1] = np.abs(angles[:, 1]) + 0.3
        rot = Rotation.from_euler(seq, angles)
        R = rot.as_matrix()
        result = identify_euler_convention(R, angles)
        assert result and result.is_rotation
        # The two readings of the same matrix, and nothing else for generic angles.
        assert found(result) == {(seq, True, False), (seq.swapcase(), False, True)}
        assert (result.matches[0].seq, result.matches[0].active) == (seq, True)
        assert not result.matches[0].negated
        assert all(m.error < 1e-14 for m in result.matches)
        check_calls(result, R, angles)

        passive = identify_euler_convention(rot.inv().as_matrix(), angles)
        assert found(passive) == {(seq, False, False), (seq.swapcase(), True, True)}
        check_calls(passive, rot.inv().as_matrix(), angles)


def test_scipy_degrees_and_broadcast():
    angles_deg = np.array([10.0, 20.0, 30.0])
    R = Rotation.from_euler("ZYX", angles_deg, degrees=True).as_matrix()
    # One angle triple broadcast against a batch of four identical matrices.
    result = identify_euler_convention(np.stack([R] * 4), angles_deg, degrees=True)
    assert result.batch_shape == (4,)
    assert found(result) == {("ZYX", True, False), ("zyx", False, True)}
    assert result.matches[0].call == 'jaxrot.euler_to_matrix(angles, "ZYX", degrees=True)'
    check_calls(result, R, angles_deg)
    # Radians given but read as degrees: nothing matches.
    assert not identify_euler_convention(R, np.deg2rad(angles_deg), degrees=True)


def test_the_notes_four_variants():
    # euler_variants returns the notes' R(a), R(-a), R(a)ᵀ, R(-a)ᵀ for "xyz".
    a = GENERIC[0]
    variants = np.asarray(jaxrot.euler_variants(a, "xyz"))
    expected = {
        "R(a)": {("xyz", True, False), ("XYZ", False, True)},
        "R(-a)": {("xyz", True, True), ("XYZ", False, False)},
        "R(a)ᵀ": {("xyz", False, False), ("XYZ", True, True)},
        "R(-a)ᵀ": {("xyz", False, True), ("XYZ", True, False)},
    }
    for M, (name, want) in zip(variants, expected.items(), strict=True):
        result = identify_euler_convention(M, a)
        assert found(result) == want
        assert {m.variant for m in result.matches} == {name}


# --------------------------------------------------------------------------------------
# Matrices typed in from textbook formulas
# --------------------------------------------------------------------------------------


def notes_R321(w, p, k, *, typo=False):
    """The notes' fully expanded R3(κ) R2(φ) R1(ω), typed in entry by entry."""
    r12 = s(w) * s(p) * c(k) - c(w) * s(k)
    if typo:  # one sign flipped, as a misprint would have it
        r12 = s(w) * s(p) * c(k) + c(w) * s(k)
    return np.array(
        [
            [c(p) * c(k), r12, c(w) * s(p) * c(k) + s(w) * s(k)],
            [c(p) * s(k), s(w) * s(p) * s(k) + c(w) * c(k), c(w) * s(p) * s(k) - s(w) * c(k)],
            [-s(p), s(w) * c(p), c(w) * c(p)],
        ]
    )


def test_notes_expanded_matrix():
    w, p, k = 0.2, -0.4, 0.9
    R = notes_R321(w, p, k)
    result = identify_euler_convention(R, [w, p, k])
    assert found(result) == {("xyz", True, False), ("XYZ", False, True)}
    assert result.matches[0].product == "R3(c) R2(b) R1(a)"
    assert "extrinsic xyz (fixed axes), active, angles as given" == result.matches[0].name


def test_misprinted_matrix_matches_nothing_and_reports_the_nearest():
    w, p, k = 0.2, -0.4, 0.05  # small angles: many conventions are about as close
    R = notes_R321(w, p, k, typo=True)
    result = identify_euler_convention(R, [w, p, k])
    assert not result and len(result) == 0 and result.matches == ()
    assert not result.is_rotation  # a sign flip breaks orthogonality
    # The nearest candidate is the intended convention, wrong in exactly the misprinted
    # entry, by exactly the misprint.
    near = result.nearest
    assert (near.seq, near.active, near.negated) == ("xyz", True, False)
    assert near.mismatched_entries == ("r12",)
    np.testing.assert_allclose(near.error, 2 * abs(c(w) * s(k)), rtol=1e-12)
    assert all(len(m.mismatched_entries) > 1 for m in result.candidates[2:])
    text = str(result)
    assert "NO convention" in text and "nearest" in text and "not a rotation" in text
    assert "wrong entries: r12" in text
    assert 'jaxrot.euler_to_matrix(angles, "xyz")' in text
    d = result.to_dict()
    assert d["found"] is False and d["nearest"]["seq"] == "xyz"


def aerospace_dcm(yaw, pitch, roll):
    """NED -> body direction cosine matrix (Stevens & Lewis, Aircraft Control and
    Simulation, eq. 1.3-20): the reference-frame rotation for yaw ψ, pitch θ, roll φ."""
    ps, th, ph = yaw, pitch, roll
    return np.array(
        [
            [c(th) * c(ps), c(th) * s(ps), -s(th)],
            [
                s(ph) * s(th) * c(ps) - c(ph) * s(ps),
                s(ph) * s(th) * s(ps) + c(ph) * c(ps),
                s(ph) * c(th),
            ],
            [
                c(ph) * s(th) * c(ps) + s(ph) * s(ps),
                c(ph) * s(th) * s(ps) - s(ph) * c(ps),
                c(ph) * c(th),
            ],
        ]
    )


def test_aerospace_yaw_pitch_roll():
    yaw, pitch, roll = 0.7, -0.3, 0.45
    C = aerospace_dcm(yaw, pitch, roll)
    # Angles in the order yaw, pitch, roll: intrinsic ZYX read as a frame rotation.
    r = identify_euler_convention(C, [yaw, pitch, roll])
    assert found(r) == {("ZYX", False, False), ("zyx", True, True)}
    assert r.matches[0].call == 'jaxrot.euler_to_matrix(angles, "ZYX").swapaxes(-1, -2)'
    # Angles in the order roll, pitch, yaw: the same matrix is passive extrinsic xyz.
    r = identify_euler_convention(C, [roll, pitch, yaw])
    assert found(r) == {("xyz", False, False), ("XYZ", True, True)}
    # The body -> NED matrix (the transpose) is the active intrinsic ZYX rotation.
    r = identify_euler_convention(C.T, [yaw, pitch, roll])
    assert found(r) == {("ZYX", True, False), ("zyx", False, True)}
    check_calls(r, C.T, [yaw, pitch, roll])
    # A misprint in entry (2, 3) of the frame rotation: the nearest candidates are the two
    # readings of the intended matrix, and both point at r23 (not at its transpose).
    C_bad = C.copy()
    C_bad[1, 2] = -C_bad[1, 2]
    r = identify_euler_convention(C_bad, [yaw, pitch, roll])
    assert not r
    assert {(m.seq, m.active, m.negated) for m in r.candidates[:2]} == {
        ("ZYX", False, False),
        ("zyx", True, True),
    }
    assert [m.mismatched_entries for m in r.candidates[:2]] == [("r23",), ("r23",)]


def goldstein_zxz(phi, theta, psi):
    """Goldstein, Classical Mechanics (3rd ed.), eq. 4.47: the x-convention Euler-angle
    matrix A, which maps space coordinates to body coordinates (a frame rotation)."""
    return np.array(
        [
            [
                c(psi) * c(phi) - c(theta) * s(phi) * s(psi),
                c(psi) * s(phi) + c(theta) * c(phi) * s(psi),
                s(psi) * s(theta),
            ],
            [
                -s(psi) * c(phi) - c(theta) * s(phi) * c(psi),
                -s(psi) * s(phi) + c(theta) * c(phi) * c(psi),
                c(psi) * s(theta),
            ],
            [s(theta) * s(phi), -s(theta) * c(phi), c(theta)],
        ]
    )


def test_goldstein_passive_zxz():
    phi, theta, psi = 0.4, 1.1, -0.8
    A = goldstein_zxz(phi, theta, psi)
    r = identify_euler_convention(A, [phi, theta, psi])
    assert found(r) == {("ZXZ", False, False), ("zxz", True, True)}
    assert r.matches[0].name == "intrinsic ZXZ (rotating axes), passive, angles as given"
    assert r.matches[0].product == "R3(-c) R1(-b) R3(-a)"


# --------------------------------------------------------------------------------------
# Batches, ties, dtypes, errors
# --------------------------------------------------------------------------------------


def test_batch_must_fit_every_pair():
    angles = GENERIC
    R = np.asarray(jaxrot.euler_to_matrix(angles, "xyz"))
    R_mixed = R.copy()
    R_mixed[1] = np.asarray(jaxrot.euler_to_matrix(angles[1], "zyx"))
    r = identify_euler_convention(R_mixed, angles)
    assert not r
    # The per-pair fits exist, but no single convention fits all three.
    assert identify_euler_convention(R_mixed[0], angles[0])
    assert identify_euler_convention(R_mixed[1], angles[1])
    errors = [m.error for m in r.candidates]
    assert errors == sorted(errors) and len(errors) == 96


def test_identity_matches_all_96():
    r = identify_euler_convention(np.eye(3), np.zeros(3))
    assert len(r) == 96 and len({(m.seq, m.active, m.negated) for m in r}) == 96
    # Ties are broken in favour of the plainest reading.
    assert r[0].active and not r[0].negated
    # A rotation about y alone, as the middle angle: every sequence with y in the middle
    # (xyz zyx xyx zyz), extrinsic or intrinsic, in its two readings.
    r = identify_euler_convention(np.asarray(jaxrot.ry(0.7)), [0.0, 0.7, 0.0])
    assert {m.seq.lower() for m in r} == {"xyz", "zyx", "xyx", "zyz"} and len(r) == 16


def test_float32_default_tolerance():
    angles = jnp.asarray(GENERIC[1], dtype=jnp.float32)
    R = jaxrot.euler_to_matrix(angles, "YZX")
    assert R.dtype == jnp.float32
    r = identify_euler_convention(R, angles)
    assert r.atol == pytest.approx(float(np.finfo(np.float32).eps) ** 0.5)
    assert found(r) == {("YZX", True, False), ("yzx", False, True)}


def test_rounded_matrix_needs_atol():
    angles = GENERIC[2]
    R = np.round(np.asarray(jaxrot.euler_to_matrix(angles, "zxy")), 4)
    assert not identify_euler_convention(R, angles)
    r = identify_euler_convention(R, angles, atol=1e-3)
    assert found(r) == {("zxy", True, False), ("ZXY", False, True)}


def test_nan_matches_nothing():
    R = np.full((3, 3), np.nan)
    r = identify_euler_convention(R, [0.1, 0.2, 0.3])
    assert not r and math.isnan(r.nearest.error)


def test_errors():
    with pytest.raises(ValueError, match=r"identify_euler_convention.*`R`.*\(\.\.\., 3, 3\)"):
        identify_euler_convention(np.eye(4), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"`angles`.*\(\.\.\., 3\)"):
        identify_euler_convention(np.eye(3), [0.0, 0.0])
    with pytest.raises(ValueError, match="broadcast"):
        identify_euler_convention(np.zeros((2, 3, 3)), np.zeros((3, 3)))
    with pytest.raises(TypeError, match="outside jit"):
        jax.jit(identify_euler_convention)(jnp.eye(3), jnp.zeros(3))


def test_bad_options():
    R, a = np.eye(3), np.zeros(3)
    for bad in (-1e-3, -1e-300, -np.inf, np.inf, np.nan):
        with pytest.raises(ValueError) as info:
            identify_euler_convention(R, a, atol=bad)
        msg = str(info.value)
        assert msg.startswith("identify_euler_convention: argument `atol`"), msg
        assert ">= 0" in msg
    fn = "identify_euler_convention"
    for bad in ("1e-3", True, np.array([1e-3, 1e-3]), 1j):
        msg = raise_type_error(identify_euler_convention, fn, "atol", R, a, atol=bad)
        assert msg.startswith(f"{fn}: argument `atol`"), msg
    for bad in ("no", "yes", "", 1, 0, None, jnp.asarray(True)):
        msg = raise_type_error(identify_euler_convention, fn, "degrees", R, a, degrees=bad)
        assert msg.startswith(f"{fn}: option `degrees`"), msg
    with pytest.raises(TypeError, match=r"identify_euler_convention: argument `R` must be real"):
        identify_euler_convention(R + 0j, a)
    # Valid spellings: 0 is an exact match, NumPy scalars and bools are fine.
    r = identify_euler_convention(R, a, atol=0)
    assert r.atol == 0.0 and len(r) == 96
    r = identify_euler_convention(R, [0.0, 0.0, 90.0], atol=np.float32(1e-6), degrees=np.bool_(1))
    assert r.degrees is True and type(r.atol) is float
    assert found(r) == found(identify_euler_convention(R, [0.0, 0.0, np.pi / 2], atol=1e-6))


@pytest.mark.parametrize("atol", [1e-12, 1e-9, 1e-6, 1e-4, 1e-2])
def test_is_rotation_whenever_a_candidate_matches(atol):
    """A rotation with every entry moved by at most `atol` (random moves and the worst
    corners, ±atol everywhere) still matches its convention within `atol`, so it must
    count as a rotation at that `atol`; moved by 10 atol along R it must not."""
    rng = np.random.default_rng(int(-math.log10(atol)))
    angles = rng.uniform(-1.5, 1.5, (64, 3))
    R = Rotation.from_euler("ZXY", angles).as_matrix()
    E = rng.uniform(-1, 1, R.shape)
    E[:16] = np.sign(E[:16])  # corners
    E[16:32] = np.sign(R[16:32])  # along the entries: grows every column
    moved = R + 0.999 * atol * E  # a margin for the rounding of R itself
    r = identify_euler_convention(moved, angles, atol=atol)
    assert ("ZXY", True, False) in found(r)
    assert r.is_rotation, (r.orthogonality_error, r.determinant)
    scaled = R * (1 + 10 * atol)  # orthogonality error ~ 20 atol
    assert not identify_euler_convention(scaled, angles, atol=atol).is_rotation
