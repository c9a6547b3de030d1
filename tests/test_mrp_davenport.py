"""Modified Rodrigues parameters, Davenport angles and the shortest arc between two
directions: SciPy agreement (float64), the documented identities, special points, ranges
and bad values. Each test runs its cases as one compiled program and checks the values
with NumPy afterwards. Batch shapes, jit, vmap, dtypes and NaN input: the registry tests;
derivatives at the special points: test_gradients (cases mrp, davenport_*, quat_shortest_arc,
and quat_to_mrp, matrix_to_mrp in the quat and matrix cases).
"""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxrot

from .helpers import (
    EULER_SEQS,
    assert_angles_close,
    assert_close,
    assert_quat_canonical,
    assert_quat_close,
    fast_jit,
    gimbal_euler,
    random_euler,
    random_quats,
    random_unit_vectors,
    sp_quat_to_matrix,
    special_quats,
)

TOL = 1e-12


def _xyzw(q):
    return np.roll(np.asarray(q, np.float64), -1, -1)


def _wxyz(q):
    return np.roll(np.asarray(q, np.float64), 1, -1)


# --------------------------------------------------------------------------------------
# Modified Rodrigues parameters
# --------------------------------------------------------------------------------------


def test_mrp_scipy_identities_and_special_points():
    q = np.concatenate([random_quats(1000, seed=60), special_quats()])
    # Non-unit scales; and MRPs of every size: |p| < 1, = 1, > 1, and beyond |p|^2's overflow.
    qs = q * np.random.default_rng(61).uniform(0.5, 2.0, (len(q), 1))
    p = random_unit_vectors(1000, seed=62) * np.random.default_rng(63).uniform(0, 2, (1000, 1))
    p_big = np.array([[1e200, 0.0, 0.0], [3e160, -4e160, 0.0], [0.0, 0.0, -1e308]])
    R = sp_quat_to_matrix(q)

    @fast_jit
    def run(q, qs, p, p_big, R):
        pq = jaxrot.quat_to_mrp(qs)
        n2 = jnp.sum(p * p, -1, keepdims=True)
        return {
            "quat_to_mrp": pq,
            "quat_to_mrp(-q)": jaxrot.quat_to_mrp(-qs),
            "round_trip": jaxrot.mrp_to_quat(pq),
            "canonical": jaxrot.quat_canonicalize(q),
            "axis_angle": jaxrot.quat_to_axis_angle(q),
            "mrp_to_quat": jaxrot.mrp_to_quat(p),
            "shadow": jaxrot.mrp_to_quat(-p / n2),
            "mrp_to_matrix": jaxrot.mrp_to_matrix(p),
            "big": jaxrot.mrp_to_quat(p_big),
            "big_matrix": jaxrot.mrp_to_matrix(p_big),
            "matrix_to_mrp": jaxrot.matrix_to_mrp(R),
            "matrix_round_trip": jaxrot.mrp_to_matrix(jaxrot.matrix_to_mrp(R)),
        }

    out = run(q, qs, p, p_big, R)
    pq = np.asarray(out["quat_to_mrp"])
    # SciPy's as_mrp, with its rule at w = 0 (the w = 0 rows of special_quats, both signs).
    assert_close(pq, Rotation.from_quat(_xyzw(qs)).as_mrp(), TOL, "quat_to_mrp vs SciPy")
    w0 = q[:, 0] == 0
    assert w0.sum() >= 9
    assert_close(pq[w0], q[w0, 1:], TOL, "w = 0: p is the vector part as given")
    # p = q_vec / (1 + w) for w >= 0, -q_vec / (1 - w) for w < 0; |p| <= 1; q and -q agree
    # except at w = 0.
    sign = np.where(q[:, :1] < 0, -1.0, 1.0)
    assert_close(pq, sign * q[:, 1:] / (1 + sign * q[:, :1]), TOL, "the formula")
    assert np.all(np.linalg.norm(pq, axis=-1) <= 1 + 1e-15)
    assert_close(np.asarray(out["quat_to_mrp(-q)"])[~w0], pq[~w0], TOL, "q and -q")
    assert_close(np.asarray(out["quat_to_mrp(-q)"])[w0], -pq[w0], TOL, "q and -q at w = 0")
    # p = axis tan(theta / 4), theta in [0, pi].
    axis, angle = (np.asarray(x) for x in out["axis_angle"])
    # (Within 2 ulp of a half-turn quat_to_axis_angle canonicalises the axis.)
    off = np.abs(q[:, 0]) > 1e-15
    assert_close(pq[off], (axis * np.tan(angle / 4)[:, None])[off], TOL, "axis tan(theta/4)")
    # mrp_to_quat(quat_to_mrp(q)) == quat_canonicalize(q / |q|), canonical; at half-turns
    # (|w| of rounding size) the two may round w to 0 differently: up to the sign there.
    assert_quat_close(out["round_trip"], out["canonical"], TOL, "round trip")
    assert_close(np.asarray(out["round_trip"])[off], np.asarray(out["canonical"])[off], TOL)
    assert_quat_canonical(out["round_trip"])
    # mrp_to_quat vs SciPy's from_mrp (up to the sign: SciPy's is not canonical).
    qp = np.asarray(out["mrp_to_quat"])
    assert_quat_close(qp, _wxyz(Rotation.from_mrp(p).as_quat()), TOL, "mrp_to_quat vs SciPy")
    assert_quat_canonical(qp)
    # q = (1 - |p|^2, 2 p) / (1 + |p|^2), times -1 where |p| > 1 (canonical).
    n2 = np.sum(p * p, -1, keepdims=True)
    formula = np.concatenate([1 - n2, 2 * p], -1) / (1 + n2) * np.where(n2 > 1, -1.0, 1.0)
    assert_close(qp, formula, TOL, "the formula")
    assert_quat_close(out["shadow"], qp, TOL, "the shadow set -p/|p|^2")
    assert_close(out["mrp_to_matrix"], Rotation.from_mrp(p).as_matrix(), TOL, "mrp_to_matrix")
    # Beyond the overflow of |p|^2: the rotation by nearly 2 pi, the identity.
    assert_close(out["big"], np.tile([1.0, 0, 0, 0], (3, 1)), TOL, "huge p")
    assert_close(out["big_matrix"], np.tile(np.eye(3), (3, 1, 1)), TOL, "huge p matrix")
    # matrix_to_mrp: as SciPy's from_matrix(R).as_mrp() away from half-turns (there the sign
    # of the axis is matrix_to_quat's); the round trip everywhere.
    pm = np.asarray(out["matrix_to_mrp"])
    sp = Rotation.from_matrix(R).as_mrp()
    half = np.abs(np.linalg.norm(sp, axis=-1) - 1) < 1e-9
    assert_close(pm[~half], sp[~half], TOL, "matrix_to_mrp vs SciPy")
    assert_close(np.abs(pm[half]), np.abs(sp[half]), TOL, "matrix_to_mrp at half-turns")
    assert_close(out["matrix_round_trip"], R, TOL, "mrp_to_matrix(matrix_to_mrp(R))")


