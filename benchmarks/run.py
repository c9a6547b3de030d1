"""Benchmark jaxrot against its peers and against the memory-bandwidth limit.

Usage:

    python benchmarks/run.py                      # full run (about 5 minutes on 2 cores)
    python benchmarks/run.py --quick              # smoke test (seconds)
    python benchmarks/run.py --json benchmarks/results.json --plot benchmarks/plot.png \\
        --markdown benchmarks/table.md --update-results benchmarks/RESULTS.md

Every figure is the median of `--repeats` (default 7) timed runs after a warm-up call;
each run is the mean of enough back-to-back calls (each one waited for with
`jax.block_until_ready`) to last at least `--min-time` seconds, so tiny batches are not
dominated by the timer. Everything runs in this process except SciPy's JAX backend,
which needs `SCIPY_ARRAY_API=1` before SciPy is first imported and so runs in a
subprocess (this same script with `--scipy-jax-worker`).

Columns:

- `jaxrot`: the op under `jax.jit`.
- `stream`: the streaming baseline, a jitted elementwise op on flat float32 arrays that
  reads exactly the bytes of the op's inputs and writes exactly the bytes of its output
  (see `streaming`). It does no arithmetic worth the name, so it is what the memory
  system allows: an op cannot be faster than this.
- `jaxlie`, `jax.scipy` (`jax.scipy.spatial.transform.Rotation`), `scipy` (SciPy
  `Rotation`, NumPy backend) and `scipy-jax` (SciPy `Rotation` on JAX arrays under
  `jax.jit`): the peers, each fed its native layout (scalar-last quaternions for the
  SciPys, prepared outside the timed region); "n/a" where a peer is not installed or has
  no such op.

Ratios: `jaxrot/stream`, `jaxrot/peer` (against the fastest peer), `grad/fwd`
(`jax.value_and_grad` of `sum(op(x))` with respect to every input, over jaxrot's forward
time) and `compile` (wall time of the first call of a freshly jitted op: trace, lower,
compile and one run, at the smallest N).

Allocator: a fresh output of a few tens of MB is above glibc's mmap threshold, so every
call would page-fault its output in (2-4x on the (N, 3, 3) ops at N = 10^6, for jaxrot,
the baseline and the peers alike, and bimodal from call to call). The script therefore
re-executes itself once with `MALLOC_MMAP_MAX_=0` and a large `MALLOC_TRIM_THRESHOLD_`,
so that freed buffers are reused, as in a long-running program; `--default-malloc` keeps
the environment as it is.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np

# --------------------------------------------------------------------------------------
# Inputs (NumPy, float64 then cast; the same seed in every process)
# --------------------------------------------------------------------------------------


def _np_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _np_matrix(q):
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
    q = _np_quats(rng, n)
    if op == "quat_to_matrix":
        args = (q,)
        xyzw = (_xyzw(q),)
    elif op in ("matrix_to_quat", "matrix_to_rotvec") or op.startswith("matrix_to_euler"):
        args = (_np_matrix(q),)
        xyzw = args
    elif op.startswith("euler_to_matrix"):
        args = (_np_euler(rng, n, proper),)
        xyzw = args
    elif op == "rotvec_to_matrix":
        args = (_np_rotvec(rng, n),)
        xyzw = args
    elif op == "quat_multiply":
        r = _np_quats(rng, n)
        args = (q, r)
        xyzw = (_xyzw(q), _xyzw(r))
    elif op == "quat_rotate":
        v = rng.normal(size=(n, 3))
        args = (q, v)
        xyzw = (_xyzw(q), v)
    elif op == "quat_slerp":
        r = _np_quats(rng, n)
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
# Peers that run on JAX arrays under jax.jit; "scipy" runs on NumPy arrays.
JAX_PEERS = ("jaxlie", "jax.scipy", "scipy-jax")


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
    if Slerp is not None:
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


# --------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------


def _block(x):
    import jax

    return jax.block_until_ready(x)


# `--clock cpu` times with the process's CPU time (all threads) instead of wall time: less
# sensitive to other processes on a shared machine, for before/after comparisons only.
CLOCK = {"fn": time.perf_counter}


def timeit(fn, args, repeats, min_time):
    """Median over `repeats` runs of the mean time per call, after one warm-up call."""
    clock = CLOCK["fn"]
    _block(fn(*args))
    t0 = time.perf_counter()
    _block(fn(*args))
    once = max(time.perf_counter() - t0, 1e-7)
    inner = int(min(max(1, min_time / once), 10_000))
    samples = []
    for _ in range(repeats):
        t0 = clock()
        for _ in range(inner):
            _block(fn(*args))
        samples.append((clock() - t0) / inner)
    return statistics.median(samples)


def first_call(make, args):
    """Wall time of the first call of a freshly jitted function (trace+compile+run)."""
    f = make()
    t0 = time.perf_counter()
    _block(f(*args))
    return time.perf_counter() - t0


def safe(fn, *a, **k):
    """Run a benchmark, turning an exception from a peer into `None` (printed n/a)."""
    try:
        return fn(*a, **k)
    except Exception as e:  # noqa: BLE001 - a broken peer must not stop the run
        print(f"    ({type(e).__name__}: {str(e).splitlines()[0][:120] if str(e) else ''})")
        return None


# --------------------------------------------------------------------------------------
# The op benchmarks
# --------------------------------------------------------------------------------------


@dataclass
class Row:
    op: str
    n: int
    times: dict = field(default_factory=dict)  # column -> seconds or None
    grad: float | None = None
    compile: float | None = None

    def ratio(self, a, b):
        x, y = self.times.get(a), self.times.get(b)
        return None if x is None or y is None else x / y

    def best_peer(self):
        vals = [(self.times[p], p) for p in PEERS if self.times.get(p) is not None]
        return min(vals) if vals else (None, None)


def _to_device(arrays):
    import jax.numpy as jnp

    return tuple(_block(jnp.asarray(a)) for a in arrays)


def bench_ops(ops, sizes, repeats, min_time, peers, grads=True, compile_times=True):
    import jax

    jax_peers = {}
    if "jaxlie" in peers:
        jax_peers["jaxlie"] = safe(jaxlie_fns)
    if "jax.scipy" in peers:
        try:
            from jax.scipy.spatial.transform import Rotation as JR
            from jax.scipy.spatial.transform import Slerp as JS
        except ImportError:
            JR = None
        jax_peers["jax.scipy"] = scipy_fns(JR, JS) if JR is not None else None
    np_fns = None
    if "scipy" in peers:
        try:
            from scipy.spatial.transform import Rotation as SR
            from scipy.spatial.transform import Slerp as SS

            np_fns = scipy_fns(SR, SS)
        except ImportError:
            np_fns = None

    rows = []
    for n in sizes:
        # One untimed call of every op first, so that the allocator's heap has grown to this
        # size's high-water mark before any figure is taken (else the first op pays for it).
        for op in ops:
            args = _to_device(make_inputs(op, n)["wxyz"])
            _block(jax.jit(jaxrot_fn(op))(*args))
        for op in ops:
            data = make_inputs(op, n)
            args = _to_device(data["wxyz"])
            row = Row(op, n)
            fwd = jax.jit(jaxrot_fn(op))
            out = fwd(*args)
            row.times["jaxrot"] = timeit(fwd, args, repeats, min_time)
            # Twice the runs for the baseline: its large fresh output buffers make it the
            # noisiest figure (page faults), and every ratio is relative to it.
            row.times["stream"] = timeit(streaming(out.shape), args, 2 * repeats, min_time)
            for peer, fns in jax_peers.items():
                if fns is None or op not in fns:
                    row.times[peer] = None
                    continue
                pargs = _to_device(data[peer_layout(peer)])
                row.times[peer] = safe(timeit, jax.jit(fns[op]), pargs, repeats, min_time)
            if "scipy" in peers:
                if np_fns is None or op not in np_fns:
                    row.times["scipy"] = None
                else:
                    row.times["scipy"] = safe(timeit, np_fns[op], data["xyzw"], repeats, min_time)
            if grads:
                argnums = tuple(range(len(args)))
                f = jaxrot_fn(op)
                vg = jax.jit(jax.value_and_grad(lambda *a, f=f: f(*a).sum(), argnums=argnums))
                row.grad = timeit(vg, args, repeats, min_time)
            if compile_times and n == min(sizes):
                # A fresh wrapper each time: jax.jit caches compilations per function.
                f = jaxrot_fn(op)
                row.compile = first_call(lambda f=f: jax.jit(_fresh(f)), args)
            rows.append(row)
            print(f"  {op:22s} N={n:<8d} " + _row_summary(row), flush=True)
    return rows


def _fresh(f):
    return lambda *a: f(*a)


def _row_summary(row):
    parts = []
    for col, t in row.times.items():
        parts.append(f"{col}={_fmt_t(t)}")
    return " ".join(parts)


# --------------------------------------------------------------------------------------
# SciPy with the JAX backend, in a subprocess
# --------------------------------------------------------------------------------------


def scipy_jax_worker(ops, sizes, repeats, min_time):
    """Runs in the subprocess: time SciPy's Rotation on JAX arrays under jax.jit."""
    import jax
    from scipy.spatial.transform import Rotation, Slerp

    fns = scipy_fns(Rotation, Slerp)
    out = {}
    for n in sizes:
        for op in ops:
            if op not in fns:
                continue
            args = _to_device(make_inputs(op, n)["xyzw"])
            t = safe(timeit, jax.jit(fns[op]), args, repeats, min_time)
            out[f"{op}|{n}"] = t
    print("SCIPY_JAX_JSON " + json.dumps(out))


