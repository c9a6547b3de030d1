"""The benchmark's cases: inputs, the ops, the peers' versions of them, the streaming
baseline."""

from __future__ import annotations

import math

import numpy as np
from _timing import block

# --------------------------------------------------------------------------------------
# Inputs (NumPy, float64 then cast; the same seed in every process)
# --------------------------------------------------------------------------------------


def np_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def np_matrix(q):
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    ).reshape(-1, 3, 3)  # fmt: skip


def _np_euler(rng, n, proper):
    a = rng.uniform(-np.pi, np.pi, size=(n, 3))
    a[:, 1] = rng.uniform(0, np.pi, n) if proper else rng.uniform(-np.pi / 2, np.pi / 2, n)
    return a


def _np_rotvec(rng, n):
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    return v * rng.uniform(0, np.pi, size=(n, 1))


def _xyzw(q):
    return np.concatenate([q[:, 1:], q[:, :1]], -1)


def make_inputs(op: str, n: int) -> dict[str, tuple[np.ndarray, ...]]:
    """float32 inputs of `op` for N = n: the `wxyz` layout and the scalar-last one."""
    rng = np.random.default_rng(1234 + n)
    f = np.float32
    proper = op.endswith("ZXZ]")
    op = op.split("[")[0]
    q = np_quats(rng, n)
    if op == "quat_to_matrix":
        args = (q,)
        xyzw = (_xyzw(q),)
    elif op in ("matrix_to_quat", "matrix_to_rotvec") or op.startswith("matrix_to_euler"):
        args = (np_matrix(q),)
        xyzw = args
    elif op.startswith("euler_to_matrix"):
        args = (_np_euler(rng, n, proper),)
        xyzw = args
    elif op == "rotvec_to_matrix":
        args = (_np_rotvec(rng, n),)
        xyzw = args
    elif op == "quat_multiply":
        r = np_quats(rng, n)
        args = (q, r)
        xyzw = (_xyzw(q), _xyzw(r))
    elif op == "quat_rotate":
        v = rng.normal(size=(n, 3))
        args = (q, v)
        xyzw = (_xyzw(q), v)
    elif op == "quat_slerp":
        r = np_quats(rng, n)
        t = rng.uniform(0, 1, size=n)
        args = (q, r, t)
        # SciPy's Slerp interpolates a sequence of key rotations: N + 1 keys at times
        # 0..N, queried once in each of the N intervals, is a batch of N pairwise slerps.
        keys = np.concatenate([q, r[-1:]], 0)
        xyzw = (_xyzw(keys), np.arange(n + 1, dtype=np.float64), np.arange(n) + t)
    else:
        raise ValueError(op)
    return {
        "wxyz": tuple(a.astype(f) for a in args),
        "xyzw": tuple(a.astype(f) for a in xyzw),
    }


def to_device(arrays):
    import jax.numpy as jnp

    return tuple(block(jnp.asarray(a)) for a in arrays)


# --------------------------------------------------------------------------------------
# Ops
# --------------------------------------------------------------------------------------

OPS = (
    "quat_to_matrix",
    "matrix_to_quat",
    "euler_to_matrix[xyz]",
    "euler_to_matrix[ZXZ]",
    "matrix_to_euler[xyz]",
    "matrix_to_euler[ZXZ]",
    "rotvec_to_matrix",
    "matrix_to_rotvec",
    "quat_multiply",
    "quat_rotate",
    "quat_slerp",
)
QUICK_OPS = ("quat_to_matrix", "quat_slerp")
PEERS = ("jaxlie", "jax.scipy", "scipy", "scipy-jax")


def _seq(op):
    return op[op.index("[") + 1 : -1] if "[" in op else None


def jaxrot_fn(op):
    import jaxrot

    seq = _seq(op)
    base = op.split("[")[0]
    fn = getattr(jaxrot, base)
    if seq is not None:
        return lambda x: fn(x, seq)
    return fn


