"""Kinematics: quaternion rates q̇ = ½ Ω(ω) q, the exponential-map integrator of angular
velocity, the inverse Euler rate map (NaN at lock) and the near-lock threshold.

Each test is one (or two) compiled programs over a stacked batch, checked with NumPy.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

from .helpers import (
    EULER_SEQS,
    assert_close,
    assert_quat_close,
    fast_jit,
    is_proper,
    random_quats,
    random_vectors,
)

FREE_PROGRAMS_AFTER_EACH_TEST = True
FRAMES = ("space", "body")
ONE = np.array([1.0, 0.0, 0.0, 0.0])
# Conventions (Tait–Bryan and proper, extrinsic and intrinsic) for the cheaper checks.
NEAR_SEQS = ("xyz", "ZYX", "zxz", "YXY")


# --------------------------------------------------------------------------------------
# q̇ = ½ Ω(ω) q
# --------------------------------------------------------------------------------------


def test_quat_kinematics_identities():
    n = 8
    q = random_quats(n, seed=11)
    w = random_vectors(n, seed=12)

    @fast_jit
    def run(q, w):
        out = {}
        pure = jnp.concatenate([jnp.zeros((n, 1)), w], -1)
        for f in FRAMES:
            Om = jaxrot.quat_kinematics_matrix(w, frame=f)
            qd = jaxrot.quat_derivative(q, w, frame=f)
            R, Rd = jax.jvp(jaxrot.quat_to_matrix, (q,), (qd,))
            out[f] = dict(
                Om=Om,
                qd=qd,
                prod=jaxrot.quat_multiply(*((pure, q) if f == "space" else (q, pure))),
                G_qd=jnp.einsum("nij,nj->ni", jaxrot.quat_rate_matrix(q, frame=f), qd),
                R=R,
                Rd=Rd,
                Om_deg=jaxrot.quat_kinematics_matrix(w * 180 / jnp.pi, frame=f, degrees=True),
                qd_deg=jaxrot.quat_derivative(q, w * 180 / jnp.pi, frame=f, degrees=True),
            )
        return out, jaxrot.skew(w)

    out, S = jax.device_get(run(q, w))
    eye = np.eye(4)
    for f in FRAMES:
        o = out[f]
        # Space: q̇ = ½ [0, ω] ⊗ q; body: q̇ = ½ q ⊗ [0, ω]; both = ½ Ω q.
        assert_close(o["qd"], 0.5 * o["prod"], 1e-15, f)
        assert_close(0.5 * np.einsum("nij,nj->ni", o["Om"], q), o["qd"], 1e-15, f)
        # The inverse of quat_rate_matrix on unit quaternions.
        assert_close(o["G_qd"], w, 1e-14, f)
        # d/dt R(q(t)) = ω̂ R (space) or R ω̂ (body).
        want = S @ o["R"] if f == "space" else o["R"] @ S
        assert_close(o["Rd"], want, 1e-14, f)
        # Ω skew, Ω² = -|ω|² I.
        assert_close(o["Om"], -np.swapaxes(o["Om"], -1, -2), 0.0, f)
        w2 = np.sum(w * w, -1)[:, None, None]
        assert_close(o["Om"] @ o["Om"], -w2 * eye, 1e-14, f)
        assert_close(o["Om_deg"], o["Om"], 1e-15, f)
        assert_close(o["qd_deg"], o["qd"], 1e-15, f)
    # The frames differ in the sign of the skew block only.
    assert_close(out["space"]["Om"][:, 1:, 1:], S, 0.0)
    assert_close(out["body"]["Om"][:, 1:, 1:], -S, 0.0)


# --------------------------------------------------------------------------------------
# The exponential-map integrator
# --------------------------------------------------------------------------------------


def _rk4(q0, omega_fn, t_end, n, frame):
    h = t_end / n

    def f(q, t):
        return jaxrot.quat_derivative(q, omega_fn(t), frame=frame)

    def step(q, k):
        t = k * h
        k1 = f(q, t)
        k2 = f(q + 0.5 * h * k1, t + 0.5 * h)
        k3 = f(q + 0.5 * h * k2, t + 0.5 * h)
        k4 = f(q + h * k3, t + h)
        return q + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

    return jax.lax.scan(step, q0, jnp.arange(n, dtype=q0.dtype))[0]


def _omega_of_t(t):
    return jnp.stack([jnp.sin(3 * t), jnp.cos(2 * t), 0.5 + 0.0 * t], -1)


def test_integrator():
    ax = np.array([1.0, -2.0, 2.0]) / 3.0
    T, dt = 64, 0.125  # total angle 0.9 * 8 = 7.2 rad: more than a turn
    omega_c = np.broadcast_to(0.9 * ax, (T, 3))
    q0 = random_quats(1, seed=21)[0]
    rng = np.random.default_rng(22)
    om = rng.normal(size=(10, 3))
    dts = rng.uniform(0.05, 0.3, size=10)
    n_fine, t_end = 4000, 2.0

    @fast_jit
    def run(q0, omega_c, om, dts):
        out = {}
        for f in FRAMES:
            # A constant ω about a fixed axis from the identity: exp(ω t).
            out[f + "/const"] = jaxrot.integrate_angular_velocity(ONE, omega_c, dt, frame=f)
            # Composition: the last step of a run is one step from the one before.
            full = jaxrot.integrate_angular_velocity(q0, om, dts, frame=f)
            head = jaxrot.integrate_angular_velocity(q0, om[:6], dts[:6], frame=f)
            tail = jaxrot.integrate_angular_velocity(head[-1], om[6:], dts[6:], frame=f)
            step = jaxrot.rotvec_to_quat(om * dts[:, None])
            for key, val in (("full", full), ("head", head), ("tail", tail), ("step", step)):
                out[f + "/" + key] = val
            # A smooth ω(t): the exponential map at the step midpoints against fine RK4.
            h = t_end / n_fine
            mids = _omega_of_t((jnp.arange(n_fine) + 0.5) * h)
            out[f + "/exp"] = jaxrot.integrate_angular_velocity(q0, mids, h, frame=f)[-1]
            out[f + "/rk4"] = _rk4(jnp.asarray(q0), _omega_of_t, t_end, n_fine, frame=f)
            # O(dt²): halving the step quarters the error.
            for n in (50, 100):
                mids = _omega_of_t((jnp.arange(n) + 0.5) * (t_end / n))
                out[f"{f}/mid{n}"] = jaxrot.integrate_angular_velocity(
                    q0, mids, t_end / n, frame=f
                )[-1]
            # Degrees: ω in deg per unit time.
            out[f + "/deg"] = jaxrot.integrate_angular_velocity(
                q0, om * 180 / jnp.pi, dts, frame=f, degrees=True
            )
        return out

    out = jax.device_get(run(q0, omega_c, om, dts))
    t = dt * np.arange(1, T + 1)
    want = np.asarray(jaxrot.rotvec_to_quat(omega_c * t[:, None]))
    for f in FRAMES:
        # Up to sign only: rotvec_to_quat canonicalises (w >= 0), the path does not.
        assert_quat_close(out[f + "/const"], want, 1e-13, f)
        assert np.all(np.sum(out[f + "/const"][1:] * out[f + "/const"][:-1], -1) > 0), "continuous"
        assert_close(out[f + "/head"], out[f + "/full"][:6], 1e-15, f)
        assert_close(out[f + "/tail"], out[f + "/full"][6:], 1e-14, f)
        s = out[f + "/step"]
        prev = np.concatenate([q0[None], out[f + "/full"][:-1]])
        one_step = jaxrot.quat_multiply(s, prev) if f == "space" else jaxrot.quat_multiply(prev, s)
        assert_close(out[f + "/full"], np.asarray(one_step), 1e-14, f)
        assert_close(out[f + "/exp"], out[f + "/rk4"], 1e-6, f)
        e50, e100 = (np.abs(out[f"{f}/mid{n}"] - out[f + "/rk4"]).max() for n in (50, 100))
        assert 3.5 < e50 / e100 < 4.5, (f, e50, e100)
        assert_close(out[f + "/deg"], out[f + "/full"], 1e-14, f)
        assert_close(np.linalg.norm(out[f + "/full"], axis=-1), np.ones(10), 1e-14, f)
    # The frames differ for a time-varying ω (rotations do not commute).
    assert np.abs(out["space/full"] - out["body/full"]).max() > 1e-2


def test_integrator_gradients_batches_and_bad_values():
    zeros = np.zeros((3, 3))
    q0 = random_quats(2, seed=31)
    omega = random_vectors(6 * 5, seed=32).reshape(3, 5, 2, 3)[:, :, 0]  # (3, 5, 3)
    dts = np.random.default_rng(33).uniform(0.01, 0.2, size=(3, 5))

    def integ(w, frame):
        return jaxrot.integrate_angular_velocity(ONE, w, 0.1, frame=frame)

    @fast_jit
    def run(q0, omega, dts):
        out = {}
        for f in FRAMES:
            out[f + "/fwd"] = jax.jacfwd(integ)(jnp.asarray(zeros), f)
            out[f + "/rev"] = jax.jacrev(integ)(jnp.asarray(zeros), f)
        # q0 (2, 1, 4) against omega (3, 5, 3) and dt (5,): batch (2, 3).
        out["bcast"] = jaxrot.integrate_angular_velocity(q0[:, None], omega, dts[0])
        out["vmap"] = jax.vmap(
            jax.vmap(jaxrot.integrate_angular_velocity, (None, 0, None)), (0, None, None)
        )(q0, omega, dts[0])
        out["per_step_dt"] = jaxrot.integrate_angular_velocity(q0[0], omega, dts)
        out["loop"] = jnp.stack(
            [jaxrot.integrate_angular_velocity(q0[0], omega[i], dts[i]) for i in range(3)]
        )
        out["zero_q"] = jaxrot.integrate_angular_velocity(jnp.zeros(4), omega[0], 0.1)
        out["nan_w"] = jaxrot.integrate_angular_velocity(q0[0], omega[0].at[2].set(jnp.nan), 0.1)
        # Euler rates: angles (3, 1, 3) against omega (5, 3), and vmap; near-lock flags.
        a = omega[:, :1] * 0.5
        out["rates"] = jaxrot.euler_rates(a, omega[0], "ZXY", frame="body")
        out["rates_vmap"] = jax.vmap(
            jax.vmap(lambda x, y: jaxrot.euler_rates(x, y, "ZXY", frame="body"), (None, 0)),
            (0, None),
        )(a[:, 0], omega[0])
        out["near"] = jaxrot.euler_near_gimbal_lock(omega * 0.5, "zxz", margin=0.3)
        out["margin"] = jaxrot.gimbal_lock_margin(omega * 0.5, "zxz")
        return out

    out = jax.device_get(run(q0, omega, dts))
    # d q_k / d ω_j = ½ dt [0, I] for j < k at ω = 0 (q0 = 1): finite, both modes.
    want = np.zeros((3, 4, 3, 3))
    for k in range(3):
        for j in range(k + 1):
            want[k, 1:, j, :] = 0.05 * np.eye(3)
    for f in FRAMES:
        assert_close(out[f + "/fwd"], want, 1e-16, f)
        assert_close(out[f + "/rev"], want, 1e-16, f)
    assert out["bcast"].shape == (2, 3, 5, 4)
    assert_close(out["bcast"], out["vmap"], 1e-15)
    assert_close(out["per_step_dt"], out["loop"], 1e-15)
    assert out["rates"].shape == (3, 5, 3)
    assert_close(out["rates"], out["rates_vmap"], 1e-13)
    assert out["near"].shape == (3, 5) and out["near"].dtype == bool
    assert np.array_equal(out["near"], out["margin"] < 0.3)
    assert np.all(np.isnan(out["zero_q"]))
    assert np.all(np.isfinite(out["nan_w"][:2])) and np.all(np.isnan(out["nan_w"][2:]))
    with pytest.raises(ValueError, match=r"integrate_angular_velocity.*`omega`.*\(\.\.\., T, 3\)"):
        jaxrot.integrate_angular_velocity(ONE, np.zeros(3), 0.1)
    with pytest.raises(ValueError, match=r"integrate_angular_velocity.*`dt`"):
        jaxrot.integrate_angular_velocity(ONE, np.zeros((5, 3)), np.ones(4))
    with pytest.raises(ValueError, match=r"integrate_angular_velocity: argument `frame`"):
        jaxrot.integrate_angular_velocity(ONE, np.zeros((5, 3)), 0.1, frame="world")
    assert jaxrot.integrate_angular_velocity(ONE, np.zeros((0, 3)), 0.1).shape == (0, 4)


# --------------------------------------------------------------------------------------
# Euler rates and the near-lock threshold
# --------------------------------------------------------------------------------------


def _lock_mid(seq):
    return np.pi / 2 if not is_proper(seq) else 0.0


def _grid(seq, seed):
    """Angles: 8 random ones at least 0.2 rad from lock, 2 at lock, 4 at 10^-k from it."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-np.pi, np.pi, size=(14, 3))
    lo, hi = (0.2, np.pi - 0.2) if is_proper(seq) else (-np.pi / 2 + 0.2, np.pi / 2 - 0.2)
    a[:8, 1] = rng.uniform(lo, hi, size=8)
    lock = _lock_mid(seq)
    a[8:10, 1] = [lock, lock + np.pi if is_proper(seq) else -lock]
    a[10:, 1] = lock - np.array([1e-2, 1e-4, 1e-6, 1e-8])
    return a