def run_scipy_jax(ops, sizes, repeats, min_time, timeout=900):
    env = dict(os.environ, SCIPY_ARRAY_API="1")
    cmd = [sys.executable, os.path.abspath(__file__), "--scipy-jax-worker"]
    cmd += ["--ops", ",".join(ops), "--sizes", ",".join(map(str, sizes))]
    cmd += ["--repeats", str(repeats), "--min-time", str(min_time)]
    cmd += ["--clock", "cpu" if CLOCK["fn"] is time.process_time else "wall"]
    try:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        print("  scipy-jax: timed out")
        return {}
    for line in proc.stdout.splitlines():
        if line.startswith("SCIPY_JAX_JSON "):
            return json.loads(line[len("SCIPY_JAX_JSON ") :])
    print("  scipy-jax: worker failed:", proc.stderr.strip().splitlines()[-1:] or proc.returncode)
    return {}


# --------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------


def _fit_problem(rng, batch, n, noise=0.01, outliers=0.0):
    q = _np_quats(rng, int(np.prod(batch)) if batch else 1)
    R = _np_matrix(q).reshape(tuple(batch) + (3, 3))
    src = rng.normal(size=tuple(batch) + (n, 3))
    dst = np.einsum("...ij,...nj->...ni", R, src) + noise * rng.normal(size=src.shape)
    if outliers:
        k = int(outliers * n)
        dst[..., :k, :] = 3.0 * rng.normal(size=dst[..., :k, :].shape)
    return src.astype(np.float32), dst.astype(np.float32), R


