"""The Lie-group layer (src/jaxrot/_lie/: `_so3.py`, `_se3.py`, `_sim3.py`, `_plane.py`):
exp against scipy.linalg.expm of hat matrices built here, the round trips, the adjoints
against expm of the small adjoints, the Jacobians against the series sum_k ad^k/(k+1)!
(SciPy's expm of a block matrix) and against the first-order perturbation of exp, the
inverses, the log(exp(x)) sweep to 1e-15, finite derivatives at 0, 1e-8, pi - 1e-6 and pi
in float32 and float64, batches, jit, vmap and bad shapes. Few programs: every group's
cases are stacked into one batch."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxrot

from . import registry
from .helpers import assert_close, fast_jit

# --------------------------------------------------------------------------------------
# Independent references, in NumPy: hat and small adjoint of each group
# --------------------------------------------------------------------------------------


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _hat(group, x):
    if group == "so3":
        return _skew(x)
    if group == "se2":
        return np.array([[0.0, -x[2], x[0]], [x[2], 0.0, x[1]], [0.0, 0.0, 0.0]])
    m = np.zeros((4, 4))
    m[:3, :3] = _skew(x[3:6]) + (x[6] * np.eye(3) if group == "sim3" else 0.0)
    m[:3, 3] = x[:3]
    return m


def _vee(group, m):
    if group == "so3":
        return np.array([m[2, 1], m[0, 2], m[1, 0]])
    if group == "se2":
        return np.array([m[0, 2], m[1, 2], m[1, 0]])
    out = np.concatenate([m[:3, 3], [m[2, 1], m[0, 2], m[1, 0]]])
    return np.append(out, m[0, 0]) if group == "sim3" else out


def _ad(group, x):
    """The matrix of y -> vee([hat x, hat y]), column by column."""
    X = _hat(group, x)
    cols = [_vee(group, X @ _hat(group, e) - _hat(group, e) @ X) for e in np.eye(len(x))]
    return np.stack(cols, -1)


def _series_jacobian(group, x):
    """J_l(x) = sum_k ad^k / (k+1)!: the top-right block of expm([[ad, I], [0, 0]])."""
    n = len(x)
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n], m[:n, n:] = _ad(group, x), np.eye(n)
    return scipy.linalg.expm(m)[:n, n:]


GROUPS = {"so3": 3, "se3": 6, "sim3": 7, "se2": 3}
ANGLE_SLICE = {"so3": slice(0, 3), "se3": slice(3, 6), "sim3": slice(3, 6), "se2": slice(2, 3)}


def _fn(group, what):
    return getattr(jaxrot, f"{group}_{what}")


def _tangents(group, n, seed):
    """Tangents with angles spread over (0, pi - 1e-9] (plus 1e-12, 1e-8, 1e-4, pi - 1e-6),
    translations of scale 0.01 to 10, log-scales in [-1, 1]."""
    rng = np.random.default_rng(seed)
    special = [1e-12, 1e-8, 1e-4, 1.0, np.pi - 1e-6, np.pi - 1e-9]
    angles = np.concatenate([special, rng.uniform(1e-3, np.pi - 1e-9, n - len(special))])
    x = rng.normal(size=(n, GROUPS[group])) * 10.0 ** rng.uniform(-2, 1, size=(n, 1))
    if group == "se2":
        x[:, 2] = angles * rng.choice([-1.0, 1.0], size=n)
    else:
        u = rng.normal(size=(n, 3))
        x[:, ANGLE_SLICE[group]] = angles[:, None] * u / np.linalg.norm(u, axis=-1, keepdims=True)
    if group == "sim3":
        x[:, 6] = rng.uniform(-1, 1, size=n)
        x[:3, 6] = [0.0, 1e-9, 1e-5]
    return x


N = 48


@pytest.fixture(scope="module")
def identities():
    """Every group's values on its batch of tangents, in one float64 program."""
    xs = {g: _tangents(g, N, i) for i, g in enumerate(GROUPS)}
    d = {
        g: np.random.default_rng(10 + i).normal(size=(N, n))
        for i, (g, n) in enumerate(GROUPS.items())
    }
    steps = (1e-3, 1e-4)

    def one_group(g, x, d):
        # One call per function (stacked arguments): XLA compiles each call anew.
        exp, log = _fn(g, "exp"), _fn(g, "log")
        Jl, Jl_neg = _fn(g, "left_jacobian")(jnp.stack([x, -x]))
        Jr = _fn(g, "right_jacobian")(x)
        hd = jnp.stack([h * d for h in steps])[..., None]
        E = exp(
            jnp.concatenate([x[None], x[None] + hd[..., 0], (Jr @ hd)[..., 0], (Jl @ hd)[..., 0]])
        )
        n = len(steps)
        E0, E_moved, E_right, E_left = E[0], E[1 : 1 + n], E[1 + n : 1 + 2 * n], E[1 + 2 * n :]
        hat = _fn(g, "hat")(x)
        out = {
            "exp": E0,
            # Some calls under vmap (checked against the same references as the others).
            "log_exp": jax.vmap(log)(E0),
            "hat": hat,
            "vee_hat": _fn(g, "vee")(hat),
            "Ad": jax.vmap(_fn(g, "adjoint"))(E0),
            "Jl": Jl,
            "Jr": Jr,
            "Jl_neg": Jl_neg,
            "Jli_Jl": _fn(g, "left_jacobian_inv")(x) @ Jl,
            "Jri_Jr": jax.vmap(_fn(g, "right_jacobian_inv"))(x) @ Jr,
        }
        # First order: exp(x + h d) against exp(x) exp(h J_r d) and exp(h J_l d) exp(x).
        right_err = jnp.max(jnp.abs(E_moved - E0 @ E_right), axis=(-2, -1))
        left_err = jnp.max(jnp.abs(E_moved - E_left @ E0), axis=(-2, -1))
        for k in range(n):
            out[f"right_err{k}"], out[f"left_err{k}"] = right_err[k], left_err[k]
        return out

    run = fast_jit(lambda xs, d: {g: one_group(g, xs[g], d[g]) for g in GROUPS})
    return xs, jax.device_get(run(xs, d))