def test_euler_rates_all_conventions():
    # Eager, not one program: the 24 conventions share their shapes, so each primitive
    # compiles once (measured: 6.7 s here against 25.5 s for one jitted program over the 24).
    grids = np.stack([_grid(s, i) for i, s in enumerate(EULER_SEQS)])  # (24, 14, 3)
    w = random_vectors(14, seed=41)
    out = {}
    for s, a in zip(EULER_SEQS, grids, strict=True):
        for f in FRAMES:
            E = np.asarray(jaxrot.euler_rate_matrix(a, s, frame=f))
            # Row 11 (10^-4 from lock): ω along E's weakest direction.
            w_f = w.copy()
            w_f[11] = np.linalg.svd(E[11])[0][:, -1]
            out[f"{s}/{f}"] = (E, w_f, np.asarray(jaxrot.euler_rates(a, w_f, s, frame=f)))
        if s in NEAR_SEQS:  # degrees on a few conventions
            deg = jaxrot.euler_rates(np.rad2deg(a), np.rad2deg(w), s, degrees=True)
            out[f"{s}/deg"] = np.asarray(deg)
        out[f"{s}/locked"] = np.asarray(jaxrot.euler_is_gimbal_locked(a, s))
    for s in EULER_SEQS:
        locked = out[f"{s}/locked"]
        assert list(np.flatnonzero(locked)) == [8, 9], s
        ok = ~locked
        for f in FRAMES:
            E, w_f, r = out[f"{s}/{f}"]
            m = np.linalg.svd(E, compute_uv=False)[:, -1]
            scale = np.maximum(1.0, np.abs(r).max(-1, keepdims=True))
            want = np.linalg.solve(E[ok], w_f[ok][..., None])[..., 0]
            assert_close((r[ok] - want) / scale[ok], np.zeros_like(want), 1e-12, s)
            assert np.all(np.isnan(r[locked])), (s, f)
            # Round trip away from lock (relative to |θ̇|, which grows near it).
            back = np.einsum("nij,nj->ni", E, r)
            assert_close(((back - w_f) / scale)[ok], np.zeros_like(want), 1e-13, s)
            # |θ̇| <= |ω| / margin, attained along the weakest direction.
            norm_r, norm_w = np.linalg.norm(r[ok], axis=-1), np.linalg.norm(w_f[ok], axis=-1)
            assert np.all(norm_r <= norm_w / m[ok] * (1 + 1e-8)), s
            assert np.isclose(norm_r[int(ok[:11].sum())], 1 / m[11], rtol=1e-8), s
        # Degrees: angles in degrees, ω and θ̇ in degrees per unit time.
        if s not in NEAR_SEQS:
            continue
        r = out[f"{s}/space"][2]
        deg = out[f"{s}/deg"]
        w_deg_ok = np.arange(14) != 11  # row 11 had another ω
        sel = ok & w_deg_ok
        assert_close(
            (deg[sel] - np.rad2deg(r[sel])) / np.rad2deg(scale_of(r[sel])), 0 * r[sel], 1e-10, s
        )
        assert np.all(np.isnan(deg[locked]))