def _angle_error(A, B):
    """Largest geodesic angle between rotation matrices; atan2 of the skew and symmetric
    parts, which stays accurate for tiny angles (arccos of the trace does not)."""
    M = np.swapaxes(np.asarray(A, np.float64), -1, -2) @ np.asarray(B, np.float64)
    s = 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0],
                        M[..., 1, 0] - M[..., 0, 1]], -1)  # fmt: skip
    c = 0.5 * (np.trace(M, axis1=-2, axis2=-1) - 1)
    return float(np.max(np.arctan2(np.linalg.norm(s, axis=-1), c)))


def bench_fitting(repeats, min_time, quick=False):
    import jax

    import jaxrot

    out = {}
    try:
        from scipy.spatial.transform import Rotation
    except ImportError:
        Rotation = None
    if not hasattr(jaxrot, "kabsch"):
        try:
            from jaxrot._fitting import _closed_form as fitting
        except ImportError:
            print("  fitting: jaxrot has no kabsch/fit_rotation yet, skipped")
            return out
    else:
        fitting = jaxrot
    kabsch = fitting.kabsch
    fit_rotation = getattr(fitting, "fit_rotation", None)
    rng = np.random.default_rng(7)

    n_single = 100 if quick else 1000
    src, dst, R = _fit_problem(rng, (), n_single)
    args = _to_device((src, dst))
    kj = jax.jit(lambda a, b: kabsch(a, b))
    compile_time = first_call(lambda: kj, args)
    rec = {"N": n_single, "jaxrot": timeit(kj, args, repeats, min_time), "compile": compile_time}
    rec["error"] = _angle_error(np.asarray(kj(*args)), R)
    if Rotation is not None:
        src64, dst64 = src.astype(np.float64), dst.astype(np.float64)
        rec["scipy"] = timeit(lambda: Rotation.align_vectors(dst64, src64), (), repeats, min_time)
    out["kabsch"] = rec
    print(f"  kabsch N={n_single}: {_fmt_t(rec['jaxrot'])} vs scipy {_fmt_t(rec.get('scipy'))}")

    batch, n_pts = ((16,), 20) if quick else ((1024,), 100)
    src, dst, R = _fit_problem(rng, batch, n_pts)
    args = _to_device((src, dst))
    kv = jax.jit(jax.vmap(kabsch))
    rec = {"batch": batch[0], "N": n_pts, "jaxrot": timeit(kv, args, repeats, min_time)}
    rec["error"] = _angle_error(np.asarray(kv(*args)), R)
    if Rotation is not None:
        src64, dst64 = src.astype(np.float64), dst.astype(np.float64)

        def loop():
            return [Rotation.align_vectors(dst64[i], src64[i])[0] for i in range(batch[0])]

        rec["scipy_loop"] = timeit(loop, (), repeats, min_time)
    out["vmap_kabsch"] = rec
    print(
        f"  vmap(kabsch) {batch[0]}x{n_pts}: {_fmt_t(rec['jaxrot'])} vs scipy loop "
        f"{_fmt_t(rec.get('scipy_loop'))}"
    )

    if fit_rotation is None:
        print("  fit_rotation: not available yet, skipped")
        return out
    for loss, outl in (("l2", 0.0),) if quick else (("l2", 0.0), ("cauchy", 0.2)):
        src, dst, R = _fit_problem(rng, (), n_single, outliers=outl)
        args = _to_device((src, dst))
        fr = jax.jit(lambda a, b, loss=loss: fit_rotation(a, b, loss=loss))
        t0 = time.perf_counter()
        res = _block(fr(*args))  # the first call compiles
        t_first = time.perf_counter() - t0
        rec = {
            "N": n_single,
            "outliers": outl,
            "time": timeit(fr, args, repeats, min_time),
            "compile": t_first,
            "steps": int(res.num_steps),
            "converged": bool(res.converged),
            "error": _angle_error(np.asarray(res.matrix), R),
        }
        if Rotation is not None:
            rec["kabsch_error"] = _angle_error(np.asarray(kabsch(*args)), R)
        out[f"fit_rotation[{loss}]"] = rec
        print(
            f"  fit_rotation[{loss}] N={n_single}: {_fmt_t(rec['time'])}, "
            f"{rec['steps']} steps, error {rec['error']:.2e} rad"
        )
    return out


