"""`jaxrot.manifold.least_squares`: the estimate against independent references
(`kabsch` for the rotations, centred `kabsch` and centroids for the rigid transform,
`numpy.linalg.lstsq` for the array leaf), far starts (170 degrees), result codes under
`vmap` without raising, other optimistix solvers, the covariance against a Monte Carlo
sample covariance, and the trace-time errors.

Few programs (each optimistix solve costs seconds to compile): one `jit(vmap)` program
holds the Monte Carlo draws of a mixed problem (a `Rotation`, a `RigidTransform` and an
array) with starts up to 170 degrees away and a NaN problem; a second one the other
solvers and the re-centring limit.
"""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
import scipy.linalg
from jax.flatten_util import ravel_pytree
from scipy.spatial.transform import Rotation as SpRotation

import jaxrot
from jaxrot import FitStatus, RigidTransform, Rotation, manifold

from .helpers import assert_close, fast_jit, without_hook

SIGMA = 0.01
DRAWS = 300
START_ANGLES = np.radians([10.0, 60.0, 120.0, 170.0])


def _mixed_residuals(x, data):
    """Whitened residuals of three separable problems: R src = dst, T p = q and
    a0 + a1 u = v, each with noise of standard deviation SIGMA."""
    src, dst, p, q, u, v = data
    return {
        "R": (x["R"].apply(src) - dst) / SIGMA,
        "T": (x["T"].apply(p) - q) / SIGMA,
        "a": (x["a"][0] + x["a"][1] * u - v) / SIGMA,
    }


def _rotvecs(rng, n, angles):
    axes = rng.normal(size=(n, 3))
    return axes / np.linalg.norm(axes, axis=-1, keepdims=True) * np.resize(angles, n)[:, None]


@pytest.fixture(scope="module")
def mixed():
    return _solve_mixed()


def _solve_mixed(jit=fast_jit):
    """DRAWS noisy problems with one truth and one design, plus a last problem with a NaN
    in its data; the starts are rotated 10 to 170 degrees away from the truth."""
    rng = np.random.default_rng(7)
    n = DRAWS + 1
    src, p, u = rng.normal(size=(6, 3)), 3.0 * rng.normal(size=(6, 3)), np.linspace(-1, 1, 5)
    r_true = SpRotation.from_rotvec([0.4, -1.2, 2.0]).as_matrix()
    t_rot = SpRotation.from_rotvec([-2.5, 0.3, 0.9]).as_matrix()
    t_vec, a_true = np.array([1.0, -2.0, 0.5]), np.array([0.7, -1.3])
    dst = src @ r_true.T + SIGMA * rng.normal(size=(n, 6, 3))
    q = p @ t_rot.T + t_vec + SIGMA * rng.normal(size=(n, 6, 3))
    v = a_true[0] + a_true[1] * u + SIGMA * rng.normal(size=(n, 5))
    dst[-1, 2, 1] = np.nan
    starts = {
        "R": np.einsum(
            "ij,njk->nik",
            r_true,
            SpRotation.from_rotvec(_rotvecs(rng, n, START_ANGLES)).as_matrix(),
        ),
        "Tq": np.einsum(
            "ij,njk->nik", t_rot, SpRotation.from_rotvec(_rotvecs(rng, n, START_ANGLES)).as_matrix()
        ),
        "Tt": rng.normal(size=(n, 3)),
        "a": np.zeros((n, 2)),
    }
    truth = {"R": r_true, "Tq": t_rot, "Tt": t_vec, "a": a_true}

    def objects(arr):
        return {
            "R": Rotation.from_matrix(arr["R"]),
            "T": RigidTransform.from_components(arr["Tt"], Rotation.from_matrix(arr["Tq"])),
            "a": arr["a"],
        }

    @jit
    def program(starts, dst, q, v):
        def one(start, dst, q, v):
            res = manifold.least_squares(
                _mixed_residuals, objects(start), (src, dst, p, q, u, v), covariance=True
            )
            delta = ravel_pytree(manifold.rminus(objects(truth), res.value))[0]
            mats = {"R": res.value["R"].as_matrix(), "T": res.value["T"].as_matrix()}
            return res, delta, mats

        return jax.vmap(one)(starts, dst, q, v)

    res, delta, mats = program(starts, dst, q, v)
    return dict(src=src, dst=dst, p=p, q=q, u=u, v=v, res=res, delta=delta, mats=mats)


