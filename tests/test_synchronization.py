"""`jaxrot.synchronize_rotations` and `jaxrot.synchronization_residuals`: exact recovery
of noiseless graphs (both initialisations), the convention relative = R_j R_i^{-1} against
SciPy, noise, outliers (Cauchy against L2), the bad-value rule, shapes, jit, vmap and a
gradient against central differences. Few programs: the cases of one configuration are
one vmapped batch of graphs of the same size (padded with edges of weight zero)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation as SciPyRotation

import jaxrot
from jaxrot import RigidTransform, Rotation

from .helpers import fast_jit

N = 30
E = 90
TRUTH = SciPyRotation.random(N, random_state=11)
TRUTH_T = np.random.default_rng(12).normal(size=(N, 3))
# The truth in the gauge T_0 = I: T_i T_0^{-1} = (R_i R_0^{-1}, t_i - R_i R_0^{-1} t_0).
GAUGED_T = TRUTH_T - (TRUTH * TRUTH[0].inv()).apply(TRUTH_T[0])


def _ring(n):
    return [(i, (i + 1) % n) for i in range(n)]


def _random_graph(n, m, seed):
    """A ring (connected) plus random chords in both directions, `m` edges in all."""
    rng = np.random.default_rng(seed)
    edges = set(_ring(n))
    while len(edges) < m:
        i, j = (int(k) for k in rng.integers(0, n, 2))
        if i != j and (j, i) not in edges:
            edges.add((i, j))
    return sorted(edges)


def _problem(edges, noise=0.0, outliers=0.0, seed=0):
    """(edges (E, 2), wxyz relative rotations (E, 4), weights (E,), outlier mask,
    relative translations (E, 3)), padded to E edges of weight zero, from SciPy:
    R_ij = exp(noise) R_j R_i^{-1}, t_ij = t_j - R_j R_i^{-1} t_i (+ noise / 100)."""
    rng = np.random.default_rng(seed)
    e = np.array(edges)
    rel = TRUTH[e[:, 1]] * TRUTH[e[:, 0]].inv()
    t = TRUTH_T[e[:, 1]] - rel.apply(TRUTH_T[e[:, 0]]) + noise / 100 * rng.normal(size=(len(e), 3))
    rel = SciPyRotation.from_rotvec(np.deg2rad(noise) * rng.normal(size=(len(e), 3))) * rel
    q = rel.as_quat(scalar_first=True)
    bad = rng.random(len(e)) < outliers
    q[bad] = SciPyRotation.random(int(bad.sum()), random_state=seed + 1).as_quat(scalar_first=True)
    t[bad] = 2.0 * rng.normal(size=(int(bad.sum()), 3))
    pad = E - len(e)
    e = np.concatenate([e, np.tile([[0, 1]], (pad, 1))])
    q = np.concatenate([q, np.tile([[1.0, 0.0, 0.0, 0.0]], (pad, 1))])
    w = np.concatenate([np.ones(E - pad), np.zeros(pad)])
    t = np.concatenate([t, np.zeros((pad, 3))])
    return e, q, w, np.concatenate([bad, np.zeros(pad, bool)]), t


RANDOM = _random_graph(N, E, 1)
RING = _problem(_ring(N))
CLEAN = _problem(RANDOM)
NOISY = _problem(RANDOM, noise=3.0, seed=2)
OUTLIERS = _problem(RANDOM, noise=1.0, outliers=0.2, seed=3)
# An index out of range: NaN at every node.
OUT_OF_RANGE = (CLEAN[0].copy(), *CLEAN[1:])
OUT_OF_RANGE[0][5, 1] = N
# Node 29 cut off (its edges of weight zero): NaN there only.
CUT = (*CLEAN[:2], np.where(np.any(CLEAN[0] == N - 1, axis=1), 0.0, CLEAN[2]), *CLEAN[3:])
# A negative weight, a NaN relative rotation, a NaN translation: NaN at every node.
NEGATIVE = (*CLEAN[:2], np.where(np.arange(E) == 7, -1.0, CLEAN[2]), *CLEAN[3:])
NAN = (CLEAN[0], np.where(np.arange(E)[:, None] == 8, np.nan, CLEAN[1]), *CLEAN[2:])
NAN_T = (*CLEAN[:4], np.where(np.arange(E)[:, None] == 9, np.nan, CLEAN[4]))
CASES = [RING, CLEAN, NOISY, OUTLIERS, OUT_OF_RANGE, CUT, NEGATIVE, NAN, NAN_T]
# (edges, quaternions, weights, translations) of every case.
BATCH = tuple(np.stack([c[k] for c in CASES]) for k in (0, 1, 2, 4))


def _errors_deg(q, nodes=slice(None)):
    """Angle (degrees) of each node's estimate from the truth in the gauge R_0 = I."""
    est = SciPyRotation.from_quat(np.asarray(q)[nodes], scalar_first=True)
    return np.rad2deg((est.inv() * TRUTH[nodes] * TRUTH[0].inv()).magnitude())