# --------------------------------------------------------------------------------------
# What the ops are made of: XLA:CPU's cost per element of a few primitives
# --------------------------------------------------------------------------------------


def bench_primitives(n, repeats, min_time):
    """Time per element of elementwise primitives on flat float32 arrays of length n, and
    of a sum over a length-3 axis (as jnp.sum and written out), under jax.jit."""
    import jax
    import jax.numpy as jnp

    from jaxrot._numerics import _trig

    rng = np.random.default_rng(3)
    x = _to_device((rng.uniform(-3, 3, n).astype(np.float32),))[0]
    y = _to_device((rng.uniform(-3, 3, n).astype(np.float32),))[0]
    v = _to_device((rng.normal(size=(n, 3)).astype(np.float32),))[0]
    cases = {
        "copy (2x)": (lambda x: 2 * x, (x,)),
        "sqrt": (lambda x: jnp.sqrt(jnp.abs(x)), (x,)),
        "divide": (lambda x, y: x / y, (x, y)),
        "exp": (jnp.exp, (x,)),
        "tanh": (jnp.tanh, (x,)),
        "sin": (jnp.sin, (x,)),
        "cos": (jnp.cos, (x,)),
        "sin + cos": (lambda x: jnp.sin(x) + jnp.cos(x), (x,)),
        "arctan2": (jnp.arctan2, (x, y)),
        "jaxrot sincos (polynomial)": (lambda x: sum(_trig.sincos(x)), (x,)),
        "jaxrot atan2 (polynomial)": (_trig.atan2, (x, y)),
        "sum over a length-3 axis (jnp.sum)": (lambda v: jnp.sum(v * v, -1), (v,)),
        "sum over a length-3 axis (written out)": (
            lambda v: v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2],
            (v,),
        ),
    }
    out = {}
    for name, (f, args) in cases.items():
        out[name] = timeit(jax.jit(f), args, repeats, min_time) / n
    try:
        xs, ys = np.asarray(x), np.asarray(y)
        out["NumPy sin"] = timeit(np.sin, (xs,), repeats, min_time) / n
        out["NumPy arctan2"] = timeit(np.arctan2, (xs, ys), repeats, min_time) / n
    except Exception:  # noqa: BLE001
        pass
    print("  " + ", ".join(f"{k}: {t * 1e9:.2f} ns" for k, t in out.items()), flush=True)
    return {"n": n, "seconds_per_element": out}