def test_mrp_exact_points():
    e = np.eye(3)
    out = fast_jit(
        lambda: (
            jaxrot.mrp_to_quat(jnp.zeros(3)),
            jaxrot.mrp_to_quat(e),
            jaxrot.mrp_to_quat(-e),
            jaxrot.mrp_to_quat(jnp.array([np.tan(np.pi / 8), 0.0, 0.0])),
            jaxrot.quat_to_mrp(jnp.array([1.0, 0.0, 0.0, 0.0])),
            jaxrot.mrp_to_quat(jnp.array([np.inf, 0.0, 0.0])),
        )
    )()
    assert_close(out[0], [1.0, 0, 0, 0], 0.0, "identity")
    # |p| = 1: the half-turn about p (canonical: the axis' first non-zero component > 0).
    assert_close(out[1], np.concatenate([np.zeros((3, 1)), e], -1), 0.0, "half-turns")
    assert_close(out[2], np.concatenate([np.zeros((3, 1)), e], -1), 0.0, "half-turns, -p")
    assert_close(out[3], [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0], TOL, "a quarter turn")
    assert_close(out[4], np.zeros(3), 0.0, "mrp of the identity")
    assert np.all(np.isnan(out[5]))


# --------------------------------------------------------------------------------------
# Davenport angles
# --------------------------------------------------------------------------------------