# The convention test's inputs: edges of the random graph, R_ij = R_j R_i^{-1} composed by
# jaxrot from the truth, the opposite convention, and an edge index out of range.
CONV_EDGES = np.array(RANDOM[:12])
_TRUTH = Rotation.from_quat(TRUTH.as_quat(scalar_first=True), scalar_first=True)
_I, _J = CONV_EDGES.T
CONV = (CONV_EDGES, _TRUTH[_J] * _TRUTH[_I].inv(), _TRUTH[_I] * _TRUTH[_J].inv(), _TRUTH)
BAD_EDGES = CONV_EDGES.copy()
BAD_EDGES[3, 0] = -1


@fast_jit
def _spectral_program(batch, conv):
    """The defaults (spectral start, Cauchy) of `synchronize_poses` on every case (whose
    rotations are `synchronize_rotations`'s) with the residuals of the result, the
    spectral start alone (`iterations=0`), and the convention test's residuals."""

    def one(e, q, w, t):
        r = Rotation.from_quat(q, scalar_first=True)
        poses = jaxrot.synchronize_poses(e, RigidTransform.from_components(t, r), N, weights=w)
        start = jaxrot.synchronize_rotations(e, r, N, weights=w, iterations=0)
        res = jaxrot.synchronization_residuals(e, r, poses.rotation)
        return poses.wxyz, poses.translation, start.wxyz, res

    e, rel, wrong, truth = conv
    residuals = jaxrot.synchronization_residuals
    conv_out = (residuals(e, rel, truth), residuals(e, wrong, truth))
    # lax.map, not vmap: the cases in turn, one loop body (vmap's batched while loops
    # compile slower).
    return jax.lax.map(lambda c: one(*c), batch), conv_out + (residuals(BAD_EDGES, rel, truth),)


@pytest.fixture(scope="module")
def spectral_cauchy():
    (out, t, start, res), conv = _spectral_program(BATCH, CONV)
    return np.asarray(out), np.asarray(start), np.asarray(t), np.asarray(res), conv


def test_noiseless_recovery_is_exact_and_node_zero_is_the_identity(spectral_cauchy):
    out, start, translations, res, _ = spectral_cauchy
    for k in (0, 1):  # ring, random graph
        assert np.max(_errors_deg(out[k])) < np.rad2deg(1e-9), k
        assert np.array_equal(out[k, 0], [1.0, 0.0, 0.0, 0.0])
        assert np.all(out[k, :, 0] >= 0)  # canonical
        assert np.max(res[k][BATCH[2][k] > 0]) < 1e-9  # the padding edges are not data
        assert np.max(_errors_deg(start[k])) < 1e-2  # the spectral start, to its 1e-6
        assert np.max(np.abs(translations[k] - GAUGED_T)) < 1e-9
        assert np.array_equal(translations[k, 0], [0.0, 0.0, 0.0])


def test_refinement_beats_initialisation(spectral_cauchy):
    """With outliers the robust refinement improves much on the (L2) spectral start;
    with Gaussian noise alone the start is already near the L2 optimum (the relaxations
    are tight at low noise) and Cauchy's estimate is as good, to a few percent."""
    out, start, _, _, _ = spectral_cauchy
    refined, initial = _errors_deg(out[3]), _errors_deg(start[3])
    assert np.mean(refined) < 0.3 * np.mean(initial), (np.mean(refined), np.mean(initial))
    refined, initial = _errors_deg(out[2]), _errors_deg(start[2])
    # 3 degrees per axis and edge, six edges per node: about 3 degrees per node.
    assert np.mean(refined) < 1.1 * np.mean(initial) and np.mean(refined) < 4.0


def test_cauchy_rejects_outliers_that_l2_follows(spectral_cauchy, chordal_l2):
    robust = _errors_deg(spectral_cauchy[0][3])
    l2 = _errors_deg(chordal_l2[0][3])
    assert OUTLIERS[3].mean() > 0.15  # about 20% of the edges are random rotations
    assert np.max(robust) < 3.0, robust
    assert np.mean(l2) > 10.0, l2
    # The translations, weighted by the rotation step's robust weights: the outliers'
    # random translations (2 per axis) do not pull them.
    assert np.max(np.abs(spectral_cauchy[2][3] - GAUGED_T)) < 0.1
    # After it, the residuals flag the outlier edges.
    res, bad = spectral_cauchy[3][3], OUTLIERS[3]
    inliers = ~bad & (OUTLIERS[2] > 0)
    assert np.rad2deg(np.max(res[inliers])) < 6.0 < 20.0 < np.rad2deg(np.median(res[bad]))


def test_bad_values_give_nan(spectral_cauchy):
    out, _, t, _, _ = spectral_cauchy
    for k in (4, 6, 7):  # index out of range, negative weight, NaN rotation
        assert np.all(np.isnan(out[k])) and np.all(np.isnan(t[k])), k
    assert np.all(np.isnan(t[8])) and np.all(np.isfinite(out[8]))  # NaN translation
    assert np.all(np.isnan(out[5, N - 1])) and np.all(np.isnan(t[5, N - 1]))
    assert np.all(np.isfinite(out[5, : N - 1])) and np.all(np.isfinite(t[5, : N - 1]))
    assert np.max(_errors_deg(out[5], slice(N - 1))) < 1e-7