def scipy_fns(Rotation, Slerp):
    """The SciPy `Rotation` API (NumPy or JAX backend; also jax.scipy's clone)."""
    fns = {
        "quat_to_matrix": lambda q: Rotation.from_quat(q).as_matrix(),
        "matrix_to_quat": lambda m: Rotation.from_matrix(m).as_quat(),
        "rotvec_to_matrix": lambda v: Rotation.from_rotvec(v).as_matrix(),
        "matrix_to_rotvec": lambda m: Rotation.from_matrix(m).as_rotvec(),
        "quat_multiply": lambda q, r: (Rotation.from_quat(q) * Rotation.from_quat(r)).as_quat(),
        "quat_rotate": lambda q, v: Rotation.from_quat(q).apply(v),
    }
    for seq in ("xyz", "ZXZ"):
        fns[f"euler_to_matrix[{seq}]"] = lambda a, s=seq: Rotation.from_euler(s, a).as_matrix()
        fns[f"matrix_to_euler[{seq}]"] = lambda m, s=seq: Rotation.from_matrix(m).as_euler(s)
    if hasattr(Slerp, "init"):  # jax.scipy's Slerp is built with Slerp.init
        fns["quat_slerp"] = lambda k, tk, t: Slerp.init(tk, Rotation.from_quat(k))(t).as_quat()
    else:
        fns["quat_slerp"] = lambda k, tk, t: Slerp(tk, Rotation.from_quat(k))(t).as_quat()
    return fns


def jaxlie_fns():
    import jax.numpy as jnp
    import jaxlie

    SO3 = jaxlie.SO3

    def rpy(m):
        r = SO3.from_matrix(m).as_rpy_radians()
        return jnp.stack([r.roll, r.pitch, r.yaw], -1)

    # jaxlie stores (w, x, y, z), like jaxrot; its roll-pitch-yaw is SciPy's "xyz"
    # (Rz(yaw) Ry(pitch) Rx(roll)). It has no proper Euler angles and no slerp.
    return {
        "quat_to_matrix": lambda q: SO3(wxyz=q).as_matrix(),
        "matrix_to_quat": lambda m: SO3.from_matrix(m).wxyz,
        "euler_to_matrix[xyz]": lambda a: SO3.from_rpy_radians(
            a[..., 0], a[..., 1], a[..., 2]
        ).as_matrix(),
        "matrix_to_euler[xyz]": rpy,
        "rotvec_to_matrix": lambda v: SO3.exp(v).as_matrix(),
        "matrix_to_rotvec": lambda m: SO3.from_matrix(m).log(),
        "quat_multiply": lambda q, r: (SO3(wxyz=q) @ SO3(wxyz=r)).wxyz,
        "quat_rotate": lambda q, v: SO3(wxyz=q) @ v,
    }


def peer_layout(peer):
    return "wxyz" if peer == "jaxlie" else "xyzw"


def peer_fns(peer):
    """The ops of an in-process peer ("jaxlie", "jax.scipy", "scipy"), or None where it is
    not installed. ("scipy-jax" needs its own process; see `_ops.run_scipy_jax`.)"""
    try:
        if peer == "jaxlie":
            return jaxlie_fns()
        if peer == "jax.scipy":
            from jax.scipy.spatial.transform import Rotation, Slerp
        else:
            from scipy.spatial.transform import Rotation, Slerp
    except ImportError:
        return None
    return scipy_fns(Rotation, Slerp)


# --------------------------------------------------------------------------------------
# The streaming baseline
# --------------------------------------------------------------------------------------


def streaming(out_shape):
    """A jitted op that reads every input element once and writes `out_shape`.

    All arrays are flattened; the flat output is the sum of the flat inputs cut into
    pieces of the output's length (the last piece zero-padded), so each input byte is read
    once and each output byte written once, in one loop with unit stride: the memory
    traffic of the op, with no arithmetic to speak of.
    """
    import jax
    import jax.numpy as jnp

    size = math.prod(out_shape)

    def f(*xs):
        acc = None
        for x in xs:
            x = x.reshape(-1)
            for start in range(0, x.size, size):
                piece = x[start : start + size]
                if piece.size < size:
                    piece = jnp.pad(piece, (0, size - piece.size))
                acc = piece if acc is None else acc + piece
        return acc.reshape(out_shape)

    return jax.jit(f)
