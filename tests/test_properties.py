"""Property tests (hypothesis): round trips between every pair of representations, the
homomorphism quaternion -> matrix, and the double cover.

Every property calls one function jitted once at import (without backend optimisation:
each runs on one small input at a time), on fixed shapes, so the examples
never recompile. The number of examples is the hypothesis profile's (tests/conftest.py:
"ci" by default, HYPOTHESIS_PROFILE=dev for more).
"""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import jaxrot

from .helpers import euler_ranges_ok, fast_jit, is_proper, lock_distance, wrap

SETTINGS = settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
PROP_SEQS = ("xyz", "ZYX", "yxy")
TOL = 1e-9  # float64; looser than the reference tests because of extreme inputs

_coef = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quats = hnp.arrays(np.float64, 4, elements=_coef).filter(lambda q: np.linalg.norm(q) > 0.1)
vectors = hnp.arrays(np.float64, 3, elements=st.floats(-4.0, 4.0, allow_nan=False))
unit_axes = hnp.arrays(np.float64, 3, elements=_coef).filter(lambda v: np.linalg.norm(v) > 0.1)
angles = st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False)


def _sign_close(a, b, tol=TOL):
    a, b = np.asarray(a), np.asarray(b)
    return min(np.abs(a - b).max(), np.abs(a + b).max()) <= tol


# --------------------------------------------------------------------------------------
# All conversions of one rotation, in one jitted program
# --------------------------------------------------------------------------------------


@fast_jit
def _from_quat(q):
    """Every representation computed from q, and every conversion back."""
    M = jaxrot.quat_to_matrix(q)
    v = jaxrot.quat_to_rotvec(q)
    ax, an = jaxrot.quat_to_axis_angle(q)
    out = {
        "M": M,
        "v": v,
        "axis": ax,
        "angle": an,
        # quaternion -> Y -> quaternion
        "q_M": jaxrot.matrix_to_quat(M),
        "q_v": jaxrot.rotvec_to_quat(v),
        "q_A": jaxrot.axis_angle_to_quat(ax, an),
        # matrix -> Y -> matrix
        "M_q": jaxrot.quat_to_matrix(jaxrot.matrix_to_quat(M)),
        "M_v": jaxrot.rotvec_to_matrix(jaxrot.matrix_to_rotvec(M)),
        "M_A": jaxrot.axis_angle_to_matrix(*jaxrot.matrix_to_axis_angle(M)),
        # rotation vector -> Y -> rotation vector
        "v_M": jaxrot.matrix_to_rotvec(jaxrot.rotvec_to_matrix(v)),
        "v_q": jaxrot.quat_to_rotvec(jaxrot.rotvec_to_quat(v)),
        # rotation vector <-> axis-angle (v = angle * axis)
        "v_A": an * ax,
        "M_of_v": jaxrot.rotvec_to_matrix(v),
        "M_of_A": jaxrot.axis_angle_to_matrix(ax, an),
        # axis-angle -> Y -> axis-angle
        "A_M": jaxrot.matrix_to_axis_angle(jaxrot.axis_angle_to_matrix(ax, an)),
        "A_q": jaxrot.quat_to_axis_angle(jaxrot.axis_angle_to_quat(ax, an)),
    }
    for seq in PROP_SEQS:
        e = jaxrot.quat_to_euler(q, seq)
        Me = jaxrot.euler_to_matrix(e, seq)
        out[f"e_{seq}"] = e
        out[f"eM_{seq}"] = jaxrot.matrix_to_euler(M, seq)
        out[f"M_e_{seq}"] = Me  # matrix -> euler -> matrix
        out[f"q_e_{seq}"] = jaxrot.euler_to_quat(e, seq)  # quat -> euler -> quat
        out[f"e_M_{seq}"] = jaxrot.matrix_to_euler(Me, seq)  # euler -> matrix -> euler
        out[f"e_q_{seq}"] = jaxrot.quat_to_euler(jaxrot.euler_to_quat(e, seq), seq)
        out[f"e_v_{seq}"] = jaxrot.matrix_to_euler(
            jaxrot.rotvec_to_matrix(jaxrot.matrix_to_rotvec(Me)), seq
        )  # euler -> rotvec -> euler
        out[f"v_e_{seq}"] = jaxrot.matrix_to_rotvec(Me)  # rotvec -> euler -> rotvec
        out[f"A_e_{seq}"] = jaxrot.matrix_to_axis_angle(Me)  # axis-angle -> euler -> axis-angle
    return out