# One program for L2 from the chordal start: its outputs on the first four cases, the
# gradient of a cost of them with respect to the relative quaternions, and the same cost
# at NOISY +- H V for a central difference.
H = 1e-6
V = np.random.default_rng(5).normal(size=(E, 4))


def _l2_cost(e, q, w):
    r = Rotation.from_quat(q, scalar_first=True)
    out = jaxrot.synchronize_rotations(e, r, N, weights=w, init="chordal", iterations=6, loss="l2")
    return jnp.sum(out.wxyz[1:, 1:] ** 2), out.wxyz


@pytest.fixture(scope="module")
def chordal_l2():
    cases = [RING, CLEAN, NOISY, OUTLIERS, NOISY, NOISY]
    batch = [np.stack([c[k] for c in cases]) for k in range(3)]  # edges, q, weights
    batch[1][4] += H * V
    batch[1][5] -= H * V
    value_and_grad = jax.value_and_grad(_l2_cost, argnums=1, has_aux=True)
    run = fast_jit(lambda batch: jax.lax.map(lambda c: value_and_grad(*c), batch))
    (cost, out), grad = run(tuple(batch))
    return np.asarray(out), np.asarray(cost), np.asarray(grad)


def test_chordal_initialisation_noiseless_is_exact(chordal_l2):
    for k in (0, 1):
        assert np.max(_errors_deg(chordal_l2[0][k])) < np.rad2deg(1e-9), k


def test_convention_relative_is_rj_ri_inverse(spectral_cauchy):
    """`relative[e] == absolute[j] * absolute[i].inv()` for edge (i, j): jaxrot's
    composition against SciPy's, zero residuals, and non-zero ones for the opposite
    convention, equal to SciPy's angle of R_j^{-1} R_ij R_i with R_ij = R_i R_j^{-1}."""
    e, rel, _, _ = CONV
    i, j = e.T
    want = (TRUTH[j] * TRUTH[i].inv()).as_quat(scalar_first=True)
    assert np.allclose(np.abs(np.sum(np.asarray(rel.wxyz) * want, -1)), 1.0, atol=1e-14)
    right, wrong, bad = (np.asarray(x) for x in spectral_cauchy[4])
    assert np.max(right) < 1e-12
    ref = (TRUTH[j].inv() * TRUTH[i] * TRUTH[j].inv() * TRUTH[i]).magnitude()
    assert np.allclose(wrong, ref, atol=1e-12) and np.min(wrong) > 0.1
    assert np.isnan(bad[3]) and np.all(np.isfinite(np.delete(bad, 3)))


def test_gradient_with_respect_to_relative_is_finite_and_matches_differences(chordal_l2):
    """L2: six Gauss-Newton steps converge (to the conjugate gradients' 1e-6), so the
    derivative of the unrolled steps (the start held constant) is the solution's."""
    _, cost, grad = chordal_l2
    assert np.all(np.isfinite(grad))
    fd = (cost[4] - cost[5]) / (2 * H)
    assert abs(np.sum(grad[2] * V) - fd) < 1e-5 * max(1.0, abs(fd)), (np.sum(grad[2] * V), fd)


def test_bad_shapes_raise():
    e, q = CLEAN[:2]
    r = Rotation.from_quat(q, scalar_first=True)
    pose = RigidTransform.from_components(CLEAN[4], r)
    sync = jaxrot.synchronize_rotations
    cases = [
        (lambda: sync(e[:, :1], r, N), r"`edges`.*\(E, 2\).*got \(90, 1\)"),
        (lambda: sync(e.astype(float), r, N), r"`edges` must be integers"),
        (lambda: sync(e[:10], r, N), r"`relative`.*\(E,\) = \(10,\).*got \(90,\)"),
        (lambda: sync(e, r, 0), r"`num_nodes` must be >= 1"),
        (lambda: sync(e, r, N, weights=np.ones(4)), r"`weights`.*\(90,\).*got \(4,\)"),
        (lambda: sync(e, r, N, init="svd"), r"`init`"),
        (lambda: sync(e, r, N, loss="tukey"), r"`loss`"),
        (lambda: sync(e, r, N, iterations=-1), r"`iterations`"),
        (lambda: jaxrot.synchronization_residuals(e, r, r[0]), r"`rotations`.*\(N,\)"),
        (lambda: jaxrot.synchronize_poses(e[:3], pose, N), r"`relative`.*\(3,\).*got \(90,\)"),
        (lambda: jaxrot.synchronize_poses(e, pose, N, loss="l1"), r"`loss`"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match="synchroniz.*" + message):
            call()
    # Not a Rotation, not an int: our ValueError, or first the annotation check's
    # TypeError (under the hook).
    with pytest.raises((TypeError, ValueError), match="relative"):
        sync(e, q, N)
    with pytest.raises((TypeError, ValueError), match="num_nodes"):
        sync(e, r, 3.0)
    with pytest.raises((TypeError, ValueError), match="relative"):
        jaxrot.synchronize_poses(e, r, N)