@pytest.mark.parametrize("group", list(GROUPS))
def test_exp_hat_adjoint_jacobians_against_references(identities, group):
    xs, out = identities
    x, o = xs[group], out[group]
    scale = np.maximum(1.0, np.linalg.norm(x, axis=-1))[:, None, None]
    hats = np.stack([_hat(group, v) for v in x])
    assert_close(o["hat"], hats, 0.0, "hat")
    # Sim(3)'s sigma is tr(A)/3: rounded.
    assert_close(o["vee_hat"], x, 4e-16 if group == "sim3" else 0.0, "vee(hat(x)) == x")
    expm = np.stack([scipy.linalg.expm(m) for m in hats])
    assert_close(o["exp"] / scale, expm / scale, 1e-13, "exp(x) == expm(hat(x))")
    Ad_ref = np.stack([scipy.linalg.expm(_ad(group, v)) for v in x])
    s2 = scale * scale
    assert_close(o["Ad"] / s2, Ad_ref / s2, 1e-12, "Ad(exp(x)) == expm(ad(x))")
    J_ref = np.stack([_series_jacobian(group, v) for v in x])
    assert_close(o["Jl"] / scale, J_ref / scale, 1e-13, "J_l == sum ad^k / (k+1)!")
    assert_close(o["Jr"], o["Jl_neg"], 1e-15 * scale.max(), "J_r(x) == J_l(-x)")
    if group == "so3":
        assert_close(o["Jr"], np.swapaxes(o["Jl"], -1, -2), 1e-15, "J_r == J_l^T")
    eye = np.broadcast_to(np.eye(x.shape[-1]), o["Jl"].shape)
    # J_l^-1 grows like 1/(2 pi - theta); here theta <= pi.
    assert_close(o["Jli_Jl"] / s2, eye / s2, 1e-13, "J_l^-1 J_l == I")
    assert_close(o["Jri_Jr"] / s2, eye / s2, 1e-13, "J_r^-1 J_r == I")
    rel = np.linalg.norm(o["log_exp"] - x, axis=-1) / np.linalg.norm(x, axis=-1)
    assert rel.max() <= 1e-12, f"log(exp(x)) relative error {rel.max():.2e}"