@SETTINGS
@given(quats)
def test_round_trips_between_all_representations(q):
    o = jax.tree_util.tree_map(np.asarray, _from_quat(q))
    qn = q / np.linalg.norm(q)
    M, v, ax, an = o["M"], o["v"], o["axis"], o["angle"]
    assert 0.0 <= an <= np.pi
    assert np.linalg.norm(v) <= np.pi + 1e-12
    # Quaternions come back up to sign, and canonical.
    for k in ("q_M", "q_v", "q_A"):
        assert _sign_close(o[k], qn), (k, o[k], qn)
        assert o[k][0] >= 0, k
    # Matrices come back exactly.
    for k in ("M_q", "M_v", "M_A", "M_of_v", "M_of_A"):
        assert np.abs(o[k] - M).max() <= TOL, k
    # Rotation vectors: exactly, except that v and -v coincide at a half-turn.
    near_pi = np.linalg.norm(v) > np.pi - 1e-6
    for k in ("v_M", "v_q", "v_A"):
        ok = _sign_close(o[k], v) if near_pi else np.abs(o[k] - v).max() <= TOL
        assert ok, (k, o[k], v)
    # Axis-angle: the angle always; the axis where it is defined.
    for k in ("A_M", "A_q"):
        ax2, an2 = o[k]
        assert abs(an2 - an) <= TOL, k
        if 1e-6 < an < np.pi - 1e-6:
            assert np.abs(ax2 - ax).max() <= TOL, (k, ax2, ax)
        elif an >= np.pi - 1e-6:
            assert _sign_close(ax2, ax), (k, ax2, ax)
    for seq in PROP_SEQS:
        e = o[f"e_{seq}"]
        assert euler_ranges_ok(e, seq), (seq, e)
        assert np.abs(o[f"M_e_{seq}"] - M).max() <= TOL, seq
        assert _sign_close(o[f"q_e_{seq}"], qn), seq
        # Angles come back themselves away from gimbal lock, else as the same matrix.
        if lock_distance(e, seq) > 1e-4:
            for k in (f"e_M_{seq}", f"e_q_{seq}", f"e_v_{seq}", f"eM_{seq}"):
                assert np.abs(wrap(o[k] - e)).max() <= 1e-8, (k, o[k], e)
        v_e = o[f"v_e_{seq}"]
        assert _sign_close(v_e, v) if near_pi else np.abs(v_e - v).max() <= TOL, seq
        assert abs(o[f"A_e_{seq}"][1] - an) <= TOL, seq


@fast_jit
def _from_euler(e_tait_bryan, e_proper):
    out = {}
    for seq in PROP_SEQS:
        e = e_proper if is_proper(seq) else e_tait_bryan
        out[seq] = jaxrot.matrix_to_euler(jaxrot.euler_to_matrix(e, seq), seq)
        out[seq + "_q"] = jaxrot.quat_to_euler(jaxrot.euler_to_quat(e, seq), seq)
    return out


@SETTINGS
@given(st.floats(-np.pi, np.pi), st.floats(0.0, np.pi), st.floats(-np.pi, np.pi))
def test_euler_round_trip_from_angles(a, b, c):
    """Angles in the documented ranges come back (away from lock) for each convention."""
    out = jax.tree_util.tree_map(
        np.asarray, _from_euler(np.array([a, b - np.pi / 2, c]), np.array([a, b, c]))
    )
    for seq in PROP_SEQS:
        mid = b if is_proper(seq) else b - np.pi / 2
        e = np.array([a, mid, c])
        if lock_distance(e, seq) < 1e-4:
            continue
        for k in (seq, seq + "_q"):
            assert np.abs(wrap(out[k] - e)).max() <= 1e-8, (k, out[k], e)


@SETTINGS
@given(vectors)
def test_rotvec_round_trip(v):
    """|v| < pi: log(exp(v)) = v; otherwise the same rotation with |log| <= pi."""
    R, back, R_back = (np.asarray(a) for a in _exp_log_exp(v))
    n = np.linalg.norm(v)
    if n < np.pi - 1e-6:
        assert np.abs(back - v).max() <= TOL
    assert np.linalg.norm(back) <= np.pi + 1e-12
    assert np.abs(R_back - R).max() <= TOL


@fast_jit
def _exp_log_exp(v):
    R = jaxrot.rotvec_to_matrix(v)
    back = jaxrot.matrix_to_rotvec(R)
    return R, back, jaxrot.rotvec_to_matrix(back)