def test_mixed_pytree_matches_kabsch_and_lstsq_from_starts_up_to_170_degrees(mixed):
    m = mixed
    res, ok = m["res"], slice(0, DRAWS)
    assert np.all(np.asarray(res.converged[ok])), np.asarray(res.status._value)
    # The references: kabsch of the rotation problem, kabsch of the centred rigid one
    # (its translation from the centroids), least squares of the linear one.
    p_c = m["p"] - m["p"].mean(axis=0)
    q_c = m["q"][ok] - m["q"][ok].mean(axis=1, keepdims=True)
    ref = np.asarray(
        jaxrot.kabsch(
            np.concatenate(
                [np.broadcast_to(m["src"], (DRAWS, 6, 3)), np.broadcast_to(p_c, (DRAWS, 6, 3))]
            ),
            np.concatenate([m["dst"][ok], q_c]),
        )
    )
    r_ref, t_rot_ref = ref[:DRAWS], ref[DRAWS:]
    t_ref = m["q"][ok].mean(axis=1) - np.einsum("nij,j->ni", t_rot_ref, m["p"].mean(axis=0))
    design = np.stack([np.ones_like(m["u"]), m["u"]], axis=1)
    a_ref = np.linalg.lstsq(design, m["v"][ok].T, rcond=None)[0].T
    assert_close(m["mats"]["R"][ok], r_ref, 1e-9, "rotation vs kabsch")
    assert_close(m["mats"]["T"][ok, :3, :3], t_rot_ref, 1e-9, "transform rotation vs kabsch")
    assert_close(m["mats"]["T"][ok, :3, 3], t_ref, 1e-9, "transform translation")
    assert_close(res.value["a"][ok], a_ref, 1e-9, "array leaf vs lstsq")
    # The cost is 1/2 |r|^2 at the estimate.
    r2 = (
        np.sum((np.einsum("nij,kj->nki", r_ref, m["src"]) - m["dst"][ok]) ** 2, axis=(1, 2))
        + np.sum(
            (np.einsum("nij,kj->nki", t_rot_ref, m["p"]) + t_ref[:, None] - m["q"][ok]) ** 2,
            axis=(1, 2),
        )
        + np.sum((a_ref @ design.T - m["v"][ok]) ** 2, axis=1)
    )
    assert_close(res.cost[ok], 0.5 * r2 / SIGMA**2, 1e-6 * float(np.max(res.cost[ok])), "cost")
    # Re-centring: one chart from a start 10 or 60 degrees away, two from 120 or 170.
    charts = np.asarray(res.num_charts[ok])
    far = np.resize(START_ANGLES, DRAWS + 1)[ok] > np.pi / 2
    assert np.all(charts[~far] == 1) and np.all(charts[far] == 2), charts
    assert np.all(np.asarray(res.value["R"].wxyz[:, 0]) >= 0)


def test_nan_data_gives_a_failure_code_for_its_problem_only(mixed):
    res = mixed["res"]
    assert int(res.status._value[-1]) == FitStatus.nonfinite._value, res.status._value[-1]
    assert not bool(res.converged[-1])
    assert np.all(np.asarray(res.status._value[:DRAWS]) == FitStatus.successful._value)


