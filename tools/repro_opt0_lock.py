"""Reproduce the wrong Davenport angles at gimbal lock under XLA:CPU opt level 0.

tests/test_mrp_davenport.py runs in the default-pipeline lane because of this (see the
comment there). Prints the (order, axes, case) entries whose angles do not reproduce the
quaternion they came from, for each set of compiler options:

    PYTHONPATH=src:. python tools/repro_opt0_lock.py [native-atan2]

`native-atan2` replaces the polynomial atan2 of `_numerics._trig` by `jnp.arctan2`.
"""

import sys

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import jaxrot  # noqa: E402
import jaxrot._numerics._safe as safe  # noqa: E402
from tests.test_mrp_davenport import ORDERS, _lock_angles, _random_axes  # noqa: E402

if "native-atan2" in sys.argv[1:]:
    safe.atan2 = jnp.arctan2


def run_lock(axes, locks):
    out = {}
    A = axes[:, None]
    for o in ORDERS:
        q = jaxrot.davenport_to_quat(A, locks[o], order=o)
        angles = jaxrot.quat_to_davenport(q, A, order=o)
        out[o] = (q, jaxrot.davenport_to_quat(A, angles, order=o))
    return out


def main():
    axes, lam = _random_axes(12, seed=70)
    locks = {o: _lock_angles(lam[o], 8, seed=73) for o in ORDERS}
    for opts in (
        {"xla_backend_optimization_level": 0, "xla_cpu_use_fusion_emitters": False},
        {"xla_backend_optimization_level": 0},
        {"xla_cpu_use_fusion_emitters": False},
        {},
    ):
        out = jax.jit(run_lock, compiler_options=opts)(axes, locks)
        bad = []
        for o in ORDERS:
            q, round_trip = (np.asarray(x) for x in out[o])
            err = np.minimum(np.abs(round_trip - q).max(-1), np.abs(round_trip + q).max(-1))
            bad += [
                (o, int(k), int(i), float(err[k, i]))
                for k, i in zip(*np.nonzero(err > 1e-9), strict=True)
            ]
        print(opts or "default options", "wrong:", bad)


if __name__ == "__main__":
    main()