def _random_axes(n, seed):
    """n triples of rows with n2 orthogonal to n1 and n3, not coordinate axes, lengths
    0.5 to 2; and the middle-angle range parameter lambda of each order."""
    rng = np.random.default_rng(seed + 1)
    n2 = random_unit_vectors(n, seed)

    def perpendicular():
        a = rng.normal(size=(n, 3))
        a = a - np.sum(a * n2, -1, keepdims=True) * n2
        return a / np.linalg.norm(a, axis=-1, keepdims=True)

    n1, n3 = perpendicular(), perpendicular()
    # One triple with n3 = n1 and one with n3 = -n1 (lambda = 0 and pi).
    n3[0], n3[1] = n1[0], -n1[1]
    axes = np.stack([n1, n2, n3], -2) * rng.uniform(0.5, 2.0, (n, 3, 1))
    lam = {
        "extrinsic": np.arctan2(np.sum(n3 * np.cross(n1, n2), -1), np.sum(n3 * n1, -1)),
        "intrinsic": np.arctan2(np.sum(n1 * np.cross(n3, n2), -1), np.sum(n1 * n3, -1)),
    }
    # n3 = n1 and n3 = -n1: lambda is 0 and pi (the rounded triple products are taken as 0).
    for o in lam:
        lam[o][:2] = 0.0, np.pi
    return axes, lam


