"""`Rotation`: SciPy's `scipy.spatial.transform.Rotation` interface as an immutable,
differentiable JAX pytree on jaxrot's functions."""

from __future__ import annotations

import numbers
import types
import warnings
from collections.abc import Iterable, Iterator

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._fitting._align import align_vectors as _align_vectors
from .._numerics._checks import (
    Flag,
    RealArrayLike,
    _fmt_shape,
    as_float,
    check_flag,
    check_tolerance,
    common_float,
    float_input,
    radians_input,
)
from .._representations._axis_angle import quat_to_rotvec, rotvec_to_quat
from .._representations._davenport import davenport_to_quat, quat_to_davenport
from .._representations._euler import (
    euler_is_gimbal_locked,
    euler_to_quat,
    parse_seq,
    quat_to_euler,
)
from .._representations._groups import quat_group, quat_reduce
from .._representations._linalg import project_to_rotation
from .._representations._mrp import mrp_to_quat, quat_to_mrp
from .._representations._quaternion import (
    matrix_to_quat,
    quat_canonicalize,
    quat_conjugate,
    quat_distance,
    quat_from_xyzw,
    quat_identity,
    quat_mean,
    quat_multiply,
    quat_norm,
    quat_normalize,
    quat_random,
    quat_rotate,
    quat_to_matrix,
    quat_to_xyzw,
)

# SciPy's thresholds: the default angular tolerance of approx_equal, and the distance to
# gimbal lock (radians) at which as_euler warns.
_APPROX_EQUAL_ATOL = 1e-8
_GIMBAL_WARN_ATOL = 1e-7