def scale_of(r):
    return np.maximum(1.0, np.abs(r).max(-1, keepdims=True))


def test_euler_rates_gradients_at_and_near_lock():
    a = np.array([[0.3, np.pi / 2, -0.4], [0.3, np.pi / 2 - 1e-3, -0.4], [0.3, 0.5, -0.4]])
    w = np.array([0.2, -0.1, 0.7])

    @fast_jit
    def run(a):
        f = lambda x: jaxrot.euler_rates(x, w, "zyx").sum()  # noqa: E731
        return jax.vmap(jax.grad(f))(a), jax.vmap(jax.jacfwd(f))(a)

    g_rev, g_fwd = jax.device_get(run(a))
    assert np.all(np.isfinite(g_rev)) and np.all(np.isfinite(g_fwd))
    assert_close(g_rev[0], np.zeros(3), 0.0, "zero gradient at lock")
    assert_close(g_rev, g_fwd, 1e-6 * np.abs(g_rev).max())


def test_near_lock_threshold_and_condition_number():
    rng = np.random.default_rng(51)
    n = 9
    grids = []
    for s in EULER_SEQS:
        a = rng.uniform(-np.pi, np.pi, size=(n, 3))
        a[:, 1] = rng.uniform(0.0, np.pi, size=n) if is_proper(s) else rng.uniform(-1.5, 1.5, n)
        grids.append(a)
    grids = np.stack(grids)
    pitch = np.array([[0.2, 89.999, -0.3], [0.2, 90.0 - 0.80, -0.3], [0.2, 90.0 - 0.82, -0.3]])

    # Eager over the 24 conventions: they share their shapes (see above).
    out = {
        s: (
            np.asarray(jaxrot.euler_rate_matrix(grids[i], s)),
            # The threshold on a few conventions (the margin itself: test_jacobian).
            np.asarray(jaxrot.euler_near_gimbal_lock(grids[i], s, margin=0.5))
            if s in NEAR_SEQS
            else None,
        )
        for i, s in enumerate(EULER_SEQS)
    }
    out["pitch"] = jax.device_get(
        (
            jaxrot.euler_rate_matrix(pitch, "xyz", degrees=True),
            jaxrot.euler_near_gimbal_lock(pitch, "xyz", degrees=True),
            jaxrot.euler_is_gimbal_locked(pitch, "xyz", degrees=True),
            jaxrot.euler_near_gimbal_lock(pitch, "xyz", margin=0.0, degrees=True),
        )
    )
    for i, s in enumerate(EULER_SEQS):
        E, near = out[s]
        sv = np.linalg.svd(E, compute_uv=False)
        m = sv[:, -1]  # = gimbal_lock_margin (test_jacobian checks that)
        mid = grids[i][:, 1]
        c = np.abs(np.cos(mid)) if is_proper(s) else np.abs(np.sin(mid))
        # σ_max = √(1 + |sin θ₂|) (Tait–Bryan) or √(1 + |cos θ₂|) (proper) = √(2 − m²).
        assert_close(sv[:, 0], np.sqrt(1 + c), 1e-13, s)
        assert_close(sv[:, 0], np.sqrt(2 - m**2), 1e-13, s)
        assert_close(sv[:, 0] / sv[:, -1], np.sqrt(2 - m**2) / m, 1e-9 * (1 / m).max(), s)
        if near is not None:
            assert np.all((near == (m < 0.5)) | (np.abs(m - 0.5) < 1e-12)), s
    E, near, locked, never = out["pitch"]
    cond = np.linalg.cond(E[0])
    assert 1.14e5 < cond < 1.15e5, cond  # 1.146e5 at 89.999°
    m0 = np.linalg.svd(E[0], compute_uv=False)[-1]
    assert 1.23e-5 < m0 < 1.24e-5, m0  # so rates up to 1 / m0 = 8.1e4 |ω|
    assert not locked[0] and near[0]  # euler_is_gimbal_locked says False there
    # The default margin 1e-2 flags a middle angle within about 0.81° of the lock.
    assert list(near) == [True, True, False]
    assert not never.any()
    assert not jaxrot.euler_near_gimbal_lock(np.full(3, np.nan))  # NaN is never near lock
    with pytest.raises(ValueError, match=r"euler_near_gimbal_lock: argument `margin`"):
        jaxrot.euler_near_gimbal_lock(pitch, margin=-1.0)