def _lock_angles(lam, n, seed):
    """(len(lam), n, 3) angles with the middle one at both ends of its range."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, (len(lam), n, 3))
    sgn = np.where(lam >= 0, 1.0, -1.0)[:, None]
    ends = np.where(np.arange(n) % 2 == 0, 0.0, np.pi)[None, :]
    a[..., 1] = sgn * (ends - np.abs(lam)[:, None])
    return a


ORDERS = ("extrinsic", "intrinsic")


# At gimbal lock, compiled with --xla_backend_optimization_level=0 (the suite's
# conftest.FAST_XLA_FLAGS), a few results are wrong rotations, not rounding: in
# test_davenport_matches_scipy's lock program one or two of the 96 extrinsic cases come
# back as another rotation (in one, the proper-Euler middle angle 2*atan2(~1e-17, ~1)
# came out as pi/2; the round trips miss the quaternions by 0.50-0.62). Measured
# 2026-12-20 with tools/repro_opt0_lock.py: opt level 0 reproduces it, alone or with the
# classic emitters; the classic emitters alone and XLA's default options give every
# result right; with jnp.arctan2 in place of the polynomial atan2 of `_numerics._trig`
# one case still fails with both options (none at opt level 0 alone). The same
# functions on the same quaternions in a smaller program are right, and the polynomial
# atan2 compiled at opt level 0 is within 4.4e-16 of NumPy's on 400k pairs. So it
# depends on the surrounding program (an XLA:CPU problem at opt level 0 is suspected,
# not proven), and this file runs in the default-pipeline lane
# (conftest.PIPELINE_FILES), with the compiler as users get it.


def _lock_checks(checks):
    """The gimbal-lock assertions, run after the others."""
    for check in checks:
        check()


def test_davenport_matches_scipy():
    n_axes, n = 12, 60
    axes, lam = _random_axes(n_axes, seed=70)
    angles = np.random.default_rng(71).uniform(-np.pi, np.pi, (n_axes, n, 3))
    q = random_quats(n_axes * n, seed=72).reshape(n_axes, n, 4)
    locks = {o: _lock_angles(lam[o], 8, seed=73) for o in ORDERS}

    @fast_jit
    def run(axes, angles, q):
        out = {}
        A = axes[:, None]  # (n_axes, 1, 3, 3): broadcast against n rotations
        for o in ORDERS:
            out[o + ".to_quat"] = jaxrot.davenport_to_quat(A, angles, order=o)
            a = jaxrot.quat_to_davenport(q, A, order=o)
            out[o + ".angles"] = a
            out[o + ".round_trip"] = jaxrot.davenport_to_quat(A, a, order=o)
            # SciPy's short names, and degrees.
            out[o + ".short"] = jaxrot.quat_to_davenport(q, A, order=o[0])
            out[o + ".degrees"] = jaxrot.davenport_to_quat(
                A, jnp.rad2deg(angles), order=o[0], degrees=True
            )
            out[o + ".angles_degrees"] = jaxrot.quat_to_davenport(q, A, order=o, degrees=True)
        out["canonical"] = jaxrot.quat_canonicalize(q)
        return out

    @fast_jit
    def run_lock(axes, locks):
        out = {}
        A = axes[:, None]
        for o in ORDERS:
            ql = jaxrot.davenport_to_quat(A, locks[o], order=o)
            out[o + ".lock_q"] = ql
            out[o + ".lock"] = jaxrot.quat_to_davenport(ql, A, order=o)
            out[o + ".lock_round_trip"] = jaxrot.davenport_to_quat(A, out[o + ".lock"], order=o)
        return out

    out = {**run(axes, angles, q), **run_lock(axes, locks)}
    lock_checks = []
    for o in ORDERS:
        for k in range(n_axes):
            sp_q = Rotation.from_davenport(axes[k], o, angles[k]).as_quat()
            assert_quat_close(out[o + ".to_quat"][k], _wxyz(sp_q), TOL, f"{o} from_davenport {k}")
            sp_a = Rotation.from_quat(_xyzw(q[k])).as_davenport(axes[k], o)
            # n3 = +-n1 (rows 0, 1): SciPy's lambda has the sign of a rounding error, and
            # with it the range of its middle angle; jaxrot's is fixed (the round trip and
            # the ranges below check these rows).
            if k >= 2:
                assert_angles_close(out[o + ".angles"][k], sp_a, TOL, f"{o} as_davenport {k}")
            # Gimbal lock: SciPy (warning) and jaxrot (no warning) both set the third angle
            # to 0.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                sp_l = Rotation.from_quat(_xyzw(out[o + ".lock_q"][k])).as_davenport(axes[k], o)
            if k >= 2:
                lock_checks.append(
                    lambda o=o, k=k, sp_l=sp_l: assert_angles_close(
                        out[o + ".lock"][k], sp_l, 1e-9, f"{o} as_davenport at lock {k}"
                    )
                )
        assert_quat_canonical(out[o + ".to_quat"])
        assert_close(out[o + ".round_trip"], out["canonical"], TOL, f"{o} round trip")
        assert_close(out[o + ".short"], out[o + ".angles"], 0.0, f"{o} 'e'/'i'")
        assert_close(out[o + ".degrees"], out[o + ".to_quat"], TOL, f"{o} degrees")
        assert_close(out[o + ".angles_degrees"], np.rad2deg(out[o + ".angles"]), 1e-10, o)
        # The angles reproduce the rotation at lock too.
        lock_checks.append(
            lambda o=o: assert_quat_close(
                out[o + ".lock_round_trip"], out[o + ".lock_q"], TOL, f"{o} lock trip"
            )
        )
        # Ranges: first and third in (-pi, pi], middle in [-lam, pi - lam] (lam >= 0) or
        # [-pi - lam, -lam] (lam < 0); n3 = n1 (row 0) [0, pi], n3 = -n1 (row 1) [-pi, 0].
        a = np.asarray(out[o + ".angles"])
        outer = a[..., [0, 2]]
        assert np.all((outer > -np.pi) & (outer <= np.pi)), o
        L = lam[o][:, None]
        lo = np.where(L >= 0, -L, -np.pi - L)
        assert np.all((a[..., 1] >= lo - 1e-15) & (a[..., 1] <= lo + np.pi + 1e-15)), o
        # At lock the third angle is exactly 0, and the ranges hold.
        lock_checks.append(
            lambda o=o, lo=lo: assert_close(
                np.clip(np.asarray(out[o + ".lock"])[..., 1], lo - 1e-15, lo + np.pi + 1e-15),
                np.asarray(out[o + ".lock"])[..., 1],
                0.0,
                f"{o}: middle angle at lock in range",
            )
        )
        lock_checks.append(
            lambda o=o: assert_close(
                np.asarray(out[o + ".lock"])[..., 2], np.zeros((n_axes, 8)), 0.0, o
            )
        )
    _lock_checks(lock_checks)


def test_davenport_with_coordinate_axes_is_euler():
    """All 24 conventions in one program: the Euler letters as axes."""
    e = np.eye(3)
    angles = {
        s: np.concatenate([random_euler(s, 200, seed=80), gimbal_euler(s, seed=81)])
        for s in EULER_SEQS
    }
    q = np.concatenate([random_quats(200, seed=82), special_quats()])
    q_lock = {s: np.asarray(jaxrot.euler_to_quat(gimbal_euler(s, seed=83), s)) for s in EULER_SEQS}

    def axes(s):
        return e[["xyz".index(c) for c in s.lower()]]

    def order(s):
        return "intrinsic" if s.isupper() else "extrinsic"

    lower = [x for x in EULER_SEQS if x.islower()]
    upper = [x for x in EULER_SEQS if x.isupper()]

    @fast_jit
    def run(angles, q, q_lock):
        out = {}
        # The Davenport side batched over the 12 sequences of each order (axes are data).
        for o, seqs in (("extrinsic", lower), ("intrinsic", upper)):
            A = jnp.stack([axes(x) for x in seqs])[:, None]
            ang = jnp.stack([angles[x] for x in seqs])
            ql = jnp.stack([q_lock[x] for x in seqs])
            dq = jaxrot.davenport_to_quat(A, ang, order=o)
            da = jaxrot.quat_to_davenport(q, A, order=o)
            dl = jaxrot.quat_to_davenport(ql, A, order=o)
            for i, x in enumerate(seqs):
                out[x] = (
                    dq[i],
                    jaxrot.euler_to_quat(angles[x], x),
                    da[i],
                    jaxrot.quat_to_euler(q, x),
                    dl[i],
                    jaxrot.quat_to_euler(q_lock[x], x),
                )
        return out

    out = run(angles, q, q_lock)
    lock_checks = []
    n_rand = 200  # the rows of random quaternions; special_quats (lock included) follow
    for s in EULER_SEQS:
        dq, eq, da, ea, dl, el = (np.asarray(x) for x in out[s])
        assert_quat_close(dq, eq, TOL, f"{s}: davenport_to_quat vs euler_to_quat")
        assert_angles_close(da[:n_rand], ea[:n_rand], 1e-11, f"{s}: quat_to_davenport")
        # The ranges agree too (not only modulo 2 pi).
        assert_close(da[:n_rand, 1], ea[:n_rand, 1], 1e-11, f"{s}: middle angle")
        assert_close(el[:, 2], np.zeros(len(el)), 0.0, f"{s}: euler third angle 0 at lock")
        lock_checks += [
            lambda da=da, ea=ea, s=s: assert_angles_close(da, ea, 1e-11, f"{s}: special"),
            lambda dl=dl, s=s: assert_close(dl[:, 2], np.zeros(len(dl)), 0.0, f"{s}: lock"),
            lambda dl=dl, el=el, s=s: assert_angles_close(dl, el, 1e-11, f"{s}: at lock"),
        ]
    _lock_checks(lock_checks)


def test_davenport_bad_axes_and_options():
    e = np.eye(3)
    tilt = lambda t: np.array([[1.0, 0, 0], [np.sin(t), np.cos(t), 0], [0, 0, 1.0]])  # noqa: E731
    q = np.array([0.9, 0.1, -0.3, 0.2])
    bad = np.stack([tilt(0.5e-7), tilt(2e-7), e * [[0], [1], [1]], e[[0, 0, 2]], e[[0, 1, 1]]])

    @fast_jit
    def run(bad):
        return (
            jaxrot.davenport_to_quat(bad, jnp.array([0.1, 0.2, 0.3])),
            jaxrot.quat_to_davenport(q, bad, order="intrinsic"),
            jaxrot.davenport_to_quat(e[[2, 0, 2]] * 3.0, jnp.array([0.1, 0.2, 0.3])),
        )

    to_q, to_a, scaled = run(bad)
    # Within the tolerance (1e-7 in float64, as SciPy): valid; beyond, or with a zero or
    # a repeated consecutive axis: NaN (SciPy raises).
    assert np.all(np.isfinite(to_q[0])) and np.all(np.isfinite(to_a[0]))
    assert np.all(np.isnan(to_q[1:])) and np.all(np.isnan(to_a[1:]))
    # n1 == n3 is allowed (proper Euler), and axes need not be unit.
    assert_close(scaled, jaxrot.euler_to_quat([0.1, 0.2, 0.3], "zxz"), TOL, "scaled axes")
    for fn, args in (
        (jaxrot.davenport_to_quat, (e, np.zeros(3))),
        (jaxrot.quat_to_davenport, (q, e)),
    ):
        with pytest.raises(ValueError, match=rf"{fn.__name__}: option `order`.*'ext'"):
            fn(*args, order="ext")
    with pytest.raises(ValueError, match=r"quat_to_davenport: argument `axes` must have shape"):
        jaxrot.quat_to_davenport(q, np.eye(2))


# --------------------------------------------------------------------------------------
# The shortest arc
# --------------------------------------------------------------------------------------


def test_shortest_arc():
    rng = np.random.default_rng(90)
    u = rng.normal(size=(500, 3)) * rng.uniform(0.1, 10.0, (500, 1))
    v = rng.normal(size=(500, 3)) * rng.uniform(0.1, 10.0, (500, 1))
    e = np.eye(3)
    d = random_unit_vectors(6, seed=91)
    ud = random_unit_vectors(6, seed=92)
    # Antiparallel (exact), near parallel and near antiparallel, extreme lengths.
    anti_u = np.concatenate([e, -e, ud, [[1.0, 1.0, 0.0], [0.0, -2.0, 2.0]]])
    special_u = np.concatenate([ud, ud, ud, 1e-300 * ud, 1e300 * ud])
    special_v = np.concatenate([ud, ud + 1e-9 * d, -ud + 1e-7 * d, 1e300 * ud[::-1], ud[::-1]])

    @fast_jit
    def run(u, v, anti_u, special_u, special_v):
        q = jaxrot.quat_shortest_arc(u, v)
        qa = jaxrot.quat_shortest_arc(anti_u, -2.0 * anti_u)
        q3 = jaxrot.quat_shortest_arc(anti_u, -3.0 * anti_u)
        qs = jaxrot.quat_shortest_arc(special_u, special_v)
        return {
            "q": q,
            "rotated": jaxrot.quat_rotate(q, u),
            "angle": jaxrot.quat_to_axis_angle(q)[1],
            "anti": qa,
            "anti_rotated": jaxrot.quat_rotate(qa, anti_u),
            "anti3_rotated": jaxrot.quat_rotate(q3, anti_u),
            "special": qs,
            "special_rotated": jaxrot.quat_rotate(qs, jnp.concatenate([ud] * 5)),
            "nan": jaxrot.quat_shortest_arc(
                jnp.array([[0.0, 0, 0], [1.0, 0, 0], [np.inf, 0, 0], [1.0, 0, 0]]),
                jnp.array([[1.0, 0, 0], [0.0, 0, 0], [1.0, 0, 0], [np.nan, 0, 0]]),
            ),
        }

    out = run(u, v, anti_u, special_u, special_v)
    nu, nv = np.linalg.norm(u, axis=-1), np.linalg.norm(v, axis=-1)
    uh, vh = u / nu[:, None], v / nv[:, None]
    q = np.asarray(out["q"])
    assert_quat_canonical(q)
    # It takes u to |u| v / |v|, by the angle between them.
    assert_close(out["rotated"] / nu[:, None], vh, TOL, "rotates u onto v")
    theta = np.arctan2(np.linalg.norm(np.cross(uh, vh), axis=-1), np.sum(uh * vh, -1))
    assert_close(out["angle"], theta, TOL, "the angle between u and v")
    # q is proportional to (1 + u.v, u x v).
    c = np.sum(uh * vh, -1)
    assert_close(
        q * ((1 + c) / q[:, 0])[:, None],
        np.concatenate([(1 + c)[:, None], np.cross(uh, vh)], -1),
        1e-11,
        "the formula",
    )
    # SciPy's align_vectors of a single pair: the shortest rotation, taking b = u onto a = v.
    sp = np.stack(
        [Rotation.align_vectors(v[i : i + 1], u[i : i + 1])[0].as_quat() for i in range(100)]
    )
    assert_quat_close(q[:100], _wxyz(sp), TOL, "SciPy align_vectors")
    # Antiparallel: a half-turn about u x e_k / |u x e_k|, e_k of the smallest |u_k|.
    ah = anti_u / np.linalg.norm(anti_u, axis=-1, keepdims=True)
    k = np.argmin(np.abs(ah), -1)
    axis = np.cross(ah, np.eye(3)[k])
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    qa = np.asarray(out["anti"])
    assert_quat_close(qa, np.concatenate([np.zeros((len(ah), 1)), axis], -1), TOL, "antiparallel")
    assert_quat_canonical(qa)
    assert_close(qa[0], [0.0, 0, 0, 1], 0.0, "x to -x: the half-turn about z")
    assert_close(out["anti_rotated"], -anti_u, 4e-16 * 3, "antiparallel: u to -u")
    # v = -3 u: u/|u| + v/|v| of rounding size, not 0; still a half-turn taking u to -u.
    assert_close(out["anti3_rotated"], -anti_u, 4e-16 * 3, "-3 u: u to -u")
    # Parallel: the identity; near (anti)parallel and at extreme lengths it still rotates u
    # onto v (to the conditioning of the direction near antiparallel, 1/|u + v|).
    sv = special_v / np.abs(special_v).max(-1, keepdims=True)  # no overflow in the norm
    qs, sv = np.asarray(out["special"]), sv / np.linalg.norm(sv, axis=-1, keepdims=True)
    assert_close(qs[:6], np.tile([1.0, 0, 0, 0], (6, 1)), 1e-15, "parallel")
    assert_close(out["special_rotated"][:12], sv[:12], TOL, "near parallel")
    assert_close(out["special_rotated"][12:18], sv[12:18], 1e-8, "near antiparallel")
    assert_close(out["special_rotated"][18:], sv[18:], TOL, "tiny and huge lengths")
    assert np.all(np.isnan(out["nan"]))