@pytest.mark.parametrize("group", list(GROUPS))
@pytest.mark.parametrize("side", ["left", "right"])
def test_jacobians_are_the_first_order_perturbation(identities, group, side):
    """The error of exp(x + h d) ~ exp(x) exp(J_r h d) is O(h^2): a tenth of h gives a
    hundredth of it (a wrong J would leave an O(h) error: a tenth)."""
    xs, out = identities
    e0, e1 = out[group][f"{side}_err0"], out[group][f"{side}_err1"]
    scale = np.maximum(1.0, np.linalg.norm(xs[group], axis=-1)) ** 3
    assert np.all(e0 <= 5e-6 * scale), f"error at h = 1e-3: {e0.max():.2e}"
    # At the identity the two sides agree exactly; only errors well above rounding count.
    seen = e0 > 1e-11
    assert seen.sum() > len(e0) // 2
    ratio = e0[seen] / np.maximum(e1[seen], 1e-300)
    assert np.all((ratio > 60) & (ratio < 160)), f"error ratio {ratio.min():.1f}..{ratio.max():.1f}"


def test_log_exp_round_trip_sweep():
    """|log(exp(x)) - x| / |x| <= 1e-15 in float64 for SO(3) and SE(3) at 2,000 angles
    log-spaced towards 0 (from 1e-10) and towards pi (to pi - 1e-9), random axes."""
    rng = np.random.default_rng(7)
    n = 1000
    angles = np.concatenate([np.geomspace(1e-10, 1.0, n), np.pi - np.geomspace(1e-9, 2.0, n)])
    u = rng.normal(size=(2 * n, 3))
    v = angles[:, None] * u / np.linalg.norm(u, axis=-1, keepdims=True)
    rho = rng.normal(size=(2 * n, 3)) * 10.0 ** rng.uniform(-2, 2, size=(2 * n, 1))
    xi = np.concatenate([rho, v], -1)
    run = fast_jit(
        lambda v, xi: (
            jaxrot.so3_log(jaxrot.so3_exp(v)),
            jaxrot.se3_log(jaxrot.se3_exp(xi)),
            jaxrot.so3_exp(v),
            jaxrot.so3_exp(jnp.rad2deg(v), degrees=True),
            jaxrot.so3_log(jaxrot.so3_exp(v), degrees=True),
        )
    )
    log3, log6, R, R_deg, log_deg = jax.device_get(run(v, xi))
    for name, got, want in (("SO(3)", log3, v), ("SE(3)", log6, xi)):
        rel = np.linalg.norm(got - want, axis=-1) / np.linalg.norm(want, axis=-1)
        i = rel.argmax()
        assert rel[i] <= 1e-15, f"{name}: relative error {rel[i]:.2e} at angle {angles[i]!r}"
    assert_close(R_deg, R, 1e-15, "so3_exp(v, degrees=True) == so3_exp(v * pi / 180)")
    assert_close(log_deg, np.rad2deg(log3), 1e-12, "so3_log(R, degrees=True)")


POINTS = (0.0, 1e-8, np.pi - 1e-6, np.pi)