@SETTINGS
@given(unit_axes, angles)
def test_axis_angle_round_trip(axis, angle):
    """R(r, α) = R(-r, -α); the recovered (axis, angle) rebuilds R."""
    R, R2, (ax, an), R3 = jax.tree_util.tree_map(np.asarray, _axis_angle(axis, angle))
    assert np.abs(R - R2).max() <= TOL
    assert 0 <= an <= np.pi
    assert np.abs(R3 - R).max() <= TOL


@fast_jit
def _axis_angle(axis, angle):
    R = jaxrot.axis_angle_to_matrix(axis, angle)
    ax, an = jaxrot.matrix_to_axis_angle(R)
    return (
        R,
        jaxrot.axis_angle_to_matrix(-axis, -angle),
        (ax, an),
        jaxrot.axis_angle_to_matrix(ax, an),
    )


# --------------------------------------------------------------------------------------
# Homomorphism and double cover
# --------------------------------------------------------------------------------------


@fast_jit
def _algebra(q, r, v):
    return {
        "R_rq": jaxrot.quat_to_matrix(jaxrot.quat_multiply(r, q)),
        "Rr_Rq": jaxrot.quat_to_matrix(r) @ jaxrot.quat_to_matrix(q),
        "R_q": jaxrot.quat_to_matrix(q),
        "R_mq": jaxrot.quat_to_matrix(-q),
        "rot_rq": jaxrot.quat_rotate(jaxrot.quat_multiply(r, q), v),
        "rot_r_rot_q": jaxrot.quat_rotate(r, jaxrot.quat_rotate(q, v)),
        "d_q_mq": jaxrot.quat_distance(q, -q),
        "q_from_R": jaxrot.matrix_to_quat(jaxrot.quat_to_matrix(q)),
        "q_from_Rm": jaxrot.matrix_to_quat(jaxrot.quat_to_matrix(-q)),
        "v_q": jaxrot.quat_to_rotvec(q),
        "v_mq": jaxrot.quat_to_rotvec(-q),
        "e_q": jaxrot.quat_to_euler(q, "zyx"),
        "e_mq": jaxrot.quat_to_euler(-q, "zyx"),
        "inv": jaxrot.quat_to_matrix(jaxrot.quat_inverse(q)),
    }


@SETTINGS
@given(quats, quats, vectors)
def test_homomorphism(q, r, v):
    """R(r q) = R(r) R(q): "q first, then r"; likewise for quat_rotate."""
    o = jax.tree_util.tree_map(np.asarray, _algebra(q, r, v))
    assert np.abs(o["R_rq"] - o["Rr_Rq"]).max() <= TOL
    assert np.abs(o["rot_rq"] - o["rot_r_rot_q"]).max() <= TOL * (1 + np.abs(v).max())
    assert np.abs(o["inv"] - o["R_q"].T).max() <= TOL, "R(q⁻¹) = R(q)ᵀ"


@SETTINGS
@given(quats, quats, vectors)
def test_double_cover(q, r, v):
    """q and -q are one rotation: same matrix, distance 0, same canonical quaternion, log."""
    o = jax.tree_util.tree_map(np.asarray, _algebra(q, r, v))
    assert np.abs(o["R_q"] - o["R_mq"]).max() <= TOL
    assert o["d_q_mq"] <= 1e-7
    assert np.abs(o["q_from_R"] - o["q_from_Rm"]).max() <= TOL
    assert _sign_close(o["q_from_R"], q / np.linalg.norm(q))
    if np.linalg.norm(o["v_q"]) < np.pi - 1e-6:
        assert np.abs(o["v_q"] - o["v_mq"]).max() <= TOL
    assert (
        np.abs(wrap(o["e_q"] - o["e_mq"])).max() <= 1e-6
        or np.abs(
            np.asarray(jaxrot.euler_to_matrix(o["e_q"], "zyx"))
            - np.asarray(jaxrot.euler_to_matrix(o["e_mq"], "zyx"))
        ).max()
        <= TOL
    )


@SETTINGS
@given(quats, st.floats(0.01, 100.0), st.booleans())
def test_scale_invariance(q, s, negate):
    s = -s if negate else s
    R1, R2 = _scaled(q, s)
    assert np.abs(np.asarray(R1) - np.asarray(R2)).max() <= TOL


@fast_jit
def _scaled(q, s):
    return jaxrot.quat_to_matrix(q), jaxrot.quat_to_matrix(s * q)


def test_jitted_once():
    """The properties above reuse one compiled program each (no per-example retracing)."""
    q = jnp.array([0.3, -0.2, 0.5, 0.1])
    _from_quat(q)
    before = _from_quat._cache_size()
    for k in range(3):
        _from_quat(q * (k + 1))
    assert _from_quat._cache_size() == before