_BYTES = {
    "f64": 8,
    "f32": 4,
    "f16": 2,
    "bf16": 2,
    "s64": 8,
    "s32": 4,
    "u32": 4,
    "s8": 1,
    "u8": 1,
    "pred": 1,
}
_SKIP = {
    "parameter",
    "constant",
    "get-tuple-element",
    "tuple",
    "bitcast",
    "copy-start",
    "copy-done",
}


def _hlo_traffic(compiled_text):
    """(kernels, MB written) of the entry computation of an optimised HLO module: every
    instruction other than parameters, constants, tuples and bitcasts is a kernel whose
    outputs go to memory."""
    import re

    entry = compiled_text[compiled_text.index("ENTRY") :]
    kernels, written = 0, 0
    for line in entry.splitlines()[1:]:
        m = re.match(r"\s*(?:ROOT )?%\S+ = (.+?) ([\w-]+)\(", line)
        if not m or m.group(2) in _SKIP:
            continue
        kernels += 1
        for dt, dims in re.findall(
            r"\b(f64|f32|f16|bf16|s64|s32|u32|s8|u8|pred)\[([\d,]*)\]", m.group(1)
        ):
            size = int(np.prod([int(d) for d in dims.split(",") if d])) if dims else 1
            written += size * _BYTES[dt]
    return kernels, written / 1e6


def hlo_profile(ops, n):
    """What XLA:CPU made of each op at batch size n: kernels and bytes written by the
    forward and by value_and_grad of the sum (from the optimised HLO, no timing)."""
    import jax

    out = {}
    for op in ops:
        args = _to_device(make_inputs(op, n)["wxyz"])
        f = jaxrot_fn(op)
        vg = jax.value_and_grad(lambda *a, f=f: f(*a).sum(), argnums=tuple(range(len(args))))
        row = {}
        for name, fn in (("forward", f), ("grad", vg)):
            kernels, mb = _hlo_traffic(jax.jit(fn).lower(*args).compile().as_text())
            row[name] = {"kernels": kernels, "mb_written": mb}
        row["input_mb"] = sum(a.size * a.dtype.itemsize for a in args) / 1e6
        out[op] = row
        print(
            f"  {op:22s} forward {row['forward']['kernels']:3d} kernels "
            f"{row['forward']['mb_written']:7.1f} MB, value_and_grad "
            f"{row['grad']['kernels']:3d} kernels {row['grad']['mb_written']:7.1f} MB",
            flush=True,
        )
    return {"n": n, "ops": out}


# --------------------------------------------------------------------------------------
# Reporting
# --------------------------------------------------------------------------------------


def _fmt_t(t):
    if t is None:
        return "n/a"
    if t < 1e-3:
        return f"{t * 1e6:.0f} µs" if t >= 1e-5 else f"{t * 1e6:.1f} µs"
    if t < 1:
        return f"{t * 1e3:.2f} ms" if t < 1e-2 else f"{t * 1e3:.1f} ms"
    return f"{t:.2f} s"


def _fmt_r(r):
    return "n/a" if r is None else f"{r:.2f}"


COLUMNS = ("jaxrot", "stream") + PEERS


def machine_info():
    import jax

    info = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "numpy": np.__version__,
    }
    for mod in ("jaxlib", "scipy", "jaxlie", "jaxrot"):
        info[mod] = _version(mod)
    return info


def _version(mod):
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:  # noqa: BLE001
        return "not installed"


