"""Batched conversions, `vmap(kabsch)` and `fit_rotation` sharded over four devices, and
`synchronize_rotations` with its edges split over them.

The batch axis is split over a 1-D mesh with `jax.sharding.NamedSharding`; the results
must equal the unsharded ones, stay sharded (no gather onto one device), and need no
device-to-host transfer (checked with `jax.transfer_guard("disallow")`).

Four CPU devices need `XLA_FLAGS=--xla_force_host_platform_device_count=4` before JAX
starts, so the checks run in a subprocess.
"""

import json
import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    r"""
    import json

    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.sharding import NamedSharding, PartitionSpec as P

    jax.config.update("jax_enable_x64", True)
    import jaxrot

    from jaxrot import fit_rotation, kabsch

    report = {"devices": jax.device_count()}
    # jax.make_mesh gives Explicit axes by default (sharding in types); the classic Auto
    # axes leave the partitioning to XLA. The conversions must work under both; the
    # iterative fit needs Auto axes (see docs/scaling.md).
    explicit = NamedSharding(jax.make_mesh((4,), ("batch",)), P("batch"))
    auto = NamedSharding(
        jax.make_mesh((4,), ("batch",), axis_types=(jax.sharding.AxisType.Auto,)), P("batch")
    )

    rng = np.random.default_rng(0)
    n = 64
    q = rng.normal(size=(n, 4))
    r = rng.normal(size=(n, 4))
    v = rng.normal(size=(n, 3))
    t = rng.uniform(size=n)
    ang = rng.uniform(-3, 3, size=(n, 3))
    R = np.asarray(jaxrot.quat_to_matrix(q))

    def conversions(q, r, v, t, ang, R):
        return {
            "quat_to_matrix": jaxrot.quat_to_matrix(q),
            "matrix_to_quat": jaxrot.matrix_to_quat(R),
            "euler_to_matrix_xyz": jaxrot.euler_to_matrix(ang, "xyz"),
            "euler_to_matrix_ZXZ": jaxrot.euler_to_matrix(ang, "ZXZ"),
            "matrix_to_euler_xyz": jaxrot.matrix_to_euler(R, "xyz"),
            "matrix_to_euler_ZXZ": jaxrot.matrix_to_euler(R, "ZXZ"),
            "rotvec_to_matrix": jaxrot.rotvec_to_matrix(v),
            "matrix_to_rotvec": jaxrot.matrix_to_rotvec(R),
            "quat_multiply": jaxrot.quat_multiply(q, r),
            "quat_rotate": jaxrot.quat_rotate(q, v),
            "quat_slerp": jaxrot.quat_slerp(q, r, t),
        }

    def compare(name, sharded, plain, atol):
        sharded = jax.tree_util.tree_leaves(sharded)
        plain = jax.tree_util.tree_leaves(plain)
        for a, b in zip(sharded, plain, strict=True):
            # Sharded along the batch over all four devices, not gathered onto one.
            assert len(a.sharding.device_set) == 4, (name, a.sharding)
            assert not a.sharding.is_fully_replicated, (name, a.sharding)
            err = float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))
            assert err <= atol, (name, err)
        report[name] = "ok"

    args = (q, r, v, t, ang, R)
    f = jax.jit(conversions)
    plain = f(*args)
    for spec in (explicit, auto):
        sharded_args = [jax.device_put(x, spec) for x in args]
        compiled = f.lower(*sharded_args).compile()
        text = compiled.as_text()
        assert "all-gather" not in text and "all-to-all" not in text, "conversions communicate"
        # Tracing may put constants on a device; running the program must not copy.
        with jax.transfer_guard("disallow"):
            sharded = compiled(*sharded_args)
        for k in plain:
            compare(k, sharded[k], plain[k], 1e-12)

    b, m = 8, 20
    Rt = np.asarray(jaxrot.quat_to_matrix(rng.normal(size=(b, 4))))
    src = rng.normal(size=(b, m, 3))
    dst = np.einsum("bij,bnj->bni", Rt, src) + 0.01 * rng.normal(size=(b, m, 3))
    dst[:, :3] += 2.0  # outliers, for the robust loss
    fits = jax.jit(
        lambda s, d: (
            jax.vmap(kabsch)(s, d),
            fit_rotation(s, d, loss="cauchy"),
        )
    )
    plain = fits(src, dst)
    kabsch_explicit = jax.jit(jax.vmap(kabsch))(
        *[jax.device_put(x, explicit) for x in (src, dst)]
    )
    compare("vmap_kabsch_explicit", kabsch_explicit, plain[0], 1e-10)
    sharded_args = [jax.device_put(x, auto) for x in (src, dst)]
    compiled = fits.lower(*sharded_args).compile()
    with jax.transfer_guard("disallow"):
        sharded = compiled(*sharded_args)
    compare("vmap_kabsch", sharded[0], plain[0], 1e-10)
    compare("fit_rotation_cauchy", sharded[1].quat, plain[1].quat, 1e-8)
    assert bool(np.all(np.asarray(sharded[1].converged)))
    assert np.array_equal(np.asarray(sharded[1].num_steps), np.asarray(plain[1].num_steps))
    report["fitting"] = "ok"

    # synchronize_rotations with the edge arrays split over the devices (Auto axes): the
    # node state is replicated, the edge sums are all-reduced.
    nodes, m = 24, 72
    chords = rng.integers(0, nodes, size=(m - nodes, 2))
    chords[:, 1] = (chords[:, 0] + 1 + chords[:, 1] % (nodes - 1)) % nodes
    ring = np.stack([np.arange(nodes), (np.arange(nodes) + 1) % nodes], 1)
    edges = np.concatenate([ring, chords]).astype(np.int32)
    truth = jaxrot.Rotation.from_rotvec(rng.normal(size=(nodes, 3)))
    noise = jaxrot.Rotation.from_rotvec(0.05 * rng.normal(size=(m, 3)))
    rel = np.array((noise * truth[edges[:, 1]] * truth[edges[:, 0]].inv()).wxyz)
    rel[::7] = np.asarray(jaxrot.Rotation.from_rotvec(rng.normal(size=(11, 3))).wxyz)
    w = rng.uniform(0.5, 1.5, m)
    sync = jax.jit(
        lambda e, q, w: jaxrot.synchronize_rotations(
            e, jaxrot.Rotation.from_quat(q, scalar_first=True), nodes, weights=w, init="chordal"
        ).wxyz
    )
    plain = sync(edges, rel, w)
    sharded_args = [jax.device_put(x, auto) for x in (edges, rel, w)]
    compiled = sync.lower(*sharded_args).compile()
    assert "all-reduce" in compiled.as_text()  # the edges' partial sums
    with jax.transfer_guard("disallow"):
        sharded = compiled(*sharded_args)
    err = float(np.max(np.abs(np.asarray(sharded) - np.asarray(plain))))
    assert err <= 1e-10, err
    report["synchronize"] = "ok"
    print("SHARDING_REPORT " + json.dumps(report))
    """
)


def test_sharded_equals_unsharded():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    ).strip()
    env["JAX_PLATFORMS"] = "cpu"
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("SHARDING_REPORT "))
    report = json.loads(line.split(" ", 1)[1])
    assert report["devices"] == 4
    ops = [
        k
        for k in report
        if k not in ("devices", "fitting", "synchronize")
        and "kabsch" not in k
        and "fit_rotation" not in k
    ]
    assert len(ops) == 11 and all(report[k] == "ok" for k in ops), report
    assert report["fitting"] == "ok", report
    assert report["synchronize"] == "ok", report