def test_covariance_matches_the_monte_carlo_sample_covariance(mixed):
    """Predicted (J^T J)^-1 against the sample covariance of x_true (-) x* over DRAWS
    draws, in the coordinates that whiten the prediction: there the sample covariance is
    I up to sampling error, of standard deviation sqrt(2/DRAWS) on the diagonal and
    sqrt(1/DRAWS) off it (Wishart); 5 of those bound every entry. The rows follow
    `ravel_pytree(zero_tangents(x))`: R (3), then T (phi, rho), then a (2), whose
    variances differ by orders of magnitude here, so a wrong order fails."""
    res, delta = mixed["res"], np.asarray(mixed["delta"][:DRAWS])
    cov = np.asarray(res.covariance[:DRAWS])
    assert cov.shape == (DRAWS, 11, 11)
    assert_close(cov, np.swapaxes(cov, -1, -2), 1e-12 * np.abs(cov).max(), "symmetric")
    assert np.all(np.linalg.eigvalsh(cov) > 0), "positive definite"
    assert np.all(np.isnan(np.asarray(res.covariance[-1])))
    predicted = cov.mean(axis=0)
    sample = delta.T @ delta / DRAWS  # E[d d^T]: the mean of d is 0 to first order
    chol = np.linalg.cholesky(predicted)
    whitened = np.linalg.solve(chol, np.linalg.solve(chol, sample).T)
    bound = 5.0 * np.sqrt(2.0 / DRAWS)
    assert np.max(np.abs(whitened - np.eye(11))) < bound, np.round(whitened, 2)
    # The residual variance |r|^2 / (m - n) (m = 41, n = 11) is chi^2_30 / 30: mean 1,
    # standard deviation sqrt(2 / 30) per draw.
    sigma2 = 2.0 * np.asarray(res.cost[:DRAWS]) / 30.0
    assert abs(sigma2.mean() - 1.0) < 5.0 * np.sqrt(2.0 / 30.0 / DRAWS)


def _rotation_residuals(x, data):
    src, dst = data
    return x.apply(src) - dst


def test_other_solvers_and_the_recentring_limit():
    """GaussNewton (with the scaled covariance) and Dogleg, eager, on one problem with
    four rotations (a `Rotation` of shape (4,), 12 unknowns) started 10 to 170 degrees
    away. The scaled covariance against (J^T J)^-1 |r|^2 / (m - n) with the Jacobian
    written out: block-diagonal, J_i = -R [src_i]_x (d/d delta of R exp(delta) src_i at 0),
    rows in the order of `ravel_pytree(zero_tangents(x))`. Dogleg limited to one chart
    succeeds from starts within 90 degrees and gives `max_steps_reached` (not raised) from
    120 and 170 degrees; the three Dogleg calls share one compilation (`max_charts` is
    traced)."""
    rng = np.random.default_rng(3)
    b, n_pts = len(START_ANGLES), 7
    src = rng.normal(size=(n_pts, 3))
    truth = SpRotation.from_rotvec(rng.normal(size=(b, 3))).as_matrix()
    dst = np.einsum("bij,kj->kbi", truth, src) + 0.05 * rng.normal(size=(n_pts, b, 3))
    ref = np.stack([SpRotation.align_vectors(dst[:, i], src)[0].as_matrix() for i in range(b)])

    def start(angles):
        turns = SpRotation.from_rotvec(_rotvecs(rng, b, angles)).as_matrix()
        return Rotation.from_matrix(np.einsum("bij,bjk->bik", truth, turns))

    near, far = start(START_ANGLES[:2]), start(START_ANGLES)
    data = (src[:, None], dst)  # residuals of shape (7, 4, 3)

    def gauss_newton(perturbation):
        return manifold.least_squares(
            _rotation_residuals,
            far,
            data,
            solver=optx.GaussNewton(rtol=1e-10, atol=1e-10),
            covariance=True,
            scale_covariance=True,
            perturbation=perturbation,
        )

    res = gauss_newton("right")
    assert bool(res.converged) and int(res.num_charts) == 2, res.status
    assert_close(res.value.as_matrix(), ref, 1e-9, "Gauss-Newton")
    skews = np.zeros((n_pts, 3, 3))
    skews[:, [2, 0, 1], [1, 2, 0]] = src
    skews -= np.swapaxes(skews, 1, 2)
    jac = np.zeros((n_pts, b, 3, b, 3))
    for i in range(b):
        jac[:, i, :, i, :] = -np.einsum("ij,kjl->kil", ref[i], skews)
    jac = jac.reshape(n_pts * b * 3, b * 3)
    r = np.einsum("bij,kj->kbi", ref, src) - dst
    expected = np.linalg.inv(jac.T @ jac) * np.sum(r**2) / (jac.shape[0] - jac.shape[1])
    assert_close(res.covariance, expected, 1e-9 * np.abs(expected).max(), "scaled covariance")
    # The left chart: the same estimate, and the covariance moved by the adjoint,
    # Sigma_left = R Sigma_right R^T block by block.
    left = gauss_newton("left")
    assert bool(left.converged), left.status
    assert_close(left.value.as_matrix(), ref, 1e-9, "Gauss-Newton, left chart")
    adjoint = scipy.linalg.block_diag(*ref)
    expected_left = adjoint @ expected @ adjoint.T
    assert_close(left.covariance, expected_left, 1e-9 * np.abs(expected).max(), "left covariance")

    dogleg = optx.Dogleg(rtol=1e-10, atol=1e-10)
    for x0, charts, ok in ((near, 1, True), (far, 1, False), (far, 8, True)):
        res = manifold.least_squares(
            _rotation_residuals, x0, data, solver=dogleg, max_charts=charts
        )
        expected = FitStatus.successful if ok else FitStatus.max_steps_reached
        assert int(res.status._value) == expected._value, (charts, res.status)
        assert int(res.num_charts) == (1 if charts == 1 else 2)
        if ok:
            assert_close(res.value.as_matrix(), ref, 1e-9, f"Dogleg, {charts} charts")