def _cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def markdown(result):
    info = result["machine"]
    lines = [
        f"Measured {info['date']} on {info['cpu']} ({info['cores']} cores), "
        f"{info['platform']}; Python {info['python']}, jax {info['jax']} "
        f"(jaxlib {info['jaxlib']}, backend {info['backend']}), numpy {info['numpy']}, "
        f"scipy {info['scipy']}, jaxlie {info['jaxlie']}, jaxrot {info['jaxrot']}. "
        f"Load average {result['load_before']:.2f} before, {result['load_after']:.2f} after "
        f"the run. Median of {result['repeats']} runs, float32, time per call for the "
        f"whole batch. Allocator: {result.get('malloc', 'default')}.",
        "",
    ]
    rows = result["rows"]
    sizes = sorted({r["n"] for r in rows})
    for n in sizes:
        lines += [
            f"**N = {n:,}**",
            "",
            "| op | jaxrot | stream | jaxlie | jax.scipy | scipy | scipy-jax "
            "| jaxrot/stream | jaxrot/peer | grad/fwd | compile |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in rows:
            if r["n"] != n:
                continue
            t = r["times"]
            cells = [f"`{r['op']}`"] + [_fmt_t(t.get(c)) for c in COLUMNS]
            cells += [_fmt_r(r["vs_stream"]), _peer_cell(r), _fmt_r(r["grad_over_fwd"])]
            cells.append("" if r["compile"] is None else f"{r['compile']:.3f} s")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    fit = result.get("fitting", {})
    if fit:
        lines += ["**Fitting** (float32; SciPy in float64 NumPy)", ""]
        lines += ["| case | jaxrot | SciPy | speed-up | steps | max error | compile |"]
        lines += ["|---|---:|---:|---:|---:|---:|---:|"]
        k = fit.get("kabsch")
        if k:
            lines.append(
                f"| `kabsch`, N = {k['N']:,} | {_fmt_t(k['jaxrot'])} | "
                f"{_fmt_t(k.get('scipy'))} (`align_vectors`) | "
                f"{_fmt_r(_div(k.get('scipy'), k['jaxrot']))}× | | {k['error']:.1e} rad | "
                f"{k['compile']:.3f} s |"
            )
        k = fit.get("vmap_kabsch")
        if k:
            lines.append(
                f"| `vmap(kabsch)`, {k['batch']:,} × {k['N']} | {_fmt_t(k['jaxrot'])} | "
                f"{_fmt_t(k.get('scipy_loop'))} (loop) | "
                f"{_fmt_r(_div(k.get('scipy_loop'), k['jaxrot']))}× | | {k['error']:.1e} rad | |"
            )
        for loss in ("l2", "cauchy"):
            k = fit.get(f"fit_rotation[{loss}]")
            if k:
                what = f", {int(k['outliers'] * 100)}% outliers" if k["outliers"] else ""
                lines.append(
                    f"| `fit_rotation` {loss}, N = {k['N']:,}{what} | {_fmt_t(k['time'])} | | "
                    f"| {k['steps']} | {k['error']:.1e} rad | {k['compile']:.2f} s |"
                )
        lines.append("")
    prim = result.get("primitives")
    if prim:
        lines += [
            f"**XLA:CPU primitives** (float32, jitted, N = {prim['n']:,} elements)",
            "",
            "| primitive | ns per element |",
            "|---|---:|",
        ]
        for name, t in prim["seconds_per_element"].items():
            lines.append(f"| {name} | {t * 1e9:.2f} |")
        lines.append("")
    hlo = result.get("hlo")
    if hlo:
        lines += [
            f"**What XLA:CPU made of each op** (optimised HLO, N = {hlo['n']:,}): kernels "
            "(fusions and other ops of the entry computation) and the bytes their outputs "
            "write, for the forward and for `value_and_grad` of the sum",
            "",
            "| op | input MB | forward kernels | forward MB written | grad kernels | "
            "grad MB written |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for op, row in hlo["ops"].items():
            f, g = row["forward"], row["grad"]
            lines.append(
                f"| `{op}` | {row['input_mb']:.0f} | {f['kernels']} | {f['mb_written']:.0f} | "
                f"{g['kernels']} | {g['mb_written']:.0f} |"
            )
        lines.append("")
    return "\n".join(lines)


def _div(a, b):
    return None if a is None or b is None else a / b


def _peer_cell(r):
    if r["vs_best_peer"] is None:
        return "n/a"
    return f"{r['vs_best_peer']:.2f} ({r['best_peer']})"


def plot(result, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    sizes = sorted({r["n"] for r in rows})
    fig, axes = plt.subplots(1, len(sizes), figsize=(6.5 * len(sizes), 6.5), squeeze=False)
    colors = dict(zip(COLUMNS, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    for ax, n in zip(axes[0], sizes, strict=True):
        rs = [r for r in rows if r["n"] == n]
        height = 0.8 / len(COLUMNS)
        for j, col in enumerate(COLUMNS):
            ys, xs = [], []
            for i, r in enumerate(rs):
                t = r["times"].get(col)
                if t is not None:
                    ys.append(i + (j - len(COLUMNS) / 2 + 0.5) * height)
                    xs.append(t * 1e3)
            ax.barh(ys, xs, height=height, label=col, color=colors.get(col))
        ax.set_yticks(range(len(rs)))
        ax.set_yticklabels([r["op"] for r in rs], fontsize=8)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel("time per batch [ms] (log scale)")
        ax.set_title(f"N = {n:,} (float32, CPU)")
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"jaxrot benchmarks, {result['machine']['cpu']}, {result['machine']['date']}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def print_table(result):
    rows = result["rows"]
    head = f"{'op':22s} {'N':>8s} " + " ".join(f"{c:>10s}" for c in COLUMNS)
    head += f" {'/stream':>8s} {'/peer':>8s} {'grad/fwd':>8s} {'compile':>8s}"
    print(head)
    print("-" * len(head))
    for r in rows:
        t = r["times"]
        line = f"{r['op']:22s} {r['n']:>8d} "
        line += " ".join(f"{_fmt_t(t.get(c)):>10s}" for c in COLUMNS)
        line += f" {_fmt_r(r['vs_stream']):>8s} {_fmt_r(r['vs_best_peer']):>8s}"
        line += f" {_fmt_r(r['grad_over_fwd']):>8s}"
        line += f" {'' if r['compile'] is None else format(r['compile'], '.3f'):>8s}"
        print(line)


def targets(result):
    """The issue's targets, checked on the measured ratios."""
    rows = result["rows"]
    big = max(r["n"] for r in rows)
    missed = []
    for r in rows:
        if r["n"] == big and r["vs_stream"] is not None and r["vs_stream"] > 1.5:
            missed.append(f"{r['op']}: {r['vs_stream']:.2f}x the streaming baseline (> 1.5)")
        if r["vs_best_peer"] is not None and r["vs_best_peer"] >= 1.0:
            missed.append(
                f"{r['op']} N={r['n']}: {r['vs_best_peer']:.2f}x {r['best_peer']} (not faster)"
            )
        if r["grad_over_fwd"] is not None and r["grad_over_fwd"] > 3.0:
            missed.append(f"{r['op']} N={r['n']}: gradient {r['grad_over_fwd']:.2f}x forward (> 3)")
        if r["compile"] is not None and r["compile"] > 0.3:
            missed.append(f"{r['op']}: compile {r['compile']:.3f} s (> 0.3)")
    k = result.get("fitting", {}).get("vmap_kabsch")
    if k and k.get("scipy_loop"):
        s = k["scipy_loop"] / k["jaxrot"]
        if s < 20:
            missed.append(f"vmap(kabsch): {s:.1f}x the SciPy loop (< 20)")
    return missed


# --------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="tiny smoke run (seconds)")
    p.add_argument("--json", metavar="PATH", help="write all figures as JSON")
    p.add_argument("--plot", metavar="PATH", help="write a PNG of time per op and library")
    p.add_argument("--markdown", metavar="PATH", help="write the tables as Markdown")
    p.add_argument(
        "--update-results",
        metavar="PATH",
        help="replace the tables between the table markers of PATH (benchmarks/RESULTS.md)",
    )
    p.add_argument("--ops", help="comma-separated subset of: " + ", ".join(OPS))
    p.add_argument("--sizes", help="comma-separated batch sizes (default 10000,1000000)")
    p.add_argument("--repeats", type=int, help="timed runs per figure (default 7)")
    p.add_argument("--min-time", type=float, default=None, help="seconds per timed run")
    p.add_argument("--peers", help="comma-separated subset of: " + ", ".join(PEERS))
    p.add_argument("--no-grad", action="store_true", help="skip value_and_grad timings")
    p.add_argument("--no-fit", action="store_true", help="skip the fitting benchmarks")
    p.add_argument(
        "--no-primitives", action="store_true", help="skip the per-element primitive costs"
    )
    p.add_argument(
        "--clock", choices=("wall", "cpu"), default="wall", help="wall (default) or CPU time"
    )
    p.add_argument(
        "--default-malloc",
        action="store_true",
        help="do not re-execute with glibc's mmap disabled (see the module docstring)",
    )
    p.add_argument("--scipy-jax-worker", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if argv is None and not a.default_malloc and "MALLOC_MMAP_MAX_" not in os.environ:
        env = dict(os.environ, MALLOC_MMAP_MAX_="0", MALLOC_TRIM_THRESHOLD_="4000000000")
        os.execve(sys.executable, [sys.executable, *sys.argv], env)

    ops = tuple(a.ops.split(",")) if a.ops else (QUICK_OPS if a.quick else OPS)
    for op in ops:
        if op not in OPS:
            p.error(f"unknown op {op!r}; choose from {', '.join(OPS)}")
    sizes = (
        tuple(int(float(s)) for s in a.sizes.split(","))
        if a.sizes
        else ((1000,) if a.quick else (10_000, 1_000_000))
    )
    repeats = a.repeats or (2 if a.quick else 7)
    min_time = a.min_time if a.min_time is not None else (0.0 if a.quick else 0.02)
    if a.clock == "cpu":
        CLOCK["fn"] = time.process_time
    if a.scipy_jax_worker:
        scipy_jax_worker(ops, sizes, repeats, min_time)
        return 0
    peers = (
        tuple(a.peers.split(","))
        if a.peers is not None
        else (("jaxlie", "jax.scipy", "scipy") if a.quick else PEERS)
    )
    peers = tuple(x for x in peers if x)

    load_before = os.getloadavg()[0]
    print(f"load average {load_before:.2f} on {os.cpu_count()} cores", flush=True)
    if load_before > 0.5 * (os.cpu_count() or 1):
        print("  warning: the machine is busy; timings will be noisy", flush=True)
    info = machine_info()
    import jax

    # Warm JAX up, so the first op's compile time does not include JAX's own start-up.
    _block(jax.jit(lambda x: x + 1)(np.ones(3, np.float32)))

    print("ops:", flush=True)
    rows = bench_ops(ops, sizes, repeats, min_time, peers, grads=not a.no_grad)
    if "scipy-jax" in peers:
        print("scipy-jax (subprocess, SCIPY_ARRAY_API=1):", flush=True)
        sj = run_scipy_jax(ops, sizes, repeats, min_time)
        for r in rows:
            r.times["scipy-jax"] = sj.get(f"{r.op}|{r.n}")
    fitting = {} if a.no_fit else bench_fitting(repeats, min_time, quick=a.quick)
    primitives = None
    if not a.quick and not a.no_primitives:
        print("primitives (N = 1,000,000 elements):", flush=True)
        primitives = bench_primitives(1_000_000, repeats, min_time)

    profile = None
    if not a.quick and not a.no_primitives:
        print("HLO (N = 1,000,000):", flush=True)
        profile = hlo_profile(ops, 1_000_000)

    out_rows = []
    for r in rows:
        best, who = r.best_peer()
        jr = r.times["jaxrot"]
        out_rows.append(
            {
                "op": r.op,
                "n": r.n,
                "times": {c: r.times.get(c) for c in COLUMNS},
                "vs_stream": r.ratio("jaxrot", "stream"),
                "best_peer": who,
                "vs_best_peer": None if best is None else jr / best,
                "grad": r.grad,
                "grad_over_fwd": None if r.grad is None else r.grad / jr,
                "compile": r.compile,
            }
        )
    result = {
        "machine": info,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "repeats": repeats,
        "min_time": min_time,
        "clock": a.clock,
        "rows": out_rows,
        "fitting": fitting,
        "primitives": primitives,
        "hlo": profile,
        "malloc": (
            "glibc, MALLOC_MMAP_MAX_=" + os.environ["MALLOC_MMAP_MAX_"]
            if "MALLOC_MMAP_MAX_" in os.environ
            else "default"
        ),
    }
    result["missed_targets"] = targets(result)
    print()
    print_table(result)
    if result["missed_targets"]:
        print("\ntargets missed:")
        for m in result["missed_targets"]:
            print("  -", m)
    else:
        print("\nall targets met")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(markdown(result) + "\n")
    if a.plot:
        plot(result, a.plot)
    if a.update_results:
        update_results(a.update_results, markdown(result))
    return 0


TABLE_START, TABLE_END = "<!-- tables: start -->", "<!-- tables: end -->"


def update_results(path, tables):
    """Put `tables` between the markers of the Markdown file `path`."""
    with open(path) as f:
        text = f.read()
    head, sep, rest = text.partition(TABLE_START)
    _, sep2, tail = rest.partition(TABLE_END)
    if not sep or not sep2:
        raise SystemExit(f"{path}: no {TABLE_START} ... {TABLE_END} markers")
    with open(path, "w") as f:
        f.write(head + TABLE_START + "\n" + tables + "\n" + TABLE_END + tail)


if __name__ == "__main__":
    sys.exit(main())