def _special_tangents(group):
    """A tangent per angle of POINTS: the whole tangent 0 at 0, tiny at 1e-8."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(len(POINTS), GROUPS[group]))
    u = np.array([0.48, -0.6, 0.64])
    for k, a in enumerate(POINTS):
        x[k] *= a if a < 1 else 1.0
        x[k, ANGLE_SLICE[group]] = a * (u if group != "se2" else 1.0)
    return x


# The derivatives of the new code paths, within the suite's time budget: the SE(3) Q block,
# Sim(3)'s matrix series (exp and J_l share it) and SE(2) in closed form. se3_exp and
# se3_log (test_se3), so3_exp and so3_log (rotvec_to_matrix and matrix_to_rotvec:
# test_gradients) and the SO(3) Jacobians (test_jacobian) have theirs tested elsewhere;
# the right Jacobians are the left ones at -x, and the inverses contain the Jacobians.
DERIVATIVES = {
    "se3": ("left_jacobian_inv",),  # Q and J_l^-1 of SO(3)
    "sim3": ("left_jacobian_inv",),  # the series J_l and its block inverse
    "se2": ("exp", "left_jacobian_inv", "log"),
}


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
def test_derivatives_finite_at_special_angles(dtype):
    """jacfwd and jacrev (and in float64 the hessian of a fixed weighting) at angles 0,
    1e-8, pi - 1e-6 and pi: finite, and jacfwd == jacrev. One program per group."""
    tol = 1e-10 if dtype == np.float64 else 2e-3
    # In float32 the SE(3) Q block's coefficients are those of test_numerics (derivatives
    # against mpmath on both sides of the switch): left out here for time.
    groups = DERIVATIVES if dtype == np.float64 else {"sim3", "se2"}
    for g, names in ((g, n) for g, n in DERIVATIVES.items() if g in groups):
        x = _special_tangents(g)
        T = np.asarray(_fn(g, "exp")(x))
        n, shape = x.shape[-1], T.shape[1:]
        z = jnp.asarray(np.concatenate([x, T.reshape(len(x), -1)], -1), dtype)

        def f(z, g=g, names=names, n=n, shape=shape):
            x, T = z[:n], z[n:].reshape(shape)
            return jnp.concatenate([_fn(g, k)(T if k == "log" else x).ravel() for k in names])

        def orders(z, f=f):
            if dtype == np.float32:
                return f(z), jax.jacrev(f)(z)
            w = jnp.cos(jnp.arange(f(z).size, dtype=z.dtype))
            return (f(z), jax.grad(lambda y: jnp.sum(w * f(y)))(z)), jax.jacrev(f)(z)

        fwd, rev = jax.device_get(fast_jit(jax.vmap(jax.jacfwd(orders, has_aux=True)))(z))
        if dtype == np.float64:
            fwd, hess = fwd
            assert np.all(np.isfinite(hess)), f"{g}: hessian not finite"
            scale = max(1.0, np.abs(hess).max())
            assert_close(hess, np.swapaxes(hess, -1, -2), tol * scale, f"{g}: symmetric")
        assert fwd.dtype == rev.dtype == dtype, g
        assert np.all(np.isfinite(fwd)) and np.all(np.isfinite(rev)), f"{g}: not finite"
        scale = max(1.0, np.abs(fwd).max())
        assert_close(fwd, rev, tol * scale, f"{g}: jacfwd == jacrev")


NEW = [
    e
    for e in registry.ENTRIES
    if e.name.split("_")[0] in ("so3", "se3", "sim3", "so2", "se2") and e.note == registry.LIE
]


def test_batches_jit_vmap_and_float32():
    """Every new function traced on a (2, 3) batch in float32 and unbatched in float64:
    output shapes and dtypes, without compiling. (The identities above run every function
    on a batch under jit, and log, the adjoint and J_r^-1 under vmap.)"""
    for e in NEW:
        core = registry.KINDS[e.args[0].kind].core
        for shape, dtype in (((2, 3), np.float32), ((), np.float64)):
            out = jax.eval_shape(e, jax.ShapeDtypeStruct(shape + core, dtype))
            assert out.shape == shape + e.outputs[0] and out.dtype == dtype, (e.name, out)


def test_bad_shapes_name_the_function_and_argument():
    for e in NEW:
        arg = e.args[0]
        if arg.expects is None:  # angles: any shape is a batch
            continue
        bad = np.zeros(registry.KINDS[arg.kind].core[:-1] + (5,))
        with pytest.raises(ValueError, match=rf"{e.name}: argument `{arg.name}`"):
            e(bad)


def test_so2_and_small_identities():
    """SO(2): exp is so2_matrix, log so2_angle, the adjoint and Jacobians 1; SO(3)'s exp,
    log, hat and vee are rotvec_to_matrix, matrix_to_rotvec, skew and vee; with sigma = 0,
    Sim(3) is SE(3)."""
    t = np.linspace(-3.1, 3.1, 7)
    v = np.random.default_rng(0).normal(size=(7, 6))
    sim = np.concatenate([v, np.zeros((7, 1))], -1)
    out = jax.device_get(
        fast_jit(
            lambda t, v, sim: {
                "exp": jaxrot.so2_exp(t),
                "exp_deg": jaxrot.so2_exp(jnp.rad2deg(t), degrees=True),
                "log": jaxrot.so2_log(jaxrot.so2_exp(t)),
                "hat": jaxrot.so2_hat(t),
                "vee": jaxrot.so2_vee(jaxrot.so2_hat(t)),
                "ones": jnp.stack(
                    [jaxrot.so2_adjoint(jaxrot.so2_exp(t))]
                    + [
                        getattr(jaxrot, f"so2_{s}_jacobian{i}")(t)
                        for s in ("left", "right")
                        for i in ("", "_inv")
                    ]
                ),
                "so3": (jaxrot.so3_exp(v[:, 3:]), jaxrot.rotvec_to_matrix(v[:, 3:])),
                "so3_adjoint": jaxrot.so3_adjoint(jaxrot.so3_exp(v[:, 3:])),
                "sim3": (jaxrot.sim3_exp(sim), jaxrot.se3_exp(v)),
                "sim3_log": jaxrot.sim3_log(jaxrot.se3_exp(v)),
            }
        )(t, v, sim)
    )
    c, s = np.cos(t), np.sin(t)
    assert_close(out["exp"], np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2), 1e-15)
    assert_close(out["exp_deg"], out["exp"], 1e-15, "so2_exp degrees")
    assert_close(out["log"], t, 1e-15, "so2_log(so2_exp(t)) == t")
    assert_close(out["hat"][:, 1, 0], t, 0.0, "so2_hat")
    assert_close(out["vee"], t, 0.0, "so2_vee(so2_hat(t)) == t")
    assert_close(out["ones"], np.ones((5, 7)), 0.0, "SO(2) adjoint and Jacobians are 1")
    assert_close(*out["so3"], 0.0, "so3_exp == rotvec_to_matrix")
    assert_close(out["so3_adjoint"], out["so3"][0], 0.0, "so3_adjoint(R) == R")
    assert_close(*out["sim3"], 1e-14, "sim3_exp(rho, phi, 0) == se3_exp(rho, phi)")
    assert_close(out["sim3_log"], sim, 1e-12, "sim3_log of a rigid transform")
    # the bad-value rule: a NaN angle or matrix gives NaN, not the constant 1
    bad = np.array([np.nan, 1.0])
    for s in ("left", "right"):
        for i in ("", "_inv"):
            out = np.asarray(getattr(jaxrot, f"so2_{s}_jacobian{i}")(bad))
            assert np.isnan(out[0]) and out[1] == 1.0, (s, i, out)
    nan_matrix = np.stack([np.full((2, 2), np.nan), np.eye(2)])
    out = np.asarray(jaxrot.so2_adjoint(nan_matrix))
    assert np.isnan(out[0]) and out[1] == 1.0, out