def test_bad_input_raises_value_errors_naming_the_argument():
    x0 = Rotation.identity()
    data = (np.eye(3), np.eye(3))
    cases = [
        (lambda x, a: "no", x0, "residual_fn"),
        (lambda x, a: x, x0, "residual_fn"),  # a Rotation, not residuals
        (lambda x, a: jnp.zeros(0), x0, "residual_fn"),
        (lambda x, a: jnp.zeros(3, jnp.int32), x0, "residual_fn"),
        (_rotation_residuals, {}, "x0"),
        (_rotation_residuals, {"a": "text"}, "x0"),
        (_rotation_residuals, {"a": np.zeros(2, np.int32)}, "x0"),
    ]
    for fn, x, name in cases:
        with pytest.raises(ValueError, match=rf"least_squares: argument `{name}`"):
            manifold.least_squares(fn, x, data)
    # (under the annotation hook the annotation rejects a string first)
    with pytest.raises(ValueError, match=r"least_squares: argument `residual_fn`"):
        without_hook(manifold.least_squares)("f", x0, data)
    with pytest.raises(ValueError, match=r"least_squares: argument `solver`"):
        manifold.least_squares(_rotation_residuals, x0, data, solver="lm")
    with pytest.raises(ValueError, match=r"least_squares: option `max_steps`"):
        manifold.least_squares(_rotation_residuals, x0, data, max_steps=0)
    with pytest.raises(ValueError, match=r"least_squares: `perturbation`"):
        manifold.least_squares(_rotation_residuals, x0, data, perturbation="middle")


def test_covariance_is_nan_when_underdetermined():
    """Fewer residuals than unknowns (m = 2 < n = 3): J^T J is singular, so the covariance
    is NaN (not the pseudo-inverse), while the solve itself succeeds."""
    res = manifold.least_squares(
        lambda x, a: jnp.stack([x[0] - 1.0, x[1] + x[2] - 2.0]),
        jnp.zeros(3),
        covariance=True,
    )
    assert bool(res.converged), res.status
    assert_close(res.value[0], 1.0, 1e-9)
    assert_close(res.value[1] + res.value[2], 2.0, 1e-9)
    assert res.covariance.shape == (3, 3) and bool(jnp.all(jnp.isnan(res.covariance)))
