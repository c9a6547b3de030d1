"""`jax.vmap(f)` compiles to the program of `f` on the batched array (the claim of
`_numerics._arrays.stack`): the same number of fusions and no extra transpose."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrot

N = 64
_rng = np.random.default_rng(0)
_Q = jnp.asarray(_rng.normal(size=(N, 4)), jnp.float32)
_R = jaxrot.quat_to_matrix(_Q)
_V = _Q[:, :3]
_T = jnp.asarray(_rng.uniform(size=N), jnp.float32)

OPS = {
    "quat_to_matrix": (jaxrot.quat_to_matrix, (_Q,)),
    "matrix_to_quat": (jaxrot.matrix_to_quat, (_R,)),
    "euler_to_matrix[xyz]": (lambda a: jaxrot.euler_to_matrix(a, "xyz"), (_V,)),
    "euler_to_matrix[ZXZ]": (lambda a: jaxrot.euler_to_matrix(a, "ZXZ"), (_V,)),
    "matrix_to_euler[xyz]": (lambda r: jaxrot.matrix_to_euler(r, "xyz"), (_R,)),
    "matrix_to_euler[ZXZ]": (lambda r: jaxrot.matrix_to_euler(r, "ZXZ"), (_R,)),
    "rotvec_to_matrix": (jaxrot.rotvec_to_matrix, (_V,)),
    "matrix_to_rotvec": (jaxrot.matrix_to_rotvec, (_R,)),
    "quat_multiply": (jaxrot.quat_multiply, (_Q, _Q[::-1])),
    "quat_rotate": (jaxrot.quat_rotate, (_Q, _V)),
    "quat_slerp": (jaxrot.quat_slerp, (_Q, _Q[::-1], _T)),
}


def _shape_of(hlo: str):
    """The kinds of instructions of an optimised HLO module, with their counts."""
    ops = re.findall(r"=\s*\S+\s+([a-z][a-z0-9-]*)\(", hlo)
    return {op: ops.count(op) for op in set(ops)}


@pytest.mark.parametrize("name", list(OPS))
def test_vmap_compiles_to_the_batched_program(name):
    f, args = OPS[name]
    batched = jax.jit(f).lower(*args).compile().as_text()
    mapped = jax.jit(jax.vmap(f)).lower(*args).compile().as_text()
    assert _shape_of(mapped).get("transpose", 0) == _shape_of(batched).get("transpose", 0)
    assert _shape_of(mapped).get("fusion", 0) == _shape_of(batched).get("fusion", 0)
    np.testing.assert_array_equal(np.asarray(jax.vmap(f)(*args)), np.asarray(f(*args)))