def _concrete(*xs) -> bool:
    """Whether all values are concrete (none is a tracer): only then can a bad value
    raise, as in SciPy; under tracing it gives NaN instead."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(xs))


def _expect_shape(fn: str, subject: str, x, trailing: tuple[int, ...], *, note: str = ""):
    """Raise unless `x.shape` ends with `trailing`, in SciPy's words ("Expected `quat` to
    have shape (..., 4), got (1, 5).", which SciPy's tests match) with jaxrot's method
    name in front; `subject` is the argument as SciPy names it (in backticks), `note`
    follows the shape it got (where SciPy's name is not jaxrot's)."""
    shape = tuple(np.shape(x))
    n = len(trailing)
    if len(shape) < n or shape[len(shape) - n :] != tuple(trailing):
        expected = "(..., " + ", ".join(str(t) for t in trailing) + ")"
        got = _fmt_shape(shape)
        raise ValueError(f"{fn}: Expected {subject} to have shape {expected}, got {got}{note}.")


def _broadcast(fn: str, message: str, *shapes) -> tuple[int, ...]:
    """The broadcast of batch shapes, or `ValueError(f"{fn}: {message}")` (SciPy's phrase in
    `message`, with the shapes it got)."""
    try:
        return tuple(np.broadcast_shapes(*shapes))
    except ValueError:
        raise ValueError(f"{fn}: {message}") from None


def _shape_arg(fn: str, num, shape) -> tuple[int, ...]:
    """The batch shape of `identity`/`random`: `num` (None: a single rotation) or `shape`."""
    if num is not None and shape is not None:
        raise ValueError(f"{fn}: Only one of `num` or `shape` can be specified.")
    if shape is not None:
        if isinstance(shape, numbers.Integral):
            return (int(shape),)
        if not isinstance(shape, tuple) or not all(isinstance(s, numbers.Integral) for s in shape):
            raise ValueError(f"{fn}: `shape` must be an int or a tuple of ints, got {shape!r}")
        return tuple(int(s) for s in shape)
    return () if num is None else (int(num),)


def _is_jax_key(rng) -> bool:
    if not isinstance(rng, jax.Array):
        return False
    return jnp.issubdtype(rng.dtype, jax.dtypes.prng_key) or (
        rng.dtype == jnp.uint32 and rng.shape == (2,)
    )


def _padded_seq(seq: str) -> tuple[str, int]:
    """A 1- or 2-axis sequence padded to 3 axes (its angles padded with 0): the added
    elementary rotations are the identity, so the rotation is the same."""
    letters = "XYZ" if seq.isupper() else "xyz"
    out = seq
    while len(out) < 3:
        out += next(c for c in letters if c not in out)
    return out, 3 - len(seq)


def _check_euler_seq(fn: str, seq) -> str:
    ok = (
        isinstance(seq, str)
        and 1 <= len(seq) <= 3
        and (set(seq) <= set("xyz") or set(seq) <= set("XYZ"))
        and all(a != b for a, b in zip(seq, seq[1:], strict=False))
    )
    if not ok:
        raise ValueError(
            f"{fn}: argument `seq` must be 1 to 3 axes from 'xyz' (extrinsic) or 'XYZ' "
            f"(intrinsic), consecutive axes different, got {seq!r}"
        )
    return seq


def _check_order(fn: str, order) -> str:
    # SciPy's check and message (before the function layer's, which words it otherwise).
    if not isinstance(order, str) or order not in ("e", "extrinsic", "i", "intrinsic"):
        raise ValueError(
            f"{fn}: order should be 'e'/'extrinsic' for extrinsic sequences or "
            f"'i'/'intrinsic' for intrinsic sequences, got {order!r}"
        )
    return order


def _raise_if_not_orthogonal(fn: str, out, axes, *others):
    """SciPy's `ValueError` for concrete input where the function layer gave NaN for
    finite, non-zero axes: only their orthogonality test can have failed there (a zero
    axis gives NaN in SciPy too, without raising)."""
    if not _concrete(out, axes, *others):
        return
    nan = np.isnan(np.asarray(out))
    if not nan.any():
        return
    ax = np.asarray(axes)
    finite = all(np.all(np.isfinite(np.asarray(x))) for x in (ax, *others))
    if finite and np.all(np.any(ax != 0, axis=-1)):
        raise ValueError(f"{fn}: Consecutive axes must be orthogonal.")


def _davenport_locked(angles, axes, intrinsic: bool, degrees: bool) -> bool:
    """Whether concrete Davenport angles are at gimbal lock by SciPy's test: the middle
    angle plus lambda (the angle between the first and third axes about the second,
    quat_to_davenport's offset) within 1e-7 of 0 or pi. NumPy, for the warning only."""
    a = np.asarray(angles, dtype=np.float64)
    ax = np.asarray(axes, dtype=np.float64)
    ax = ax / np.linalg.norm(ax, axis=-1, keepdims=True)
    n1, n2, n3 = ax[..., 0, :], ax[..., 1, :], ax[..., 2, :]
    if intrinsic:
        n1, n3 = n3, n1
    lam = np.arctan2(np.sum(n3 * np.cross(n1, n2), -1), np.sum(n3 * n1, -1))
    mid = np.deg2rad(a[..., 1]) if degrees else a[..., 1]
    d = np.mod(mid + lam, np.pi)
    return bool(np.any(np.minimum(d, np.pi - d) <= _GIMBAL_WARN_ATOL))


def _check_align_shapes(fn: str, a, b, weights):
    """`align_vectors`' shape errors in SciPy's words, for jaxrot's shapes: `a`, `b` of
    shape `(3,)` or `(..., N, 3)` with the same N and broadcasting batches, `weights`
    `(..., N)` broadcasting too."""
    shapes = {}
    for name, x in (("a", a), ("b", b)):
        x = as_float(x, name, fn=fn)
        if x.ndim == 0 or x.shape[-1] != 3:
            raise ValueError(
                f"{fn}: Expected input `{name}` to have shape (3,), (N, 3) or (..., N, 3), got "
                f"{_fmt_shape(x.shape)}."
            )
        shapes[name] = x.shape if x.ndim >= 2 else (1, 3)
    sa, sb = shapes["a"], shapes["b"]
    same = (
        f"Expected inputs `a` and `b` to have same shapes (..., N, 3) (the same N, batches "
        f"that broadcast), got {_fmt_shape(np.shape(a))} and {_fmt_shape(np.shape(b))}."
    )
    if sa[-2] != sb[-2]:
        raise ValueError(f"{fn}: {same}")
    batch = _broadcast(fn, same, sa[:-2], sb[:-2])
    if weights is None:
        return
    w = as_float(weights, "weights", fn=fn)
    n = sa[-2]
    if w.ndim == 0:
        raise ValueError(
            f"{fn}: Expected `weights` to be 1 dimensional, shape (N,) = ({n},) (or (..., {n}) "
            f"for a batch of problems), got shape ()."
        )
    if w.shape[-1] != n:
        raise ValueError(
            f"{fn}: Expected `weights` to have number of values equal to number of input "
            f"vectors, shape (..., {n}), got {_fmt_shape(w.shape)}."
        )
    _broadcast(
        fn,
        f"Expected `weights` of shape {_fmt_shape(w.shape)} to broadcast against the batch "
        f"{_fmt_shape(batch)} of `a` and `b`.",
        batch,
        w.shape[:-1],
    )


def _index(indexer):
    """SciPy's `quat[indexer, ...]` as a JAX index: lists and tuples are index arrays."""
    if isinstance(indexer, (list, tuple)):
        indexer = np.asarray(indexer)
        # `[]` is an empty index list (NumPy reads it as float).
        return indexer.astype(int) if indexer.size == 0 else indexer
    return indexer


def _check_index_bounds(indexer, n: int):
    """SciPy's `IndexError` for concrete indices out of range of an axis of size `n` (an
    integer, an integer array, a boolean mask of another length); traced indices are not
    checked (JAX clamps them)."""
    if isinstance(indexer, numbers.Integral) and not -n <= indexer < n:
        raise IndexError(f"index {indexer} is out of bounds for axis 0 with size {n}")
    if not isinstance(indexer, (np.ndarray, jnp.ndarray)) or not _concrete(indexer):
        return
    ind = np.asarray(indexer)
    if np.issubdtype(ind.dtype, np.integer) and ind.size:
        if ind.min() < -n or ind.max() >= n:
            raise IndexError(f"index out of bounds for axis 0 with size {n}")
    if ind.dtype == bool and ind.ndim >= 1 and ind.shape[0] != n:
        raise IndexError(f"boolean index of length {ind.shape[0]} for axis 0 with size {n}")


class Rotation(eqx.Module):
    r"""Rotations in 3 dimensions: SciPy's `scipy.spatial.transform.Rotation` (1.17) on
    jaxrot, as an immutable pytree that works under `jit`, `vmap` and `grad`.

    The one field, `wxyz`, holds canonical unit quaternions, scalar first,
    shape `(*shape, 4)`: `r.wxyz == quat_canonicalize(r.wxyz)` and
    `quat_to_matrix(r.wxyz) == r.as_matrix()`. The names, argument orders, defaults and
    conventions are SciPy's: `as_quat()` and `from_quat()` are **scalar last** unless
    `scalar_first=True`, so `Rotation.from_quat(q, scalar_first=True).as_quat(scalar_first=True)
    == quat_canonicalize(q / |q|)`; `apply` is active (`r.apply(v) == r.as_matrix() @ v`);
    `p * q` is "`q` first, then `p`" (`(p * q).as_matrix() == p.as_matrix() @ q.as_matrix()`,
    jaxrot's `quat_multiply(p, q)`); Euler letters as SciPy's and jaxrot's.

    **Single or stacked.** A rotation built from one quaternion (`wxyz` of shape `(4,)`)
    is *single*: `len()`, indexing and iteration raise `TypeError`, as in SciPy. Under
    `vmap` the rotation inside the mapped function is the single element. Otherwise
    `r.shape` is the batch shape (any number of axes, as SciPy 1.17's ND rotations),
    `len(r) == r.shape[0]`, and `r[i]`, `r[i] = p` and `for p in r` index the first axis.

    **Bad values.** Where SciPy raises a `ValueError` on a value (a zero quaternion in
    `from_quat`, a matrix with $\det \le 0$ in `from_matrix`, a negative weight in
    `mean`), `Rotation` raises the same error class when the input is concrete, and gives
    NaN when it is traced (under `jit`, `vmap`, `grad`), following jaxrot's rule. Wrong
    shapes raise `ValueError` at trace time, in SciPy's words after the method's name,
    with the argument, the expected and the received shape
    (``Rotation.from_quat: Expected `quat` to have shape (..., 4), got (1, 5).``).

    **Deliberate differences from SciPy.** jaxrot stores the canonical quaternion
    ($w \ge 0$), so `as_quat(canonical=False)` returns it too (SciPy returns the sign it
    was given); both are the same rotation. Floats keep their dtype (float32 stays
    float32; SciPy computes in float64). `approx_equal` and `magnitude` of single
    rotations return 0-d arrays. The constructor is SciPy's,
    `Rotation(quat, normalize=True, copy=True, scalar_first=False)` (scalar last), and
    equals `from_quat`; `normalize=False` trusts unit input and only picks the canonical
    sign; `copy` has no effect (JAX arrays are immutable). `r[i] = p` rebinds
    `r.wxyz` to `r.wxyz.at[i].set(p.wxyz)`: no array is mutated, and other references to
    the old array keep it. `reduce` returns canonical quaternions and
    `create_group` canonical elements (SciPy's may have the other sign);
    `align_vectors` also takes batches of problems, shape `(..., N, 3)`.
    """

    wxyz: Float[Array, "*batch 4"]
    """Canonical unit quaternions `(w, x, y, z)`, scalar first, $w \\ge 0$."""

    def __init__(
        self,
        quat: RealArrayLike,
        normalize: Flag = True,
        copy: Flag = True,
        scalar_first: Flag = False,
    ):
        fn = "Rotation"
        normalize = check_flag(fn, "normalize", normalize)
        check_flag(fn, "copy", copy)
        scalar_first = check_flag(fn, "scalar_first", scalar_first)
        q = as_float(quat, "quat", fn=fn)
        _expect_shape(fn, "`quat`", q, (4,))
        if not scalar_first:
            q = quat_from_xyzw(q)
        if normalize:
            if _concrete(q) and np.any(np.asarray(quat_norm(q)) == 0):
                raise ValueError(f"{fn}: Found zero norm quaternions in `quat`.")
            q = quat_normalize(q)
        self.wxyz = quat_canonicalize(q)

    @classmethod
    def _new(cls, wxyz) -> Rotation:
        """A rotation of quaternions already canonical and unit (no checks)."""
        r = object.__new__(cls)
        object.__setattr__(r, "wxyz", wxyz)
        return r

    # ----------------------------------------------------------------------------------
    # Constructors
    # ----------------------------------------------------------------------------------

    @classmethod
    def from_quat(cls, quat: RealArrayLike, *, scalar_first: Flag = False) -> Rotation:
        r"""Initialise from quaternions, normalised: scalar last `(x, y, z, w)` by default,
        as SciPy, or scalar first with `scalar_first=True`.

        `Rotation.from_quat(q, scalar_first=True).wxyz == quat_canonicalize(q / |q|)`.

        **Arguments:**

        - `quat`: quaternions, shape `(..., 4)`; a zero quaternion raises `ValueError`
          (concrete input) or gives NaN (traced).
        - `scalar_first`: whether `quat` is `(w, x, y, z)`.

        **Returns:**

        A `Rotation` of shape `quat.shape[:-1]` (single for shape `(4,)`).
        """
        fn = "Rotation.from_quat"
        scalar_first = check_flag(fn, "scalar_first", scalar_first)
        q = as_float(quat, "quat", fn=fn)
        _expect_shape(fn, "`quat`", q, (4,))
        if not scalar_first:
            q = quat_from_xyzw(q)
        if _concrete(q) and np.any(np.asarray(quat_norm(q)) == 0):
            raise ValueError(f"{fn}: Found zero norm quaternions in `quat`.")
        return cls._new(quat_canonicalize(quat_normalize(q)))

    @classmethod
    def from_matrix(cls, matrix: RealArrayLike, *, assume_valid: Flag = False) -> Rotation:
        r"""Initialise from rotation matrices; a matrix that is not orthogonal is replaced
        by the nearest rotation (Frobenius norm), as in SciPy.

        `Rotation.from_matrix(M).as_matrix() == project_to_rotation(M)` for
        $\det M > 0$; `== M` for $M \in SO(3)$.

        **Arguments:**

        - `matrix`: matrices, shape `(..., 3, 3)`. $\det \le 0$ (a reflection, a singular
          matrix) raises `ValueError` (concrete input) or gives NaN (traced).
        - `assume_valid`: skip the projection and the determinant check (only for exact
          rotation matrices, as in SciPy).

        **Returns:**

        A `Rotation` of shape `matrix.shape[:-2]`.
        """
        fn = "Rotation.from_matrix"
        assume_valid = check_flag(fn, "assume_valid", assume_valid)
        M = as_float(matrix, "matrix", fn=fn)
        _expect_shape(fn, "`matrix`", M, (3, 3))
        if assume_valid:
            return cls._new(matrix_to_quat(M))
        det = jnp.linalg.det(M)
        if _concrete(M) and np.any(np.asarray(det) <= 0):
            ind = int(np.flatnonzero(np.asarray(det) <= 0)[0])
            raise ValueError(
                f"{fn}: Non-positive determinant (left-handed or null coordinate frame) in "
                f"rotation matrix {ind}."
            )
        q = matrix_to_quat(project_to_rotation(M))
        return cls._new(jnp.where((det > 0)[..., None], q, jnp.nan))

    @classmethod
    def from_rotvec(cls, rotvec: RealArrayLike, degrees: Flag = False) -> Rotation:
        r"""Initialise from rotation vectors $v = \theta u$ (axis $u$, angle $\theta$).

        `Rotation.from_rotvec(v).wxyz == rotvec_to_quat(v)`.

        **Arguments:**

        - `rotvec`: rotation vectors, shape `(..., 3)`.
        - `degrees`: whether $|v|$ is in degrees.

        **Returns:**

        A `Rotation` of shape `rotvec.shape[:-1]`.
        """
        fn = "Rotation.from_rotvec"
        v = radians_input(fn, "rotvec", rotvec, degrees=degrees)
        # SciPy's message calls the argument `rot_vec`; its tests match that phrase.
        _expect_shape(fn, "`rot_vec`", v, (3,), note=" (`rot_vec`: the argument `rotvec`)")
        return cls._new(rotvec_to_quat(v))

    @classmethod
    def from_euler(cls, seq: str, angles: RealArrayLike, degrees: Flag = False) -> Rotation:
        r"""Initialise from Euler angles about 1 to 3 axes, as SciPy: lowercase letters
        extrinsic (fixed axes), uppercase intrinsic (rotating axes).

        `Rotation.from_euler(seq, a).wxyz == euler_to_quat(a, seq)` for 3-letter `seq`;
        `from_euler("xyz", [a, b, c]).as_matrix() == rz(c) @ ry(b) @ rx(a)`.

        **Arguments:**

        - `seq`: 1 to 3 axes from `"xyz"` or `"XYZ"`, consecutive axes different.
        - `angles`: shape `(..., len(seq))`; for one axis a scalar is one rotation.
        - `degrees`: whether the angles are in degrees.

        **Returns:**

        A `Rotation` of shape `angles.shape[:-1]` (after a scalar is read as `(1,)`).
        """
        fn = "Rotation.from_euler"
        seq = _check_euler_seq(fn, seq)
        a = radians_input(fn, "angles", angles, degrees=degrees)
        if a.ndim == 0:
            a = a[None]
        if a.shape[-1] != len(seq):
            raise ValueError(
                f"{fn}: Expected last dimension of `angles` to match number of sequence axes "
                f"specified, shape (..., {len(seq)}) for seq {seq!r}, got {_fmt_shape(a.shape)}."
            )
        seq3, pad = _padded_seq(seq)
        if pad:
            a = jnp.concatenate([a, jnp.zeros(a.shape[:-1] + (pad,), a.dtype)], -1)
        return cls._new(euler_to_quat(a, seq3))

    @classmethod
    def from_mrp(cls, mrp: RealArrayLike) -> Rotation:
        r"""Initialise from modified Rodrigues parameters $p = u \tan(\theta/4)$.

        `Rotation.from_mrp(p).wxyz == mrp_to_quat(p)`.

        **Arguments:**

        - `mrp`: shape `(..., 3)`.

        **Returns:**

        A `Rotation` of shape `mrp.shape[:-1]`.
        """
        fn = "Rotation.from_mrp"
        p = as_float(mrp, "mrp", fn=fn)
        _expect_shape(fn, "`mrp`", p, (3,))
        return cls._new(mrp_to_quat(p))

    @classmethod
    def from_davenport(
        cls, axes: RealArrayLike, order: str, angles: RealArrayLike, degrees: Flag = False
    ) -> Rotation:
        r"""Initialise from Davenport angles: rotations about 1 to 3 given axes, consecutive
        axes orthogonal (SciPy's argument order and shapes).

        `Rotation.from_davenport(n, order, a).wxyz == davenport_to_quat(n, a, order=order)`
        for 3 axes; fewer axes are the same rotation with the missing angles 0 (one axis:
        `from_rotvec(a * n / |n|)`).

        **Arguments:**

        - `axes`: one axis, shape `(3,)`, or `(..., k, 3)` with `k` from 1 to 3 (rows).
        - `order`: `"e"`/`"extrinsic"` (fixed axes) or `"i"`/`"intrinsic"`.
        - `angles`: shape `(..., k)`; a scalar for one axis. Batches broadcast.
        - `degrees`: whether the angles are in degrees.

        Non-orthogonal consecutive axes raise `ValueError` (concrete) or give NaN (traced).

        **Returns:**

        A `Rotation` of shape `broadcast(axes.shape[:-2], angles.shape[:-1])` (after
        `axes` of shape `(3,)` is read as `(1, 3)` and a scalar angle as `(1,)`).
        """
        fn = "Rotation.from_davenport"
        order = _check_order(fn, order)
        ax = float_input(fn, "axes", axes)
        a = radians_input(fn, "angles", angles, degrees=degrees)
        if ax.ndim == 1:
            ax = ax[None]
        if ax.ndim < 2 or ax.shape[-1] != 3 or not 1 <= ax.shape[-2] <= 3:
            raise ValueError(
                f"{fn}: Expected `axes` to have shape (3,) or (..., k, 3), up to 3 axes (k from "
                f"1 to 3), got {_fmt_shape(np.shape(axes))}."
            )
        k = ax.shape[-2]
        if a.ndim == 0:
            a = a[None]
        if a.shape[-1] != k:
            raise ValueError(
                f"{fn}: Expected `angles` to match number of axes, shape (..., {k}) for {k} "
                f"axes, got {_fmt_shape(a.shape)}."
            )
        batch = _broadcast(
            fn,
            f"Expected `angles` to match the axes, got `angles` of batch shape "
            f"{_fmt_shape(a.shape[:-1])} and `axes` of batch shape {_fmt_shape(ax.shape[:-2])}, "
            "which do not broadcast.",
            ax.shape[:-2],
            a.shape[:-1],
        )
        ax, a = common_float(ax, a)
        if k == 1:
            # One rotation about n / |n| (quat_normalize of (0, n): NaN for n = 0, as SciPy).
            u = quat_normalize(jnp.concatenate([jnp.zeros_like(ax[..., :1]), ax], -1))
            u = jnp.broadcast_to(u[..., 0, 1:], batch + (3,))
            q = rotvec_to_quat(jnp.broadcast_to(a, batch + (1,)) * u)
        else:
            if k == 2:
                # The third axis the first again (orthogonal to the second), angle 0.
                ax = jnp.concatenate([ax, ax[..., :1, :]], -2)
                a = jnp.concatenate([a, jnp.zeros_like(a[..., :1])], -1)
            q = davenport_to_quat(ax, a, order=order)
        _raise_if_not_orthogonal(fn, q, ax, a)
        return cls._new(q)

    @staticmethod
    def identity(num: int | None = None, *, shape: int | tuple[int, ...] | None = None) -> Rotation:
        r"""The identity rotation(s): `Rotation.identity().wxyz == [1, 0, 0, 0]`.

        **Arguments:**

        - `num`: the number of rotations; `None` (default) for a single rotation.
        - `shape`: the batch shape instead of `num` (not both).

        **Returns:**

        A `Rotation` of shape `()` (single), `(num,)` or `shape`.
        """
        # A staticmethod, as SciPy's: too many positional arguments then raise SciPy's
        # TypeError ("takes from 0 to 1 positional arguments"), which counts no `cls`.
        return Rotation._new(quat_identity(_shape_arg("Rotation.identity", num, shape)))

    @staticmethod
    def random(
        num: int | None = None,
        rng=None,
        *,
        shape: int | tuple[int, ...] | None = None,
        random_state=None,
    ) -> Rotation:
        r"""Random rotations, uniform on SO(3) (Haar measure).

        With a NumPy `rng` (a `numpy.random.Generator`, a seed, or `None` for fresh
        entropy) the sample is SciPy's: `Rotation.random(n, rng=s)` is the rotation of
        `scipy...Rotation.random(n, rng=s)` (a normal 4-vector per rotation, read scalar
        last, normalised). With a JAX PRNG key it is `quat_random(key, shape)`, which works
        under `jit` and `vmap`.

        **Arguments:**

        - `num`: the number of rotations; `None` (default) for a single rotation.
        - `rng`: a `numpy.random.Generator`, a seed for `numpy.random.default_rng`, `None`,
          or a JAX PRNG key.
        - `shape`: the batch shape instead of `num` (not both).
        - `random_state`: SciPy's legacy keyword (before `rng`), with its legacy meaning:
          a `numpy.random.RandomState`, or a seed of one; the sample is then SciPy's
          `Rotation.random(n, random_state=s)`. Not together with `rng`.

        **Returns:**

        A `Rotation` of shape `()` (single), `(num,)` or `shape`.
        """
        # A staticmethod, as SciPy's (see `identity`).
        fn = "Rotation.random"
        batch = _shape_arg(fn, num, shape)
        if random_state is not None:
            if rng is not None:
                raise TypeError(f"{fn}: pass `rng` or the legacy `random_state`, not both.")
            # SciPy's `check_random_state`: a seed makes a legacy RandomState.
            if not isinstance(random_state, np.random.RandomState):
                random_state = np.random.RandomState(random_state)
            return Rotation.from_quat(random_state.normal(size=batch + (4,)))
        if _is_jax_key(rng):
            return Rotation._new(quat_random(rng, batch))
        sample = np.random.default_rng(rng).normal(size=batch + (4,))
        return Rotation.from_quat(sample)

    @classmethod
    def create_group(cls, group: object, axis: object = "Z") -> Rotation:
        r"""A finite rotation group, SciPy's elements in SciPy's order, canonical:
        `Rotation.create_group(g, axis).wxyz == quat_group(g, axis=axis)`.

        **Arguments:**

        - `group`: `"I"`, `"O"`, `"T"`, `"Cn"` or `"Dn"` (`n` a positive integer); a
          non-string raises `ValueError`, as SciPy (hence the annotation `object`).
        - `axis`: the axis of `Cn` and `Dn`, `"X"`, `"Y"` or `"Z"` (or lowercase); a
          non-string raises `ValueError`.

        **Returns:**

        A stacked `Rotation` of shape `(|G|,)`.
        """
        fn = "Rotation.create_group"
        # SciPy's checks, before quat_group's annotations could reject the type first.
        if not isinstance(group, str):
            raise ValueError(f"{fn}: `group` argument must be a string, got {group!r}")
        if not isinstance(axis, str):
            raise ValueError(f"{fn}: `axis` must be one of 'X', 'Y', 'Z', got {axis!r}")
        return cls._new(quat_group(group, axis=axis))

    @classmethod
    def align_vectors(
        cls,
        a: RealArrayLike,
        b: RealArrayLike,
        weights: RealArrayLike | None = None,
        return_sensitivity: Flag = False,
    ):
        r"""The rotation that best aligns vectors `b` onto `a` (Wahba's problem), SciPy's
        special cases included: `Rotation.align_vectors(a, b)[0].wxyz ==
        align_vectors(a, b)[0]`, so `rot.apply(b[i]) ≈ a[i]`.

        **Arguments:**

        - `a`, `b`: shape `(N, 3)` (or `(3,)`, one pair); also `(..., N, 3)`, a batch of
          problems (SciPy's NumPy backend raises there).
        - `weights`: non-negative, shape `(..., N)`; at most one `inf` (its pair aligned
          exactly).
        - `return_sensitivity`: also return the sensitivity matrix (not for one pair nor
          with an infinite weight).

        Where SciPy raises on a value (a negative weight, two infinite weights, a zero
        primary vector), `ValueError` for concrete input, NaN when traced.

        **Returns:**

        `(rotation, rssd)` or `(rotation, rssd, sensitivity)`: a single rotation for one
        problem, the rssd of shape `()` and the sensitivity `(3, 3)` (batches prepend).
        """
        fn = "Rotation.align_vectors"
        flag = check_flag(fn, "return_sensitivity", return_sensitivity)
        _check_align_shapes(fn, a, b, weights)
        concrete = _concrete(a, b, weights)
        if concrete:
            # SciPy's value errors, with its messages, before the function layer's NaN.
            an, bn = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
            w = None if weights is None else np.asarray(weights, dtype=np.float64)
            n_pairs = an.shape[-2] if an.ndim >= 2 else 1
            n_inf = 0 if w is None else int(np.max(np.sum(np.isposinf(w), axis=-1), initial=0))
            if flag and (n_pairs == 1 or n_inf > 0):
                raise ValueError(
                    f"{fn}: Cannot return sensitivity matrix with an infinite weight or one "
                    "vector pair"
                )
            if w is not None and np.any(w < 0):
                raise ValueError(f"{fn}: `weights` may not contain negative values")
            if n_inf > 1:
                raise ValueError(f"{fn}: Only one infinite weight is allowed")
        out = _align_vectors(a, b, weights, return_sensitivity=flag)
        if concrete and np.any(np.isnan(np.asarray(out[0]))):
            an, bn = np.atleast_2d(an), np.atleast_2d(bn)
            if n_pairs == 1:
                primary = np.ones(an.shape[:-1], bool)
            else:
                primary = np.isposinf(w) if w is not None else np.zeros(an.shape[:-1], bool)
            zero = ~np.any(an != 0, axis=-1) | ~np.any(bn != 0, axis=-1)
            if np.any(primary & zero):
                raise ValueError(f"{fn}: Cannot align zero length primary vectors")
        return (cls._new(out[0]), *out[1:])

    @classmethod
    def concatenate(cls, rotations: Rotation | Iterable[Rotation]) -> Rotation:
        r"""Concatenate rotations along the first axis (single rotations count as one).

        `Rotation.concatenate([p, q]).wxyz == jnp.concatenate([p.wxyz, q.wxyz])` for
        stacked `p`, `q`.

        **Arguments:**

        - `rotations`: a `Rotation` (returned as it is) or a sequence of them.

        **Returns:**

        A stacked `Rotation`.
        """
        if isinstance(rotations, Rotation):
            return cls._new(rotations.wxyz)
        rotations = list(rotations)
        if not all(isinstance(r, Rotation) for r in rotations):
            raise TypeError("Rotation.concatenate: input must contain Rotation objects only")
        qs = common_float(*[jnp.atleast_2d(r.wxyz) for r in rotations])
        return cls._new(jnp.concatenate(qs, axis=0))

    # ----------------------------------------------------------------------------------
    # Representations
    # ----------------------------------------------------------------------------------

    def as_quat(
        self, canonical: Flag = False, *, scalar_first: Flag = False
    ) -> Float[Array, "*batch 4"]:
        r"""Represent as unit quaternions, scalar last `(x, y, z, w)` by default (SciPy).

        `r.as_quat(scalar_first=True) == r.wxyz`, canonical ($w \ge 0$) whatever
        `canonical` says (see the class notes).

        **Arguments:**

        - `canonical`: accepted for SciPy; the result is canonical either way.
        - `scalar_first`: whether to return `(w, x, y, z)`.

        **Returns:**

        Shape `(*r.shape, 4)`.
        """
        check_flag("Rotation.as_quat", "canonical", canonical)
        scalar_first = check_flag("Rotation.as_quat", "scalar_first", scalar_first)
        return self.wxyz if scalar_first else quat_to_xyzw(self.wxyz)

    def as_matrix(self) -> Float[Array, "*batch 3 3"]:
        r"""Represent as rotation matrices: `r.as_matrix() == quat_to_matrix(r.wxyz)`.

        **Returns:**

        Shape `(*r.shape, 3, 3)`.
        """
        return quat_to_matrix(self.wxyz)

    def as_rotvec(self, degrees: Flag = False) -> Float[Array, "*batch 3"]:
        r"""Represent as rotation vectors, $|v| \in [0, \pi]$:
        `r.as_rotvec() == quat_to_rotvec(r.wxyz)`.

        **Arguments:**

        - `degrees`: whether $|v|$ is in degrees.

        **Returns:**

        Shape `(*r.shape, 3)`.
        """
        degrees = check_flag("Rotation.as_rotvec", "degrees", degrees)
        return quat_to_rotvec(self.wxyz, degrees=degrees)

    def as_euler(
        self, seq: str, degrees: Flag = False, *, suppress_warnings: Flag = False
    ) -> Float[Array, "*batch 3"]:
        r"""Represent as Euler angles in one of the 24 conventions:
        `r.as_euler(seq) == quat_to_euler(r.wxyz, seq)`.

        At gimbal lock the third angle is set to 0, as in SciPy; for concrete input a
        `UserWarning` says so (within $10^{-7}$ rad of lock, SciPy's threshold), unless
        `suppress_warnings`.

        **Arguments:**

        - `seq`: 3 axes, lowercase extrinsic or uppercase intrinsic.
        - `degrees`: whether to return degrees.
        - `suppress_warnings`: whether to skip the gimbal-lock warning.

        **Returns:**

        Shape `(*r.shape, 3)`, the angles in the order of the letters.
        """
        fn = "Rotation.as_euler"
        parse_seq(fn, seq)
        degrees = check_flag(fn, "degrees", degrees)
        suppress = check_flag(fn, "suppress_warnings", suppress_warnings)
        angles = quat_to_euler(self.wxyz, seq, degrees=degrees)
        if not suppress and _concrete(angles):
            locked = euler_is_gimbal_locked(angles, seq, atol=_GIMBAL_WARN_ATOL, degrees=degrees)
            if np.any(np.asarray(locked)):
                warnings.warn(
                    "Gimbal lock detected. Setting third angle to zero since it is not "
                    "possible to uniquely determine all angles.",
                    stacklevel=2,
                )
        return angles

    def as_mrp(self) -> Float[Array, "*batch 3"]:
        r"""Represent as modified Rodrigues parameters, $|p| \le 1$ (angles in
        $[0, \pi]$): `r.as_mrp() == quat_to_mrp(r.wxyz)`.

        **Returns:**

        Shape `(*r.shape, 3)`.
        """
        return quat_to_mrp(self.wxyz)

    def as_davenport(
        self,
        axes: RealArrayLike,
        order: str,
        degrees: Flag = False,
        *,
        suppress_warnings: Flag = False,
    ) -> Float[Array, "*batch 3"]:
        r"""Represent as Davenport angles about three given axes:
        `r.as_davenport(n, order) == quat_to_davenport(r.wxyz, n, order=order)`.

        At gimbal lock the third angle is set to 0, as in SciPy; for concrete input a
        `UserWarning` says so (the middle angle within $10^{-7}$ rad of the ends of its
        range, SciPy's test), unless `suppress_warnings`.

        **Arguments:**

        - `axes`: three axes as rows, shape `(..., 3, 3)`, consecutive ones orthogonal
          (otherwise `ValueError` for concrete input, NaN when traced); its batch
          broadcasts against `r.shape`.
        - `order`: `"e"`/`"extrinsic"` or `"i"`/`"intrinsic"`.
        - `degrees`: whether to return degrees.
        - `suppress_warnings`: whether to skip the gimbal-lock warning.

        **Returns:**

        Shape `(*broadcast(r.shape, axes.shape[:-2]), 3)`, the angles in the order of the
        axes.
        """
        fn = "Rotation.as_davenport"
        order = _check_order(fn, order)
        degrees = check_flag(fn, "degrees", degrees)
        suppress = check_flag(fn, "suppress_warnings", suppress_warnings)
        ax = as_float(axes, "axes", fn=fn)
        _expect_shape(fn, "`axes` (3 axes as rows)", ax, (3, 3))
        _broadcast(
            fn,
            f"Expected `axes` to match number of rotations, got `axes` of batch shape "
            f"{_fmt_shape(ax.shape[:-2])} for rotations of shape {_fmt_shape(self.shape)}, "
            "which do not broadcast.",
            ax.shape[:-2],
            self.shape,
        )
        angles = quat_to_davenport(self.wxyz, ax, order=order, degrees=degrees)
        _raise_if_not_orthogonal(fn, angles, ax, self.wxyz)
        if not suppress and _concrete(angles, ax):
            if _davenport_locked(angles, ax, order in ("i", "intrinsic"), degrees):
                warnings.warn(
                    "Gimbal lock detected. Setting third angle to zero since it is not "
                    "possible to uniquely determine all angles.",
                    stacklevel=2,
                )
        return angles

    # ----------------------------------------------------------------------------------
    # Operations
    # ----------------------------------------------------------------------------------

    def apply(self, vectors: RealArrayLike, inverse: Flag = False) -> Float[Array, "*batch 3"]:
        r"""Rotate vectors: `r.apply(v) == r.as_matrix() @ v` (active), and
        `r.apply(v, inverse=True) == r.as_matrix().T @ v`.

        **Arguments:**

        - `vectors`: shape `(..., 3)`; its batch broadcasts against `r.shape`.
        - `inverse`: whether to apply the inverse rotation.

        **Returns:**

        Shape `(*broadcast(r.shape, vectors.shape[:-1]), 3)`.
        """
        fn = "Rotation.apply"
        inverse = check_flag(fn, "inverse", inverse)
        v = as_float(vectors, "vectors", fn=fn)
        if v.ndim == 0 or v.shape[-1] != 3:
            raise ValueError(
                f"{fn}: Expected input of shape (..., 3) as `vectors`, got {_fmt_shape(v.shape)}."
            )
        _broadcast(
            fn,
            f"Cannot broadcast {_fmt_shape(self.shape)} rotations to {_fmt_shape(v.shape[:-1])} "
            f"vectors (`vectors` of shape {_fmt_shape(v.shape)}).",
            self.shape,
            v.shape[:-1],
        )
        q = quat_conjugate(self.wxyz) if inverse else self.wxyz
        return quat_rotate(q, v)

    def __mul__(self, other: Rotation) -> Rotation | types.NotImplementedType:
        r"""Compose: `p * q` is "`q` first, then `p`",
        `(p * q).as_matrix() == p.as_matrix() @ q.as_matrix()`; the batch shapes broadcast.
        """
        if not isinstance(other, Rotation):
            return NotImplemented
        _broadcast(
            "Rotation.__mul__",
            f"Cannot broadcast {_fmt_shape(self.shape)} rotations in first (`self`) to "
            f"{_fmt_shape(other.shape)} rotations in second object (`other`).",
            self.shape,
            other.shape,
        )
        q = quat_multiply(self.wxyz, other.wxyz)
        return type(self)._new(quat_canonicalize(quat_normalize(q)))

    def __pow__(self, n, modulus: None = None) -> Rotation:
        r"""Power: the angle scaled by `n` about the same axis,
        `r ** n == Rotation.from_rotvec(n * r.as_rotvec())` (principal root for fractional
        `n`); for a concrete `n` of 0, 1 or -1 exactly the identity, `r` and `r.inv()`.
        """
        if modulus is not None:
            raise NotImplementedError("Rotation.__pow__: modulus not supported")
        if not isinstance(n, numbers.Real):
            n = float_input("Rotation.__pow__", "n", n)
            if n.shape == (1,):
                n = n[0]
            elif n.ndim != 0:
                raise ValueError(
                    "Rotation.__pow__: Array exponent must be a scalar: argument `n` must have "
                    "shape () or (1,), got "
                    f"{tuple(n.shape)}"
                )
        if _concrete(n):
            if n == 0:
                return type(self).identity(shape=self.shape)
            if n == 1:
                return type(self)._new(self.wxyz)
            if n == -1:
                return self.inv()
        q = rotvec_to_quat(n * quat_to_rotvec(self.wxyz))
        return type(self)._new(quat_canonicalize(q))

    def inv(self) -> Rotation:
        r"""The inverse rotations: `r.inv().as_matrix() == r.as_matrix().T`, and
        `r.inv().wxyz == quat_canonicalize(quat_conjugate(r.wxyz))`.

        **Returns:**

        A `Rotation` of shape `r.shape`.
        """
        return type(self)._new(quat_canonicalize(quat_conjugate(self.wxyz)))

    def magnitude(self) -> Float[Array, "*batch"]:
        r"""The rotation angles, in $[0, \pi]$: `r.magnitude() == |r.as_rotvec()|`.

        **Returns:**

        Shape `r.shape`.
        """
        return quat_distance(quat_identity(dtype=self.wxyz.dtype), self.wxyz)

    def approx_equal(
        self, other: Rotation, atol=None, degrees: Flag = False
    ) -> Bool[Array, "*batch"]:
        r"""Whether the angle between two rotations is below `atol`:
        `p.approx_equal(q) == ((q * p.inv()).magnitude() < atol)`.

        **Arguments:**

        - `other`: rotations; the batch shapes broadcast.
        - `atol`: the angular tolerance; `None` for $10^{-8}$ rad (SciPy's default).
        - `degrees`: whether `atol` is in degrees (with `atol=None` a warning, as SciPy).

        **Returns:**

        Booleans, shape `broadcast(p.shape, q.shape)`.
        """
        fn = "Rotation.approx_equal"
        degrees = check_flag(fn, "degrees", degrees)
        atol = check_tolerance(fn, "atol", atol)
        if atol is None:
            if degrees:
                warnings.warn(
                    "atol must be set to use the degrees flag, defaulting to 1e-8 radians.",
                    stacklevel=2,
                )
            atol = _APPROX_EQUAL_ATOL
        elif degrees:
            atol = jnp.deg2rad(atol)
        _broadcast(
            fn,
            f"Expected broadcastable shapes in both rotations, got `self` of shape "
            f"{_fmt_shape(self.shape)} and `other` of shape {_fmt_shape(other.shape)}.",
            self.shape,
            other.shape,
        )
        return quat_distance(self.wxyz, other.wxyz) < atol

    def mean(self, weights: RealArrayLike | None = None, axis=None) -> Rotation:
        r"""The chordal L2 mean (Markley et al. 2007), over all rotations or over `axis`:
        `r.mean().wxyz == quat_mean(r.wxyz.reshape(-1, 4))`.

        **Arguments:**

        - `weights`: non-negative weights, broadcasting against `r.shape`; a negative
          weight raises `ValueError` (concrete) or gives NaN (traced).
        - `axis`: an axis or a tuple of axes of `r.shape` to average over; `None` for all.

        **Returns:**

        A `Rotation` of the remaining batch shape (single for `axis=None`).
        """
        fn = "Rotation.mean"
        q = jnp.atleast_2d(self.wxyz)
        batch = q.shape[:-1]
        nd = len(batch)
        if batch[0] == 0:
            raise ValueError(f"{fn}: Mean of an empty rotation set is undefined.")
        if axis is None:
            axes = tuple(range(nd))
        elif isinstance(axis, numbers.Integral):
            axes = (int(axis),)
        elif isinstance(axis, tuple):
            axes = axis
        else:
            raise ValueError(f"{fn}: `axis` must be None, int, or tuple of ints.")
        if axes and (min(axes) < -nd or max(axes) > nd - 1):
            raise ValueError(f"{fn}: axis {axis} is out of bounds for rotations of shape {batch}.")
        axes = tuple(sorted({a % nd for a in axes}))
        keep = tuple(i for i in range(nd) if i not in axes)
        keep_shape = tuple(batch[i] for i in keep)
        order = keep + axes
        if weights is None:
            w = jnp.ones(batch, q.dtype)
        else:
            w = float_input(fn, "weights", weights)
            bad = (
                f"Expected `weights` to be broadcastable to rotation shape {_fmt_shape(batch)}, "
                f"got {_fmt_shape(w.shape)}."
            )
            if _broadcast(fn, bad, batch, w.shape) != batch:
                raise ValueError(f"{fn}: {bad}")
            if _concrete(w) and np.any(np.asarray(w) < 0):
                raise ValueError(f"{fn}: `weights` must be non-negative.")
            q, w = common_float(q, w)
            w = jnp.broadcast_to(w, batch)
        q = jnp.transpose(q, order + (nd,)).reshape(keep_shape + (-1, 4))
        w = jnp.transpose(w, order).reshape(keep_shape + (-1,))
        return type(self)._new(quat_mean(q, weights=w))

    def reduce(
        self,
        left: Rotation | None = None,
        right: Rotation | None = None,
        return_indices: Flag = False,
    ):
        r"""Reduce by symmetry groups: the rotation $l\, r\, g$ of smallest angle with $l$
        from `left`, $g$ from `right` (SciPy's `l * p * r`):
        `r.reduce(L, R).wxyz == quat_reduce(r.wxyz, left=L.wxyz, right=R.wxyz)`.

        **Arguments:**

        - `left`, `right`: `Rotation`s (e.g. `Rotation.create_group("O")`), or None for
          the identity.
        - `return_indices`: also return the indices into `left` and `right`.

        **Returns:**

        The reduced `Rotation` (of shape `r.shape`, canonical); with `return_indices`,
        `(reduced, i, j)` with integer indices of shape `r.shape`, `(1,)` for a single
        rotation (as SciPy), each None where its group is None.
        """
        fn = "Rotation.reduce"
        return_indices = check_flag(fn, "return_indices", return_indices)
        groups = []
        for name, g in (("left", left), ("right", right)):
            if g is not None and not isinstance(g, Rotation):
                raise TypeError(f"{fn}: `{name}` must be a Rotation or None, got {type(g)}")
            groups.append(None if g is None else jnp.atleast_2d(g.wxyz))
        q, i, j = quat_reduce(self.wxyz, left=groups[0], right=groups[1], return_indices=True)
        out = type(self)._new(q)
        if not return_indices:
            return out
        if self.single:
            i, j = (None if x is None else x.reshape(1) for x in (i, j))
        return out, i, j

    # ----------------------------------------------------------------------------------
    # Container
    # ----------------------------------------------------------------------------------

    @property
    def single(self) -> bool:
        """Whether this is a single rotation (`wxyz` of shape `(4,)`)."""
        return self.wxyz.ndim == 1

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape, `wxyz.shape[:-1]` (`()` for a single rotation)."""
        return tuple(self.wxyz.shape[:-1])

    def __bool__(self) -> bool:
        return True

    def __len__(self) -> int:
        if self.single:
            raise TypeError("Single rotation has no len().")
        return self.wxyz.shape[0]

    def _check_subscriptable(self):
        if self.single:
            raise TypeError("Single rotation is not subscriptable.")

    def __getitem__(self, indexer) -> Rotation:
        self._check_subscriptable()
        indexer = _index(indexer)
        _check_index_bounds(indexer, self.wxyz.shape[0])
        if indexer is Ellipsis:
            return type(self)._new(self.wxyz)
        return type(self)._new(self.wxyz[indexer, ...])

    def __setitem__(self, indexer, value: Rotation):
        self._check_subscriptable()
        if not isinstance(value, Rotation):
            raise TypeError("value must be a Rotation object")
        indexer = _index(indexer)
        _check_index_bounds(indexer, self.wxyz.shape[0])
        q = self.wxyz.at[indexer].set(value.wxyz.astype(self.wxyz.dtype))
        # Rebinds the field; the old array is not mutated.
        object.__setattr__(self, "wxyz", q)

    def __iter__(self) -> Iterator[Rotation]:
        # Not a generator itself, so that `iter(single)` raises at once.
        if self.single:
            raise TypeError("Single rotation is not iterable.")
        return (type(self)._new(self.wxyz[i]) for i in range(self.wxyz.shape[0]))

    def __repr__(self) -> str:
        if not _concrete(self.wxyz):
            return f"Rotation(wxyz={self.wxyz!r})"
        m = repr(np.asarray(self.as_matrix())).splitlines()
        m[1:] = [" " * 21 + line for line in m[1:]]
        return "Rotation.from_matrix(" + "\n".join(m) + ")"
